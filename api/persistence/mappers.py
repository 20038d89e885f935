"""Rows <-> domain objects. The domain (``rworld.model``) never sees a row."""

from __future__ import annotations

from typing import Any

import numpy as np

from api.persistence.tables import utcnow
from rworld.model.nodes import WORLD, Affixment, NodeKind, properties_from_dict
from rworld.model.tree import Node


def flat_pose(T: np.ndarray) -> list[float]:
    """A 4×4 pose as 16 row-major floats."""
    return np.asarray(T, dtype=float).ravel().tolist()


def pose_from_flat(values: list[float]) -> np.ndarray:
    return np.asarray(values, dtype=float).reshape(4, 4)


def node_values(node: Node) -> dict[str, Any]:
    """The column values of a node's row (without ``world_id``)."""
    props = {k: v for k, v in node.properties.to_dict().items() if v is not None}
    return {
        "name": node.name,
        "parent_name": None if node.parent == WORLD else node.parent,
        "kind": node.kind.value,
        "affixment": node.affixment.value,
        "pose": flat_pose(node.pose),
        "nominal_pose": flat_pose(node.nominal_pose),
        "properties": props,
        "version": node.version,
        "pose_covariance": None
        if node.pose_covariance is None
        else np.asarray(node.pose_covariance, dtype=float).ravel().tolist(),
        "updated_at": utcnow(),
    }


def node_state(node: Node) -> dict[str, Any]:
    """What the change log keeps of a node: enough to rebuild the tree at a revision."""
    return {
        "kind": node.kind.value,
        "parent": node.parent,
        "affixment": node.affixment.value,
        "pose": flat_pose(node.pose),
        "nominal_pose": flat_pose(node.nominal_pose),
    }


def node_from_values(values: Any) -> Node:
    """A node from a row mapping (trusted: it was validated when written)."""
    kind = NodeKind(values["kind"])
    return Node(
        name=values["name"],
        kind=kind,
        parent=values["parent_name"] or WORLD,
        affixment=Affixment(values["affixment"]),
        pose=pose_from_flat(values["pose"]),
        nominal_pose=pose_from_flat(values["nominal_pose"]),
        properties=properties_from_dict(kind, values["properties"] or {}),
        version=values["version"],
        pose_covariance=None
        if values["pose_covariance"] is None
        else np.asarray(values["pose_covariance"], dtype=float).reshape(6, 6),
    )
