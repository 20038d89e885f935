from __future__ import annotations

import numpy as np
import pytest
from scipy.spatial.transform import Rotation

from rworld.calibration.conditions import (
    ACCEPTED_KINDS,
    CONDITION_TYPES,
    condition_frame,
    meets_condition,
)
from rworld.errors import InvalidGeometryError
from rworld.geometry.features import Circle, Line, Plane, Point
from rworld.geometry.transforms import rotation_angle

RNG = np.random.default_rng(5)
FEATURES = {
    "plane": Plane(RNG.normal(size=3), 0.3),
    "line": Line(RNG.normal(size=3), RNG.normal(size=3)),
    "circle": Circle(RNG.normal(size=3), RNG.normal(size=3), 0.05),
}


def _pose(seed: int) -> np.ndarray:
    T = np.eye(4)
    T[:3, :3] = Rotation.random(random_state=seed).as_matrix()
    T[:3, 3] = np.random.default_rng(seed).normal(size=3)
    return T


CASES = [(c, k) for c in CONDITION_TYPES for k in ACCEPTED_KINDS[c]]


@pytest.mark.parametrize("condition, kind", CASES)
@pytest.mark.parametrize("seed", range(5))
def test_condition_is_met_and_idempotent(condition, kind, seed) -> None:
    T = _pose(seed)
    T2 = condition_frame(T, FEATURES[kind], condition)
    assert meets_condition(T2, FEATURES[kind], condition)
    np.testing.assert_allclose(condition_frame(T2, FEATURES[kind], condition), T2, atol=1e-12)


@pytest.mark.parametrize("condition, kind", [c for c in CASES if c[0] not in ("C3", "C13")])
@pytest.mark.parametrize("seed", range(3))
def test_rotation_is_the_smallest_and_keeps_the_origin(condition, kind, seed) -> None:
    T = _pose(seed)
    feature = FEATURES[kind]
    T2 = condition_frame(T, feature, condition)
    np.testing.assert_allclose(T2[:3, 3], T[:3, 3])
    best = rotation_angle(np.linalg.inv(T) @ T2)
    rng = np.random.default_rng(seed)
    # random rotations meeting the condition, near the answer, are never smaller
    for _ in range(50):
        axis = rng.normal(size=3)
        angle = rng.uniform(0, 0.3)
        R = Rotation.from_rotvec(axis / np.linalg.norm(axis) * angle).as_matrix()
        Tc = T2.copy()
        Tc[:3, :3] = R @ T2[:3, :3]
        Tc = condition_frame(Tc, feature, condition)  # back onto the condition set
        assert rotation_angle(np.linalg.inv(T) @ Tc) >= best - 1e-12


def test_c3_projects_the_origin() -> None:
    T = np.eye(4)
    T[:3, 3] = [1, 2, 3]
    out = condition_frame(T, Plane([0, 0, 1], -1), "C3")
    np.testing.assert_allclose(out[:3, 3], [1, 2, 1])
    out = condition_frame(T, Line([0, 0, 0], [1, 0, 0]), "C3")
    np.testing.assert_allclose(out[:3, 3], [1, 0, 0])


def test_c6_turns_z_onto_the_nearer_normal_sign() -> None:
    T = np.eye(4)
    tilted = Plane([0.1, 0, -1], 0)  # normal nearly -Z
    out = condition_frame(T, tilted, "C6")
    np.testing.assert_allclose(out[:3, 2], -tilted.normal, atol=1e-15)
    assert rotation_angle(out) == pytest.approx(np.arctan(0.1))


def test_ties_are_broken_as_documented() -> None:
    T = np.eye(4)
    # Z lies in the plane x = 0: +n and -n are both 90° away -> +n
    out = condition_frame(T, Plane([1, 0, 0], 0), "C6")
    np.testing.assert_allclose(out[:3, 2], [1, 0, 0], atol=1e-15)
    # C7 with Z parallel to the plane's normal: +90° about X
    out = condition_frame(T, Plane([0, 0, 1], 0), "C7")
    np.testing.assert_allclose(out[:3, 0], [1, 0, 0], atol=1e-15)
    np.testing.assert_allclose(out[:3, 2], [0, -1, 0], atol=1e-15)


def test_c13_origin_at_centre_and_xy_in_the_circle_plane() -> None:
    circle = Circle([1, 2, 3], [0, 0, 1], 0.1)
    T = _pose(1)
    out = condition_frame(T, circle, "C13")
    np.testing.assert_allclose(out[:3, 3], [1, 2, 3])
    assert abs(abs(out[2, 2]) - 1) < 1e-12


def test_refusals() -> None:
    with pytest.raises(InvalidGeometryError, match="unknown condition"):
        condition_frame(np.eye(4), FEATURES["plane"], "C1")
    with pytest.raises(InvalidGeometryError, match="needs a plane"):
        condition_frame(np.eye(4), FEATURES["line"], "C6")
    with pytest.raises(InvalidGeometryError, match="needs a circle"):
        condition_frame(np.eye(4), Point([0, 0, 0]), "C13")
