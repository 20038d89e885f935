"""Start and stop a real ``rworld serve`` process for tests and benchmarks."""

from __future__ import annotations

import os
import signal
import socket
import subprocess
import sys
import time
from collections.abc import Iterator
from contextlib import contextmanager

import httpx2 as httpx


def free_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return int(s.getsockname()[1])


@contextmanager
def running_server(
    db_url: str,
    port: int | None = None,
    timeout: float = 30.0,
    env: dict[str, str] | None = None,
    demo: bool = False,
) -> Iterator[str]:
    """A ``rworld serve`` subprocess on 127.0.0.1; yields its base URL, stops it after.

    The demo cell is left out unless ``demo``: tests start from an empty database.
    While ``RWORLD_TEST_POSTGRES_URL`` is set, the tests run on PostgreSQL: a SQLite
    ``db_url`` is refused (take it from the ``db_url`` fixture).
    """
    if os.environ.get("RWORLD_TEST_POSTGRES_URL") and db_url.startswith("sqlite"):
        raise AssertionError(f"a SQLite database ({db_url}) in a PostgreSQL test run")
    port = port or free_port()
    env = {**os.environ, "PYTHONUNBUFFERED": "1", **(env or {})}
    process = subprocess.Popen(
        [
            sys.executable,
            "-m",
            "rworld",
            "serve",
            "--port",
            str(port),
            "--db",
            db_url,
            "--log-level",
            "warning",
            *([] if demo else ["--empty"]),
        ],
        env=env,
        stdout=subprocess.PIPE,
        stderr=subprocess.STDOUT,
        text=True,
    )
    base = f"http://127.0.0.1:{port}"
    try:
        deadline = time.monotonic() + timeout
        while True:
            if process.poll() is not None:
                raise RuntimeError(f"rworld serve exited early:\n{process.stdout.read()}")  # type: ignore[union-attr]
            try:
                if httpx.get(f"{base}/api/v1/health", timeout=1.0).status_code == 200:
                    break
            except httpx.TransportError:
                pass
            if time.monotonic() > deadline:
                raise RuntimeError("rworld serve did not answer /health in time")
            time.sleep(0.1)
        yield base
    finally:
        process.send_signal(signal.SIGINT)
        try:
            process.wait(timeout=15)
        except subprocess.TimeoutExpired:
            process.kill()
            process.wait()
        if process.stdout:
            process.stdout.close()
