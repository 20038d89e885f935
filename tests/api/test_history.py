"""Lookups at earlier revisions and the change feed (server-sent events)."""

from __future__ import annotations

import json

import numpy as np

from tests.api.test_nodes import assert_problem


def at(x, y, z):
    return {"position": [x, y, z], "quaternion": [0, 0, 0, 1]}


def read_events(client, world, **params):
    headers = params.pop("headers", {})
    events = []
    with client.stream("GET", f"{world}/events", params=params, headers=headers) as response:
        assert response.status_code == 200
        assert response.headers["content-type"].startswith("text/event-stream")
        block: dict[str, str] = {}
        for line in response.iter_lines():
            if not line:
                if "id" in block:
                    events.append(
                        {
                            "id": int(block["id"]),
                            "event": block["event"],
                            **json.loads(block["data"]),
                        }
                    )
                block = {}
                continue
            key, _, value = line.partition(": ")
            block[key] = value
    return events


def test_lookups_at_earlier_revisions(client, world):
    client.post(f"{world}/nodes", json={"name": "a", "kind": "frame", "pose": at(1, 0, 0)})
    client.post(
        f"{world}/nodes", json={"name": "b", "kind": "frame", "parent": "a", "pose": at(0, 1, 0)}
    )
    r2 = client.get(world).json()["revision"]
    client.put(f"{world}/nodes/a/pose", json={"pose": at(5, 0, 0)})
    client.delete(f"{world}/nodes/b")

    def position(revision, name, relative_to="world"):
        r = client.get(
            f"{world}/revisions/{revision}/poses/{name}", params={"relative_to": relative_to}
        )
        assert r.status_code == 200, r.text
        return r.json()["pose"]["position"]

    assert position(r2, "b") == [1, 1, 0]
    assert position(r2 + 1, "b") == [5, 1, 0]
    assert position(r2 + 1, "a", "b") == [0, -1, 0]
    assert_problem(client.get(f"{world}/revisions/{r2 + 2}/poses/b"), 404, "not_found")
    assert_problem(client.get(f"{world}/revisions/1/poses/b"), 404, "not_found")  # not yet
    assert_problem(client.get(f"{world}/revisions/99/poses/a"), 404, "not_found")
    np.testing.assert_allclose(position(r2 + 2, "a"), [5, 0, 0])


def test_the_change_feed_says_what_changed_and_why_and_resumes(client, world):
    client.post(f"{world}/nodes", json={"name": "a", "kind": "frame"})
    client.post(f"{world}/nodes", json={"name": "b", "kind": "frame"})
    client.put(f"{world}/nodes/a/pose", json={"pose": at(1, 0, 0)})
    client.post(f"{world}/nodes/b/attach", json={"parent": "a"})
    events = read_events(client, world, limit=4)
    assert [(e["node"], e["action"]) for e in events] == [
        ("a", "created"),
        ("b", "created"),
        ("a", "moved"),
        ("b", "attached"),
    ]
    assert events[3]["reason"]["parent"] == "a"
    assert [e["revision"] for e in events] == [1, 2, 3, 4]
    client.delete(f"{world}/nodes/b")
    resumed = read_events(client, world, limit=1, headers={"Last-Event-ID": str(events[-1]["id"])})
    assert [(e["node"], e["action"]) for e in resumed] == [("b", "deleted")]
    problem = assert_problem(
        client.get(f"{world}/events", params={"after": 999}), 400, "future_event"
    )
    assert "newest event" in problem["detail"]
    assert client.get(f"{world}/events", headers={"Last-Event-ID": "x"}).status_code == 422


def test_calibration_events_name_their_record(client, world):
    client.post(f"{world}/nodes", json={"name": "a", "kind": "frame"})
    first = read_events(client, world, limit=1)
    client.post(f"{world}/nodes/a/revert", json={"to": "nominal"})
    events = read_events(client, world, after=first[-1]["id"], limit=1)
    assert events[0]["action"] == "reverted" and events[0]["reason"]["calibration"] >= 1
