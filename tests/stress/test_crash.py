"""Crashes: 20 rounds of SIGKILL of ``rworld serve`` at a random moment of a concurrent
load, a restart on the same database, and then: the database is sound (SQLite's
``integrity_check`` and ``foreign_key_check``, or amcheck on PostgreSQL, and every
foreign key), and every write the service acknowledged, in any round, is there.

With ``RWORLD_TEST_POSTGRES_URL`` set, ``db_url`` is a fresh PostgreSQL database and the
same rounds run there.
"""

from __future__ import annotations

import json
import threading
import time

import httpx2 as httpx
import numpy as np
import pytest
from sqlalchemy import create_engine, text

from tests.api.server import ServerProcess
from tests.stress import workload
from tests.stress.integrity import integrity_problems

pytestmark = pytest.mark.server

ROUNDS = 20
CLIENTS = 8
OPERATIONS = 400  # per client and round at most: the kill comes first


def stored(db_url: str) -> tuple[int, dict[tuple[int, str], dict], dict[int, int]]:
    """(world revision, change-log states by (revision, node), measurement revisions by id)."""
    engine = create_engine(db_url)
    try:
        with engine.connect() as conn:
            world_id, revision = conn.execute(
                text("SELECT id, revision FROM world WHERE name = :n"), {"n": workload.WORLD}
            ).one()
            changes = {
                (int(r), str(n)): s
                for r, n, s in conn.execute(
                    text("SELECT revision, node_name, state FROM change WHERE world_id = :w"),
                    {"w": world_id},
                )
            }
            measured = {
                int(i): int(r)
                for i, r in conn.execute(text("SELECT id, world_revision FROM measurement"))
            }
    finally:
        engine.dispose()
    return int(revision), changes, measured


def state_of(raw: object) -> dict:
    """A change-log state as stored: JSON text (SQLite, read without the ORM) or a dict."""
    return json.loads(raw) if isinstance(raw, str) else raw  # type: ignore[return-value]


def missing_writes(db_url: str, acknowledged: list[workload.Outcome]) -> list[str]:
    """Acknowledged writes the database does not hold as they were acknowledged."""
    revision, changes, measured = stored(db_url)
    problems = []
    for o in acknowledged:
        r = o.revision
        if r > revision:
            problems.append(f"{o.op} acknowledged at revision {r}, world only at {revision}")
        elif o.op == "measure":
            if measured.get(o.body["id"]) != r:
                problems.append(f"measurement {o.body['id']} (revision {r}) is not stored")
        elif o.op == "joints":
            if (r, workload.ARM) not in changes:
                problems.append(f"joint values of revision {r} are not in the change log")
        else:
            node = o.body.get("node", o.body)
            name = o.body.get("moved", node["name"])
            state = changes.get((r, name))
            if state is None:
                problems.append(f"{o.op} of {name} (revision {r}) is not in the change log")
                continue
            state = state_of(state)
            if name == node["name"] and (
                state["parent"] != node["parent"]
                or not workload.close(
                    np.reshape(state["pose"], (4, 4)), node["pose"]["matrix"], 1e-12
                )
            ):
                problems.append(f"{o.op} of {name} (revision {r}) is stored otherwise")
    return problems


class Killer:
    """SIGKILLs the server once ``after`` writes were acknowledged, ``delay`` s later: a
    random moment of the load, with requests of the other clients in flight."""

    def __init__(self, server: ServerProcess, after: int, delay: float) -> None:
        self.server = server
        self.after = after
        self.timer = threading.Timer(delay, server.kill)
        self.lock = threading.Lock()
        self.seen = 0

    def count(self, outcome: workload.Outcome) -> None:
        with self.lock:
            self.seen += outcome.acknowledged
            if self.seen == self.after and outcome.acknowledged:
                self.timer.start()

    def join(self) -> None:
        with self.lock:
            if not self.timer.is_alive() and self.seen < self.after:
                self.timer.start()  # the load ended first (it should not): kill now
        self.timer.join()


def test_sigkill_at_random_moments_loses_no_acknowledged_write(db_url, capsys):
    rng = np.random.default_rng(20)
    acknowledged: list[workload.Outcome] = []
    started = time.perf_counter()
    kills_mid_write = 0
    server = ServerProcess(db_url)
    server.start()
    try:
        with httpx.Client(base_url=server.base, timeout=60) as http:
            workload.setup_world(http)
        for round_ in range(ROUNDS):
            killer = Killer(server, int(rng.integers(1, 120)), float(rng.uniform(0, 0.02)))
            outcomes, _ = workload.run_clients(
                server.base, CLIENTS, OPERATIONS, seed=round_, progress=killer.count
            )
            killer.join()
            assert server.process is None  # killed mid-load, not after it
            kills_mid_write += any(o.status is None and o.op in workload.WRITES for o in outcomes)
            assert workload.server_errors(outcomes) == [], f"round {round_}"
            acknowledged += [o for o in outcomes if o.acknowledged]

            server.start()  # the same port, the same database
            assert integrity_problems(db_url) == [], f"round {round_}"
            revisions = [o.revision for o in acknowledged]
            assert len(revisions) == len(set(revisions)), f"round {round_}: a revision was reused"
            assert missing_writes(db_url, acknowledged) == [], f"round {round_}"

        with httpx.Client(base_url=server.base, timeout=60) as http:
            served = {n["name"]: n for n in http.get(f"{workload.API}/nodes").json()}
            # Every node at least at the version last acknowledged for it, and exactly
            # as acknowledged if no later write (an unacknowledged one) changed it.
            latest: dict[str, dict] = {}
            for o in sorted(acknowledged, key=lambda o: o.revision):
                if o.op in ("move", "attach", "detach"):
                    latest[o.body.get("node", o.body)["name"]] = o.body.get("node", o.body)
            for name, node in latest.items():
                assert served[name]["version"] >= node["version"]
                if served[name]["version"] == node["version"]:
                    assert served[name]["parent"] == node["parent"]
                    assert workload.close(served[name]["pose"]["matrix"], node["pose"]["matrix"])
            # The node rows and the change log agree: the world rebuilt from the log at
            # its last revision is the world served.
            revision = http.get(workload.API).json()["revision"]
            for name in served:
                now = http.get(f"{workload.API}/poses/{name}").json()["pose"]["matrix"]
                logged = http.get(f"{workload.API}/revisions/{revision}/poses/{name}").json()
                assert workload.close(logged["pose"]["matrix"], now, 1e-12), name
    finally:
        server.stop()
    elapsed = time.perf_counter() - started
    with capsys.disabled():
        print(
            f"\ncrash: {ROUNDS} SIGKILLs ({kills_mid_write} with a write in flight), "
            f"{len(acknowledged)} acknowledged writes all present, database sound after "
            f"each restart; {elapsed:.1f} s"
        )
