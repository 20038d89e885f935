"""Mixed concurrent load on one world: 8 clients × 500 operations (moves, attaches and
detaches, joint values, measurements, lookups and reads; ``tests/stress/workload.py``)
against ``rworld serve`` (uvicorn, one worker) on a SQLite file, loopback only.

Throughput counts every answered request (refusals included: a stale ``If-Match`` or
a cycle is work too); latencies are per request, client-side. The baseline is the same
mix from one client alone: the ratio says what concurrency buys (throughput) and costs
(latency) on this machine.
"""

from __future__ import annotations

import tempfile
from pathlib import Path

import httpx2 as httpx

from bench.harness import Result
from tests.api.server import running_server
from tests.stress import workload

CLIENTS = 8
OPERATIONS = 500


def measure(clients: int) -> dict[str, float]:
    with (
        tempfile.TemporaryDirectory() as tmp,
        running_server(f"sqlite:///{Path(tmp) / 'load.db'}") as base,
        httpx.Client(base_url=base, timeout=60) as http,
    ):
        workload.setup_world(http)
        outcomes, wall = workload.run_clients(base, clients, OPERATIONS, seed=7)
    errors = workload.server_errors(outcomes)
    if errors or any(o.status is None for o in outcomes):
        raise RuntimeError(f"the load saw 5xx or dropped connections: {errors[:3]}")
    return workload.latency_summary(outcomes, wall)


def run() -> list[Result]:
    alone = measure(1)
    loaded = measure(CLIENTS)
    label = f"{CLIENTS} clients x {OPERATIONS} mixed ops"
    baseline = f"1 client x {OPERATIONS}, same mix"
    return [
        Result(
            f"throughput, {label}",
            loaded["throughput"],
            "ops/s",
            baseline,
            alone["throughput"],
        ),
        Result(f"p50 latency, {label}", loaded["p50_ms"], "ms", baseline, alone["p50_ms"]),
        Result(f"p99 latency, {label}", loaded["p99_ms"], "ms", baseline, alone["p99_ms"]),
    ]
