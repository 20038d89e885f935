"""Lookups at an earlier revision, and the change feed (server-sent events)."""

from __future__ import annotations

import asyncio
import time
from collections.abc import AsyncIterator
from typing import Annotated, Any

import pydantic_core
from fastapi import APIRouter, Header, Query, Request
from fastapi.responses import StreamingResponse
from starlette.concurrency import run_in_threadpool

from api.auth import Role, allow, still_authorised
from api.deps import SessionDep
from api.routers.nodes import ERRORS
from api.schemas.common import Problem
from api.schemas.nodes import PoseLookup
from api.services import history as service
from rworld.errors import InputError, RworldError

router = APIRouter(prefix="/worlds/{world}", tags=["history"], dependencies=allow(Role.reader))

POLL_SECONDS = 0.25
KEEPALIVE_SECONDS = 15.0


@router.get(
    "/revisions/{revision}/poses/{name}",
    response_model=PoseLookup,
    responses=ERRORS,
    summary="A pose lookup as the world stood at an earlier revision",
)
def lookup_at(
    world: str,
    revision: int,
    name: str,
    session: SessionDep,
    relative_to: Annotated[str, Query(description="The frame to express it in")] = "world",
) -> dict[str, Any]:
    return service.lookup_at(session, world, revision, name, relative_to)


@router.get(
    "/events",
    responses={
        200: {"content": {"text/event-stream": {}}, "description": "Server-sent events"},
        400: {"model": Problem, "description": "Resumed from an event not yet reached"},
        404: {"model": Problem, "description": "Unknown world"},
    },
    summary="The change feed: every node change as a server-sent event, resumable",
)
async def events(
    world: str,
    request: Request,
    last_event_id: Annotated[
        str | None, Header(description="Resume after this event id (as EventSource does)")
    ] = None,
    after: Annotated[int | None, Query(ge=0, description="Resume after this event id")] = None,
    limit: Annotated[
        int | None, Query(ge=1, description="End the stream after this many events")
    ] = None,
) -> StreamingResponse:
    start = after
    if start is None and last_event_id is not None:
        try:
            start = int(last_event_id)
        except ValueError:
            raise InputError(f"Last-Event-ID {last_event_id!r} is not an event id") from None
    first = await run_in_threadpool(_fetch, request, world, start or 0, limit or 500)
    return StreamingResponse(
        _stream(request, world, first, start or 0, limit),
        media_type="text/event-stream",
        headers={"Cache-Control": "no-cache", "X-Accel-Buffering": "no"},
    )


def _fetch(request: Request, world: str, after: int, limit: int) -> list[dict[str, Any]]:
    with request.app.state.sessionmaker() as session:
        return service.events_after(session, world, after, limit)


def _frame(event: dict[str, Any]) -> bytes:
    data = pydantic_core.to_json(
        {k: event[k] for k in ("revision", "node", "action", "reason", "at")}
    ).decode()
    return f"id: {event['id']}\nevent: {event['action']}\ndata: {data}\n\n".encode()


async def _stream(
    request: Request,
    world: str,
    first: list[dict[str, Any]],
    after: int,
    limit: int | None,
) -> AsyncIterator[bytes]:
    sent = 0
    batch = first
    quiet_since = time.monotonic()
    yield b"retry: 1000\n\n"
    while True:
        for event in batch:
            yield _frame(event)
            after = event["id"]
            sent += 1
            if limit is not None and sent >= limit:
                return
        if batch:
            quiet_since = time.monotonic()
        elif time.monotonic() - quiet_since > KEEPALIVE_SECONDS:
            yield b": keepalive\n\n"
            quiet_since = time.monotonic()
        if await request.is_disconnected() or not await still_authorised(request):
            return  # a revoked token's stream ends within the token cache's TTL
        await asyncio.sleep(0 if batch else POLL_SECONDS)
        remaining = 500 if limit is None else min(500, limit - sent)
        try:
            batch = await run_in_threadpool(_fetch, request, world, after, remaining)
        except RworldError:  # the world was deleted under the stream: it ends
            return
