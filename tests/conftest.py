"""Shared fixtures: a fresh database per test, migrated by Alembic, and a TestClient.

The database is a SQLite file, or, when ``RWORLD_TEST_POSTGRES_URL`` names a PostgreSQL
server (an administrative URL), a database created on it for the test and dropped after
(``.ci/run`` runs the suite once on SQLite and once so). Every test that touches a
database takes its URL from :func:`db_url` (or :func:`module_db_url`); on PostgreSQL a
SQLite connection opened by a test is an error, so none slips back to SQLite unnoticed.
"""

from __future__ import annotations

import os
import sqlite3
import uuid
from collections.abc import Iterator
from contextlib import contextmanager
from pathlib import Path
from typing import Any

import pytest
from fastapi.testclient import TestClient
from sqlalchemy import event
from sqlalchemy.pool import Pool

from api.main import create_app
from api.settings import Settings

POSTGRES = os.environ.get("RWORLD_TEST_POSTGRES_URL")
"""An administrative PostgreSQL URL: set, the tests' databases are PostgreSQL ones."""


def sqlite_only(reason: str) -> pytest.MarkDecorator:
    """Skip a test of SQLite itself on PostgreSQL, saying why."""
    return pytest.mark.skipif(bool(POSTGRES), reason=f"SQLite only: {reason}")


postgres_only = pytest.mark.skipif(
    not POSTGRES, reason="needs PostgreSQL: set RWORLD_TEST_POSTGRES_URL"
)


@contextmanager
def fresh_database(sqlite_file: Path) -> Iterator[str]:
    """The URL of a new, empty database: ``sqlite_file``, or one on the PostgreSQL server."""
    if not POSTGRES:
        yield f"sqlite:///{sqlite_file}"
        return
    from sqlalchemy import create_engine, text
    from sqlalchemy.engine import make_url

    name = f"rworld_test_{uuid.uuid4().hex[:12]}"
    admin = create_engine(POSTGRES, isolation_level="AUTOCOMMIT")
    try:
        with admin.connect() as conn:
            conn.execute(text(f'CREATE DATABASE "{name}"'))
        try:
            yield make_url(POSTGRES).set(database=name).render_as_string(hide_password=False)
        finally:
            with admin.connect() as conn:
                conn.execute(text(f'DROP DATABASE IF EXISTS "{name}" WITH (FORCE)'))
    finally:
        admin.dispose()


def _refuse_sqlite(dbapi_connection: Any, _record: Any) -> None:
    if isinstance(dbapi_connection, sqlite3.Connection):
        raise AssertionError(
            "a test opened a SQLite database while RWORLD_TEST_POSTGRES_URL is set: take "
            "its URL from the db_url fixture, or skip it on PostgreSQL with a reason"
        )


@pytest.fixture(scope="session", autouse=True)
def _no_sqlite_on_postgres() -> Iterator[None]:
    if not POSTGRES:
        yield
        return
    event.listen(Pool, "connect", _refuse_sqlite)
    try:
        yield
    finally:
        event.remove(Pool, "connect", _refuse_sqlite)


@pytest.fixture
def db_url(tmp_path: Path) -> Iterator[str]:
    with fresh_database(tmp_path / "rworld.db") as url:
        yield url


@pytest.fixture(scope="module")
def module_db_url(tmp_path_factory: pytest.TempPathFactory) -> Iterator[str]:
    """One database for a module's tests (a module-scoped server's)."""
    with fresh_database(tmp_path_factory.mktemp("db") / "rworld.db") as url:
        yield url


@pytest.fixture
def settings(db_url: str) -> Settings:
    return Settings(database_url=db_url, max_body_bytes=1_000_000)


@pytest.fixture
def client(settings: Settings) -> Iterator[TestClient]:
    with TestClient(create_app(settings)) as c:
        yield c


@pytest.fixture
def world(client: TestClient) -> str:
    assert client.post("/api/v1/worlds", json={"name": "cell"}).status_code == 201
    return "/api/v1/worlds/cell"
