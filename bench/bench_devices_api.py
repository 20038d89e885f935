"""Joint moves through the API: set a robot's joints, read the grasped part's pose.

One round trip is a ``PUT .../devices/{name}/joints`` and a ``GET .../poses/{part}``,
sequentially from one client, against ``rworld serve`` (uvicorn, one worker) on a
SQLite file. The PUMA 560's table drives a six-joint arm.
"""

from __future__ import annotations

import tempfile
import time
from pathlib import Path

import httpx2 as httpx
import numpy as np

from bench.harness import Result
from rworld.model.kinematics import chain_to_dict
from tests.api.server import running_server
from tests.reference.devices import puma560_chain

ROUND_TRIPS = 400


def run() -> list[Result]:
    chain = chain_to_dict(puma560_chain())
    rng = np.random.default_rng(3)
    with (
        tempfile.TemporaryDirectory() as tmp,
        running_server(f"sqlite:///{Path(tmp) / 'd.db'}") as base,
        httpx.Client(base_url=f"{base}/api/v1/worlds/cell", timeout=30) as http,
    ):
        httpx.post(f"{base}/api/v1/worlds", json={"name": "cell"}).raise_for_status()
        http.post("/nodes", json={"name": "puma", "kind": "device", **chain}).raise_for_status()
        tcp = http.get("/devices/puma").json()["links"][-1]["node"]
        http.post("/nodes", json={"name": "part", "kind": "object", "parent": tcp})
        values = rng.uniform(-0.5, 0.5, size=(ROUND_TRIPS, 6)).tolist()
        for q in values[:20]:  # warm up
            http.put("/devices/puma/joints", json={"values": q})
            http.get("/poses/part")
        start = time.perf_counter()
        for q in values:
            http.put("/devices/puma/joints", json={"values": q}).raise_for_status()
            http.get("/poses/part").raise_for_status()
        rate = ROUND_TRIPS / (time.perf_counter() - start)
    return [
        Result(
            "set joints + read grasped part, uvicorn 1 worker",
            rate,
            "round trips/s",
            target=">= 300",
        )
    ]
