from __future__ import annotations

import json

import numpy as np
import pytest
from scipy.spatial.transform import Rotation

from rworld.errors import InvalidGeometryError
from rworld.geometry.features import (
    Circle,
    Cylinder,
    Line,
    Plane,
    Point,
    Sphere,
    feature_from_dict,
)


def _pose(seed: int) -> np.ndarray:
    T = np.eye(4)
    T[:3, :3] = Rotation.random(random_state=seed).as_matrix()
    T[:3, 3] = np.random.default_rng(seed).normal(size=3)
    return T


FEATURES = [
    Plane([0, 0, 2], -3),
    Line([1, 2, 3], [0, 3, 4]),
    Circle([1, 0, 0], [0, 0, -5], 0.5),
    Sphere([0, 1, 0], 0.25),
    Cylinder([0, 0, 1], [1, 1, 0], 0.1),
    Point([4, 5, 6]),
]


def test_unit_vectors_are_normalised_and_plane_offset_scaled_with_them() -> None:
    plane = Plane([0, 0, 2], -3)
    np.testing.assert_allclose(plane.normal, [0, 0, 1])
    assert plane.offset == -1.5  # the same plane 2z - 3 = 0, with a unit normal
    np.testing.assert_allclose(Line([0, 0, 0], [0, 3, 4]).direction, [0, 0.6, 0.8])
    np.testing.assert_allclose(Plane.from_point_normal([0, 0, 5], [0, 0, 7]).point, [0, 0, 5])


@pytest.mark.parametrize("feature", FEATURES, ids=lambda f: f.kind)
def test_dict_round_trip_through_json(feature) -> None:
    data = json.loads(json.dumps(feature.to_dict()))
    again = feature_from_dict(feature.kind, data).to_dict()
    assert again.keys() == feature.to_dict().keys()
    for key, value in feature.to_dict().items():
        np.testing.assert_allclose(again[key], value, rtol=0, atol=1e-15)


@pytest.mark.parametrize("feature", FEATURES, ids=lambda f: f.kind)
def test_transformed_composes(feature) -> None:
    A, B = _pose(1), _pose(2)
    left = feature.transformed(A @ B).to_dict()
    right = feature.transformed(B).transformed(A).to_dict()
    for key in left:
        np.testing.assert_allclose(left[key], right[key], atol=1e-12)


def test_plane_transform_keeps_points_on_it() -> None:
    T = _pose(3)
    plane = Plane([1, 2, 3], 0.7)
    p = plane.point + np.cross(plane.normal, [1, 0, 0])
    moved = plane.transformed(T)
    q = T[:3, :3] @ p + T[:3, 3]
    assert abs(float(moved.signed_distance(q))) < 1e-12


@pytest.mark.parametrize(
    "make",
    [
        lambda: Plane([0, 0, 0], 1),
        lambda: Plane([np.nan, 0, 1], 1),
        lambda: Plane([0, 0, 1], np.inf),
        lambda: Line([0, 0], [1, 0, 0]),
        lambda: Sphere([0, 0, 0], -1),
        lambda: Circle([0, 0, 0], [0, 0, 1], 0),
        lambda: Cylinder([0, 0, 0], [0, 0, 1], float("nan")),
        lambda: Point(["a", 0, 0]),
        lambda: feature_from_dict("torus", {}),
        lambda: feature_from_dict("plane", {"normal": [0, 0, 1]}),
    ],
)
def test_invalid_geometry_is_refused(make) -> None:
    with pytest.raises(InvalidGeometryError):
        make()


def test_distances() -> None:
    assert Sphere([0, 0, 0], 1).signed_distance(np.array([[2.0, 0, 0]]))[0] == pytest.approx(1)
    assert Cylinder([0, 0, 0], [0, 0, 1], 1).signed_distance(np.array([[0.5, 0, 9]]))[
        0
    ] == pytest.approx(-0.5)
    assert Circle([0, 0, 0], [0, 0, 1], 1).distance(np.array([[1.0, 0, 1]]))[0] == pytest.approx(1)
    assert Line([0, 0, 0], [1, 0, 0]).distance(np.array([[5.0, 3, 4]]))[0] == pytest.approx(5)
