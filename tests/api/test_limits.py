"""The per-request limits of the settings: points per fit or measurement, nodes per
request. Beyond one, a 413 problem naming the limit, its value and the setting; the
database is untouched."""

from __future__ import annotations

from collections.abc import Iterator

import numpy as np
import pytest
from fastapi.testclient import TestClient

from api.main import create_app
from api.settings import Settings
from tests.api.test_devices import PLANAR_ARM, URDF

MAX_POINTS = 5
MAX_NODES = 3


@pytest.fixture
def small(db_url: str) -> Iterator[TestClient]:
    settings = Settings(database_url=db_url, max_points=MAX_POINTS, max_batch_nodes=MAX_NODES)
    with TestClient(create_app(settings)) as client:
        assert client.post("/api/v1/worlds", json={"name": "cell"}).status_code == 201
        yield client


W = "/api/v1/worlds/cell"


def plane_points(n: int) -> list[list[float]]:
    rng = np.random.default_rng(7)
    return [[float(x), float(y), 0.0] for x, y in rng.uniform(-1, 1, size=(n, 2))]


def over_limit(response, what: str, limit: int, setting: str, count: int) -> None:
    assert response.status_code == 413, response.text
    assert response.headers["content-type"] == "application/problem+json"
    problem = response.json()
    assert problem["code"] == "limit_exceeded" and problem["status"] == 413
    assert problem["setting"] == setting and problem["max"] == limit
    assert problem["count"] == count and problem["limit"] == what
    assert setting in problem["detail"] and f"limit of {limit} {what}" in problem["detail"]


def revision(client: TestClient) -> int:
    return int(client.get(W).json()["revision"])


def test_fit_refuses_more_points_than_the_limit(small):
    fit = "/api/v1/geometry/fit"
    assert small.post(fit, json={"kind": "plane", "points": plane_points(5)}).status_code == 200
    response = small.post(fit, json={"kind": "plane", "points": plane_points(6)})
    over_limit(response, "points", MAX_POINTS, "RWORLD_MAX_POINTS", 6)


def test_binary_fit_refuses_more_points_than_the_limit(small):
    def binary(n: int):
        raw = np.asarray(plane_points(n), dtype="<f8").tobytes()
        headers = {"content-type": "application/octet-stream"}
        return small.post("/api/v1/geometry/fit?kind=plane", content=raw, headers=headers)

    assert binary(5).status_code == 200
    over_limit(binary(6), "points", MAX_POINTS, "RWORLD_MAX_POINTS", 6)


def test_measurement_over_the_limit_stores_nothing(small):
    node = {"name": "plate", "kind": "object"}
    assert small.post(f"{W}/nodes", json=node).status_code == 201
    feature = {"name": "top", "kind": "plane", "nominal": {"normal": [0, 0, 1], "offset": 0}}
    assert small.post(f"{W}/nodes/plate/features", json=feature).status_code == 201
    before = revision(small)
    response = small.post(f"{W}/features/top/measurements", json={"points": plane_points(6)})
    over_limit(response, "points", MAX_POINTS, "RWORLD_MAX_POINTS", 6)
    assert small.get(f"{W}/features/top/measurements").json() == []
    assert revision(small) == before
    ok = small.post(f"{W}/features/top/measurements", json={"points": plane_points(5)})
    assert ok.status_code == 201, ok.text


def test_batch_over_the_limit_creates_nothing(small):
    nodes = [{"name": f"n{i}", "kind": "frame"} for i in range(MAX_NODES + 1)]
    response = small.post(f"{W}/nodes:batch", json={"nodes": nodes})
    over_limit(response, "nodes", MAX_NODES, "RWORLD_MAX_BATCH_NODES", MAX_NODES + 1)
    assert small.get(f"{W}/nodes").json() == [] and revision(small) == 0
    response = small.post(f"{W}/nodes:batch", json={"nodes": nodes[:MAX_NODES]})
    assert response.status_code == 201, response.text


def test_devices_count_with_their_links_and_tcps(small):
    # The planar arm is 4 nodes: itself, two links and a TCP.
    response = small.post(f"{W}/nodes", json=PLANAR_ARM)
    over_limit(response, "nodes", MAX_NODES, "RWORLD_MAX_BATCH_NODES", 4)
    response = small.post(f"{W}/nodes:batch", json={"nodes": [PLANAR_ARM]})
    over_limit(response, "nodes", MAX_NODES, "RWORLD_MAX_BATCH_NODES", 4)
    assert small.get(f"{W}/nodes").json() == [] and revision(small) == 0


def test_urdf_import_over_the_limit_creates_nothing(small):
    response = small.post(f"{W}/devices:import-urdf", json={"name": "two", "urdf": URDF})
    assert response.status_code == 413, response.text
    assert response.json()["count"] > MAX_NODES
    assert response.json()["setting"] == "RWORLD_MAX_BATCH_NODES"
    assert small.get(f"{W}/nodes").json() == [] and revision(small) == 0


def test_limits_come_from_the_environment(monkeypatch):
    monkeypatch.setenv("RWORLD_MAX_POINTS", "123")
    monkeypatch.setenv("RWORLD_MAX_BATCH_NODES", "45")
    monkeypatch.setenv("RWORLD_MAX_BODY_BYTES", "6789")
    settings = Settings.from_env()
    assert (settings.max_points, settings.max_batch_nodes, settings.max_body_bytes) == (
        123,
        45,
        6789,
    )
    defaults = Settings()
    assert (defaults.max_points, defaults.max_batch_nodes) == (1_000_000, 20_000)
