"""Devices through the API: links as nodes, joint moves, grasping, Jacobian, dynamics,
URDF import, sensor readings, and the bad inputs."""

from __future__ import annotations

import numpy as np
import pytest

from rworld.model import kinematics
from rworld.model.urdf import chain_from_urdf
from tests.api.test_nodes import assert_problem, snapshot

PLANAR_ARM = {
    "name": "arm",
    "kind": "device",
    "pose": {"position": [0.0, 0.0, 0.5], "quaternion": [0, 0, 0, 1]},
    "joints": [
        {"name": "j1", "type": "revolute", "a": 0.5, "limits": {"position": [-3.0, 3.0]}},
        {
            "name": "j2",
            "type": "revolute",
            "a": 0.4,
            "limits": {"position": [-2.0, 2.0], "effort": 50.0},
        },
    ],
    "links": [
        {
            "name": "upper",
            "mass": 2.0,
            "center_of_mass": [-0.25, 0, 0],
            "inertia": [[0.01, 0, 0], [0, 0.05, 0], [0, 0, 0.05]],
        },
        {
            "name": "fore",
            "mass": 1.0,
            "center_of_mass": [-0.2, 0, 0],
            "inertia": [[0.005, 0, 0], [0, 0.02, 0], [0, 0, 0.02]],
        },
    ],
    "tcps": [{"name": "tool", "pose": [[1, 0, 0, 0.1], [0, 1, 0, 0], [0, 0, 1, 0], [0, 0, 0, 1]]}],
}

URDF = """<robot name="two">
  <link name="base"/>
  <link name="l1"><inertial><mass value="1"/><origin xyz="0.1 0 0"/>
    <inertia ixx="0.01" iyy="0.01" izz="0.01" ixy="0" ixz="0" iyz="0"/></inertial></link>
  <link name="l2"/>
  <link name="flange"/>
  <joint name="j1" type="revolute"><parent link="base"/><child link="l1"/>
    <origin xyz="0 0 0.1" rpy="0 0 0"/><axis xyz="0 0 1"/>
    <limit lower="-3" upper="3" effort="10" velocity="1"/></joint>
  <joint name="j2" type="prismatic"><parent link="l1"/><child link="l2"/>
    <origin xyz="0.3 0 0" rpy="1.5707963267948966 0 0"/><axis xyz="0 0 1"/>
    <limit lower="0" upper="0.2" effort="10" velocity="1"/></joint>
  <joint name="tool" type="fixed"><parent link="l2"/><child link="flange"/>
    <origin xyz="0 0 0.05"/></joint>
</robot>"""


def matrix(client, world, name, relative_to="world"):
    body = client.get(f"{world}/poses/{name}", params={"relative_to": relative_to}).json()
    return np.array(body["pose"]["matrix"])


@pytest.fixture
def arm(client, world):
    response = client.post(f"{world}/nodes", json=PLANAR_ARM)
    assert response.status_code == 201, response.text
    return world


def test_links_and_tcps_are_nodes_following_the_joints(client, arm):
    device = client.get(f"{arm}/devices/arm").json()
    assert [p["node"] for p in device["links"]] == ["arm.upper", "arm.fore"]
    assert device["tcps"] == [{"name": "tool", "node": "arm.tool"}]
    np.testing.assert_allclose(matrix(client, arm, "arm.tool")[:3, 3], [1.0, 0, 0.5], atol=1e-12)
    out = client.put(f"{arm}/devices/arm/joints", json={"values": [np.pi / 2, -np.pi / 2]})
    assert out.status_code == 200 and out.json()["values"] == [np.pi / 2, -np.pi / 2]
    np.testing.assert_allclose(matrix(client, arm, "arm.tool")[:3, 3], [0.5, 0.5, 0.5], atol=1e-12)
    assert client.get(f"{arm}/devices/arm/joints").json()["values"] == [np.pi / 2, -np.pi / 2]


def test_a_grasped_part_follows_the_tcp_and_stays_on_release(client, arm):
    client.post(
        f"{arm}/nodes",
        json={
            "name": "part",
            "kind": "object",
            "pose": {"position": [1.0, 0.0, 0.5], "quaternion": [0, 0, 0, 1]},
        },
    )
    assert client.post(f"{arm}/nodes/part/attach", json={"parent": "arm.tool"}).status_code == 200
    grip = matrix(client, arm, "part", "arm.tool")
    client.put(f"{arm}/devices/arm/joints", json={"values": [0.3, 0.7]})
    np.testing.assert_allclose(matrix(client, arm, "part", "arm.tool"), grip, atol=1e-12)
    np.testing.assert_allclose(
        matrix(client, arm, "part"), matrix(client, arm, "arm.tool") @ grip, atol=1e-12
    )
    held = matrix(client, arm, "part")
    assert client.post(f"{arm}/nodes/part/detach").status_code == 200
    client.put(f"{arm}/devices/arm/joints", json={"values": [0.0, 0.0]})
    np.testing.assert_allclose(matrix(client, arm, "part"), held, atol=1e-12)


def test_jacobian_dynamics_and_static_torques_match_the_core(client, arm):
    client.put(f"{arm}/devices/arm/joints", json={"values": [0.4, -0.9]})
    chain = kinematics.chain_from_dict({k: PLANAR_ARM[k] for k in ("joints", "links", "tcps")})
    J = client.get(f"{arm}/devices/arm/jacobian", params={"tcp": "tool"}).json()
    np.testing.assert_allclose(
        J["jacobian"], kinematics.jacobian(chain, [0.4, -0.9], "tool"), atol=1e-12
    )
    tau = client.post(f"{arm}/devices/arm/dynamics", json={"velocities": [0.1, 0.2]}).json()
    expected = kinematics.inverse_dynamics(chain, [0.4, -0.9], [0.1, 0.2], [0, 0], [0, 0, -9.80665])
    np.testing.assert_allclose(tau["torques"], expected, atol=1e-12)
    wrench = [0, 0, -10, 0, 0, 0]
    static = client.post(
        f"{arm}/devices/arm/static-torques", json={"wrench": wrench, "tcp": "tool"}
    ).json()
    np.testing.assert_allclose(
        static["torques"],
        kinematics.static_torques(chain, [0.4, -0.9], wrench, "tool"),
        atol=1e-12,
    )


def test_urdf_import_builds_an_exact_device(client, world):
    body = {
        "name": "two",
        "urdf": URDF,
        "pose": {"position": [1, 2, 0], "quaternion": [0, 0, 0, 1]},
    }
    response = client.post(f"{world}/devices:import-urdf", json=body)
    assert response.status_code == 201, response.text
    client.put(f"{world}/devices/two/joints", json={"values": [0.5, 0.1]})
    chain = chain_from_urdf(URDF)
    T = np.eye(4)
    T[:3, 3] = [1, 2, 0]
    expected = T @ kinematics.forward_kinematics(chain, [0.5, 0.1], chain.tcps[0].name)
    tcp = f"two.{chain.tcps[0].name}"
    np.testing.assert_allclose(matrix(client, world, tcp), expected, atol=1e-12)


@pytest.mark.parametrize(
    ("urdf", "words"),
    [
        (URDF.replace('<child link="l2"/>', '<child link="nowhere"/>'), "nowhere"),
        (
            URDF.replace(
                '<parent link="l2"/><child link="flange"/>',
                '<parent link="l2"/><child link="base"/>',
            ),
            "",
        ),
        ("<robot", ""),
    ],
)
def test_bad_urdf_is_422(client, world, urdf, words):
    before = snapshot(client, world)
    r = client.post(f"{world}/devices:import-urdf", json={"name": "bad", "urdf": urdf})
    assert r.status_code == 422, r.text
    assert words in r.json()["detail"]
    assert snapshot(client, world) == before


def test_bad_joint_values(client, arm):
    before = snapshot(client, arm)
    body = assert_problem(
        client.put(f"{arm}/devices/arm/joints", json={"values": [0.0, 2.5]}), 422, "invalid_input"
    )
    assert "j2" in body["detail"]
    assert client.put(f"{arm}/devices/arm/joints", json={"values": [0.0]}).status_code == 422
    r = client.put(
        f"{arm}/devices/arm/joints",
        content=b'{"values": [NaN, 0]}',
        headers={"content-type": "application/json"},
    )
    assert r.status_code == 422
    assert_problem(
        client.put(f"{arm}/devices/nope/joints", json={"values": [0, 0]}), 404, "not_found"
    )
    assert snapshot(client, arm) == before
    client.post(f"{arm}/nodes", json={"name": "box", "kind": "object"})
    assert client.put(f"{arm}/devices/box/joints", json={"values": [0]}).status_code == 422


def test_links_cannot_be_moved_edited_or_deleted_alone(client, arm):
    before = snapshot(client, arm)
    pose = {"pose": {"position": [0, 0, 0], "quaternion": [0, 0, 0, 1]}}
    assert_problem(client.put(f"{arm}/nodes/arm.fore/pose", json=pose), 422, "invalid_input")
    assert_problem(client.delete(f"{arm}/nodes/arm.tool"), 422, "invalid_input")
    assert_problem(client.post(f"{arm}/nodes/arm.upper/detach"), 422, "invalid_input")
    assert_problem(
        client.patch(f"{arm}/nodes/arm", json={"joint_values": [1, 1]}), 422, "invalid_input"
    )
    assert snapshot(client, arm) == before


def test_deleting_a_device_takes_its_links_but_not_what_it_holds(client, arm):
    client.post(f"{arm}/nodes", json={"name": "part", "kind": "object", "parent": "arm.tool"})
    body = assert_problem(client.delete(f"{arm}/nodes/arm"), 409, "has_children")
    assert body["children"] == ["part"]
    client.post(f"{arm}/nodes/part/detach")
    deleted = client.delete(f"{arm}/nodes/arm").json()["deleted"]
    assert deleted == ["arm", "arm.upper", "arm.fore", "arm.tool"]


def test_touch_sensor_reading_changes_as_an_object_enters_and_leaves(client, arm):
    client.post(
        f"{arm}/nodes",
        json={
            "name": "probe",
            "kind": "sensor",
            "parent": "arm.tool",
            "sensor_type": "touch",
            "box": {"size": [0.02, 0.02, 0.02]},
        },
    )
    client.post(
        f"{arm}/nodes",
        json={
            "name": "block",
            "kind": "object",
            "pose": {"position": [0.0, 1.0, 0.5], "quaternion": [0, 0, 0, 1]},
            "bounding_box": {"size": [0.1, 0.1, 0.1]},
        },
    )
    reading = client.get(f"{arm}/sensors/probe/reading").json()
    assert reading["reading"]["contact"] is False and reading["objects"] == []
    client.put(f"{arm}/devices/arm/joints", json={"values": [np.pi / 2, 0.0]})
    reading = client.get(f"{arm}/sensors/probe/reading").json()
    assert reading["reading"]["contact"] is True and reading["objects"] == ["block"]
    client.put(f"{arm}/devices/arm/joints", json={"values": [0.0, 0.0]})
    assert client.get(f"{arm}/sensors/probe/reading").json()["objects"] == []
    assert client.get(f"{arm}/sensors/block/reading").status_code == 422


def test_joint_values_honour_if_match(client, arm):
    got = client.get(f"{arm}/devices/arm/joints")
    etag = got.headers["etag"]
    assert (
        etag
        == f'"{got.json()["version"]}"'
        == f'"{client.get(f"{arm}/nodes/arm").json()["version"]}"'
    )
    moved = client.put(
        f"{arm}/devices/arm/joints", json={"values": [0.1, 0.2]}, headers={"If-Match": etag}
    )
    assert moved.status_code == 200, moved.text
    assert moved.headers["etag"] == f'"{moved.json()["version"]}"' != etag
    assert moved.json()["revision"] == client.get(arm).json()["revision"]
    before = snapshot(client, arm)
    assert_problem(
        client.put(
            f"{arm}/devices/arm/joints", json={"values": [0.5, 0.5]}, headers={"If-Match": etag}
        ),
        412,
        "stale_version",
    )
    assert snapshot(client, arm) == before
    assert client.get(f"{arm}/devices/arm/joints").json()["values"] == [0.1, 0.2]
    again = client.put(
        f"{arm}/devices/arm/joints",
        json={"values": [0.5, 0.5]},
        headers={"If-Match": moved.headers["etag"]},
    )
    assert again.status_code == 200 and again.json()["values"] == [0.5, 0.5]
