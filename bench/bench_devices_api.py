"""Joint moves through the API: set a robot's joints, read the grasped part's pose.

One round trip is a ``PUT .../devices/{name}/joints`` and a ``GET .../poses/{part}``,
sequentially from one client, against ``rworld serve`` (uvicorn, one worker) on a
SQLite file. The PUMA 560's table drives a six-joint arm. Two clients: the standard
library's ``http.client`` on one kept-alive connection (the server's own cost, with a
thin client, as a robot controller's would be) and httpx2 (what ``rworld.client``
uses: a heavier client whose own time on this machine counts against the rate).
"""

from __future__ import annotations

import http.client
import json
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
    values = rng.uniform(-0.5, 0.5, size=(ROUND_TRIPS, 6)).tolist()
    with (
        tempfile.TemporaryDirectory() as tmp,
        running_server(f"sqlite:///{Path(tmp) / 'd.db'}") as base,
        httpx.Client(base_url=f"{base}/api/v1/worlds/cell", timeout=30) as api,
    ):
        httpx.post(f"{base}/api/v1/worlds", json={"name": "cell"}).raise_for_status()
        api.post("/nodes", json={"name": "puma", "kind": "device", **chain}).raise_for_status()
        tcp = api.get("/devices/puma").json()["links"][-1]["node"]
        api.post("/nodes", json={"name": "part", "kind": "object", "parent": tcp})
        for q in values[:20]:  # warm up
            api.put("/devices/puma/joints", json={"values": q})
            api.get("/poses/part")
        start = time.perf_counter()
        for q in values:
            api.put("/devices/puma/joints", json={"values": q}).raise_for_status()
            api.get("/poses/part").raise_for_status()
        httpx_rate = ROUND_TRIPS / (time.perf_counter() - start)
        thin_rate = thin_client_rate(base, values)
    return [
        Result(
            "set joints + read grasped part (http.client), uvicorn 1 worker",
            thin_rate,
            "round trips/s",
            target=">= 300",
        ),
        Result(
            "set joints + read grasped part (httpx2 client), uvicorn 1 worker",
            httpx_rate,
            "round trips/s",
        ),
    ]


def thin_client_rate(base: str, values: list[list[float]]) -> float:
    """Round trips a second on one kept-alive connection of the standard library."""
    host, port = base.removeprefix("http://").split(":")
    connection = http.client.HTTPConnection(host, int(port))
    headers = {"content-type": "application/json"}

    def round_trip(q: list[float]) -> None:
        body = json.dumps({"values": q})
        connection.request("PUT", "/api/v1/worlds/cell/devices/puma/joints", body, headers)
        response = connection.getresponse()
        response.read()
        if response.status != 200:
            raise RuntimeError(f"PUT joints answered {response.status}")
        connection.request("GET", "/api/v1/worlds/cell/poses/part")
        response = connection.getresponse()
        response.read()
        if response.status != 200:
            raise RuntimeError(f"GET pose answered {response.status}")

    for q in values[:20]:
        round_trip(q)
    start = time.perf_counter()
    for q in values:
        round_trip(q)
    rate = len(values) / (time.perf_counter() - start)
    connection.close()
    return rate
