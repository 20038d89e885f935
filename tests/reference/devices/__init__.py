"""Reference devices with known parameters and where they came from (see each JSON's ``source``)."""

from __future__ import annotations

import json
from pathlib import Path
from typing import Any

import numpy as np
from scipy.spatial.transform import Rotation

from rworld.model.kinematics import Chain, Joint, JointLimits, Link

HERE = Path(__file__).parent


def puma560_data() -> dict[str, Any]:
    """The PUMA 560 reference table (``puma560.json``)."""
    return json.loads((HERE / "puma560.json").read_text())


def puma560_chain() -> Chain:
    """The PUMA 560 as an rworld chain: standard DH joints, rigid links."""
    data = puma560_data()
    joints = tuple(
        Joint(
            j["name"],
            "revolute",
            theta=j["theta"],
            alpha=j["alpha"],
            a=j["a"],
            s=j["d"],
            limits=JointLimits(tuple(j["qlim"])),
        )
        for j in data["joints"]
    )
    links = tuple(
        Link(
            link["name"],
            link["mass"],
            tuple(link["center_of_mass"]),
            tuple(
                tuple(link["inertia_diagonal"][r] if r == c else 0.0 for c in range(3))
                for r in range(3)
            ),
        )
        for link in data["links"]
    )
    return Chain(joints, links, base_link="base")


# --------------------------------------------------------------------------- independent kinematics
# A second, deliberately plain implementation the tests compare rworld's against:
# numpy products of full 4×4 matrices, scipy rotations, no shared code with
# rworld.model.kinematics beyond reading the joints' parameters.


def dh_matrix(theta: float, d: float, a: float, alpha: float) -> np.ndarray:
    """Rz(theta) · Tz(d) · Tx(a) · Rx(alpha), built as four separate matrices."""
    Rz = np.eye(4)
    Rz[:3, :3] = Rotation.from_euler("z", theta).as_matrix()
    Tz = np.eye(4)
    Tz[2, 3] = d
    Tx = np.eye(4)
    Tx[0, 3] = a
    Rx = np.eye(4)
    Rx[:3, :3] = Rotation.from_euler("x", alpha).as_matrix()
    return Rz @ Tz @ Tx @ Rx


def motion_matrix(axis, revolute: bool, value: float) -> np.ndarray:
    """Rotation about (or translation along) a unit axis, via scipy's rotation vector."""
    M = np.eye(4)
    axis = np.asarray(axis, dtype=float)
    if revolute:
        M[:3, :3] = Rotation.from_rotvec(axis * value).as_matrix()
    else:
        M[:3, 3] = axis * value
    return M


def joint_matrix(joint, value: float) -> np.ndarray:
    """``T_{i-1}_{i}`` of one joint, independently of rworld's code."""
    revolute = joint.type == "revolute"
    if joint.origin is None:
        theta = joint.theta + (value if revolute else 0.0)
        d = joint.s + (0.0 if revolute else value)
        return dh_matrix(theta, d, joint.a, joint.alpha)
    return np.array(joint.origin) @ motion_matrix(joint.axis, revolute, value)


def reference_frames(chain, q) -> list[np.ndarray]:
    """``T_base_i`` for frame 0 (the chain's base) and every link, by matrix products."""
    T = np.array(chain.base, dtype=float)
    frames = [T]
    for joint, value in zip(chain.joints, q, strict=True):
        T = T @ joint_matrix(joint, value)
        frames.append(T)
    return frames


def reference_axes(chain, q) -> list[tuple[np.ndarray, np.ndarray]]:
    """(axis, point on it) of every joint in the base frame."""
    frames = reference_frames(chain, q)
    out = []
    for i, joint in enumerate(chain.joints):
        before = frames[i] if joint.origin is None else frames[i] @ np.array(joint.origin)
        axis = np.array([0.0, 0.0, 1.0]) if joint.origin is None else np.array(joint.axis)
        out.append((before[:3, :3] @ axis, before[:3, 3].copy()))
    return out


def reference_point_jacobian(chain, q, link_index: int, point_in_link) -> np.ndarray:
    """Geometric Jacobian (linear rows, then angular) of a point fixed in a link."""
    frames = reference_frames(chain, q)
    T = frames[link_index + 1]
    p = T[:3, :3] @ np.asarray(point_in_link, dtype=float) + T[:3, 3]
    J = np.zeros((6, len(chain.joints)))
    for j, (axis, o) in enumerate(reference_axes(chain, q)[: link_index + 1]):
        if chain.joints[j].type == "revolute":
            J[:3, j] = np.cross(axis, p - o)
            J[3:, j] = axis
        else:
            J[:3, j] = axis
    return J


def random_values(chain, rng: np.random.Generator) -> np.ndarray:
    """Joint values drawn uniformly inside the limits (within ±π for unlimited joints)."""
    out = []
    for joint in chain.joints:
        lo, hi = joint.limits.position
        out.append(rng.uniform(max(lo, -np.pi), min(hi, np.pi)))
    return np.array(out)
