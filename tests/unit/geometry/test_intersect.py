from __future__ import annotations

import numpy as np
import pytest

from rworld.errors import DegenerateGeometryError
from rworld.geometry.features import Line, Plane
from rworld.geometry.intersect import (
    line_line_closest_points,
    line_line_intersection,
    line_plane_intersection,
    plane_plane_intersection,
    three_planes_intersection,
)


def test_skew_lines_closest_points_are_the_common_perpendicular() -> None:
    a, b = line_line_closest_points(Line([0, 0, 0], [1, 0, 0]), Line([5, 3, 2], [0, 1, 0]))
    np.testing.assert_allclose(a, [5, 0, 0])
    np.testing.assert_allclose(b, [5, 0, 2])
    np.testing.assert_allclose(
        line_line_intersection(Line([0, 0, 0], [1, 1, 0]), Line([2, 0, 0], [0, 1, 0])), [2, 2, 0]
    )


def test_line_plane_and_three_planes() -> None:
    p = line_plane_intersection(Line([1, 1, 5], [0, 0, -1]), Plane([0, 0, 1], -2))
    np.testing.assert_allclose(p, [1, 1, 2])
    q = three_planes_intersection(Plane([1, 0, 0], -1), Plane([0, 1, 0], -2), Plane([0, 0, 1], -3))
    np.testing.assert_allclose(q, [1, 2, 3])


def test_plane_plane_line() -> None:
    line = plane_plane_intersection(Plane([1, 0, 0], -1), Plane([0, 1, 0], -2))
    np.testing.assert_allclose(line.direction, [0, 0, 1])
    np.testing.assert_allclose(line.point, [1, 2, 0], atol=1e-15)


@pytest.mark.parametrize(
    "call",
    [
        lambda: line_line_closest_points(Line([0, 0, 0], [1, 0, 0]), Line([0, 1, 0], [-1, 0, 0])),
        lambda: line_plane_intersection(Line([0, 0, 0], [1, 0, 0]), Plane([0, 0, 1], 0)),
        lambda: plane_plane_intersection(Plane([0, 0, 1], 0), Plane([0, 0, -1], 3)),
        lambda: three_planes_intersection(
            Plane([1, 0, 0], 0), Plane([0, 1, 0], 0), Plane([1, 1, 0], 0)
        ),
    ],
)
def test_parallel_inputs_are_degenerate(call) -> None:
    with pytest.raises(DegenerateGeometryError):
        call()
