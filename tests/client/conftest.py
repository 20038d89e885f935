from __future__ import annotations

from collections.abc import Iterator

import pytest

from rworld.client import Client
from tests.api.server import running_server


@pytest.fixture(scope="module")
def server(tmp_path_factory: pytest.TempPathFactory) -> Iterator[str]:
    db = tmp_path_factory.mktemp("client") / "rworld.db"
    with running_server(f"sqlite:///{db}", env={"RWORLD_MAX_BODY_BYTES": "1000000"}) as base:
        yield base


@pytest.fixture
def rw(server: str) -> Iterator[Client]:
    with Client(server, timeout=10) as client:
        yield client
