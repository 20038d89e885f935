"""A real ``rworld serve``: write a world, stop, start again, every pose is unchanged;
two started at once on a new database."""

from __future__ import annotations

from concurrent.futures import ThreadPoolExecutor
from contextlib import ExitStack

import httpx2 as httpx
import numpy as np
import pytest
from scipy.spatial.transform import Rotation

from tests.api.server import running_server

pytestmark = pytest.mark.server


def test_poses_survive_a_restart(db_url: str):
    rng = np.random.default_rng(11)
    nodes = []
    for i in range(60):
        parent = f"n{int(rng.integers(i))}" if i and rng.random() < 0.8 else None
        nodes.append(
            {
                "name": f"n{i}",
                "kind": "frame",
                "parent": parent,
                "affixment": "rigid" if rng.random() < 0.5 else "nonrigid",
                "pose": {
                    "position": rng.normal(size=3).tolist(),
                    "quaternion": Rotation.random(random_state=rng).as_quat().tolist(),
                },
            }
        )
    with running_server(db_url) as base, httpx.Client(base_url=base) as http:
        assert http.post("/api/v1/worlds", json={"name": "cell"}).status_code == 201
        assert (
            http.post("/api/v1/worlds/cell/nodes:batch", json={"nodes": nodes}).status_code == 201
        )
        moved = http.put(
            "/api/v1/worlds/cell/nodes/n7/pose",
            json={"pose": {"position": [1, 2, 3], "quaternion": [0, 0, 0, 1]}},
        )
        assert moved.status_code == 200
        before = {
            n["name"]: http.get(f"/api/v1/worlds/cell/poses/{n['name']}").json()["pose"]
            for n in nodes
        }
        tree_before = http.get("/api/v1/worlds/cell/tree").json()
    with running_server(db_url) as base, httpx.Client(base_url=base) as http:
        after = {
            name: http.get(f"/api/v1/worlds/cell/poses/{name}").json()["pose"] for name in before
        }
        assert after == before  # the JSON numbers, exactly
        assert http.get("/api/v1/worlds/cell/tree").json() == tree_before


def test_a_first_run_serves_the_demo_cell_once(db_url: str):
    with running_server(db_url, demo=True) as base, httpx.Client(base_url=base) as http:
        worlds = http.get("/api/v1/worlds").json()["worlds"]
        assert [w["name"] for w in worlds] == ["demo"] and worlds[0]["node_count"] == 8
        features = http.get("/api/v1/worlds/demo/nodes/fixture/features").json()
        assert [f["name"] for f in features] == [
            "fixture-top",
            "fixture-front",
            "fixture-side",
            "locating-pin",
        ]
        grasp = http.get("/api/v1/worlds/demo/poses/grasp").json()["pose"]
        assert grasp["position"][2] == pytest.approx(0.75 + 0.04 + 0.03, abs=1e-12)
        http.delete("/api/v1/worlds/demo/nodes/grasp").raise_for_status()
    with running_server(db_url, demo=True) as base, httpx.Client(base_url=base) as http:
        # Not an empty database any more: nothing is re-created.
        assert http.get("/api/v1/worlds/demo").json()["node_count"] == 7


def test_two_processes_started_at_once_on_a_new_database_migrate_and_seed_it_once(db_url: str):
    """Both migrate the database and look for worlds as they start: one migrates and
    creates the demo cell, the other waits for it and finds them done."""
    servers = [running_server(db_url, demo=True) for _ in range(2)]
    with ExitStack() as stack:
        with ThreadPoolExecutor(2) as pool:
            starting = [pool.submit(server.__enter__) for server in servers]
        for server, started in zip(servers, starting, strict=True):
            if started.exception() is None:
                stack.push(server.__exit__)  # stopped on the way out, whatever happens
        bases = [started.result() for started in starting]
        for base in bases:
            with httpx.Client(base_url=base, timeout=30) as http:
                worlds = http.get("/api/v1/worlds").json()["worlds"]
                assert [(w["name"], w["node_count"]) for w in worlds] == [("demo", 8)]
                features = http.get("/api/v1/worlds/demo/nodes/fixture/features").json()
                assert len(features) == 4
