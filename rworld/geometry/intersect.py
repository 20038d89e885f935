"""Intersections of lines and planes (document 001, section 4.2.2).

All functions take features of :mod:`rworld.geometry.features` in one frame and
return points (3,) in metres or a :class:`Line`. Parallel inputs are decided from
the sine of the angle between the directions against ``tolerance.PARALLEL_SINE``
and refused with a :class:`DegenerateGeometryError`.
"""

from __future__ import annotations

import numpy as np
from numpy.typing import NDArray

from rworld.errors import DegenerateGeometryError
from rworld.geometry import tolerance
from rworld.geometry.features import Line, Plane

Array = NDArray[np.float64]


def line_line_closest_points(line1: Line, line2: Line) -> tuple[Array, Array]:
    """The closest points of two lines: (point on line 1 (3,), point on line 2 (3,)).

    For intersecting lines both are the intersection point (to round-off); for skew
    lines they are the ends of the common perpendicular.

    Raises
    ------
    DegenerateGeometryError
        If the lines are parallel (every point is a closest point).
    """
    d1, d2 = line1.direction, line2.direction
    sine = float(np.linalg.norm(np.cross(d1, d2)))
    if sine < tolerance.PARALLEL_SINE:
        raise DegenerateGeometryError(
            "the two lines are parallel and have no unique closest points; use lines in "
            "different directions"
        )
    w = line1.point - line2.point
    b = float(d1 @ d2)
    d = float(d1 @ w)
    e = float(d2 @ w)
    denom = sine * sine
    s = (b * e - d) / denom
    t = (e - b * d) / denom
    return line1.point + s * d1, line2.point + t * d2


def line_line_intersection(line1: Line, line2: Line) -> Array:
    """The intersection of two (nearly) intersecting lines: the midpoint of the closest points.

    Raises
    ------
    DegenerateGeometryError
        If the lines are parallel.
    """
    p1, p2 = line_line_closest_points(line1, line2)
    return 0.5 * (p1 + p2)


def line_plane_intersection(line: Line, plane: Plane) -> Array:
    """The point (3,) where ``line`` meets ``plane``.

    Raises
    ------
    DegenerateGeometryError
        If the line is parallel to the plane.
    """
    dn = float(line.direction @ plane.normal)
    if abs(dn) < tolerance.PARALLEL_SINE:
        raise DegenerateGeometryError(
            "the line is parallel to the plane and does not meet it in one point; use a line "
            "that crosses the plane"
        )
    s = -float(plane.signed_distance(line.point)) / dn
    return line.point + s * line.direction


def plane_plane_intersection(plane1: Plane, plane2: Plane) -> Line:
    """The line where two planes meet; its point is the one nearest the origin.

    The direction is n1 × n2 (normalised).

    Raises
    ------
    DegenerateGeometryError
        If the planes are parallel.
    """
    direction = np.cross(plane1.normal, plane2.normal)
    sine = float(np.linalg.norm(direction))
    if sine < tolerance.PARALLEL_SINE:
        raise DegenerateGeometryError(
            "the two planes are parallel and do not meet in a line; use planes with different "
            "normals"
        )
    A = np.vstack([plane1.normal, plane2.normal])
    b = -np.array([plane1.offset, plane2.offset])
    point = np.linalg.lstsq(A, b, rcond=None)[0]  # minimum-norm: nearest the origin
    return Line(point, direction / sine)


def three_planes_intersection(plane1: Plane, plane2: Plane, plane3: Plane) -> Array:
    """The point (3,) common to three planes.

    Raises
    ------
    DegenerateGeometryError
        If two of the planes are parallel or the three share one direction
        (|det(n1, n2, n3)| below ``PARALLEL_SINE``).
    """
    N = np.vstack([plane1.normal, plane2.normal, plane3.normal])
    if abs(float(np.linalg.det(N))) < tolerance.PARALLEL_SINE:
        raise DegenerateGeometryError(
            "the three planes do not meet in one point (two are parallel, or all three "
            "contain one direction); use three planes whose normals span space"
        )
    return np.linalg.solve(N, -np.array([plane1.offset, plane2.offset, plane3.offset]))
