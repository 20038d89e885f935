"""FastAPI dependencies, as typed aliases (``SessionDep``, ``CacheDep``, ``IfMatch``)."""

from __future__ import annotations

from collections.abc import Iterator
from typing import Annotated

from fastapi import Depends, Header, Request
from sqlalchemy.orm import Session

from api.services.store import TreeCache


def get_session(request: Request) -> Iterator[Session]:
    session = request.app.state.sessionmaker()
    try:
        yield session
    finally:
        session.close()


async def get_cache(request: Request) -> TreeCache:
    # async: a plain attribute read must not cost a hop to the thread pool.
    cache: TreeCache = request.app.state.tree_cache
    return cache


SessionDep = Annotated[Session, Depends(get_session)]
CacheDep = Annotated[TreeCache, Depends(get_cache)]
IfMatch = Annotated[
    str | None,
    Header(description="The node's ETag (its version) from a GET; a stale one is a 412."),
]
