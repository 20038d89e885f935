"""Devices in the world tree: their links and tool centre points as nodes.

A device node is the base of its chain. Each link is a ``frame`` node named
``<device>.<link>``, affixed rigidly to the previous link (the first to the
device), whose pose relative to its parent is the chain's ``T_{i-1}_{i}`` at the
device's joint values; each TCP is a ``frame`` node ``<device>.<tcp>`` under its
link. Both are marked ``part_of`` the device: their poses follow the joints, so
anything affixed to a link or a TCP (a gripper, a grasped part, a camera) follows
when the joints move (document 001, sections 2-4).
"""

from __future__ import annotations

import numpy as np
from numpy.typing import ArrayLike

from rworld.errors import InputError
from rworld.geometry.transforms import Array
from rworld.model.kinematics import Chain, link_poses, validate_joint_values
from rworld.model.nodes import (
    Affixment,
    DeviceProperties,
    FrameProperties,
    NodeKind,
)
from rworld.model.tree import Node, WorldTree


def part_name(device: str, part: str) -> str:
    """The node name of a device's link or TCP."""
    return f"{device}.{part}"


def device_chain(node: Node) -> Chain:
    """The chain of a device node.

    Raises
    ------
    InputError
        If the node is not a device with joints.
    """
    props = node.properties
    if node.kind is not NodeKind.DEVICE or not isinstance(props, DeviceProperties):
        raise InputError(f"{node.name!r} is a {node.kind.value}, not a device")
    if props.chain is None:
        raise InputError(f"device {node.name!r} has no joints; create it with 'joints'")
    return props.chain


def _link_parent(device: Node, chain: Chain, link: str | None) -> str:
    """The node a TCP hangs from: its link's node, the last link's, or the device."""
    if link is None:
        return part_name(device.name, chain.links[-1].name)
    if link == chain.base_link:
        return device.name
    chain.link_index(link)  # raises on an unknown link
    return part_name(device.name, link)


def device_parts(device: Node) -> list[Node]:
    """The link and TCP nodes of a new device, parents first, at its joint values."""
    props = device.properties
    if not isinstance(props, DeviceProperties) or props.chain is None:
        return []
    chain = props.chain
    parts = []
    parent = device.name
    mark = FrameProperties(part_of=device.name)
    for link, T in zip(chain.links, link_poses(chain, props.joint_values), strict=True):
        name = part_name(device.name, link.name)
        parts.append(_part(name, parent, T, mark))
        parent = name
    for tcp in chain.tcps:
        pose = np.array(tcp.pose, dtype=float)
        parts.append(
            _part(
                part_name(device.name, tcp.name), _link_parent(device, chain, tcp.link), pose, mark
            )
        )
    return parts


def _part(name: str, parent: str, T: Array, mark: FrameProperties) -> Node:
    return Node(
        name=name,
        kind=NodeKind.FRAME,
        parent=parent,
        affixment=Affixment.RIGID,
        pose=np.array(T, dtype=float),
        nominal_pose=np.array(T, dtype=float),
        properties=mark,
    )


def set_joint_values(tree: WorldTree, device: str, q: ArrayLike) -> list[Node]:
    """Move a device's joints: its link nodes' relative poses follow (one change).

    Raises
    ------
    InputError
        Wrong number of values, NaN, or a value outside its joint's limits (named).
    """
    node = tree.node(device)
    chain = device_chain(node)
    values = validate_joint_values(chain, q)
    props = node.properties
    assert isinstance(props, DeviceProperties)
    changed = [node.changed(properties=props.moved(tuple(values)))]
    for link, T in zip(chain.links, link_poses(chain, values), strict=True):
        part = tree.node(part_name(device, link.name))
        changed.append(part.changed(pose=T, nominal_pose=T))
    return tree.replace_parts(changed)


def joint_values(tree: WorldTree, device: str) -> tuple[float, ...]:
    node = tree.node(device)
    device_chain(node)
    props = node.properties
    assert isinstance(props, DeviceProperties)
    return props.joint_values
