"""A mixed concurrent workload against one world of a real ``rworld serve``, the record of
what the service acknowledged, and the checks run on that record.

Clients are threads, each with its own HTTP client, each drawing its operations from
its own seeded generator: moves (some with ``If-Match``), attaches and detaches, joint
values of a device, measurements of features, pose lookups and node reads. Every
answer is kept as an :class:`Outcome`; an acknowledged write (a 2xx) carries the world
revision it made, so the acknowledged writes can be replayed serially, in revision
order, into a :class:`~rworld.model.tree.WorldTree` built by the same code the service
runs (:func:`replay`), and the replay compared with what the service holds.
"""

from __future__ import annotations

import itertools
import threading
import time
from collections import defaultdict
from collections.abc import Callable
from dataclasses import dataclass, field
from typing import Any

import httpx2 as httpx
import numpy as np
from scipy.spatial.transform import Rotation

from api.schemas.nodes import NodeCreate
from api.services.nodes import build_node, with_parts
from rworld.model.devices import set_joint_values
from rworld.model.tree import WorldTree

WORLD = "cell"
API = f"/api/v1/worlds/{WORLD}"
FIXTURES = [f"fixture{i}" for i in range(4)]
PARTS = [f"part{i}" for i in range(12)]
MARKS = [f"mark{i}" for i in range(12)]
ARM = "arm"
TOOL = "arm.tool"
PINS = [f"pin{i}" for i in range(4)]
JOINT_LIMITS = [(-3.0, 3.0), (-2.0, 2.0)]
WRITES = {"move", "attach", "detach", "joints", "measure"}
#: Relative weights of the operations a client draws.
MIX = {
    "move": 25,
    "attach": 10,
    "detach": 5,
    "joints": 10,
    "measure": 15,
    "lookup": 30,
    "node": 5,
}


def matrix(T: np.ndarray) -> dict[str, Any]:
    return {"matrix": np.asarray(T).tolist()}


def random_pose(rng: np.random.Generator, scale: float = 1.0) -> np.ndarray:
    T = np.eye(4)
    T[:3, :3] = Rotation.random(random_state=rng).as_matrix()
    T[:3, 3] = rng.uniform(-scale, scale, 3)
    return T


def cell_nodes(rng: np.random.Generator) -> list[dict[str, Any]]:
    """The nodes of the world, as the batch request that creates them."""
    nodes: list[dict[str, Any]] = [
        {"name": "table", "kind": "object", "pose": matrix(random_pose(rng))}
    ]
    nodes += [
        {"name": f, "kind": "object", "parent": "table", "pose": matrix(random_pose(rng, 0.5))}
        for f in FIXTURES
    ]
    nodes.append(
        {
            "name": ARM,
            "kind": "device",
            "parent": "table",
            "pose": matrix(random_pose(rng, 0.5)),
            "joints": [
                {"name": "j1", "type": "revolute", "a": 0.5, "limits": {"position": [-3, 3]}},
                {"name": "j2", "type": "revolute", "a": 0.4, "limits": {"position": [-2, 2]}},
            ],
            "links": [{"name": "upper", "mass": 2.0}, {"name": "fore", "mass": 1.0}],
            "tcps": [{"name": "tool", "pose": np.eye(4).tolist()}],
        }
    )
    for i, part in enumerate(PARTS):
        nodes.append(
            {
                "name": part,
                "kind": "object",
                "parent": FIXTURES[i % len(FIXTURES)],
                "affixment": "nonrigid",
                "pose": matrix(random_pose(rng, 0.2)),
            }
        )
    nodes += [
        {"name": m, "kind": "frame", "parent": p, "pose": matrix(random_pose(rng, 0.1))}
        for m, p in zip(MARKS, PARTS, strict=True)
    ]
    return nodes


def setup_world(http: httpx.Client, seed: int = 0) -> tuple[list[dict[str, Any]], int]:
    """Create the world, its nodes and features; (the node bodies, the revision reached)."""
    rng = np.random.default_rng(seed)
    http.post("/api/v1/worlds", json={"name": WORLD}).raise_for_status()
    nodes = cell_nodes(rng)
    http.post(f"{API}/nodes:batch", json={"nodes": nodes}).raise_for_status()
    for pin, fixture in zip(PINS, FIXTURES, strict=True):
        http.post(
            f"{API}/nodes/{fixture}/features",
            json={"name": pin, "kind": "point", "nominal": {"center": [0.0, 0.0, 0.01]}},
        ).raise_for_status()
    return nodes, int(http.get(API).json()["revision"])


def initial_tree(nodes: list[dict[str, Any]], revision: int) -> WorldTree:
    """The tree those bodies make, built by the code the service's routes run."""
    tree = WorldTree(revision=revision)
    for body in nodes:
        parsed = NodeCreate.model_validate(body)
        node = build_node(
            parsed.name,
            parsed.kind,
            parsed.parent,
            parsed.affixment,
            None if parsed.pose is None else parsed.pose.to_array(),
            None,
            parsed.properties(),
        )
        tree.add_many(with_parts([node]))
    return tree


@dataclass
class Outcome:
    """One request and what came of it. ``status`` None: no answer (the connection
    failed), so whether a write took effect is unknown."""

    client: int
    op: str
    args: dict[str, Any]
    status: int | None
    body: Any
    latency: float
    started: float

    @property
    def acknowledged(self) -> bool:
        return self.op in WRITES and self.status is not None and 200 <= self.status < 300

    @property
    def revision(self) -> int:
        body = self.body
        return int(body["revision"] if "revision" in body else body["node"]["revision"])


@dataclass
class Client:
    """One simulated client: its generator, its HTTP client and the versions it has seen."""

    index: int
    http: httpx.Client
    rng: np.random.Generator
    seen: dict[str, int] = field(default_factory=dict)

    def step(self) -> Outcome:
        ops, weights = zip(*MIX.items(), strict=True)
        p = np.asarray(weights, dtype=float) / sum(weights)
        op = str(self.rng.choice(ops, p=p))
        method, path, args, headers, body = getattr(self, f"_{op}")()
        started = time.perf_counter()
        try:
            response = self.http.request(method, path, json=body, headers=headers)
        except httpx.TransportError:
            return Outcome(self.index, op, args, None, None, 0.0, started)
        latency = time.perf_counter() - started
        try:
            answer = response.json()
        except ValueError:
            answer = response.text
        outcome = Outcome(self.index, op, args, response.status_code, answer, latency, started)
        if response.status_code < 300 and isinstance(answer, dict):
            node = answer.get("node", answer)
            if "name" in node and "version" in node:
                self.seen[node["name"]] = int(node["version"])
        return outcome

    def _pick(self, names: list[str]) -> str:
        return names[int(self.rng.integers(len(names)))]

    def _move(self) -> tuple[str, str, dict[str, Any], dict[str, str], dict[str, Any]]:
        name = self._pick(PARTS + MARKS + FIXTURES[:1])
        relative_to = "world" if self.rng.random() < 0.7 else self._pick(["table", *FIXTURES])
        T = random_pose(self.rng, 0.8)
        headers = {}
        if name in self.seen and self.rng.random() < 0.3:
            headers["If-Match"] = f'"{self.seen[name]}"'
        args = {"name": name, "pose": T.tolist(), "relative_to": relative_to}
        body = {"pose": matrix(T), "relative_to": relative_to}
        return "PUT", f"{API}/nodes/{name}/pose", args, headers, body

    def _attach(self) -> tuple[str, str, dict[str, Any], dict[str, str], dict[str, Any]]:
        name = self._pick(PARTS)
        parent = self._pick([*FIXTURES, *PARTS, TOOL, "table"])
        affixment = "rigid" if self.rng.random() < 0.5 else "nonrigid"
        keep = "world" if self.rng.random() < 0.7 else "relative"
        args = {"name": name, "parent": parent, "affixment": affixment, "keep": keep}
        body = {"parent": parent, "affixment": affixment, "keep": keep}
        return "POST", f"{API}/nodes/{name}/attach", args, {}, body

    def _detach(self) -> tuple[str, str, dict[str, Any], dict[str, str], None]:
        name = self._pick(PARTS)
        return "POST", f"{API}/nodes/{name}/detach", {"name": name}, {}, None

    def _joints(self) -> tuple[str, str, dict[str, Any], dict[str, str], dict[str, Any]]:
        values = [float(self.rng.uniform(lo, hi)) for lo, hi in JOINT_LIMITS]
        return "PUT", f"{API}/devices/{ARM}/joints", {"values": values}, {}, {"values": values}

    def _measure(self) -> tuple[str, str, dict[str, Any], dict[str, str], dict[str, Any]]:
        pin = self._pick(PINS)
        points = (self.rng.normal(scale=1e-4, size=(4, 3)) + [0.5, 0.2, 0.8]).tolist()
        return (
            "POST",
            f"{API}/features/{pin}/measurements",
            {"feature": pin},
            {},
            {"points": points},
        )

    def _lookup(self) -> tuple[str, str, dict[str, Any], dict[str, str], None]:
        name = self._pick([*PARTS, *MARKS, TOOL])
        relative_to = "world" if self.rng.random() < 0.6 else self._pick(["table", *FIXTURES])
        args = {"name": name, "relative_to": relative_to}
        return "GET", f"{API}/poses/{name}?relative_to={relative_to}", args, {}, None

    def _node(self) -> tuple[str, str, dict[str, Any], dict[str, str], None]:
        name = self._pick([*PARTS, *MARKS, ARM])
        return "GET", f"{API}/nodes/{name}", {"name": name}, {}, None


def run_clients(
    base: str,
    clients: int,
    operations: int,
    seed: int,
    stop: threading.Event | None = None,
    progress: Callable[[Outcome], None] | None = None,
) -> tuple[list[Outcome], float]:
    """``clients`` threads × ``operations`` each; (every outcome, wall seconds).

    ``progress`` sees every outcome as it comes. A client stops early once ``stop``
    is set or after its first failed connection (the server is gone).
    """
    outcomes: list[list[Outcome]] = [[] for _ in range(clients)]
    barrier = threading.Barrier(clients + 1)

    def work(index: int) -> None:
        rng = np.random.default_rng([seed, index])
        with httpx.Client(base_url=base, timeout=60.0) as http:
            client = Client(index, http, rng)
            barrier.wait()
            for _ in range(operations):
                if stop is not None and stop.is_set():
                    return
                outcome = client.step()
                outcomes[index].append(outcome)
                if progress is not None:
                    progress(outcome)
                if outcome.status is None:
                    return

    threads = [threading.Thread(target=work, args=(i,)) for i in range(clients)]
    for thread in threads:
        thread.start()
    barrier.wait()
    start = time.perf_counter()
    for thread in threads:
        thread.join()
    wall = time.perf_counter() - start
    return [o for per_client in outcomes for o in per_client], wall


def latency_summary(outcomes: list[Outcome], wall: float) -> dict[str, float]:
    answered = [o.latency for o in outcomes if o.status is not None]
    ms = np.asarray(answered) * 1e3
    return {
        "operations": len(answered),
        "throughput": len(answered) / wall,
        "p50_ms": float(np.percentile(ms, 50)),
        "p99_ms": float(np.percentile(ms, 99)),
        "wall_s": wall,
    }


def server_errors(outcomes: list[Outcome]) -> list[str]:
    return [
        f"{o.op} {o.args} -> {o.status}: {o.body}"
        for o in outcomes
        if o.status is not None and o.status >= 500
    ]


# --------------------------------------------------------------------- replay
def _changed(tree: WorldTree, outcome: Outcome) -> list[str]:
    """Apply one acknowledged write to ``tree``; the names whose stored state changed."""
    a = outcome.args
    if outcome.op == "move":
        changed = tree.move(a["name"], np.asarray(a["pose"]), a["relative_to"])
    elif outcome.op == "attach":
        changed = tree.attach(a["name"], a["parent"], a["affixment"], a["keep"])
    elif outcome.op == "detach":
        changed = tree.detach(a["name"])
    elif outcome.op == "joints":
        changed = set_joint_values(tree, ARM, a["values"])
    else:  # a measurement changes no node here (no frame is conditioned on a pin)
        changed = []
    return [n.name for n in changed]


def close(a: Any, b: Any, atol: float = 1e-9) -> bool:
    return bool(np.allclose(np.asarray(a, dtype=float), np.asarray(b, dtype=float), atol=atol))


def replay(
    tree: WorldTree, outcomes: list[Outcome], first_revision: int
) -> tuple[WorldTree, list[str]]:
    """Replay the acknowledged writes in revision order into ``tree`` (changed in place)
    and compare every answer with the replay as it stood at the answer's revision.

    Returns the tree and the problems found: revisions that are not exactly the
    sequence ``first_revision + 1, ...`` (a lost or doubled write), an answer whose
    version, pose or parent differs from the replay's, a node whose answered versions
    do not increase, a lookup or read that saw a state the replay never had at its
    revision.
    """
    problems: list[str] = []
    writes = sorted((o for o in outcomes if o.acknowledged), key=lambda o: o.revision)
    revisions = [o.revision for o in writes]
    expected = list(range(first_revision + 1, first_revision + 1 + len(writes)))
    if revisions != expected:
        doubled = sorted({r for r in revisions if revisions.count(r) > 1})
        missing = sorted(set(expected) - set(revisions))[:10]
        problems.append(f"write revisions not contiguous: doubled {doubled}, missing {missing}")
    reads: dict[int, list[Outcome]] = defaultdict(list)
    for o in outcomes:
        if o.op in ("lookup", "node") and o.status == 200:
            reads[int(o.body["revision"])].append(o)
    answered: dict[str, list[tuple[int, int]]] = defaultdict(list)

    def check_reads(revision: int) -> None:
        for o in reads.pop(revision, []):
            name = o.args["name"]
            if o.op == "lookup":
                T = tree.relative_pose(name, o.args["relative_to"])
                if not close(T, o.body["pose"]["matrix"]):
                    problems.append(f"lookup of {name} at revision {revision} differs")
            else:
                node = tree.node(name)
                if o.body["version"] != node.version or not close(
                    node.pose, o.body["pose"]["matrix"]
                ):
                    problems.append(f"read of {name} at revision {revision} differs")

    check_reads(first_revision)
    for o in writes:
        try:
            changed = _changed(tree, o)
        except Exception as exc:  # the service accepted what the replay refuses
            problems.append(f"revision {o.revision}: {o.op} {o.args} refused in replay: {exc}")
            continue
        tree.revision = o.revision
        body = o.body
        if o.op in ("move", "attach", "detach"):
            node_body = body.get("node", body)
            node = tree.node(node_body["name"])
            if node.name in changed:  # a rigid move changes its root, not the node asked
                answered[node.name].append((o.revision, node_body["version"]))
            if (
                node_body["version"] != node.version
                or node_body["parent"] != node.parent
                or not close(node_body["pose"]["matrix"], node.pose)
                or not close(node_body["world_pose"]["matrix"], tree.world_pose(node.name))
            ):
                problems.append(f"revision {o.revision}: {o.op} answer of {node.name} differs")
            if o.op == "move" and body["moved"] != changed[0]:
                problems.append(f"revision {o.revision}: moved {body['moved']}, not {changed[0]}")
        elif o.op == "joints":
            answered[ARM].append((o.revision, body["version"]))
            if body["version"] != tree.node(ARM).version:
                problems.append(f"revision {o.revision}: joints answer version differs")
        check_reads(o.revision)
    for name, pairs in answered.items():
        versions = [v for _, v in sorted(pairs)]
        if any(b <= a for a, b in itertools.pairwise(versions)):
            problems.append(f"versions of {name} do not strictly increase: {versions}")
    for revision, left in reads.items():
        problems.append(f"{len(left)} reads saw revision {revision}, which no write made")
    return tree, problems


def compare_with_service(http: httpx.Client, tree: WorldTree) -> list[str]:
    """Every node's parent, affixment, pose (≤ 1e-9) and version, service against tree."""
    problems = []
    served = {n["name"]: n for n in http.get(f"{API}/nodes").json()}
    if set(served) != {n.name for n in tree}:
        problems.append(f"node sets differ: {sorted(set(served) ^ {n.name for n in tree})}")
    for node in tree:
        got = served.get(node.name)
        if got is None:
            continue
        if (
            got["parent"] != node.parent
            or got["affixment"] != node.affixment.value
            or got["version"] != node.version
            or not close(got["pose"]["matrix"], node.pose)
        ):
            problems.append(
                f"{node.name}: service {got['parent']} v{got['version']}, replay "
                f"{node.parent} v{node.version}"
            )
    return problems


def missing_measurements(http: httpx.Client, outcomes: list[Outcome]) -> list[str]:
    """Acknowledged measurements the service does not have (by id, with their revision)."""
    stored = {}
    for pin in PINS:
        for m in http.get(f"{API}/features/{pin}/measurements").json():
            stored[m["id"]] = (m["feature"], m["world_revision"])
    problems = []
    for o in outcomes:
        if o.op == "measure" and o.acknowledged:
            found = stored.get(o.body["id"])
            if found != (o.args["feature"], o.revision):
                problems.append(f"measurement {o.body['id']} of {o.args['feature']}: {found}")
    return problems
