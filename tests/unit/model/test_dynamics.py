"""Newton–Euler inverse dynamics against independent computations.

The independent route is Lagrangian: the mass matrix ``M(q) = Σ m Jvᵀ Jv + Jωᵀ I Jω``
from centre-of-mass Jacobians (built in ``tests.reference.devices`` from plain
matrix products), gravity ``G(q) = −Σ m Jvᵀ g``, and the Coriolis and centrifugal
terms ``Ṁ q̇ − ½ ∂(q̇ᵀ M q̇)/∂q`` from Richardson-extrapolated central differences
of ``M`` (error O(h⁴)). roboticstoolbox-python's ``rne`` is a second check.
"""

from __future__ import annotations

import math
import warnings

import numpy as np
import pytest
from scipy.spatial.transform import Rotation

from rworld.errors import InputError
from rworld.model.kinematics import (
    STANDARD_GRAVITY,
    Chain,
    Joint,
    Link,
    Tcp,
    gravity_torques,
    inverse_dynamics,
    static_torques,
)
from tests.reference.devices import (
    puma560_chain,
    random_values,
    reference_frames,
    reference_point_jacobian,
)

G = np.array([0.0, 0.0, -9.81])


def mass_matrix(chain: Chain, q) -> np.ndarray:
    frames = reference_frames(chain, q)
    M = np.zeros((chain.dof, chain.dof))
    for i, link in enumerate(chain.links):
        J = reference_point_jacobian(chain, q, i, link.center_of_mass)
        R = frames[i + 1][:3, :3]
        I = R @ np.array(link.inertia) @ R.T
        M += link.mass * J[:3].T @ J[:3] + J[3:].T @ I @ J[3:]
    return M


def gravity_vector(chain: Chain, q, g) -> np.ndarray:
    tau = np.zeros(chain.dof)
    for i, link in enumerate(chain.links):
        J = reference_point_jacobian(chain, q, i, link.center_of_mass)
        tau -= link.mass * J[:3].T @ np.asarray(g)
    return tau


def dM(chain: Chain, q, k: int, h: float = 1e-3) -> np.ndarray:
    """∂M/∂q_k by Richardson-extrapolated central differences."""

    def central(step):
        dq = np.zeros(chain.dof)
        dq[k] = step
        return (mass_matrix(chain, q + dq) - mass_matrix(chain, q - dq)) / (2 * step)

    return (4 * central(h / 2) - central(h)) / 3


def lagrangian_torques(chain: Chain, q, qd, qdd, g) -> np.ndarray:
    derivatives = [dM(chain, q, k) for k in range(chain.dof)]
    M_dot = sum(d * qd[k] for k, d in enumerate(derivatives))
    coriolis = M_dot @ qd - 0.5 * np.array([qd @ d @ qd for d in derivatives])
    return mass_matrix(chain, q) @ qdd + coriolis + gravity_vector(chain, q, g)


def prismatic_chain() -> Chain:
    """A track (prismatic DH), a skew-axis origin joint, a prismatic origin joint, a DH revolute."""
    origin = np.eye(4)
    origin[:3, :3] = Rotation.from_euler("xyz", [0.2, 0.5, -0.4]).as_matrix()
    origin[:3, 3] = [0.1, -0.05, 0.3]
    origin2 = np.eye(4)
    origin2[:3, :3] = Rotation.from_euler("zyx", [1.0, -0.3, 0.6]).as_matrix()
    origin2[:3, 3] = [0.0, 0.2, -0.1]
    base = np.eye(4)
    base[:3, :3] = Rotation.from_euler("x", 0.4).as_matrix()
    joints = (
        Joint("track", "prismatic", theta=0.3, alpha=-math.pi / 2, a=0.05, s=0.2),
        Joint("j1", "revolute", origin=tuple(map(tuple, origin)), axis=(0.3, -0.4, 0.8)),
        Joint("slide", "prismatic", origin=tuple(map(tuple, origin2)), axis=(1.0, 1.0, 0.2)),
        Joint("j2", "revolute", alpha=0.3, a=0.2, s=-0.1),
    )
    rng = np.random.default_rng(99)
    links = []
    for i in range(len(joints)):
        A = rng.normal(size=(3, 3))
        links.append(
            Link(f"l{i}", 1.0 + i, tuple(rng.normal(scale=0.1, size=3)), tuple(map(tuple, A @ A.T)))
        )
    return Chain(joints, tuple(links), base=tuple(map(tuple, base)))


CHAINS = {"puma560": puma560_chain, "prismatic": prismatic_chain}


@pytest.fixture(params=sorted(CHAINS))
def chain(request) -> Chain:
    return CHAINS[request.param]()


def random_state(chain, rng):
    return random_values(chain, rng), rng.normal(size=chain.dof), rng.normal(size=chain.dof)


@pytest.mark.parametrize("g", [G, np.zeros(3)], ids=["gravity", "no-gravity"])
def test_newton_euler_equals_the_lagrangian_torques(chain, g):
    rng = np.random.default_rng(20)
    for _ in range(5):
        q, qd, qdd = random_state(chain, rng)
        np.testing.assert_allclose(
            inverse_dynamics(chain, q, qd, qdd, g),
            lagrangian_torques(chain, q, qd, qdd, g),
            rtol=0,
            atol=1e-9,
        )


def test_the_torques_are_linear_in_the_accelerations_with_the_mass_matrix(chain):
    # τ(q, 0, q̈) − τ(q, 0, 0) = M(q) q̈ exactly: no finite differences involved.
    rng = np.random.default_rng(21)
    for _ in range(10):
        q, _, qdd = random_state(chain, rng)
        zeros = np.zeros(chain.dof)
        tau = inverse_dynamics(chain, q, zeros, qdd, np.zeros(3))
        np.testing.assert_allclose(tau, mass_matrix(chain, q) @ qdd, rtol=0, atol=1e-12)


def test_a_static_pose_under_gravity_needs_the_transposed_jacobians_of_the_weights(chain):
    # Holding still, the joints supply Σ J_cᵀ (−m g): each link's weight taken at its
    # centre of mass through static_torques (the Jacobian route, not Newton–Euler).
    rng = np.random.default_rng(22)
    for _ in range(10):
        q = random_values(chain, rng)
        expected = np.zeros(chain.dof)
        for link in chain.links:
            com = np.eye(4)
            com[:3, 3] = link.center_of_mass
            tcp = Tcp("com", tuple(map(tuple, com)), link=link.name)
            expected += static_torques(chain, q, np.r_[-link.mass * G, 0, 0, 0], tcp)
        np.testing.assert_allclose(gravity_torques(chain, q, G), expected, rtol=0, atol=1e-12)
        np.testing.assert_allclose(
            gravity_torques(chain, q, G), gravity_vector(chain, q, G), atol=1e-12
        )


def test_the_default_gravity_is_standard_gravity_down_the_base_z_axis():
    chain = puma560_chain()
    q = random_values(chain, np.random.default_rng(23))
    np.testing.assert_allclose(
        gravity_torques(chain, q), gravity_torques(chain, q, STANDARD_GRAVITY)
    )
    assert STANDARD_GRAVITY == (0.0, 0.0, -9.80665)


def test_a_tilted_base_turns_gravity_with_it():
    # The same arm on a base rotated by R sees gravity Rᵀ g in its own frame.
    chain = puma560_chain()
    R = Rotation.from_euler("xyz", [0.3, -0.5, 0.2]).as_matrix()
    base = np.eye(4)
    base[:3, :3] = R
    tilted = Chain(chain.joints, chain.links, base=tuple(map(tuple, base)))
    q = random_values(chain, np.random.default_rng(24))
    np.testing.assert_allclose(
        gravity_torques(tilted, q, G), gravity_torques(chain, q, R.T @ G), atol=1e-12
    )


@pytest.fixture(scope="module")
def rtb_puma():
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        pytest.importorskip("roboticstoolbox")
        import roboticstoolbox as rtb

        robot = rtb.models.DH.Puma560().nofriction(coulomb=True, viscous=True)
    for link in robot.links:
        link.Jm = 0.0  # rigid links only: no motor inertia
    return robot


@pytest.mark.parametrize("g", [G, np.zeros(3)], ids=["gravity", "no-gravity"])
def test_puma_newton_euler_equals_roboticstoolbox_rne(rtb_puma, g):
    chain = puma560_chain()
    rng = np.random.default_rng(25)
    for _ in range(50):
        q, qd, qdd = random_state(chain, rng)
        qd, qdd = 3 * qd, 5 * qdd
        np.testing.assert_allclose(
            inverse_dynamics(chain, q, qd, qdd, g), rtb_puma.rne(q, qd, qdd, gravity=g), atol=1e-9
        )


@pytest.mark.parametrize(
    ("qd", "qdd", "gravity", "message"),
    [
        (np.zeros(5), np.zeros(6), G, "joint velocities: the chain has 6 joints"),
        (np.zeros(6), np.full(6, np.nan), G, "joint accelerations: NaN"),
        (np.zeros(6), np.zeros(6), [0, 0], "gravity must be 3 numbers"),
        (np.zeros(6), np.zeros(6), [0, 0, np.inf], "gravity contains NaN"),
    ],
)
def test_bad_dynamics_input_is_refused(qd, qdd, gravity, message):
    with pytest.raises(InputError, match=message):
        inverse_dynamics(puma560_chain(), np.zeros(6), qd, qdd, gravity)


def test_bad_wrench_is_refused():
    with pytest.raises(InputError, match="wrench must be 6 numbers"):
        static_torques(puma560_chain(), np.zeros(6), np.zeros(3))
