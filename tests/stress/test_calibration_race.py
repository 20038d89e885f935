"""Two calibrations of one node at the same moment, on a real ``rworld serve``: they
run one after the other (the second starts from the pose the first wrote), or with
the same ``If-Match`` the second is refused cleanly (412); never interleaved."""

from __future__ import annotations

import threading

import httpx2 as httpx
import numpy as np
import pytest

from rworld.geometry.transforms import transform_points
from tests.api.server import running_server
from tests.api.test_calibration import FACES, NOMINAL, TRUTH_ERROR, face_points

pytestmark = pytest.mark.server

W = "/api/v1/worlds/cell"
ROUNDS = 6


def make_block(http: httpx.Client) -> None:
    http.post("/api/v1/worlds", json={"name": "cell"}).raise_for_status()
    http.post(f"{W}/nodes", json={"name": "table", "kind": "object"}).raise_for_status()
    block = {"name": "block", "kind": "object", "parent": "table"}
    http.post(f"{W}/nodes", json={**block, "pose": {"matrix": NOMINAL.tolist()}}).raise_for_status()
    rng = np.random.default_rng(3)
    truth = NOMINAL @ TRUTH_ERROR
    for name, (normal, offset) in FACES.items():
        http.post(
            f"{W}/nodes/block/features",
            json={"name": name, "kind": "plane", "nominal": {"normal": normal, "offset": offset}},
        ).raise_for_status()
        outside = transform_points(truth, -offset * np.asarray(normal) + 0.5 * np.asarray(normal))
        http.post(
            f"{W}/features/{name}/measurements",
            json={
                "points": face_points(rng, normal, offset, truth).tolist(),
                "outside_point": outside.tolist(),
            },
        ).raise_for_status()


def calibrate_together(base: str, headers: list[dict[str, str]]) -> list[httpx.Response]:
    barrier = threading.Barrier(len(headers))
    answers: list[httpx.Response | None] = [None] * len(headers)

    def call(i: int) -> None:
        with httpx.Client(base_url=base, timeout=60) as http:
            barrier.wait()
            answers[i] = http.post(
                f"{W}/nodes/block/calibrate",
                json={"features": list(FACES), "apply": True, "requested_by": f"client{i}"},
                headers=headers[i],
            )

    threads = [threading.Thread(target=call, args=(i,)) for i in range(len(headers))]
    for t in threads:
        t.start()
    for t in threads:
        t.join()
    assert all(a is not None for a in answers)
    return answers  # type: ignore[return-value]


def test_concurrent_calibrations_of_one_node_are_serialised(db_url):
    with running_server(db_url) as base, httpx.Client(base_url=base, timeout=60) as http:
        make_block(http)
        for _ in range(ROUNDS):
            before = http.get(f"{W}/nodes/block").json()
            first, second = sorted(
                calibrate_together(base, [{}, {}]), key=lambda r: r.json()["revision"]
            )
            assert first.status_code == second.status_code == 200, (first.text, second.text)
            assert second.json()["revision"] == first.json()["revision"] + 1
            assert first.json()["version"] == before["version"] + 1
            assert second.json()["version"] == before["version"] + 2
            history = http.get(f"{W}/nodes/block/calibrations").json()
            newest, older = history[0], history[1]
            assert [newest["id"], older["id"]] == [
                second.json()["calibration"],
                first.json()["calibration"],
            ]
            # One after the other: the second started from what the first wrote.
            np.testing.assert_allclose(
                older["pose_before"]["matrix"], before["pose"]["matrix"], atol=1e-12
            )
            np.testing.assert_allclose(
                newest["pose_before"]["matrix"], older["pose_after"]["matrix"], atol=1e-12
            )
            now = http.get(f"{W}/nodes/block").json()
            assert now["version"] == before["version"] + 2
            np.testing.assert_allclose(
                now["pose"]["matrix"], newest["pose_after"]["matrix"], atol=1e-12
            )

        for _ in range(ROUNDS):
            got = http.get(f"{W}/nodes/block")
            records = len(http.get(f"{W}/nodes/block/calibrations").json())
            answers = calibrate_together(base, [{"If-Match": got.headers["etag"]}] * 2)
            assert sorted(a.status_code for a in answers) == [200, 412], [a.text for a in answers]
            refused = next(a for a in answers if a.status_code == 412)
            assert refused.json()["code"] == "stale_version"
            assert len(http.get(f"{W}/nodes/block/calibrations").json()) == records + 1
            assert http.get(f"{W}/nodes/block").json()["version"] == got.json()["version"] + 1
