"""FastAPI dependencies, as typed aliases (``SessionDep``, ``CacheDep``, ``IfMatch``)."""

from __future__ import annotations

from collections.abc import AsyncIterator, Callable
from typing import Annotated, Any, TypeVar

from fastapi import Depends, Header, Request
from sqlalchemy.orm import Session
from starlette.concurrency import run_in_threadpool

from api.services.store import TreeCache


async def get_session(request: Request) -> AsyncIterator[Session]:
    # async: making a Session does no I/O (it connects on first use, in the endpoint's
    # worker thread), so it need not cost every request a hop to the thread pool.
    session = request.app.state.sessionmaker()
    try:
        yield session
    finally:
        session.close()


async def get_cache(request: Request) -> TreeCache:
    # async: a plain attribute read must not cost a hop to the thread pool.
    cache: TreeCache = request.app.state.tree_cache
    return cache


T = TypeVar("T")

SessionDep = Annotated[Session, Depends(get_session)]
CacheDep = Annotated[TreeCache, Depends(get_cache)]
IfMatch = Annotated[
    str | None,
    Header(description="The node's ETag (its version) from a GET; a stale one is a 412."),
]
FeatureIfMatch = Annotated[
    str | None,
    Header(
        description="The feature's ETag from a GET (it changes with every measurement); "
        "a stale one is a 412."
    ),
]
WorldIfMatch = Annotated[
    str | None,
    Header(description="The world's ETag (its revision) from a GET; a stale one is a 412."),
]

REVISION_HEADER = "World-Revision"
"""The header of a write answered without a body (204): the world revision it made."""


async def in_worker(request: Request, service: Callable[..., T], *args: Any) -> T:
    """Run ``service(session, cache, *args)`` in one worker thread with its own session.

    The hot endpoints are ``async`` and call this: one hop to the thread pool for
    the database work, where a plain ``def`` endpoint costs FastAPI two (the call
    and the response's serialisation).
    """

    def call() -> T:
        with request.app.state.sessionmaker() as session:
            return service(session, request.app.state.tree_cache, *args)

    return await run_in_threadpool(call)
