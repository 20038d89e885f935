"""Auxiliary frames conditioned on one feature: condition types C3–C13 (document 001, §5).

An auxiliary frame is connected to one feature of its owner and is moved by the
*smallest* translation or rotation that meets the condition the feature imposes:

====  ==========================================================  ==================
type  condition (document 001, section 5)                          feature
====  ==========================================================  ==================
C3    the origin lies on the line or plane                          line, plane
C4    the X-axis is perpendicular to the plane                      plane
C5    the Y-axis is perpendicular to the plane                      plane
C6    the Z-axis is perpendicular to the plane                      plane
C7    the (X,Y)-plane is perpendicular to the line or plane         line, plane
C8    the (X,Z)-plane is perpendicular to the line or plane         line, plane
C9    the (Y,Z)-plane is perpendicular to the line or plane         line, plane
C10   the (X,Y)-plane is parallel to the plane                      plane
C11   the (X,Z)-plane is parallel to the plane                      plane
C12   the (Y,Z)-plane is parallel to the plane                      plane
C13   the origin is the circle's centre and the (X,Y)-plane is      circle
      the circle's plane
====  ==========================================================  ==================

How each is met (T_owner_frame = [R | o], axes the columns of R):

- C3 translates the origin to its orthogonal projection on the feature (the text of
  §5); the rotation is kept.
- An axis perpendicular to a plane (C4–C6) is an axis parallel to the plane's normal;
  a coordinate plane parallel to a plane (C10–C12) is the same thing for the axis
  normal to that coordinate plane (C10 ≡ Z ∥ n, C11 ≡ Y ∥ n, C12 ≡ X ∥ n), so C6
  and C10, C5 and C11, C4 and C12 move a frame identically. The axis is turned onto
  whichever of +n and −n is nearer, by the rotation about the frame origin through the
  smallest angle (about axis × target). **Tie**: when the axis lies in the plane
  (90° from both), it is turned onto +n, the feature's own normal.
- A coordinate plane perpendicular to a *line* (C7–C9) has its normal axis (Z for C7,
  Y for C8, X for C9) parallel to the line: turned onto the nearer of ±d as above
  (tie: +d).
- A coordinate plane perpendicular to a *plane* (C7–C9) has its normal axis lying in
  that plane: the axis is turned onto its own projection into the plane (the smallest
  rotation, angle asin |axis·n|). **Tie**: when the axis is parallel to n every
  direction of the plane is 90° away; the frame is then turned by +90° about its
  first axis lying in the coordinate plane (X for C7 and C8, Y for C9).
- C13 moves the origin to the circle's centre and turns Z onto the nearer of ±n
  (tie: +n) by the smallest rotation; X and Y follow that rotation.

Rotations are about the frame's origin (the origin does not move), except in C3 and
C13 which translate it. Poses in metres; all features in the owner's frame.
"""

from __future__ import annotations

from typing import Any

import numpy as np
from numpy.typing import ArrayLike, NDArray

from rworld.errors import InvalidGeometryError
from rworld.geometry import tolerance
from rworld.geometry.features import Circle, Line, Plane
from rworld.geometry.transforms import as_pose

Array = NDArray[np.float64]

CONDITION_TYPES = tuple(f"C{k}" for k in range(3, 14))

#: Condition type -> feature kinds it accepts.
ACCEPTED_KINDS: dict[str, tuple[str, ...]] = {
    "C3": ("line", "plane"),
    "C4": ("plane",),
    "C5": ("plane",),
    "C6": ("plane",),
    "C7": ("line", "plane"),
    "C8": ("line", "plane"),
    "C9": ("line", "plane"),
    "C10": ("plane",),
    "C11": ("plane",),
    "C12": ("plane",),
    "C13": ("circle",),
}

_AXIS_PARALLEL = {"C4": 0, "C5": 1, "C6": 2, "C10": 2, "C11": 1, "C12": 0}
# C7..C9: (axis normal to the coordinate plane, first axis in it used to break ties)
_PLANE_NORMAL_AXIS = {"C7": (2, 0), "C8": (1, 0), "C9": (0, 1)}


def rotation_between(a: ArrayLike, b: ArrayLike) -> Array:
    """The smallest rotation (3, 3) turning unit vector ``a`` onto unit vector ``b``.

    Rodrigues' formula about a × b. For ``a`` = −``b`` no smallest rotation is unique;
    callers avoid that case (they pick the nearer of ±b).
    """
    a = np.asarray(a, dtype=float)
    b = np.asarray(b, dtype=float)
    axis = np.cross(a, b)
    s = float(np.linalg.norm(axis))
    c = float(a @ b)
    if s < tolerance.ZERO_LENGTH:
        if c > 0:
            return np.eye(3)
        raise InvalidGeometryError("opposite vectors have no unique smallest rotation")
    k = axis / s
    K = np.array([[0.0, -k[2], k[1]], [k[2], 0.0, -k[0]], [-k[1], k[0], 0.0]])
    angle = float(np.arctan2(s, c))
    return np.eye(3) + np.sin(angle) * K + (1.0 - np.cos(angle)) * (K @ K)


def _axis_rotation(axis: Array, angle: float) -> Array:
    k = axis / np.linalg.norm(axis)
    K = np.array([[0.0, -k[2], k[1]], [k[2], 0.0, -k[0]], [-k[1], k[0], 0.0]])
    return np.eye(3) + np.sin(angle) * K + (1.0 - np.cos(angle)) * (K @ K)


def _align_axis_parallel(R: Array, axis: int, target: Array) -> Array:
    """R turned so column ``axis`` is ±target (nearer sign; tie → +target)."""
    a = R[:, axis]
    goal = target if float(a @ target) >= 0.0 else -target
    return rotation_between(a, goal) @ R


def _align_axis_into_plane(R: Array, axis: int, tie_axis: int, n: Array) -> Array:
    """R turned so column ``axis`` lies in the plane with normal n (smallest rotation)."""
    a = R[:, axis]
    inplane = a - float(a @ n) * n
    norm = float(np.linalg.norm(inplane))
    if norm < tolerance.ZERO_LENGTH:
        return _axis_rotation(R[:, tie_axis], np.pi / 2.0) @ R
    return rotation_between(a, inplane / norm) @ R


def _check_kind(condition_type: str, feature: Any) -> str:
    if condition_type not in ACCEPTED_KINDS:
        raise InvalidGeometryError(
            f"unknown condition type {condition_type!r}; auxiliary frames take C3 ... C13 "
            "(C1 and C2 condition natural frames through registration)"
        )
    kind = getattr(feature, "kind", None)
    if kind not in ACCEPTED_KINDS[condition_type]:
        raise InvalidGeometryError(
            f"condition {condition_type} needs a "
            f"{' or '.join(ACCEPTED_KINDS[condition_type])} feature, "
            f"got {kind or type(feature).__name__}"
        )
    return str(kind)


def condition_frame(
    T_owner_frame: ArrayLike, feature: Plane | Line | Circle, condition_type: str
) -> Array:
    """The auxiliary frame's new pose meeting ``condition_type`` for ``feature``.

    Parameters
    ----------
    T_owner_frame : array_like, shape (4, 4)
        Current pose of the auxiliary frame in its owner's frame (metres).
    feature : Plane, Line or Circle
        The feature, in the owner's frame (see :data:`ACCEPTED_KINDS`).
    condition_type : {'C3', ..., 'C13'}

    Returns
    -------
    ndarray, shape (4, 4)
        ``T_owner_frame`` after the smallest translation (C3), rotation about the
        origin (C4–C12) or translation and rotation (C13) that meets the condition;
        ties broken as the module docstring states. A frame that already meets the
        condition is returned unchanged (to round-off).

    Raises
    ------
    InvalidGeometryError
        Unknown condition type, a feature kind the condition does not accept, or an
        invalid pose.
    """
    T = as_pose(T_owner_frame, "T_owner_frame")
    kind = _check_kind(condition_type, feature)
    R, o = T[:3, :3], T[:3, 3]
    out = T.copy()
    if condition_type == "C3":
        if kind == "plane":
            plane: Plane = feature  # type: ignore[assignment]
            out[:3, 3] = o - float(plane.signed_distance(o)) * plane.normal
        else:
            out[:3, 3] = feature.project(o)  # type: ignore[union-attr]
        return out
    if condition_type in _AXIS_PARALLEL:
        out[:3, :3] = _align_axis_parallel(R, _AXIS_PARALLEL[condition_type], feature.normal)  # type: ignore[union-attr]
    elif condition_type in _PLANE_NORMAL_AXIS:
        axis, tie = _PLANE_NORMAL_AXIS[condition_type]
        if kind == "line":
            out[:3, :3] = _align_axis_parallel(R, axis, feature.direction)  # type: ignore[union-attr]
        else:
            out[:3, :3] = _align_axis_into_plane(R, axis, tie, feature.normal)  # type: ignore[union-attr]
    else:  # C13
        circle: Circle = feature  # type: ignore[assignment]
        out[:3, :3] = _align_axis_parallel(R, 2, circle.normal)
        out[:3, 3] = circle.center
    return as_pose(out, "conditioned pose")


def meets_condition(
    T_owner_frame: ArrayLike,
    feature: Plane | Line | Circle,
    condition_type: str,
    atol: float = 1e-9,
) -> bool:
    """Whether a frame meets ``condition_type`` for ``feature`` to ``atol`` (m, rad-ish)."""
    T = as_pose(T_owner_frame, "T_owner_frame")
    kind = _check_kind(condition_type, feature)
    R, o = T[:3, :3], T[:3, 3]
    if condition_type == "C3":
        if kind == "plane":
            return abs(float(feature.signed_distance(o))) <= atol  # type: ignore[union-attr]
        return float(feature.distance(o[None])[0]) <= atol  # type: ignore[union-attr]
    if condition_type in _AXIS_PARALLEL:
        a = R[:, _AXIS_PARALLEL[condition_type]]
        return float(np.linalg.norm(np.cross(a, feature.normal))) <= atol  # type: ignore[union-attr]
    if condition_type in _PLANE_NORMAL_AXIS:
        a = R[:, _PLANE_NORMAL_AXIS[condition_type][0]]
        if kind == "line":
            return float(np.linalg.norm(np.cross(a, feature.direction))) <= atol  # type: ignore[union-attr]
        return abs(float(a @ feature.normal)) <= atol  # type: ignore[union-attr]
    circle: Circle = feature  # type: ignore[assignment]
    return (
        float(np.linalg.norm(o - circle.center)) <= atol
        and float(np.linalg.norm(np.cross(R[:, 2], circle.normal))) <= atol
    )
