"""Forward kinematics, link poses, the Jacobian and joint-value validation of serial chains."""

from __future__ import annotations

import json
import math
import warnings

import numpy as np
import pytest
from scipy.spatial.transform import Rotation

from rworld.errors import InputError, InvalidGeometryError, NotFoundError
from rworld.model.kinematics import (
    Chain,
    Joint,
    JointLimits,
    Link,
    Tcp,
    chain_from_dict,
    chain_to_dict,
    effort_violations,
    forward_kinematics,
    jacobian,
    link_poses,
    static_torques,
    validate_joint_values,
)
from rworld.model.tree import WorldTree, new_node
from tests.reference.devices import (
    puma560_chain,
    random_values,
    reference_frames,
    reference_point_jacobian,
)

SAMPLES = 50


def tool_pose() -> np.ndarray:
    T = np.eye(4)
    T[:3, :3] = Rotation.from_euler("xyz", [0.3, -0.2, 1.1]).as_matrix()
    T[:3, 3] = [0.01, -0.02, 0.12]
    return T


def base_pose() -> np.ndarray:
    T = np.eye(4)
    T[:3, :3] = Rotation.from_euler("zyx", [0.7, 0.1, -0.3]).as_matrix()
    T[:3, 3] = [1.0, 2.0, 0.5]
    return T


def mixed_chain() -> Chain:
    """Revolute and prismatic DH joints, origin joints with skew axes, a base and TCPs."""
    origin = np.eye(4)
    origin[:3, :3] = Rotation.from_euler("xyz", [0.2, 0.5, -0.4]).as_matrix()
    origin[:3, 3] = [0.1, -0.05, 0.3]
    joints = (
        Joint("track", "prismatic", theta=0.3, alpha=-math.pi / 2, a=0.05, s=0.2),
        Joint("j1", "revolute", theta=0.1, alpha=math.pi / 2, a=0.0, s=0.4),
        Joint("j2", "revolute", origin=tuple(map(tuple, origin)), axis=(0.3, -0.4, 0.8)),
        Joint("slide", "prismatic", origin=tuple(map(tuple, tool_pose())), axis=(1.0, 1.0, 0.0)),
        Joint("j3", "revolute", alpha=0.3, a=0.2, s=-0.1),
    )
    links = tuple(
        Link(
            f"l{i}",
            1.0 + i,
            (0.01 * i, -0.02, 0.03),
            ((0.1, 0.01, 0), (0.01, 0.2, 0), (0, 0, 0.25)),
        )
        for i in range(len(joints))
    )
    tcps = (
        Tcp("tool", tuple(map(tuple, tool_pose()))),
        Tcp("elbow_cam", tuple(map(tuple, tool_pose())), link="l1"),
        Tcp("base_mark", tuple(map(tuple, tool_pose())), link="base"),
    )
    return Chain(joints, links, base=tuple(map(tuple, base_pose())), tcps=tcps, base_link="base")


CHAINS = {"puma560": puma560_chain, "mixed": mixed_chain}


@pytest.fixture(params=sorted(CHAINS))
def chain(request) -> Chain:
    return CHAINS[request.param]()


def test_forward_kinematics_equals_an_independent_product_of_matrices(chain):
    rng = np.random.default_rng(1)
    for _ in range(SAMPLES):
        q = random_values(chain, rng)
        np.testing.assert_allclose(
            forward_kinematics(chain, q), reference_frames(chain, q)[-1], rtol=0, atol=1e-12
        )


def test_forward_kinematics_of_a_tcp(chain):
    rng = np.random.default_rng(2)
    q = random_values(chain, rng)
    tcp = Tcp("t", tuple(map(tuple, tool_pose())))
    expected = reference_frames(chain, q)[-1] @ tool_pose()
    np.testing.assert_allclose(forward_kinematics(chain, q, tcp), expected, atol=1e-12)


def test_a_tcp_on_a_named_link_or_the_base_follows_that_link():
    chain = mixed_chain()
    q = random_values(chain, np.random.default_rng(3))
    frames = reference_frames(chain, q)
    np.testing.assert_allclose(
        forward_kinematics(chain, q, "elbow_cam"), frames[2] @ tool_pose(), atol=1e-12
    )
    np.testing.assert_allclose(
        forward_kinematics(chain, q, "base_mark"), frames[0] @ tool_pose(), atol=1e-12
    )
    np.testing.assert_allclose(
        forward_kinematics(chain, q, "tool"), frames[-1] @ tool_pose(), atol=1e-12
    )


def test_link_poses_are_the_relative_poses_whose_product_is_the_chain(chain):
    rng = np.random.default_rng(4)
    q = random_values(chain, rng)
    frames = reference_frames(chain, q)
    poses = link_poses(chain, q)
    assert len(poses) == chain.dof
    np.testing.assert_allclose(poses[0], frames[1], atol=1e-12)  # includes the chain's base
    for i in range(1, chain.dof):
        np.testing.assert_allclose(poses[i], np.linalg.inv(frames[i]) @ frames[i + 1], atol=1e-12)
    product = np.linalg.multi_dot(poses) if len(poses) > 1 else poses[0]
    np.testing.assert_allclose(product, forward_kinematics(chain, q), atol=1e-12)


def test_every_pose_is_a_rigid_transform(chain):
    rng = np.random.default_rng(5)
    for _ in range(10):
        T = forward_kinematics(chain, random_values(chain, rng))
        np.testing.assert_allclose(T[:3, :3].T @ T[:3, :3], np.eye(3), atol=1e-14)
        assert np.linalg.det(T[:3, :3]) == pytest.approx(1.0, abs=1e-14)
        np.testing.assert_array_equal(T[3], [0, 0, 0, 1])


def test_the_paper_recursion_for_alpha_90_degrees():
    # Eq. 7: with α = 90°, z_{i+1} = x_i sin θ − y_i cos θ.
    theta = 0.4
    chain = Chain((Joint("j", theta=0.0, alpha=math.pi / 2),), (Link("l"),))
    R = forward_kinematics(chain, [theta])[:3, :3]
    x, y = np.eye(3)[:, 0], np.eye(3)[:, 1]
    np.testing.assert_allclose(R[:, 2], x * math.sin(theta) - y * math.cos(theta), atol=1e-15)
    np.testing.assert_allclose(R[:, 0], x * math.cos(theta) + y * math.sin(theta), atol=1e-15)


# --------------------------------------------------------------------------- Jacobian


def test_the_jacobian_equals_an_independent_geometric_jacobian(chain):
    rng = np.random.default_rng(6)
    for _ in range(SAMPLES):
        q = random_values(chain, rng)
        expected = reference_point_jacobian(chain, q, chain.dof - 1, [0, 0, 0])
        np.testing.assert_allclose(jacobian(chain, q), expected, rtol=0, atol=1e-12)


def fd_jacobian(chain, q, tcp, h=1e-6):
    """Central differences of forward kinematics: linear rows, then angular."""
    J = np.zeros((6, len(q)))
    for i in range(len(q)):
        dq = np.zeros(len(q))
        dq[i] = h
        Tp = forward_kinematics(chain, q + dq, tcp)
        Tm = forward_kinematics(chain, q - dq, tcp)
        J[:3, i] = (Tp[:3, 3] - Tm[:3, 3]) / (2 * h)
        J[3:, i] = Rotation.from_matrix(Tp[:3, :3] @ Tm[:3, :3].T).as_rotvec() / (2 * h)
    return J


@pytest.mark.parametrize("tcp", [None, "tool", "elbow_cam", "base_mark"])
def test_the_jacobian_agrees_with_finite_differences(tcp):
    chain = mixed_chain()
    rng = np.random.default_rng(7)
    for _ in range(10):
        q = random_values(chain, rng)
        np.testing.assert_allclose(jacobian(chain, q, tcp), fd_jacobian(chain, q, tcp), atol=1e-8)


def test_the_puma_jacobian_agrees_with_finite_differences():
    chain = puma560_chain()
    rng = np.random.default_rng(8)
    tcp = Tcp("t", tuple(map(tuple, tool_pose())))
    for _ in range(10):
        q = random_values(chain, rng)
        np.testing.assert_allclose(jacobian(chain, q, tcp), fd_jacobian(chain, q, tcp), atol=1e-8)


def test_joints_after_the_tcp_link_have_zero_columns():
    chain = mixed_chain()
    J = jacobian(chain, random_values(chain, np.random.default_rng(9)), "elbow_cam")
    assert np.all(J[:, 2:] == 0) and np.any(J[:, :2] != 0)
    assert np.all(jacobian(chain, np.zeros(chain.dof), "base_mark") == 0)


def test_static_torques_are_the_transposed_jacobian_times_the_wrench():
    chain = mixed_chain()
    rng = np.random.default_rng(10)
    q = random_values(chain, rng)
    w = rng.normal(size=6)
    np.testing.assert_allclose(
        static_torques(chain, q, w, "tool"), jacobian(chain, q, "tool").T @ w
    )
    # Virtual work: τ · q̇ equals the wrench's power f · v + m · ω for any joint rates.
    qd = rng.normal(size=chain.dof)
    twist = jacobian(chain, q, "tool") @ qd
    assert static_torques(chain, q, w, "tool") @ qd == pytest.approx(w @ twist, rel=1e-12)


# ---------------------------------------------------------------- against roboticstoolbox


@pytest.fixture(scope="module")
def rtb_puma():
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        rtb = pytest.importorskip("roboticstoolbox")
        return rtb.models.DH.Puma560()


def test_puma_forward_kinematics_and_jacobian_equal_roboticstoolbox(rtb_puma):
    chain = puma560_chain()
    rng = np.random.default_rng(11)
    for _ in range(SAMPLES):
        q = random_values(chain, rng)
        np.testing.assert_allclose(forward_kinematics(chain, q), rtb_puma.fkine(q).A, atol=1e-12)
        np.testing.assert_allclose(jacobian(chain, q), rtb_puma.jacob0(q), atol=1e-12)


# --------------------------------------------------------------------------- bad input


def test_a_wrong_number_of_values_is_refused_naming_the_count():
    with pytest.raises(InputError, match=r"6 joints .* got 5 values"):
        forward_kinematics(puma560_chain(), np.zeros(5))


@pytest.mark.parametrize("bad", [math.nan, math.inf])
def test_nan_or_infinite_values_are_refused_naming_the_joint(bad):
    q = np.zeros(6)
    q[2] = bad
    with pytest.raises(InputError, match=r"NaN or infinite value for joint\(s\) \['j3'\]"):
        validate_joint_values(puma560_chain(), q)


def test_a_value_outside_the_limits_is_refused_naming_the_joint_and_limits():
    q = np.zeros(6)
    q[4] = 2.0  # j5 is limited to ±100°
    with pytest.raises(
        InputError, match=r"joint 'j5' value 2 is outside its limits \[-1.74533, 1.74533\]"
    ) as e:
        validate_joint_values(puma560_chain(), q)
    assert e.value.extra["joint"] == "j5"


def test_the_limits_themselves_are_accepted():
    chain = puma560_chain()
    lows = [j.limits.position[0] for j in chain.joints]
    assert validate_joint_values(chain, lows) == tuple(lows)


def test_non_numbers_are_refused():
    with pytest.raises(InputError):
        validate_joint_values(puma560_chain(), ["a"] * 6)


def test_an_unknown_tcp_is_not_found():
    with pytest.raises(NotFoundError, match="no TCP 'gripper'"):
        forward_kinematics(mixed_chain(), np.zeros(5), "gripper")


@pytest.mark.parametrize(
    ("make", "message"),
    [
        (lambda: Chain((Joint("a"), Joint("b")), (Link("l"),)), "one link per joint"),
        (lambda: Chain((Joint("a"), Joint("a")), (Link("l"), Link("m"))), "joint name 'a'"),
        (lambda: Chain((), ()), "at least one joint"),
        (lambda: Chain((Joint("a"),), (Link("l"),), tcps=(Tcp("t", link="x"),)), "link 'x'"),
        (lambda: Joint("a", origin=tuple(map(tuple, np.eye(4)))), "both origin and axis"),
        (lambda: Joint("a", a=1.0, origin=tuple(map(tuple, np.eye(4))), axis=(0, 0, 1)), "no DH"),
        (lambda: Joint("a", origin=tuple(map(tuple, np.eye(4))), axis=(0, 0, 0)), "zero length"),
        (lambda: Joint("a", "screw"), "not 'revolute' or 'prismatic'"),
        (lambda: JointLimits((1.0, -1.0)), "lo <= hi"),
        (lambda: JointLimits(velocity=-1.0), "positive"),
        (lambda: Link("l", mass=-1.0), "mass must be >= 0"),
        (lambda: Link("l", inertia=((1, 2, 0), (0, 1, 0), (0, 0, 1))), "symmetric"),
        (lambda: Link("l", inertia=((-1, 0, 0), (0, 1, 0), (0, 0, 1))), "positive semi-definite"),
        (lambda: Tcp("t", ((2, 0, 0, 0), (0, 1, 0, 0), (0, 0, 1, 0), (0, 0, 0, 1))), "rotation"),
    ],
)
def test_malformed_chains_are_refused(make, message):
    with pytest.raises(InvalidGeometryError, match=message):
        make()


def test_inputs_are_not_mutated():
    chain = puma560_chain()
    q = np.full(6, 0.1)
    before = q.copy()
    forward_kinematics(chain, q)
    jacobian(chain, q)
    np.testing.assert_array_equal(q, before)


# --------------------------------------------------------------------------- JSON form


def test_the_json_form_round_trips():
    for make in CHAINS.values():
        chain = make()
        again = chain_from_dict(json.loads(json.dumps(chain_to_dict(chain))))
        assert again == chain
        q = random_values(chain, np.random.default_rng(12))
        np.testing.assert_array_equal(forward_kinematics(again, q), forward_kinematics(chain, q))


def test_the_api_form_of_a_device():
    chain = chain_from_dict(
        {
            "joints": [
                {"name": "j1", "type": "revolute", "theta": 0.1, "alpha": 1.5, "a": 0.2, "s": 0.3,
                 "limits": {"position": [-1, 1], "velocity": 2, "effort": 50}},
                {"name": "j2", "type": "prismatic"},
            ],
            "tcps": [{"name": "tool", "pose": np.eye(4).tolist()}],
        }
    )  # fmt: skip
    assert [link.name for link in chain.links] == ["j1_link", "j2_link"]
    assert chain.joints[0].limits == JointLimits((-1.0, 1.0), 2.0, None, 50.0)
    assert chain.joints[1].limits.position == (-math.inf, math.inf)
    assert chain.tcp("tool").link is None


@pytest.mark.parametrize(
    ("data", "message"),
    [
        ({}, "needs 'joints'"),
        ({"joints": [{"name": "j", "speed": 1}]}, r"a joint has no fields \['speed'\]"),
        ({"joints": [{"type": "revolute"}]}, "needs a 'name'"),
        ({"joints": [{"name": "j", "limits": {"position": [1]}}]}, r"must be \[lo, hi\]"),
        ({"joints": [{"name": "j"}], "extra": 1}, "a device has no fields"),
        ({"joints": [{"name": "j", "theta": "x"}]}, "theta"),
    ],
)
def test_a_malformed_json_form_is_refused(data, message):
    with pytest.raises(InvalidGeometryError, match=message):
        chain_from_dict(data)


def test_effort_violations_name_the_overloaded_joints():
    chain = chain_from_dict(
        {
            "joints": [
                {"name": "a", "limits": {"effort": 10}},
                {"name": "b"},
                {"name": "c", "limits": {"effort": 1}},
            ]
        }
    )
    assert effort_violations(chain, [10.0, 1e6, -1.5]) == ("c",)
    assert effort_violations(chain, [-11.0, 0, 0]) == ("a",)


# --------------------------------------------------------------------------- in the world tree


def test_a_grasped_part_follows_the_tcp_and_stays_on_release():
    # How the world tree holds a device: link nodes chained under the device node with
    # link_poses as their relative poses, TCP nodes under their link.
    chain = puma560_chain()
    tcp = Tcp("gripper", tuple(map(tuple, tool_pose())))
    q0, q1 = np.zeros(6), random_values(chain, np.random.default_rng(13))
    tree = WorldTree()
    tree.add(new_node("robot", "device", pose=base_pose()))
    parent = "robot"
    for link, T in zip(chain.links, link_poses(chain, q0), strict=True):
        tree.add(new_node(link.name, "frame", parent, "rigid", T))
        parent = link.name
    tree.add(new_node("gripper", "frame", parent, "rigid", tool_pose()))
    T_world_part = base_pose() @ forward_kinematics(chain, q0, tcp) @ pose_offset()
    tree.add(new_node("part", "object", pose=T_world_part))
    tree.attach("part", "gripper", "rigid")

    for link, T in zip(chain.links, link_poses(chain, q1), strict=True):
        tree.set_relative_pose(link.name, T)
    moved = base_pose() @ forward_kinematics(chain, q1, tcp) @ pose_offset()
    np.testing.assert_allclose(tree.world_pose("part"), moved, atol=1e-12)

    tree.detach("part")
    for link, T in zip(chain.links, link_poses(chain, q0), strict=True):
        tree.set_relative_pose(link.name, T)
    np.testing.assert_allclose(tree.world_pose("part"), moved, atol=1e-12)


def pose_offset() -> np.ndarray:
    T = np.eye(4)
    T[:3, 3] = [0.0, 0.0, 0.05]
    return T
