"""Node kinds of the world tree and their kind-specific properties.

RWORLD's four primitives (document 001, section 2): ``object`` (a rigid body:
mass, inertia, centre of mass, bounding box, optional mesh reference),
``device`` (a chain of joints and links; its joints arrive with the devices
issue), ``sensor`` (touch, tactile, proximity or presence, modelled as a box
in its own frame, with a range) and ``frame`` (a marked location).

Properties are plain frozen dataclasses, validated on construction and
converted to and from JSON-ready dicts for the service and the database.
"""

from __future__ import annotations

import re
from dataclasses import dataclass, fields
from enum import StrEnum
from typing import Any

import numpy as np

from rworld.errors import InvalidGeometryError
from rworld.geometry.transforms import Array, finite_array

WORLD = "world"
"""Name of the world root. It is not a node: it never moves and has no properties."""

NAME_PATTERN = re.compile(r"^[A-Za-z0-9_][A-Za-z0-9_.\-]{0,127}$")


class NodeKind(StrEnum):
    OBJECT = "object"
    DEVICE = "device"
    SENSOR = "sensor"
    FRAME = "frame"


class Affixment(StrEnum):
    """How a node is held by its parent (document 001, section 4)."""

    RIGID = "rigid"
    NONRIGID = "nonrigid"


class SensorType(StrEnum):
    TOUCH = "touch"
    TACTILE = "tactile"
    PROXIMITY = "proximity"
    PRESENCE = "presence"


def check_name(name: str, what: str = "node name") -> str:
    """``name`` if it is a usable node name; the world root's name is reserved.

    Raises
    ------
    InvalidGeometryError
        If the name is empty, too long, uses characters outside ``[A-Za-z0-9_.-]``,
        or is ``world``.
    """
    if not isinstance(name, str) or not NAME_PATTERN.match(name):
        raise InvalidGeometryError(
            f"{what} {name!r} is not valid: use 1-128 characters of letters, digits, "
            "'_', '.' and '-', not starting with '.' or '-'"
        )
    if name == WORLD:
        raise InvalidGeometryError(f"{what} 'world' is reserved for the world root; pick another")
    return name


def _vector(value: Any, what: str) -> Array:
    return finite_array(value, (3,), what)


def _positive_vector(value: Any, what: str) -> Array:
    v = _vector(value, what)
    if np.any(v <= 0):
        raise InvalidGeometryError(
            f"{what} must have three positive sizes in metres, got {v.tolist()}"
        )
    return v


@dataclass(frozen=True)
class Box:
    """An oriented box: centre (3,) and edge lengths (3,), in metres, axes of the owner's frame."""

    center: tuple[float, float, float]
    size: tuple[float, float, float]

    @classmethod
    def from_dict(cls, data: dict[str, Any], what: str = "box") -> Box:
        if not isinstance(data, dict) or "size" not in data:
            raise InvalidGeometryError(
                f"{what} must be {{'center': [x, y, z], 'size': [dx, dy, dz]}}"
            )
        center = _vector(data.get("center", [0.0, 0.0, 0.0]), f"{what}.center")
        size = _positive_vector(data["size"], f"{what}.size")
        return cls(tuple(center.tolist()), tuple(size.tolist()))

    def to_dict(self) -> dict[str, Any]:
        return {"center": list(self.center), "size": list(self.size)}


@dataclass(frozen=True)
class ObjectProperties:
    """A rigid object's physical properties, all in the object's own frame (SI units)."""

    mass: float | None = None
    center_of_mass: tuple[float, float, float] | None = None
    inertia: tuple[tuple[float, float, float], ...] | None = None
    bounding_box: Box | None = None
    mesh: str | None = None

    @classmethod
    def from_dict(cls, data: dict[str, Any]) -> ObjectProperties:
        mass = data.get("mass")
        if mass is not None:
            mass = float(finite_array(mass, (), "mass"))
            if mass < 0:
                raise InvalidGeometryError(f"mass must be >= 0 kg, got {mass}")
        com = data.get("center_of_mass")
        com_t = None if com is None else tuple(_vector(com, "center_of_mass").tolist())
        inertia = data.get("inertia")
        inertia_t = None if inertia is None else _inertia(inertia)
        box = data.get("bounding_box")
        box_v = None if box is None else Box.from_dict(box, "bounding_box")
        mesh = data.get("mesh")
        if mesh is not None and not isinstance(mesh, str):
            raise InvalidGeometryError("mesh must be a string (a file name or URI)")
        return cls(mass, com_t, inertia_t, box_v, mesh)  # type: ignore[arg-type]

    def to_dict(self) -> dict[str, Any]:
        return {
            "mass": self.mass,
            "center_of_mass": None if self.center_of_mass is None else list(self.center_of_mass),
            "inertia": None if self.inertia is None else [list(r) for r in self.inertia],
            "bounding_box": None if self.bounding_box is None else self.bounding_box.to_dict(),
            "mesh": self.mesh,
        }


def _inertia(value: Any) -> tuple[tuple[float, ...], ...]:
    """A 3×3 inertia tensor about the centre of mass: symmetric, positive semi-definite."""
    I = finite_array(value, (3, 3), "inertia")
    if not np.allclose(I, I.T, rtol=1e-9, atol=1e-12):
        raise InvalidGeometryError("inertia must be a symmetric 3×3 tensor (kg·m²)")
    eig = np.linalg.eigvalsh(I)
    scale = max(float(np.max(np.abs(eig))), 1e-300)
    if eig[0] < -1e-9 * scale:
        raise InvalidGeometryError(
            f"inertia must be positive semi-definite; its smallest eigenvalue is {eig[0]:.3g}"
        )
    # Triangle inequality of the principal moments: a physical body obeys it.
    e = np.sort(eig)
    if e[2] > e[0] + e[1] + 1e-9 * scale:
        raise InvalidGeometryError(
            "inertia violates the triangle inequality of principal moments "
            f"({e.tolist()}); no rigid body has it"
        )
    return tuple(tuple(row) for row in I.tolist())


@dataclass(frozen=True)
class SensorProperties:
    """A sensor modelled by a box in its own frame (document 001, section 7).

    ``range`` (metres) is the sensing depth of a proximity sensor; ``cells`` the
    (rows, columns) of a tactile array; ``segments`` the number of range segments
    of a proximity sensor.
    """

    sensor_type: SensorType
    box: Box
    range: float | None = None
    cells: tuple[int, int] | None = None
    segments: int | None = None

    @classmethod
    def from_dict(cls, data: dict[str, Any]) -> SensorProperties:
        raw_type = data.get("sensor_type")
        try:
            sensor_type = SensorType(str(raw_type))
        except ValueError:
            raise InvalidGeometryError(
                f"sensor_type {raw_type!r} is not one of {[t.value for t in SensorType]}"
            ) from None
        if data.get("box") is None:
            raise InvalidGeometryError(
                "a sensor needs its box: {'center': [x, y, z], 'size': [dx, dy, dz]} in its frame"
            )
        box = Box.from_dict(data["box"], "box")
        rng = data.get("range")
        if rng is not None:
            rng = float(finite_array(rng, (), "range"))
            if rng <= 0:
                raise InvalidGeometryError(f"range must be > 0 m, got {rng}")
        cells = data.get("cells")
        if cells is not None:
            if len(cells) != 2 or any(int(c) != c or c < 1 for c in cells):
                raise InvalidGeometryError("cells must be [rows, columns], two positive integers")
            cells = (int(cells[0]), int(cells[1]))
        segments = data.get("segments")
        if segments is not None and (int(segments) != segments or segments < 1):
            raise InvalidGeometryError("segments must be a positive integer")
        return cls(sensor_type, box, rng, cells, None if segments is None else int(segments))

    def to_dict(self) -> dict[str, Any]:
        return {
            "sensor_type": self.sensor_type.value,
            "box": self.box.to_dict(),
            "range": self.range,
            "cells": None if self.cells is None else list(self.cells),
            "segments": self.segments,
        }


@dataclass(frozen=True)
class NoProperties:
    """Frames carry no properties; devices' joints arrive with the devices issue."""

    @classmethod
    def from_dict(cls, data: dict[str, Any]) -> NoProperties:
        return cls()

    def to_dict(self) -> dict[str, Any]:
        return {}


Properties = ObjectProperties | SensorProperties | NoProperties

_PROPERTY_TYPES: dict[
    NodeKind, type[ObjectProperties] | type[SensorProperties] | type[NoProperties]
] = {
    NodeKind.OBJECT: ObjectProperties,
    NodeKind.SENSOR: SensorProperties,
    NodeKind.DEVICE: NoProperties,
    NodeKind.FRAME: NoProperties,
}


def property_names(kind: NodeKind) -> set[str]:
    """The property fields a node of ``kind`` accepts."""
    return {f.name for f in fields(_PROPERTY_TYPES[kind])}


def properties_from_dict(kind: NodeKind, data: dict[str, Any]) -> Properties:
    """Validated properties of a node of ``kind``; unknown fields are refused by name.

    Raises
    ------
    InvalidGeometryError
        On a field the kind does not have or a value out of its domain.
    """
    unknown = set(data) - property_names(kind)
    if unknown:
        allowed = sorted(property_names(kind)) or "none"
        raise InvalidGeometryError(
            f"a {kind.value} has no properties {sorted(unknown)}; allowed: {allowed}"
        )
    return _PROPERTY_TYPES[kind].from_dict(data)


def merge_properties(kind: NodeKind, current: Properties, changes: dict[str, Any]) -> Properties:
    """``current`` with the fields in ``changes`` replaced (a PATCH), validated as a whole."""
    merged = {k: v for k, v in current.to_dict().items() if v is not None}
    for key, value in changes.items():
        if value is None:
            merged.pop(key, None)
        else:
            merged[key] = value
    return properties_from_dict(kind, merged)
