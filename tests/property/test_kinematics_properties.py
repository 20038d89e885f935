"""Random chains: forward kinematics equals explicit products, is equivariant in the base,
the mass matrix is symmetric positive definite, and the box test is frame-independent."""

from __future__ import annotations

import numpy as np
from hypothesis import given, settings
from hypothesis import strategies as st
from scipy.spatial.transform import Rotation

from rworld.model.kinematics import (
    Chain,
    Joint,
    Link,
    forward_kinematics,
    inverse_dynamics,
    jacobian,
    link_poses,
    static_torques,
)
from rworld.model.sensing import OrientedBox, boxes_intersect
from tests.reference.devices import reference_frames

seeds = st.integers(0, 2**32 - 1)


def random_pose(rng) -> np.ndarray:
    T = np.eye(4)
    T[:3, :3] = Rotation.random(random_state=rng).as_matrix()
    T[:3, 3] = rng.normal(size=3)
    return T


def random_chain(seed: int, size: int, base=None) -> tuple[Chain, np.random.Generator]:
    rng = np.random.default_rng(seed)
    joints, links = [], []
    for i in range(size):
        kind = "revolute" if rng.random() < 0.7 else "prismatic"
        if rng.random() < 0.6:
            theta, alpha = rng.uniform(-np.pi, np.pi, 2)
            a, s = rng.normal(scale=0.3, size=2)
            joints.append(Joint(f"j{i}", kind, theta, alpha, a, s))
        else:
            origin = tuple(map(tuple, random_pose(rng)))
            joints.append(Joint(f"j{i}", kind, origin=origin, axis=tuple(rng.normal(size=3))))
        A = rng.normal(size=(3, 3))
        inertia = A @ A.T + 0.01 * np.eye(3)
        links.append(
            Link(
                f"l{i}",
                rng.uniform(0.1, 5),
                tuple(rng.normal(scale=0.1, size=3)),
                tuple(map(tuple, inertia)),
            )
        )
    base_rows = None if base is None else tuple(map(tuple, base))
    chain = Chain(tuple(joints), tuple(links), **({} if base_rows is None else {"base": base_rows}))
    return chain, rng


@settings(max_examples=60, deadline=None)
@given(seeds, st.integers(1, 8))
def test_forward_kinematics_equals_the_explicit_product_and_the_link_poses(seed, size):
    chain, rng = random_chain(seed, size)
    q = rng.uniform(-3, 3, size)
    T = forward_kinematics(chain, q)
    np.testing.assert_allclose(T, reference_frames(chain, q)[-1], atol=1e-11)
    product = np.eye(4)
    for relative in link_poses(chain, q):
        product = product @ relative
    np.testing.assert_allclose(product, T, atol=1e-11)


@settings(max_examples=40, deadline=None)
@given(seeds, st.integers(1, 6))
def test_moving_the_base_moves_every_pose_and_turns_the_jacobian(seed, size):
    rng0 = np.random.default_rng(seed ^ 0x5EED)
    base = random_pose(rng0)
    chain, rng = random_chain(seed, size)
    moved, _ = random_chain(seed, size, base=base)
    q = rng.uniform(-3, 3, size)
    np.testing.assert_allclose(
        forward_kinematics(moved, q), base @ forward_kinematics(chain, q), atol=1e-11
    )
    R6 = np.kron(np.eye(2), base[:3, :3])
    np.testing.assert_allclose(jacobian(moved, q), R6 @ jacobian(chain, q), atol=1e-11)


@settings(max_examples=40, deadline=None)
@given(seeds, st.integers(1, 6))
def test_the_mass_matrix_is_symmetric_positive_semi_definite(seed, size):
    chain, rng = random_chain(seed, size)
    q = rng.uniform(-3, 3, size)
    zeros = np.zeros(size)
    M = np.column_stack([inverse_dynamics(chain, q, zeros, e, np.zeros(3)) for e in np.eye(size)])
    np.testing.assert_allclose(M, M.T, atol=1e-10 * max(1.0, np.abs(M).max()))
    # Positive semi-definite: exactly singular only for degenerate chains (two prismatic
    # joints along one direction), which random axes never draw to round-off.
    assert np.linalg.eigvalsh(0.5 * (M + M.T))[0] > -1e-12 * np.abs(M).max()


@settings(max_examples=40, deadline=None)
@given(seeds, st.integers(1, 6))
def test_power_balance_of_the_joint_torques(seed, size):
    # With no gravity, q̇ · τ(q, q̇, q̈) = d/dt (½ q̇ᵀ M q̇) = q̇ᵀ M q̈ + ½ q̇ᵀ Ṁ q̇:
    # the Coriolis terms do no work beyond Ṁ's, checked against a time step of M.
    chain, rng = random_chain(seed, size)
    q, qd, qdd = rng.uniform(-3, 3, size), rng.normal(size=size), rng.normal(size=size)
    zeros, g0 = np.zeros(size), np.zeros(3)

    def M(qq):
        return np.column_stack([inverse_dynamics(chain, qq, zeros, e, g0) for e in np.eye(size)])

    h = 1e-5
    M_dot = (M(q + h * qd) - M(q - h * qd)) / (2 * h)
    power = qd @ inverse_dynamics(chain, q, qd, qdd, g0)
    expected = qd @ M(q) @ qdd + 0.5 * qd @ M_dot @ qd
    assert abs(power - expected) <= 1e-6 * max(1.0, abs(expected))


@settings(max_examples=40, deadline=None)
@given(seeds, st.integers(1, 6))
def test_static_torques_are_the_virtual_work_of_the_wrench(seed, size):
    chain, rng = random_chain(seed, size)
    q, qd, w = rng.uniform(-3, 3, size), rng.normal(size=size), rng.normal(size=6)
    twist = jacobian(chain, q) @ qd
    np.testing.assert_allclose(static_torques(chain, q, w) @ qd, w @ twist, rtol=1e-10, atol=1e-12)


@settings(max_examples=100, deadline=None)
@given(seeds)
def test_box_interference_does_not_depend_on_the_frame(seed):
    rng = np.random.default_rng(seed)
    a = OrientedBox(random_pose(rng), rng.uniform(0.1, 1, 3))
    b = OrientedBox(random_pose(rng), rng.uniform(0.1, 1, 3))
    T = random_pose(rng)
    moved_a = OrientedBox(T @ a.T_world_box, a.half_sizes)
    moved_b = OrientedBox(T @ b.T_world_box, b.half_sizes)
    assert boxes_intersect(a, b) == boxes_intersect(b, a)
    # Round-off can flip a case that is tangent to ~1e-12; random boxes are not.
    assert boxes_intersect(a, b) == boxes_intersect(moved_a, moved_b)
