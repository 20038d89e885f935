"""Bad input the fuzzer (tests/fuzz) found answered wrongly, and the README's table of
bad inputs: each gets a 4xx problem-details body with its ``code`` and changes nothing."""

from __future__ import annotations

import numpy as np
from fastapi.testclient import TestClient

PROBLEM = "application/problem+json"


def refused(response, status: int, code: str) -> dict:
    assert response.status_code == status, response.text
    assert response.headers["content-type"] == PROBLEM
    body = response.json()
    assert body["status"] == status and body["code"] == code
    return body


def frame(client: TestClient, world: str, name: str = "f", **extra) -> dict:
    response = client.post(f"{world}/nodes", json={"name": name, "kind": "frame", **extra})
    assert response.status_code == 201, response.text
    return response.json()


def test_huge_quaternion_is_normalised_not_a_500(client, world):
    # Its squared norm overflowed to inf, the quaternion divided by it became zero: a 500.
    frame(client, world)
    q = [4.8e16, -1.5e213, 1.6e159, -5.6e16]
    response = client.patch(
        f"{world}/nodes/f", json={"pose": {"position": [0, 0, 0], "quaternion": q}}
    )
    assert response.status_code == 200, response.text
    expected = np.array(q) / 1.5e213
    got = response.json()["pose"]["quaternion"]
    np.testing.assert_allclose(np.abs(got), np.abs(expected / np.linalg.norm(expected)), atol=1e-12)


def test_zero_and_tiny_quaternions_are_refused(client, world):
    for q in ([0, 0, 0, 0], [1e-300, 0, 0, 0]):
        body = {"name": "f", "kind": "frame", "pose": {"position": [0, 0, 0], "quaternion": q}}
        problem = refused(client.post(f"{world}/nodes", json=body), 422, "invalid_geometry")
        assert "zero length" in problem["detail"]
    assert client.get(f"{world}/nodes/f").status_code == 404


def test_calibration_id_beyond_database_integers_is_unknown(client, world):
    # SQLite cannot bind an integer over 2**63 - 1: it was an OverflowError, a 500.
    frame(client, world)
    for to in (10**30, str(10**30), -5, 0):
        refused(client.post(f"{world}/nodes/f/revert", json={"to": to}), 404, "not_found")
    assert client.get(f"{world}/nodes/f").json()["version"] == 1


def test_measurement_limit_beyond_database_integers_lists_all(client, world):
    frame(client, world)
    feature = {"name": "top", "kind": "plane", "nominal": {"normal": [0, 0, 1], "offset": 0}}
    assert client.post(f"{world}/nodes/f/features", json=feature).status_code == 201
    points = [[0, 0, 0], [1, 0, 0], [0, 1, 0], [1, 1, 0]]
    assert (
        client.post(f"{world}/features/top/measurements", json={"points": points}).status_code
        == 201
    )
    response = client.get(f"{world}/features/top/measurements", params={"limit": 10**30})
    assert response.status_code == 200 and len(response.json()) == 1


def test_body_that_is_not_utf8_is_a_422(client, world):
    # FastAPI answers 400 "There was an error parsing the body", undocumented.
    for path in (f"{world}/nodes", "/api/v1/worlds"):
        response = client.post(
            path, content=b"\xff\xfe{", headers={"content-type": "application/json"}
        )
        problem = refused(response, 422, "validation_error")
        assert problem["errors"][0]["type"] == "json_invalid"
    assert client.get(f"{world}/nodes").json() == []


def test_malformed_json_is_a_422(client, world):
    response = client.post(
        f"{world}/nodes", content=b'{"name": "f", ', headers={"content-type": "application/json"}
    )
    refused(response, 422, "validation_error")
    assert client.get(f"{world}/nodes").json() == []


def test_values_of_another_json_type_are_refused(client, world):
    # Lax pydantic took false for 0.0 and "0.5" for 0.5, which the schema calls invalid.
    body = {
        "name": "f",
        "kind": "frame",
        "pose": {"position": [0, "0.5", 0], "quaternion": [0, 0, 0, 1]},
    }
    refused(client.post(f"{world}/nodes", json=body), 422, "validation_error")
    plane = {
        "known_plane": {"normal": [0, 0, 1], "offset": False},
        "elements": [{"id": "s", "type": "point"}],
        "contacts": [],
    }
    refused(client.post("/api/v1/geometry/fixture/check", json=plane), 422, "validation_error")
    refused(
        client.post(f"{world}/nodes", json={"name": "f", "kind": "frame", "cells": [2.0, 2]}),
        422,
        "validation_error",
    )
    assert client.get(f"{world}/nodes").json() == []


def test_blank_query_flag_is_the_routes_to_judge(client, world):
    # The lookup fast path dropped `covariance=` and answered 200 for a value the route refuses.
    frame(client, world)
    refused(client.get(f"{world}/poses/f", params={"covariance": ""}), 422, "validation_error")
    assert client.get(f"{world}/poses/f").status_code == 200


def test_error_responses_are_documented_as_problem_details(client):
    schema = client.get("/openapi.json").json()
    for path, operations in schema["paths"].items():
        for method, operation in operations.items():
            for status, response in operation["responses"].items():
                if status.startswith(("4", "5")):
                    assert list(response["content"]) == [PROBLEM], (method, path, status)
            if "requestBody" in operation:
                assert "413" in operation["responses"], (method, path)
    assert "HTTPValidationError" not in schema["components"]["schemas"]
