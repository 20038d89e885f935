"""Serial chains: joints, links, tool centre points, forward kinematics, Jacobian, dynamics.

A device is a serial chain (document 001, section 4). Joint ``i`` (1-based in the
paper, 0-based here) carries link ``i``; link ``i``'s frame is placed relative to
the previous one (the chain's base frame for the first link) by

- a **Denavit–Hartenberg joint** (standard convention, as the paper's recursion
  and API.md use it)::

      T_{i-1}_{i}(q) = Rz(θ) · Tz(s) · Tx(a) · Rx(α)

  with ``θ = theta + q`` for a revolute joint and ``s = s + q`` for a prismatic
  one; the joint moves about (along) the previous frame's z axis;

- or an **origin joint** (what a URDF joint is, whether or not DH could express
  it): ``T_{i-1}_{i}(q) = origin · M(axis, q)`` with ``origin`` a fixed 4×4 pose
  and ``M`` the rotation by ``q`` about the unit ``axis`` (revolute) or the
  translation by ``q`` along it (prismatic), ``axis`` in the frame after
  ``origin``. Its DH parameters must be zero.

Frames, all in the chain's **base frame** (the device node's frame): the chain's
fixed ``base`` pose places frame 0 (the first joint's reference frame) in it.
``forward_kinematics`` returns ``T_base_tcp``; the Jacobian and the dynamics
(gravity, wrenches, forces) use base-frame vectors. Units SI: metres, radians,
kilograms, newtons.

Algorithms
----------
- Forward kinematics: the paper's forward recursion, eqs. 1, 3 and 10–11:
  ``x_{i+1} = x_i cos θ + y_i sin θ``, ``z_{i+1} = z_i cos α + (x_i sin θ − y_i
  cos θ) sin α``, ``y = z × x`` (a dextral set), ``r_{i+1} = r_i + s z_i + a
  x_{i+1}``, written with plain floats (no per-joint numpy calls: six joints take
  a few microseconds).
- Geometric Jacobian: column ``i`` is ``[z_i × (p_tcp − o_i); z_i]`` for a revolute
  joint and ``[z_i; 0]`` for a prismatic one (``z_i`` the joint axis, ``o_i`` a
  point on it, both in the base frame). **Rows: linear velocity (3) first, then
  angular velocity (3), both in the base frame.**
- Inverse dynamics: recursive Newton–Euler (eqs. 13–18): a forward pass of angular
  velocities and accelerations (eqs. 16–17) and of the linear accelerations of
  the frame origins and centres of mass (eq. 18, base acceleration ``−g`` so the
  weights enter as inertial forces), then a backward pass of forces and moments,
  projected on the joint axes.
- Quasi-static torques: ``τ = Jᵀ w`` for a wrench ``w = [f; m]`` at the TCP.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass, field
from enum import StrEnum
from typing import Any

import numpy as np
from numpy.typing import ArrayLike

from rworld.errors import InputError, InvalidGeometryError, NotFoundError
from rworld.geometry import tolerance
from rworld.geometry.transforms import Array, as_pose, finite_array
from rworld.model.names import check_name

#: Standard gravity (m/s²), pointing along −z of the base frame by default.
STANDARD_GRAVITY = (0.0, 0.0, -9.80665)

# A pose as plain floats: the 3×4 upper block of a 4×4, row-major.
_Pose12 = tuple[float, float, float, float, float, float, float, float, float, float, float, float]
_IDENTITY12: _Pose12 = (1.0, 0.0, 0.0, 0.0, 0.0, 1.0, 0.0, 0.0, 0.0, 0.0, 1.0, 0.0)

PoseRows = tuple[tuple[float, ...], ...]


class JointType(StrEnum):
    REVOLUTE = "revolute"
    PRISMATIC = "prismatic"


@dataclass(frozen=True)
class JointLimits:
    """Limits of one joint: position ``[lo, hi]`` (rad or m), and optional
    velocity (rad/s or m/s), acceleration (rad/s² or m/s²) and effort (N·m or N)."""

    position: tuple[float, float] = (-math.inf, math.inf)
    velocity: float | None = None
    acceleration: float | None = None
    effort: float | None = None

    def __post_init__(self) -> None:
        lo, hi = (float(v) for v in self.position)
        if math.isnan(lo) or math.isnan(hi) or lo > hi:
            raise InvalidGeometryError(
                f"joint position limits must be [lo, hi] with lo <= hi, got {[lo, hi]}"
            )
        object.__setattr__(self, "position", (lo, hi))
        for what in ("velocity", "acceleration", "effort"):
            value = getattr(self, what)
            if value is None:
                continue
            value = float(value)
            if not value > 0:
                raise InvalidGeometryError(
                    f"joint {what} limit must be a positive number or absent, got {value}"
                )
            object.__setattr__(self, what, value)


@dataclass(frozen=True)
class Joint:
    """One joint of a serial chain (see the module docstring for the two forms).

    ``theta``, ``alpha`` (rad), ``a``, ``s`` (m) are the DH parameters; for an
    origin joint ``origin`` is the fixed 4×4 pose (nested rows) and ``axis`` the
    unit joint axis in the frame after it, and the DH parameters are zero.
    """

    name: str
    type: JointType = JointType.REVOLUTE
    theta: float = 0.0
    alpha: float = 0.0
    a: float = 0.0
    s: float = 0.0
    limits: JointLimits = field(default_factory=JointLimits)
    origin: PoseRows | None = None
    axis: tuple[float, float, float] | None = None

    def __post_init__(self) -> None:
        check_name(self.name, "joint name")
        try:
            object.__setattr__(self, "type", JointType(self.type))
        except ValueError:
            raise InvalidGeometryError(
                f"joint {self.name!r}: type {self.type!r} is not 'revolute' or 'prismatic'"
            ) from None
        for what in ("theta", "alpha", "a", "s"):
            value = float(finite_array(getattr(self, what), (), f"joint {self.name!r} {what}"))
            object.__setattr__(self, what, value)
        if (self.origin is None) != (self.axis is None):
            raise InvalidGeometryError(
                f"joint {self.name!r}: give both origin and axis (an origin joint) or neither "
                "(a DH joint)"
            )
        if self.origin is not None and self.axis is not None:
            if any((self.theta, self.alpha, self.a, self.s)):
                raise InvalidGeometryError(
                    f"joint {self.name!r}: an origin joint has no DH parameters; put the whole "
                    "fixed transform in origin and leave theta, alpha, a, s at 0"
                )
            T = as_pose(self.origin, f"joint {self.name!r} origin")
            object.__setattr__(self, "origin", _rows(T))
            axis = finite_array(self.axis, (3,), f"joint {self.name!r} axis")
            norm = float(np.linalg.norm(axis))
            if norm < tolerance.ZERO_LENGTH:
                raise InvalidGeometryError(
                    f"joint {self.name!r}: the axis has zero length; give a unit direction"
                )
            if abs(norm - 1.0) > tolerance.UNIT_ROUNDOFF:  # a unit axis is kept bit for bit
                axis = axis / norm
            object.__setattr__(self, "axis", tuple(axis.tolist()))

    @property
    def is_dh(self) -> bool:
        """Whether the joint is given by DH parameters (not by an origin and an axis)."""
        return self.origin is None


@dataclass(frozen=True)
class Link:
    """A link's mass (kg), centre of mass (m) and inertia about the centre of mass
    (kg·m², 3×3), both in the link's own frame."""

    name: str
    mass: float = 0.0
    center_of_mass: tuple[float, float, float] = (0.0, 0.0, 0.0)
    inertia: tuple[tuple[float, float, float], ...] = ((0.0,) * 3,) * 3

    def __post_init__(self) -> None:
        check_name(self.name, "link name")
        mass = float(finite_array(self.mass, (), f"link {self.name!r} mass"))
        if mass < 0:
            raise InvalidGeometryError(f"link {self.name!r}: mass must be >= 0 kg, got {mass}")
        object.__setattr__(self, "mass", mass)
        com = finite_array(self.center_of_mass, (3,), f"link {self.name!r} center_of_mass")
        object.__setattr__(self, "center_of_mass", tuple(com.tolist()))
        I = finite_array(self.inertia, (3, 3), f"link {self.name!r} inertia")
        scale = max(float(np.max(np.abs(I))), tolerance.INERTIA_FLOOR)
        if np.max(np.abs(I - I.T)) > tolerance.INERTIA_SYMMETRY * scale:
            raise InvalidGeometryError(
                f"link {self.name!r}: inertia must be a symmetric 3×3 tensor (kg·m²)"
            )
        if float(np.linalg.eigvalsh(I)[0]) < -tolerance.INERTIA_SYMMETRY * scale:
            raise InvalidGeometryError(
                f"link {self.name!r}: inertia must be positive semi-definite"
            )
        object.__setattr__(self, "inertia", tuple(tuple(r) for r in I.tolist()))


@dataclass(frozen=True)
class Tcp:
    """A tool centre point: its pose (nested 4×4 rows) relative to a link's frame,
    the last link when ``link`` is None."""

    name: str
    pose: PoseRows = tuple(tuple(r) for r in np.eye(4).tolist())
    link: str | None = None

    def __post_init__(self) -> None:
        check_name(self.name, "TCP name")
        object.__setattr__(self, "pose", _rows(as_pose(self.pose, f"TCP {self.name!r} pose")))


@dataclass(frozen=True)
class Chain:
    """A serial chain: one link per joint, a fixed ``base`` pose of frame 0 in the
    device's base frame, and its tool centre points.

    Raises
    ------
    InvalidGeometryError
        On a count mismatch, duplicate joint or link names, or a TCP on an unknown link.
    """

    joints: tuple[Joint, ...]
    links: tuple[Link, ...]
    base: PoseRows = tuple(tuple(r) for r in np.eye(4).tolist())
    tcps: tuple[Tcp, ...] = ()
    base_link: str | None = None
    _steps: tuple[Any, ...] = field(init=False, repr=False, compare=False)
    _base12: _Pose12 = field(init=False, repr=False, compare=False)

    def __post_init__(self) -> None:
        object.__setattr__(self, "joints", tuple(self.joints))
        object.__setattr__(self, "links", tuple(self.links))
        object.__setattr__(self, "tcps", tuple(self.tcps))
        if not self.joints:
            raise InvalidGeometryError("a chain needs at least one joint")
        if len(self.links) != len(self.joints):
            raise InvalidGeometryError(
                f"a chain needs one link per joint: {len(self.joints)} joints, "
                f"{len(self.links)} links"
            )
        _unique([j.name for j in self.joints], "joint")
        link_names = [link.name for link in self.links]
        _unique(link_names + ([self.base_link] if self.base_link else []), "link")
        _unique([t.name for t in self.tcps], "TCP")
        known = set(link_names) | ({self.base_link} if self.base_link else set())
        for tcp in self.tcps:
            if tcp.link is not None and tcp.link not in known:
                raise InvalidGeometryError(
                    f"TCP {tcp.name!r} is on link {tcp.link!r}, which the chain does not have; "
                    f"links: {sorted(known)}"
                )
        base = as_pose(self.base, "chain base")
        object.__setattr__(self, "base", _rows(base))
        object.__setattr__(self, "_base12", _pose12(base))
        object.__setattr__(self, "_steps", tuple(_step(j) for j in self.joints))

    @property
    def dof(self) -> int:
        """The number of joints."""
        return len(self.joints)

    def link_index(self, name: str) -> int:
        """Index of a link by name (−1 for the base link).

        Raises
        ------
        NotFoundError
            If the chain has no such link.
        """
        if name == self.base_link:
            return -1
        for i, link in enumerate(self.links):
            if link.name == name:
                return i
        raise NotFoundError(
            f"the chain has no link {name!r}; links: {[link.name for link in self.links]}"
        )

    def tcp(self, name: str) -> Tcp:
        """A TCP of the chain by name.

        Raises
        ------
        NotFoundError
            If the chain has no such TCP.
        """
        for tcp in self.tcps:
            if tcp.name == name:
                return tcp
        raise NotFoundError(f"the chain has no TCP {name!r}; TCPs: {[t.name for t in self.tcps]}")


# --------------------------------------------------------------------------- JSON form

_JOINT_KEYS = {"name", "type", "theta", "alpha", "a", "s", "limits", "origin", "axis"}
_LIMIT_KEYS = {"position", "velocity", "acceleration", "effort"}
_LINK_KEYS = {"name", "mass", "center_of_mass", "inertia"}
_TCP_KEYS = {"name", "pose", "link"}
_CHAIN_KEYS = {"joints", "links", "tcps", "base", "base_link"}


def chain_from_dict(data: dict[str, Any]) -> Chain:
    """A chain from its JSON form (API.md, "Devices"), poses as row-major 4×4 lists::

        {"joints": [{"name", "type", "theta", "alpha", "a", "s",
                     "limits": {"position": [lo, hi], "velocity", "acceleration", "effort"},
                     "origin": 4×4 (origin joints only), "axis": [x, y, z] (origin joints only)}],
         "links": [{"name", "mass", "center_of_mass", "inertia": 3×3}]   (optional),
         "tcps": [{"name", "pose": 4×4, "link": name | null}]            (optional),
         "base": 4×4 (optional), "base_link": name (optional)}

    Without ``links`` every joint carries a massless link named ``<joint>_link``.
    Missing DH parameters are 0; missing limits are unbounded.

    Raises
    ------
    InvalidGeometryError
        On an unknown field, a missing name, or any value a part refuses.
    """
    _known(data, _CHAIN_KEYS, "a device")
    joints_data = data.get("joints")
    if not isinstance(joints_data, list) or not joints_data:
        raise InvalidGeometryError("a device needs 'joints': a non-empty list of joints")
    joints = []
    for j in joints_data:
        _known(j, _JOINT_KEYS, "a joint")
        limits = j.get("limits") or {}
        _known(limits, _LIMIT_KEYS, f"joint {j.get('name')!r} limits")
        position = limits.get("position")
        joints.append(
            Joint(
                name=_name(j, "joint"),
                type=j.get("type", "revolute"),
                theta=j.get("theta", 0.0),
                alpha=j.get("alpha", 0.0),
                a=j.get("a", 0.0),
                s=j.get("s", 0.0),
                limits=JointLimits(
                    (-math.inf, math.inf)
                    if position is None
                    else _pair(position, f"joint {j['name']!r} limits.position"),
                    limits.get("velocity"),
                    limits.get("acceleration"),
                    limits.get("effort"),
                ),
                origin=None
                if j.get("origin") is None
                else _rows(finite_array(j["origin"], (4, 4), "origin")),
                axis=None
                if j.get("axis") is None
                else tuple(finite_array(j["axis"], (3,), "axis").tolist()),
            )
        )
    links_data = data.get("links")
    if links_data is None:
        links = [Link(f"{joint.name}_link") for joint in joints]
    else:
        links = []
        for link in links_data:
            _known(link, _LINK_KEYS, "a link")
            links.append(
                Link(
                    _name(link, "link"),
                    link.get("mass", 0.0),
                    tuple(link.get("center_of_mass", (0.0, 0.0, 0.0))),
                    tuple(map(tuple, link.get("inertia", ((0.0,) * 3,) * 3))),
                )
            )
    tcps = []
    for tcp in data.get("tcps") or []:
        _known(tcp, _TCP_KEYS, "a TCP")
        pose = tcp.get("pose")
        tcps.append(
            Tcp(
                _name(tcp, "TCP"),
                _rows(np.eye(4)) if pose is None else _rows(finite_array(pose, (4, 4), "TCP pose")),
                tcp.get("link"),
            )
        )
    base = data.get("base")
    return Chain(
        tuple(joints),
        tuple(links),
        _rows(np.eye(4)) if base is None else _rows(finite_array(base, (4, 4), "base")),
        tuple(tcps),
        data.get("base_link"),
    )


def chain_to_dict(chain: Chain) -> dict[str, Any]:
    """The JSON form of a chain (what :func:`chain_from_dict` reads); infinite position
    limits are written as null."""

    def limit(value: float) -> float | None:
        return None if math.isinf(value) else value

    joints = []
    for j in chain.joints:
        entry: dict[str, Any] = {
            "name": j.name,
            "type": j.type.value,
            "theta": j.theta,
            "alpha": j.alpha,
            "a": j.a,
            "s": j.s,
            "limits": {
                "position": [limit(j.limits.position[0]), limit(j.limits.position[1])],
                "velocity": j.limits.velocity,
                "acceleration": j.limits.acceleration,
                "effort": j.limits.effort,
            },
        }
        if not j.is_dh:
            entry["origin"] = [list(r) for r in j.origin or ()]
            entry["axis"] = list(j.axis or ())
        joints.append(entry)
    return {
        "joints": joints,
        "links": [
            {
                "name": link.name,
                "mass": link.mass,
                "center_of_mass": list(link.center_of_mass),
                "inertia": [list(r) for r in link.inertia],
            }
            for link in chain.links
        ],
        "tcps": [
            {"name": t.name, "pose": [list(r) for r in t.pose], "link": t.link} for t in chain.tcps
        ],
        "base": [list(r) for r in chain.base],
        "base_link": chain.base_link,
    }


def _known(data: Any, allowed: set[str], what: str) -> None:
    if not isinstance(data, dict):
        raise InvalidGeometryError(f"{what} must be an object with fields {sorted(allowed)}")
    unknown = set(data) - allowed
    if unknown:
        raise InvalidGeometryError(
            f"{what} has no fields {sorted(unknown)}; allowed: {sorted(allowed)}"
        )


def _name(data: dict[str, Any], what: str) -> str:
    name = data.get("name")
    if not isinstance(name, str):
        raise InvalidGeometryError(f"every {what} needs a 'name'")
    return name


def _pair(value: Any, what: str) -> tuple[float, float]:
    if not isinstance(value, list | tuple) or len(value) != 2:
        raise InvalidGeometryError(f"{what} must be [lo, hi]")
    lo = -math.inf if value[0] is None else float(value[0])
    hi = math.inf if value[1] is None else float(value[1])
    return (lo, hi)


# --------------------------------------------------------------------------- validation


def validate_joint_values(chain: Chain, q: ArrayLike) -> tuple[float, ...]:
    """The joint values ``q`` (rad or m, one per joint) as floats, checked.

    Raises
    ------
    InputError
        If the count differs from the chain's, a value is NaN or infinite, or a
        value lies outside its joint's position limits (the message names the
        joint, its value and its limits).

    Examples
    --------
    >>> chain = Chain((Joint("j1", limits=JointLimits((-1.0, 1.0))),), (Link("l1"),))
    >>> validate_joint_values(chain, [0.5])
    (0.5,)
    >>> validate_joint_values(chain, [2.0])
    Traceback (most recent call last):
    ...
    rworld.errors.InputError: joint 'j1' value 2 is outside its limits [-1, 1] (rad)
    """
    values = _values(chain, q, "joint values")
    for joint, value in zip(chain.joints, values, strict=True):
        lo, hi = joint.limits.position
        if not lo <= value <= hi:
            unit = "rad" if joint.type is JointType.REVOLUTE else "m"
            raise InputError(
                f"joint {joint.name!r} value {value:g} is outside its limits "
                f"[{lo:g}, {hi:g}] ({unit})",
                joint=joint.name,
                limits=[lo, hi],
            )
    return values


def _values(chain: Chain, q: ArrayLike, what: str) -> tuple[float, ...]:
    try:
        array = np.asarray(q, dtype=float)
    except (TypeError, ValueError) as exc:
        raise InputError(f"{what} must be {chain.dof} numbers, one per joint: {exc}") from exc
    if array.shape != (chain.dof,):
        raise InputError(
            f"{what}: the chain has {chain.dof} joints "
            f"({', '.join(j.name for j in chain.joints)}), got {array.size} values"
        )
    bad = [
        j.name for j, v in zip(chain.joints, array.tolist(), strict=True) if not math.isfinite(v)
    ]
    if bad:
        raise InputError(f"{what}: NaN or infinite value for joint(s) {bad}; give finite numbers")
    return tuple(array.tolist())


# --------------------------------------------------------------------------- kinematics


def link_poses(chain: Chain, q: ArrayLike) -> list[Array]:
    """The pose of each link relative to the previous one, ``T_{i-1}_{i}`` (4×4 each).

    The first entry is link 0 relative to the chain's base frame (the device
    node), so it includes ``chain.base``; the world tree stores these as the link
    nodes' relative poses.

    Raises
    ------
    InputError
        As :func:`validate_joint_values`.
    """
    values = validate_joint_values(chain, q)
    out = []
    for i, (step, value) in enumerate(zip(chain._steps, values, strict=True)):
        A = _joint_pose12(_IDENTITY12 if i else chain._base12, step, value)
        out.append(_array(A))
    return out


def forward_kinematics(chain: Chain, q: ArrayLike, tcp: Tcp | str | None = None) -> Array:
    """``T_base_tcp`` (4×4, metres) by the forward recursion (eqs. 1, 3, 10–11).

    ``tcp`` is a :class:`Tcp`, the name of one of the chain's TCPs, or None for the
    last link's frame (the flange).

    Raises
    ------
    InputError
        As :func:`validate_joint_values`.
    NotFoundError
        For an unknown TCP name.
    """
    values = validate_joint_values(chain, q)
    tcp_obj = chain.tcp(tcp) if isinstance(tcp, str) else tcp
    last = chain.dof - 1
    if tcp_obj is not None and tcp_obj.link is not None:
        last = chain.link_index(tcp_obj.link)
    T = chain._base12
    steps = chain._steps
    for i in range(last + 1):
        T = _joint_pose12(T, steps[i], values[i])
    if tcp_obj is not None:
        T = _mul12(T, _pose12(tcp_obj.pose))
    return _array(T)


def jacobian(chain: Chain, q: ArrayLike, tcp: Tcp | str | None = None) -> Array:
    """The geometric Jacobian of a TCP, shape (6, n), in the base frame.

    Rows 0–2 map joint rates to the TCP origin's linear velocity (m/s), rows 3–5
    to the angular velocity (rad/s), both in the chain's base frame. Joints after
    the TCP's link have zero columns.

    Raises
    ------
    InputError
        As :func:`validate_joint_values`.
    NotFoundError
        For an unknown TCP name.
    """
    values = validate_joint_values(chain, q)
    tcp_obj = chain.tcp(tcp) if isinstance(tcp, str) else tcp
    last = chain.dof - 1
    if tcp_obj is not None and tcp_obj.link is not None:
        last = chain.link_index(tcp_obj.link)
    axes, points, frames = _axes_points(chain, values, last)
    T = frames[-1]
    if tcp_obj is not None:
        T = _mul12(T, _pose12(tcp_obj.pose))
    p = (T[3], T[7], T[11])
    J = np.zeros((6, chain.dof))
    for i in range(last + 1):
        w = axes[i]
        if chain.joints[i].type is JointType.REVOLUTE:
            o = points[i]
            d = (p[0] - o[0], p[1] - o[1], p[2] - o[2])
            J[0:3, i] = _cross(w, d)
            J[3:6, i] = w
        else:
            J[0:3, i] = w
    return J


def static_torques(
    chain: Chain, q: ArrayLike, wrench: ArrayLike, tcp: Tcp | str | None = None
) -> Array:
    """The joint torques (N·m) or forces (N) with which the chain, held still, exerts a
    wrench at a TCP (quasi-static, no gravity): ``τ = Jᵀ w``, shape (n,).

    ``wrench`` is ``[fx, fy, fz, mx, my, mz]`` (N, N·m) applied **by** the robot at
    the TCP origin, in the base frame (the order of the Jacobian's rows).

    Raises
    ------
    InputError
        As :func:`validate_joint_values`, or a wrench that is not 6 finite numbers.
    """
    w = _vector(wrench, 6, "wrench")
    return np.asarray(jacobian(chain, q, tcp).T @ w, dtype=float)


# --------------------------------------------------------------------------- dynamics


def inverse_dynamics(
    chain: Chain,
    q: ArrayLike,
    qd: ArrayLike,
    qdd: ArrayLike,
    gravity: ArrayLike = STANDARD_GRAVITY,
) -> Array:
    """Joint torques (N·m) or forces (N), shape (n,), by recursive Newton–Euler.

    ``q``, ``qd``, ``qdd`` are the joint positions, velocities and accelerations
    (rad, rad/s, rad/s² or m, m/s, m/s²); ``gravity`` (m/s², shape (3,)) is the
    gravitational acceleration in the base frame (``[0, 0, -9.80665]`` by
    default; zeros for none). The base does not move.

    Forward pass (eqs. 16–18), in base-frame vectors, for each joint with axis
    ``z`` through point ``o``::

        revolute:  ω_i = ω_{i-1} + z q̇,  ω̇_i = ω̇_{i-1} + ω_{i-1} × z q̇ + z q̈,
                   a_o = a_{i-1} + ω̇_{i-1} × (o − p_{i-1}) + ω_{i-1} × (ω_{i-1} × (o − p_{i-1})),
                   a_i = a_o + ω̇_i × (p_i − o) + ω_i × (ω_i × (p_i − o))
        prismatic: ω_i = ω_{i-1},  ω̇_i = ω̇_{i-1},  r = p_i − p_{i-1},
                   a_i = a_{i-1} + ω̇_i × r + ω_i × (ω_i × r) + 2 ω_i × z q̇ + z q̈
        centre of mass c (base-frame offset from p_i):  a_c = a_i + ω̇_i × c + ω_i × (ω_i × c)

    with ``a_base = −g``. (For a DH joint ``o = p_{i-1}``, and the first line is
    the paper's ``V̇_i``.) Inertial force and moment (eqs. 13–14): ``F = m a_c``,
    ``N = I ω̇ + ω × I ω`` with ``I = R I_link Rᵀ``. Backward pass: ``f_i = f_{i+1} +
    F_i``, moments about the joint point ``n_i = n_{i+1} + (o_{i+1} − o_i) × f_{i+1}
    + (p_c − o_i) × F_i + N_i``; ``τ_i = z · n_i`` (revolute) or ``z · f_i``
    (prismatic).

    Raises
    ------
    InputError
        If ``q`` fails :func:`validate_joint_values`, or ``qd``, ``qdd``,
        ``gravity`` have the wrong length or non-finite values.
    """
    values = validate_joint_values(chain, q)
    rates = _values(chain, qd, "joint velocities")
    accels = _values(chain, qdd, "joint accelerations")
    g = _vector(gravity, 3, "gravity")
    n = chain.dof
    axes, points, frames = _axes_points(chain, values, n - 1)
    revolute = [joint.type is JointType.REVOLUTE for joint in chain.joints]
    cross = _cross

    # Plain-float 3-vectors throughout: numpy's per-call overhead on 3-vectors is
    # larger than the arithmetic (a numpy version measured 1.5 ms for six joints).
    w = (0.0, 0.0, 0.0)
    wd = (0.0, 0.0, 0.0)
    acc = (-float(g[0]), -float(g[1]), -float(g[2]))  # the base "falls up" at g
    p_prev = (frames[0][3], frames[0][7], frames[0][11])
    forces, moments, coms = [], [], []
    for i in range(n):
        z = axes[i]
        Ti = frames[i + 1]
        p = (Ti[3], Ti[7], Ti[11])
        qd_i, qdd_i = rates[i], accels[i]
        if revolute[i]:
            o = points[i]
            r_o = _sub(o, p_prev)
            acc_o = _add3(acc, cross(wd, r_o), cross(w, cross(w, r_o)))
            wd = _add3(wd, _scale(cross(w, z), qd_i), _scale(z, qdd_i))
            w = _add(w, _scale(z, qd_i))
            r = _sub(p, o)
            acc = _add3(acc_o, cross(wd, r), cross(w, cross(w, r)))
        else:
            r = _sub(p, p_prev)
            acc = _add3(
                _add3(acc, cross(wd, r), cross(w, cross(w, r))),
                _scale(cross(w, z), 2.0 * qd_i),
                _scale(z, qdd_i),
            )
        link = chain.links[i]
        R = (Ti[0:3], Ti[4:7], Ti[8:11])
        c = _matvec(R, link.center_of_mass)
        a_c = _add3(acc, cross(wd, c), cross(w, cross(w, c)))
        # N = I ω̇ + ω × I ω with I = R I_link Rᵀ, evaluated as R (I_link (Rᵀ v)).
        I = link.inertia
        Iwd = _matvec(R, _matvec(I, _tmatvec(R, wd)))
        Iw = _matvec(R, _matvec(I, _tmatvec(R, w)))
        forces.append(_scale(a_c, link.mass))
        moments.append(_add(Iwd, cross(w, Iw)))
        coms.append(_add(p, c))
        p_prev = p

    tau = np.zeros(n)
    f = (0.0, 0.0, 0.0)
    m = (0.0, 0.0, 0.0)
    o_next = (0.0, 0.0, 0.0)
    for i in range(n - 1, -1, -1):
        o = points[i]
        m = _add(
            _add3(m, cross(_sub(o_next, o), f), cross(_sub(coms[i], o), forces[i])), moments[i]
        )
        f = _add(f, forces[i])
        z = axes[i]
        v = m if revolute[i] else f
        tau[i] = z[0] * v[0] + z[1] * v[1] + z[2] * v[2]
        o_next = o
    return tau


def gravity_torques(chain: Chain, q: ArrayLike, gravity: ArrayLike = STANDARD_GRAVITY) -> Array:
    """The joint torques that hold the chain still under gravity: ``inverse_dynamics``
    with zero velocities and accelerations, shape (n,)."""
    zeros = np.zeros(chain.dof)
    return inverse_dynamics(chain, q, zeros, zeros, gravity)


def effort_violations(chain: Chain, tau: ArrayLike) -> tuple[str, ...]:
    """Names of the joints whose torque or force ``tau`` (one per joint) exceeds its
    effort limit: what the actuators cannot supply (document 001, section 4)."""
    values = _values(chain, tau, "joint torques")
    return tuple(
        j.name
        for j, t in zip(chain.joints, values, strict=True)
        if j.limits.effort is not None and abs(t) > j.limits.effort
    )


# --------------------------------------------------------------------------- helpers


def _unique(names: Sequence[str], what: str) -> None:
    seen: set[str] = set()
    for name in names:
        if name in seen:
            raise InvalidGeometryError(f"{what} name {name!r} is used twice; names must be unique")
        seen.add(name)


def _vector(value: ArrayLike, size: int, what: str) -> Array:
    try:
        array = np.asarray(value, dtype=float)
    except (TypeError, ValueError) as exc:
        raise InputError(f"{what} must be {size} numbers: {exc}") from exc
    if array.shape != (size,):
        raise InputError(f"{what} must be {size} numbers, got shape {array.shape}")
    if not np.all(np.isfinite(array)):
        raise InputError(f"{what} contains NaN or infinite values; give finite numbers")
    return array


def _rows(T: Array) -> PoseRows:
    return tuple(tuple(float(x) for x in row) for row in T)


def _pose12(T: Any) -> _Pose12:
    r0, r1, r2 = T[0], T[1], T[2]
    return (
        float(r0[0]),
        float(r0[1]),
        float(r0[2]),
        float(r0[3]),
        float(r1[0]),
        float(r1[1]),
        float(r1[2]),
        float(r1[3]),
        float(r2[0]),
        float(r2[1]),
        float(r2[2]),
        float(r2[3]),
    )


def _array(T: _Pose12) -> Array:
    return np.array(
        (
            (T[0], T[1], T[2], T[3]),
            (T[4], T[5], T[6], T[7]),
            (T[8], T[9], T[10], T[11]),
            (0.0, 0.0, 0.0, 1.0),
        )
    )


def _mul12(A: _Pose12, B: _Pose12) -> _Pose12:
    a0, a1, a2, a3, a4, a5, a6, a7, a8, a9, a10, a11 = A
    b0, b1, b2, b3, b4, b5, b6, b7, b8, b9, b10, b11 = B
    return (
        a0 * b0 + a1 * b4 + a2 * b8,
        a0 * b1 + a1 * b5 + a2 * b9,
        a0 * b2 + a1 * b6 + a2 * b10,
        a0 * b3 + a1 * b7 + a2 * b11 + a3,
        a4 * b0 + a5 * b4 + a6 * b8,
        a4 * b1 + a5 * b5 + a6 * b9,
        a4 * b2 + a5 * b6 + a6 * b10,
        a4 * b3 + a5 * b7 + a6 * b11 + a7,
        a8 * b0 + a9 * b4 + a10 * b8,
        a8 * b1 + a9 * b5 + a10 * b9,
        a8 * b2 + a9 * b6 + a10 * b10,
        a8 * b3 + a9 * b7 + a10 * b11 + a11,
    )


def _cross(u: Sequence[float], v: Sequence[float]) -> tuple[float, float, float]:
    return (
        u[1] * v[2] - u[2] * v[1],
        u[2] * v[0] - u[0] * v[2],
        u[0] * v[1] - u[1] * v[0],
    )


Vec3 = tuple[float, float, float]


def _add(u: Sequence[float], v: Sequence[float]) -> Vec3:
    return (u[0] + v[0], u[1] + v[1], u[2] + v[2])


def _add3(u: Sequence[float], v: Sequence[float], w: Sequence[float]) -> Vec3:
    return (u[0] + v[0] + w[0], u[1] + v[1] + w[1], u[2] + v[2] + w[2])


def _sub(u: Sequence[float], v: Sequence[float]) -> Vec3:
    return (u[0] - v[0], u[1] - v[1], u[2] - v[2])


def _scale(u: Sequence[float], k: float) -> Vec3:
    return (u[0] * k, u[1] * k, u[2] * k)


def _matvec(M: Sequence[Sequence[float]], v: Sequence[float]) -> Vec3:
    r0, r1, r2 = M
    return (
        r0[0] * v[0] + r0[1] * v[1] + r0[2] * v[2],
        r1[0] * v[0] + r1[1] * v[1] + r1[2] * v[2],
        r2[0] * v[0] + r2[1] * v[1] + r2[2] * v[2],
    )


def _tmatvec(M: Sequence[Sequence[float]], v: Sequence[float]) -> Vec3:
    r0, r1, r2 = M
    return (
        r0[0] * v[0] + r1[0] * v[1] + r2[0] * v[2],
        r0[1] * v[0] + r1[1] * v[1] + r2[1] * v[2],
        r0[2] * v[0] + r1[2] * v[1] + r2[2] * v[2],
    )


# A joint's precomputed step: (is_dh, revolute, theta, cos α, sin α, a, s, origin12, axis).
def _step(joint: Joint) -> tuple[Any, ...]:
    revolute = joint.type is JointType.REVOLUTE
    if joint.is_dh:
        return (
            True,
            revolute,
            joint.theta,
            math.cos(joint.alpha),
            math.sin(joint.alpha),
            joint.a,
            joint.s,
            None,
            None,
        )
    return (False, revolute, 0.0, 1.0, 0.0, 0.0, 0.0, _pose12(joint.origin), joint.axis)


def _joint_pose12(T: _Pose12, step: tuple[Any, ...], value: float) -> _Pose12:
    """``T · T_{i-1}_{i}(value)`` for one joint's precomputed step."""
    is_dh, revolute, theta, ca, sa, a, s, origin, axis = step
    if not is_dh:
        return _mul12(_mul12(T, origin), _motion12(axis, revolute, value))
    if revolute:
        theta = theta + value
    else:
        s = s + value
    ct = math.cos(theta)
    st = math.sin(theta)
    xx, xy, xz, px, yx, yy, yz, py, zx, zy, zz, pz = T  # rows; columns are x, y, z axes
    # Eq. 1: x_{i+1} = x_i cos θ + y_i sin θ (x_i is column 0: (xx, yx, zx)).
    nx0 = xx * ct + xy * st
    nx1 = yx * ct + yy * st
    nx2 = zx * ct + zy * st
    # Eq. 3: z_{i+1} = z_i cos α + (x_i sin θ − y_i cos θ) sin α.
    nz0 = xz * ca + (xx * st - xy * ct) * sa
    nz1 = yz * ca + (yx * st - yy * ct) * sa
    nz2 = zz * ca + (zx * st - zy * ct) * sa
    # y = z × x (a dextral set).
    ny0 = nz1 * nx2 - nz2 * nx1
    ny1 = nz2 * nx0 - nz0 * nx2
    ny2 = nz0 * nx1 - nz1 * nx0
    # Eqs. 10–11: r_{i+1} = r_i + s z_i + a x_{i+1}.
    return (
        nx0,
        ny0,
        nz0,
        px + s * xz + a * nx0,
        nx1,
        ny1,
        nz1,
        py + s * yz + a * nx1,
        nx2,
        ny2,
        nz2,
        pz + s * zz + a * nx2,
    )


def _motion12(axis: tuple[float, float, float], revolute: bool, value: float) -> _Pose12:
    """Rotation by ``value`` about a unit axis (Rodrigues), or translation along it."""
    ux, uy, uz = axis
    if not revolute:
        return (1.0, 0.0, 0.0, ux * value, 0.0, 1.0, 0.0, uy * value, 0.0, 0.0, 1.0, uz * value)
    c = math.cos(value)
    s = math.sin(value)
    v = 1.0 - c
    return (
        c + ux * ux * v,
        ux * uy * v - uz * s,
        ux * uz * v + uy * s,
        0.0,
        uy * ux * v + uz * s,
        c + uy * uy * v,
        uy * uz * v - ux * s,
        0.0,
        uz * ux * v - uy * s,
        uz * uy * v + ux * s,
        c + uz * uz * v,
        0.0,
    )


def _axes_points(
    chain: Chain, values: Sequence[float], last: int
) -> tuple[list[tuple[float, float, float]], list[tuple[float, float, float]], list[_Pose12]]:
    """Joint axes and a point on each (base frame) for joints 0..last, and the frames
    ``T_base_i`` for i = frame 0 (the chain's base) .. link ``last``."""
    T = chain._base12
    frames = [T]
    axes, points = [], []
    for i in range(last + 1):
        step = chain._steps[i]
        if step[0]:  # DH: the joint moves about the previous frame's z axis, through its origin
            axes.append((T[2], T[6], T[10]))
            points.append((T[3], T[7], T[11]))
        else:
            B = _mul12(T, step[7])
            ux, uy, uz = step[8]
            axes.append(
                (
                    B[0] * ux + B[1] * uy + B[2] * uz,
                    B[4] * ux + B[5] * uy + B[6] * uz,
                    B[8] * ux + B[9] * uy + B[10] * uz,
                )
            )
            points.append((B[3], B[7], B[11]))
        T = _joint_pose12(T, step, values[i])
        frames.append(T)
    return axes, points, frames
