"""Two ``rworld serve`` processes on one PostgreSQL database serve one world.

What one process writes, the other answers at once (each keeps its own tree cache,
checked against the world's revision on every request); writers split over both lose
no acknowledged update, and a stale ``If-Match`` is a 412 on either.
"""

from __future__ import annotations

import threading
from collections.abc import Iterator
from concurrent.futures import ThreadPoolExecutor
from dataclasses import dataclass, field
from typing import Any

import httpx2 as httpx
import pytest

from tests.api.server import running_server
from tests.api.test_devices import PLANAR_ARM
from tests.conftest import postgres_only

pytestmark = [pytest.mark.server, postgres_only]

W = "/api/v1/worlds/cell"
THREADS_PER_PROCESS = 4
ROUNDS = 20


def pose(x: float, y: float = 0.0, z: float = 0.0) -> dict[str, Any]:
    return {"position": [x, y, z], "quaternion": [0, 0, 0, 1]}


@pytest.fixture
def pair(db_url: str) -> Iterator[tuple[httpx.Client, httpx.Client]]:
    with (
        running_server(db_url) as a,
        running_server(db_url) as b,
        httpx.Client(base_url=a, timeout=30) as http_a,
        httpx.Client(base_url=b, timeout=30) as http_b,
    ):
        yield http_a, http_b


def everything(http: httpx.Client, names: list[str]) -> dict[str, Any]:
    """What a client can see of the world: tree, every node with its ETag, poses."""
    seen: dict[str, Any] = {"tree": http.get(f"{W}/tree").json(), "world": http.get(W).json()}
    for name in names:
        node = http.get(f"{W}/nodes/{name}")
        assert node.status_code == 200, node.text
        seen[name] = (node.headers["etag"], node.json())
        seen[f"pose {name}"] = http.get(f"{W}/poses/{name}").json()
        seen[f"pose {name} in table"] = http.get(
            f"{W}/poses/{name}", params={"relative_to": "table"}
        ).json()
    return seen


def test_a_write_through_one_process_is_seen_at_once_through_the_other(pair):
    a, b = pair
    assert a.post("/api/v1/worlds", json={"name": "cell"}).status_code == 201
    assert b.get(W).json()["revision"] == 0
    nodes = [
        {"name": "table", "kind": "object", "pose": pose(1.0, 0.0, 0.75)},
        {"name": "fixture", "kind": "object", "parent": "table", "affixment": "rigid"},
        {"name": "part", "kind": "object", "parent": "fixture", "affixment": "nonrigid"},
        {"name": "grip", "kind": "frame", "parent": "part", "pose": pose(0, 0, 0.05)},
    ]
    assert a.post(f"{W}/nodes:batch", json={"nodes": nodes}).status_code == 201
    assert a.post(f"{W}/nodes", json=PLANAR_ARM).status_code == 201
    names = ["table", "fixture", "part", "grip", "arm", "arm.tool"]
    seen = everything(a, names)
    assert everything(b, names) == seen  # B had never read the world: it loads it

    # Each write through one process, then every read through the other, at once.
    writes = [
        (a, "put", "nodes/part/pose", {"pose": pose(1.5, 0.5, 1.0)}),
        (b, "put", "nodes/fixture/pose", {"pose": pose(2.0, 0.0, 0.75)}),
        (a, "put", "devices/arm/joints", {"values": [0.3, -0.7]}),
        (b, "post", "nodes/part/attach", {"parent": "arm.tool", "keep": "world"}),
        (a, "put", "devices/arm/joints", {"values": [1.0, 0.5]}),  # the part follows
        (b, "post", "nodes/part/detach", None),
        (a, "patch", "nodes/grip", {"pose": pose(0, 0, 0.08)}),
    ]
    for number, (writer, method, path, body) in enumerate(writes, start=1):
        other = b if writer is a else a
        before = everything(other, names)  # warms the other's cache
        answer = writer.request(method, f"{W}/{path}", json=body)
        assert answer.status_code == 200, answer.text
        after = everything(writer, names)
        assert after != before
        assert after["world"]["revision"] == before["world"]["revision"] + 1
        assert everything(other, names) == after, f"write {number} through one is not seen"
    part = everything(b, names)["part"]
    assert part[1]["parent"] == "world" and part[0] == '"4"'  # moved, attached, moved, detached


@dataclass
class Acknowledged:
    """The writes a thread was told succeeded: (revision, version, pose) each."""

    own: list[tuple[int, int, dict[str, Any]]] = field(default_factory=list)
    shared: list[tuple[int, int, dict[str, Any]]] = field(default_factory=list)
    refused: int = 0


def writer(http: httpx.Client, thread: int, start: threading.Barrier) -> Acknowledged:
    """ROUNDS moves of the thread's own node and of the shared one, each with If-Match."""
    done = Acknowledged()
    own = f"n{thread}"
    version = int(http.get(f"{W}/nodes/{own}").headers["etag"].strip('"'))
    start.wait()
    for i in range(ROUNDS):
        # Only this thread writes its node: its If-Match is never stale.
        answer = http.put(
            f"{W}/nodes/{own}/pose",
            json={"pose": pose(thread, i, 0.0)},
            headers={"If-Match": f'"{version}"'},
        )
        assert answer.status_code == 200, answer.text
        out = answer.json()
        assert out["node"]["version"] == version + 1
        version = out["node"]["version"]
        done.own.append((out["revision"], version, out["node"]["pose"]))

        # Every thread of both processes writes the shared node: read, then write if unchanged.
        etag = http.get(f"{W}/nodes/shared").headers["etag"]
        answer = http.put(
            f"{W}/nodes/shared/pose",
            json={"pose": pose(thread, i, 1.0)},
            headers={"If-Match": etag},
        )
        if answer.status_code == 412:
            assert answer.json()["code"] == "stale_version"
            done.refused += 1
            continue
        assert answer.status_code == 200, answer.text
        out = answer.json()
        assert out["node"]["version"] == int(etag.strip('"')) + 1
        done.shared.append((out["revision"], out["node"]["version"], out["node"]["pose"]))
    return done


def test_writers_split_over_two_processes_lose_no_acknowledged_update(pair):
    a, b = pair
    threads = 2 * THREADS_PER_PROCESS
    assert a.post("/api/v1/worlds", json={"name": "cell"}).status_code == 201
    nodes = [{"name": "table", "kind": "object"}, {"name": "shared", "kind": "frame"}]
    nodes += [{"name": f"n{t}", "kind": "frame"} for t in range(threads)]
    assert b.post(f"{W}/nodes:batch", json={"nodes": nodes}).status_code == 201
    start_revision = a.get(W).json()["revision"]

    # One HTTP client per thread; threads 0, 2, 4, ... through A, the others through B.
    bases = [str(a.base_url), str(b.base_url)]
    clients = [httpx.Client(base_url=bases[t % 2], timeout=60) for t in range(threads)]
    start = threading.Barrier(threads, timeout=120)  # a thread that failed early frees the rest
    try:
        with ThreadPoolExecutor(threads) as pool:
            futures = [pool.submit(writer, clients[t], t, start) for t in range(threads)]
            results = [f.result() for f in futures]
    finally:
        for c in clients:
            c.close()

    shared = sorted((w for r in results for w in r.shared), key=lambda w: w[:2])
    assert shared, "no write of the shared node succeeded"
    assert sum(r.refused for r in results) + len(shared) == threads * ROUNDS
    # Every acknowledged write made its own revision, and refused ones made none.
    revisions = [w[0] for r in results for w in (*r.own, *r.shared)]
    refused = sum(r.refused for r in results)
    assert len(set(revisions)) == len(revisions) == 2 * threads * ROUNDS - refused
    final_revision = start_revision + len(revisions)
    assert sorted(revisions) == list(range(start_revision + 1, final_revision + 1))
    # Versions are consecutive: each acknowledged write of a node is exactly one version.
    assert [w[1] for w in shared] == list(range(2, 2 + len(shared)))
    for r in results:
        assert [w[1] for w in r.own] == list(range(2, 2 + ROUNDS))

    names = ["table", "shared", *(f"n{t}" for t in range(threads))]
    seen = everything(a, names)
    assert everything(b, names) == seen  # both processes serve one world
    assert seen["world"]["revision"] == final_revision
    assert seen["shared"][0] == f'"{1 + len(shared)}"'
    assert seen["shared"][1]["pose"] == shared[-1][2]  # the last acknowledged write stands
    for t, r in enumerate(results):
        assert seen[f"n{t}"][1]["pose"] == r.own[-1][2]
    # Every acknowledged write is there in the history, at the revision it was told.
    for revision, _version, written in shared:
        at = b.get(f"{W}/revisions/{revision}/poses/shared").json()
        assert at["pose"] == written

    # A stale If-Match is refused on either process, and changes nothing.
    for http in (a, b):
        stale = http.put(
            f"{W}/nodes/shared/pose", json={"pose": pose(9, 9, 9)}, headers={"If-Match": '"1"'}
        )
        assert stale.status_code == 412, stale.text
        assert stale.json()["code"] == "stale_version"
    assert everything(a, names) == seen == everything(b, names)
