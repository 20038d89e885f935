"""Engines, sessions and migrations.

SQLite runs with foreign keys on, the WAL journal and a busy timeout, so
readers never block the writer and a second writer waits instead of failing.
The schema is Alembic's: :func:`upgrade` brings a database to the head revision,
one process at a time (:func:`startup_lock`).
"""

from __future__ import annotations

import os
import sys
from collections.abc import Iterator
from contextlib import contextmanager
from pathlib import Path
from typing import Any

import pydantic_core
from alembic import command
from alembic.config import Config
from sqlalchemy import Engine, create_engine, event, text
from sqlalchemy.engine import make_url
from sqlalchemy.orm import Session, sessionmaker
from sqlalchemy.pool import NullPool

#: The largest integer SQLite and PostgreSQL's BIGINT can bind (e.g. as a LIMIT).
SQL_INT_MAX = 2**63 - 1
#: The largest id: ids are INTEGER columns, 32 bits on PostgreSQL; a larger one is no id.
ID_MAX = 2**31 - 1
MIGRATIONS = Path(__file__).resolve().parents[2] / "migrations"


def is_sqlite(url: str) -> bool:
    return make_url(url).get_backend_name() == "sqlite"


def _json_dumps(value: Any) -> str:
    # pydantic-core's serializer: shortest round-trip floats, several times json.dumps.
    return pydantic_core.to_json(value).decode()


JSON_CODEC: dict[str, Any] = {
    "json_serializer": _json_dumps,
    "json_deserializer": pydantic_core.from_json,
}


def make_engine(url: str, busy_timeout_ms: int = 10_000) -> Engine:
    """An engine for ``url``; SQLite files get foreign keys, WAL and a busy timeout."""
    if not is_sqlite(url):
        return create_engine(url, pool_pre_ping=True, **JSON_CODEC)
    parsed = make_url(url)
    if parsed.database and parsed.database != ":memory:":
        Path(parsed.database).expanduser().resolve().parent.mkdir(parents=True, exist_ok=True)
    engine = create_engine(
        url,
        connect_args={"check_same_thread": False, "timeout": busy_timeout_ms / 1000},
        **JSON_CODEC,
    )

    @event.listens_for(engine, "connect")
    def _sqlite_pragmas(dbapi_connection: Any, _record: Any) -> None:
        cursor = dbapi_connection.cursor()
        cursor.execute("PRAGMA foreign_keys=ON")
        cursor.execute("PRAGMA journal_mode=WAL")
        cursor.execute(f"PRAGMA busy_timeout={int(busy_timeout_ms)}")
        cursor.execute("PRAGMA synchronous=NORMAL")
        cursor.close()

    return engine


def make_sessionmaker(engine: Engine) -> sessionmaker[Session]:
    return sessionmaker(engine, expire_on_commit=False)


@contextmanager
def one_session(url: str) -> Iterator[Session]:
    """A session on ``url`` for a one-off job (a command, a test's setup); its engine
    is disposed afterwards, so no connection outlives it."""
    engine = make_engine(url)
    try:
        with make_sessionmaker(engine)() as session:
            yield session
    finally:
        engine.dispose()


def alembic_config(url: str) -> Config:
    """An Alembic configuration for ``url`` that needs no ini file."""
    config = Config()
    config.set_main_option("script_location", str(MIGRATIONS))
    config.set_main_option("sqlalchemy.url", url.replace("%", "%%"))
    return config


STARTUP_LOCK = 0x72776F726C64
"""The PostgreSQL advisory lock key of :func:`startup_lock` ("rworld" in ASCII)."""


@contextmanager
def startup_lock(url: str, blocking: bool = True) -> Iterator[bool]:
    """Held by one process at a time while it migrates the database or seeds it.

    Two processes starting at once on a new database would both create the tables
    (or both the demo cell): a migration and a seeding take several transactions, which
    the database's own locks do not hold together. PostgreSQL: a session advisory lock
    on a connection of its own. A SQLite file: an exclusive ``flock`` of its folder
    (never of the file itself, whose POSIX locks are SQLite's; not on Windows). Other
    databases: none.

    Yields whether the lock is held: always with ``blocking``; without, False when
    another holder has it (nothing waits).
    """
    parsed = make_url(url)
    if parsed.get_backend_name() == "postgresql":
        engine = create_engine(url, poolclass=NullPool)
        try:
            with engine.connect() as conn:
                function = "pg_advisory_lock" if blocking else "pg_try_advisory_lock"
                held = conn.execute(text(f"SELECT {function}(:key)"), {"key": STARTUP_LOCK})
                got = blocking or bool(held.scalar())
                conn.commit()
                yield got  # closing the connection (NullPool) releases the lock
        finally:
            engine.dispose()
    elif is_sqlite(url) and parsed.database and parsed.database != ":memory:":
        if sys.platform == "win32":  # no flock: processes there must not start at once
            yield True
            return
        import fcntl

        folder = Path(parsed.database).expanduser().resolve().parent
        folder.mkdir(parents=True, exist_ok=True)
        fd = os.open(folder, os.O_RDONLY)
        try:
            try:
                fcntl.flock(fd, fcntl.LOCK_EX if blocking else fcntl.LOCK_EX | fcntl.LOCK_NB)
            except BlockingIOError:
                yield False
                return
            yield True
        finally:
            os.close(fd)  # releases the flock
    else:
        yield True


def upgrade(url: str, revision: str = "head") -> None:
    """Create or migrate the database at ``url`` to ``revision`` (one process at a time)."""
    make_engine(url).dispose()  # creates the SQLite file's folder and sets WAL once
    with startup_lock(url):
        command.upgrade(alembic_config(url), revision)


def downgrade(url: str, revision: str = "base") -> None:
    with startup_lock(url):
        command.downgrade(alembic_config(url), revision)


def check(url: str) -> None:
    """Raise if the models hold changes no migration has (``alembic check``)."""
    command.check(alembic_config(url))
