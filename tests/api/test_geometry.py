"""The stateless geometry endpoints: fit, register, fixture solve and check."""

from __future__ import annotations

import numpy as np
import pytest
from scipy.spatial.transform import Rotation

from api.schemas.geometry import FIXTURE_EXAMPLE
from tests.api.test_nodes import assert_problem


def plane_points(rng, n=50, offset=(0.0, 0.0, 0.0)):
    P = np.c_[rng.uniform(-0.1, 0.1, (n, 2)), np.zeros(n)] + offset
    P[:, 2] += rng.normal(scale=1e-6, size=n)
    return P


def test_fit_plane_oriented_toward_the_outside_point(client):
    rng = np.random.default_rng(3)
    P = plane_points(rng, offset=(100.0, 0.0, 2.0))
    body = {"kind": "plane", "points": P.tolist(), "outside_point": [100.0, 0.0, 3.0]}
    out = client.post("/api/v1/geometry/fit", json=body)
    assert out.status_code == 200, out.text
    fit = out.json()
    np.testing.assert_allclose(fit["normal"], [0, 0, 1], atol=1e-4)
    assert abs(np.dot(fit["normal"], P.mean(axis=0)) + fit["offset"]) < 1e-9  # through the centroid
    assert len(fit["residuals"]) == 50 and fit["n_points"] == 50
    np.testing.assert_allclose(fit["rms"], np.sqrt(np.mean(np.square(fit["residuals"]))))
    assert fit["covariance"] is not None


def test_fit_sphere_with_probe_compensation(client):
    rng = np.random.default_rng(4)
    directions = Rotation.random(40, random_state=rng).apply([0, 0, 1])
    directions[:, 2] = np.abs(directions[:, 2])  # a hemisphere
    centres = np.array([1.0, 2.0, 3.0]) + (0.05 + 0.002) * directions
    body = {"kind": "sphere", "points": centres.tolist(), "probe_radius": 0.002}
    fit = client.post("/api/v1/geometry/fit", json=body).json()
    np.testing.assert_allclose(fit["center"], [1, 2, 3], atol=1e-12)
    np.testing.assert_allclose(fit["radius"], 0.05, atol=1e-12)


@pytest.mark.parametrize(
    ("body", "code"),
    [
        (
            {"kind": "plane", "points": [[0, 0, 0], [1, 0, 0], [2, 0, 0], [3, 0, 0]]},
            "degenerate_geometry",
        ),
        ({"kind": "sphere", "points": [[0, 0, 0], [1, 0, 0]]}, None),
        ({"kind": "plane", "points": [[0, 0, 0], [1, 0], [0, 1, 0]]}, None),
        ({"kind": "plane", "points": []}, None),
        ({"kind": "torus", "points": [[0, 0, 0]]}, "validation_error"),
        (
            {"kind": "plane", "points": [[0, 0, 0], [1, 0, 0], [0, 1, 0]], "probe_radius": 0.001},
            None,
        ),
    ],
)
def test_bad_fits_are_422_with_a_reason(client, body, code):
    r = client.post("/api/v1/geometry/fit", json=body)
    assert r.status_code == 422, r.text
    problem = r.json()
    assert problem["detail"]
    if code:
        assert problem["code"] == code


def test_fit_refuses_nan(client):
    payload = b'{"kind": "point", "points": [[NaN, 0, 0]]}'
    r = client.post(
        "/api/v1/geometry/fit", content=payload, headers={"content-type": "application/json"}
    )
    assert r.status_code == 422


def test_register_three_planes_recovers_the_pose(client):
    rng = np.random.default_rng(5)
    R = Rotation.random(random_state=rng).as_matrix()
    t = np.array([0.5, -0.2, 1.0])
    pairs = []
    for n, c in (([1, 0, 0], -0.1), ([0, 1, 0], -0.2), ([0, 0, 1], -0.3)):
        n = np.array(n, dtype=float)
        nw = R @ n
        cw = c - nw @ t
        pairs.append(
            {
                "kind": "plane",
                "nominal": {"normal": n.tolist(), "offset": c},
                "measured": {"normal": nw.tolist(), "offset": cw},
            }
        )
    out = client.post("/api/v1/geometry/register", json={"pairs": pairs})
    assert out.status_code == 200, out.text
    T = np.array(out.json()["pose"]["matrix"])
    np.testing.assert_allclose(T[:3, :3], R, atol=1e-12)
    np.testing.assert_allclose(T[:3, 3], t, atol=1e-12)
    assert out.json()["orthogonality_error"] < 1e-12


def test_register_parallel_planes_is_422(client):
    pairs = [
        {
            "kind": "plane",
            "nominal": {"normal": [0, 0, 1], "offset": -z},
            "measured": {"normal": [0, 0, 1], "offset": -z},
        }
        for z in (0.0, 1.0, 2.0)
    ]
    r = client.post("/api/v1/geometry/register", json={"pairs": pairs})
    assert r.status_code == 422 and r.json()["detail"]


def test_fixture_example_1_selects_the_nominal_solution(client):
    out = client.post("/api/v1/geometry/fixture/solve", json=FIXTURE_EXAMPLE)
    assert out.status_code == 200, out.text
    body = out.json()
    centres = [s["elements"]["s2"]["center"] for s in body["solutions"]]
    assert len(centres) == 2
    chosen = body["solutions"][body["selected"]]["elements"]["s2"]["center"]
    np.testing.assert_allclose(chosen, [5, 1, 3], atol=1e-9)
    assert [s["elements"] for s in body["stages"]] == [["s1"], ["s2"]]


def test_fixture_underdetermined_is_422_naming_the_element(client):
    body = dict(FIXTURE_EXAMPLE, contacts=FIXTURE_EXAMPLE["contacts"][:2])
    body.pop("nominal")
    r = client.post("/api/v1/geometry/fixture/solve", json=body)
    problem = assert_problem(r, 422, "underdetermined")
    assert "s2" in problem["detail"] and problem["elements"] == ["s2"]
    check = client.post("/api/v1/geometry/fixture/check", json=body).json()
    assert check["zero_dimensional"] is False and check["free_elements"] == ["s2"]


def test_fixture_unknown_element_is_422(client):
    body = dict(FIXTURE_EXAMPLE)
    body["contacts"] = [
        *FIXTURE_EXAMPLE["contacts"],
        {"element": "s9", "probe": {"type": "point", "center": [0, 0, 0]}},
    ]
    r = client.post("/api/v1/geometry/fixture/solve", json=body)
    assert r.status_code == 422 and "s9" in r.json()["detail"]


def test_fit_takes_binary_points_with_parameters_in_the_query(client):
    rng = np.random.default_rng(6)
    P = plane_points(rng, n=200)
    json_fit = client.post(
        "/api/v1/geometry/fit",
        json={"kind": "plane", "points": P.tolist(), "outside_point": [0, 0, 1]},
    ).json()
    binary = client.post(
        "/api/v1/geometry/fit",
        params={"kind": "plane", "outside_point": "0,0,1"},
        content=P.astype("<f8").tobytes(),
        headers={"content-type": "application/octet-stream"},
    )
    assert binary.status_code == 200, binary.text
    assert binary.json() == json_fit
    bad = client.post(
        "/api/v1/geometry/fit",
        params={"kind": "plane"},
        content=b"\x00" * 25,
        headers={"content-type": "application/octet-stream"},
    )
    assert bad.status_code == 422 and "24 bytes" in bad.json()["detail"]
    missing = client.post(
        "/api/v1/geometry/fit",
        content=P.tobytes(),
        headers={"content-type": "application/octet-stream"},
    )
    assert missing.status_code == 422 and missing.json()["code"] == "validation_error"
