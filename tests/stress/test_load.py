"""Load: 8 concurrent clients × 500 mixed operations on one world of a real
``rworld serve`` over a SQLite file (loopback only). Afterwards every acknowledged
write is there, the versions add up, nothing answered 5xx, and the final tree equals
a serial replay of the acknowledged writes in revision order."""

from __future__ import annotations

import httpx2 as httpx
import pytest

from tests.api.server import running_server
from tests.stress import workload

pytestmark = pytest.mark.server

CLIENTS = 8
OPERATIONS = 500


def test_concurrent_mixed_load_equals_its_serial_replay(db_url, capsys):
    with running_server(db_url) as base, httpx.Client(base_url=base, timeout=60) as http:
        nodes, first = workload.setup_world(http)
        tree = workload.initial_tree(nodes, first)
        assert workload.compare_with_service(http, tree) == []

        outcomes, wall = workload.run_clients(base, CLIENTS, OPERATIONS, seed=2026)

        assert len(outcomes) == CLIENTS * OPERATIONS
        assert [o for o in outcomes if o.status is None] == []
        assert workload.server_errors(outcomes) == []
        refused = {o.status for o in outcomes if o.status is not None and o.status >= 400}
        assert refused <= {409, 412, 422}, refused  # cycles, stale If-Match, moving with it
        tree, problems = workload.replay(tree, outcomes, first)
        assert problems == []
        assert workload.compare_with_service(http, tree) == []
        assert workload.missing_measurements(http, outcomes) == []
        assert http.get(workload.API).json()["revision"] == tree.revision

    stats = workload.latency_summary(outcomes, wall)
    writes = sum(o.acknowledged for o in outcomes)
    counts = {op: sum(o.op == op for o in outcomes) for op in workload.MIX}
    with capsys.disabled():
        print(
            f"\nload: {CLIENTS} clients x {OPERATIONS} ops = {stats['operations']} in "
            f"{stats['wall_s']:.2f} s: {stats['throughput']:.0f} ops/s, "
            f"p50 {stats['p50_ms']:.2f} ms, p99 {stats['p99_ms']:.2f} ms; "
            f"{writes} writes acknowledged, refused {sorted(refused)}; mix {counts}"
        )
