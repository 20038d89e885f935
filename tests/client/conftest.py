from __future__ import annotations

from collections.abc import Iterator

import pytest

from rworld.client import Client
from tests.api.server import running_server


@pytest.fixture(scope="module")
def server(module_db_url: str) -> Iterator[str]:
    with running_server(module_db_url, env={"RWORLD_MAX_BODY_BYTES": "1000000"}) as base:
        yield base


@pytest.fixture
def rw(server: str) -> Iterator[Client]:
    with Client(server, timeout=10) as client:
        yield client
