"""The fit endpoint's overhead over the in-process call, for 10⁵ points (issue 3).

Both fit the same sphere cap; the HTTP figure is a real ``rworld serve`` (uvicorn, one
worker) on loopback, request encoding and response decoding included.
"""

from __future__ import annotations

import json
import tempfile
import time
from pathlib import Path

import httpx2 as httpx
import numpy as np

from bench.harness import Result, median_time
from rworld.geometry.fitting import fit_feature
from tests.api.server import running_server

N = 100_000


def sphere_cap(rng: np.random.Generator, n: int) -> np.ndarray:
    polar = rng.uniform(0, np.radians(60), n)
    azimuth = rng.uniform(0, 2 * np.pi, n)
    d = np.c_[np.sin(polar) * np.cos(azimuth), np.sin(polar) * np.sin(azimuth), np.cos(polar)]
    return np.array([10.0, -5.0, 2.0]) + 0.025 * d + rng.normal(scale=2e-6, size=(n, 3))


def run() -> list[Result]:
    P = sphere_cap(np.random.default_rng(1), N)
    body = json.dumps({"kind": "sphere", "points": P.tolist()}).encode()
    in_process = median_time(lambda: fit_feature("sphere", P), repeat=5)
    with (
        tempfile.TemporaryDirectory() as tmp,
        running_server(f"sqlite:///{Path(tmp) / 'g.db'}") as base,
        httpx.Client(base_url=base, timeout=120) as http,
    ):
        headers = {"content-type": "application/json"}

        def call() -> None:
            response = http.post("/api/v1/geometry/fit", content=body, headers=headers)
            response.raise_for_status()
            response.json()

        def call_binary() -> None:
            response = http.post(
                "/api/v1/geometry/fit",
                params={"kind": "sphere"},
                content=P.astype("<f8").tobytes(),
                headers={"content-type": "application/octet-stream"},
            )
            response.raise_for_status()
            response.json()

        start = time.perf_counter()
        call()
        first = time.perf_counter() - start
        over_http = median_time(call, repeat=5)
        over_binary = median_time(call_binary, repeat=5)
    return [
        Result(
            "sphere fit, 10⁵ points, POST /geometry/fit",
            over_http * 1e3,
            "ms",
            "the same fit in process",
            in_process * 1e3,
        ),
        Result("  of which HTTP, JSON and validation", (over_http - in_process) * 1e3, "ms"),
        Result("  first call (cold)", first * 1e3, "ms"),
        Result(
            "sphere fit, 10⁵ points, binary body",
            over_binary * 1e3,
            "ms",
            "the same fit in process",
            in_process * 1e3,
        ),
    ]
