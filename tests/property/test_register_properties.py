"""Properties of frames from features: exact recovery, proper rotations (Hypothesis)."""

from __future__ import annotations

import numpy as np
from hypothesis import assume, given, settings
from hypothesis import strategies as st
from scipy.spatial.transform import Rotation

from rworld.calibration.register import intersection_points, register_features
from rworld.geometry.features import Line, Plane, Point

seeds = st.integers(min_value=0, max_value=2**32 - 1)


def _pose(rng: np.random.Generator, scale: float = 10.0) -> np.ndarray:
    T = np.eye(4)
    T[:3, :3] = Rotation.random(random_state=rng.integers(2**31)).as_matrix()
    T[:3, 3] = rng.normal(size=3) * scale
    return T


def _features(rng: np.random.Generator, n_planes: int, n_lines: int, n_points: int):
    out = [Plane(rng.normal(size=3), rng.normal()) for _ in range(n_planes)]
    out += [Line(rng.normal(size=3), rng.normal(size=3)) for _ in range(n_lines)]
    out += [Point(rng.normal(size=3)) for _ in range(n_points)]
    return out


@settings(max_examples=80, deadline=None)
@given(
    seed=seeds,
    counts=st.sampled_from(
        [
            (3, 0, 0),
            (5, 0, 0),
            (0, 2, 0),
            (0, 3, 0),
            (0, 0, 3),
            (0, 0, 6),
            (1, 1, 0),
            (2, 1, 1),
            (1, 0, 2),
        ]
    ),
)
def test_oriented_registration_recovers_a_random_pose(seed: int, counts) -> None:
    rng = np.random.default_rng(seed)
    T = _pose(rng)
    pairs = [(f, f.transformed(T)) for f in _features(rng, *counts)]
    reg = register_features(pairs, oriented=True)
    np.testing.assert_allclose(reg.pose, T, atol=1e-9)
    assert reg.orthogonality_error < 1e-12
    assert np.linalg.det(reg.pose[:3, :3]) > 0


@settings(max_examples=80, deadline=None)
@given(
    seed=seeds,
    counts=st.sampled_from([(4, 0, 0), (6, 0, 0), (0, 3, 0), (2, 2, 0), (0, 0, 3), (1, 1, 2)]),
    flip=st.booleans(),
)
def test_unoriented_registration_ignores_signs(seed: int, counts, flip: bool) -> None:
    rng = np.random.default_rng(seed)
    T = _pose(rng)
    pairs = []
    for f in _features(rng, *counts):
        m = f.transformed(T)
        if flip and not isinstance(m, Point):
            m = m.flipped()
        pairs.append((f, m))
    # random lines may run too near parallel to a plane or each other (sine < 1e-2) for
    # an intersection to be formed; such draws cannot give 3 points and are skipped
    Pn, _, _ = intersection_points(pairs)
    assume(len(Pn) >= 3 and np.linalg.svd(Pn - Pn.mean(axis=0), compute_uv=False)[1] > 1e-3)
    reg = register_features(pairs, oriented=False)
    np.testing.assert_allclose(reg.pose, T, atol=1e-8)
    assert reg.orthogonality_error < 1e-12


@settings(max_examples=60, deadline=None)
@given(seed=seeds)
def test_orthogonal_method_stays_a_rotation_under_coefficient_errors(seed: int) -> None:
    """Document 001, 4.1.3.3 sensitivity analysis: 0.1–1 % relative coefficient errors."""
    rng = np.random.default_rng(seed)
    T = _pose(rng)
    pairs = []
    for f in _features(rng, 5, 0, 0):
        m = f.transformed(T)
        q = np.append(m.normal, m.offset) * (1 + rng.uniform(0.001, 0.01, 4))
        pairs.append((f, Plane(q[:3], q[3])))
    reg = register_features(pairs, method="orthogonal")
    R = reg.pose[:3, :3]
    assert np.max(np.abs(R.T @ R - np.eye(3))) < 1e-12
    assert np.linalg.det(R) > 0
