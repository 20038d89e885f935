"""The one mapping from rworld's error tree to HTTP problem details (RFC 9457)."""

from __future__ import annotations

import logging
import uuid
from typing import Any

from fastapi import FastAPI, Request
from fastapi.encoders import jsonable_encoder
from fastapi.exceptions import RequestValidationError
from fastapi.responses import JSONResponse
from sqlalchemy.exc import IntegrityError, OperationalError
from starlette.exceptions import HTTPException as StarletteHTTPException

from rworld.errors import (
    AuthenticationError,
    ConflictError,
    InputError,
    NotFoundError,
    PermissionDeniedError,
    RworldError,
    StaleVersionError,
)

log = logging.getLogger("rworld.api")

PROBLEM_JSON = "application/problem+json"
TYPE_BASE = "https://rworld.dev/problems/"
WWW_AUTHENTICATE = 'Bearer realm="rworld"'


def status_of(error: RworldError) -> int:
    if isinstance(error, NotFoundError):
        return 404
    if isinstance(error, AuthenticationError):
        return 401
    if isinstance(error, PermissionDeniedError):
        return 403
    if isinstance(error, StaleVersionError) and error.extra.get("precondition"):
        return 412
    if isinstance(error, ConflictError):
        return 409
    if isinstance(error, InputError):
        return 422
    return 400


def problem(
    status: int, title: str, detail: str, code: str, instance: str | None, **extra: Any
) -> JSONResponse:
    body = {
        "type": TYPE_BASE + code,
        "title": title,
        "status": status,
        "detail": detail,
        "code": code,
        "instance": instance,
        **extra,
    }
    return JSONResponse(jsonable_encoder(body), status_code=status, media_type=PROBLEM_JSON)


def _extra(error: RworldError) -> dict[str, Any]:
    return {k: v for k, v in error.extra.items() if k != "precondition"}


async def on_rworld_error(request: Request, exc: Exception) -> JSONResponse:
    assert isinstance(exc, RworldError)
    status = status_of(exc)
    response = problem(status, exc.title, exc.message, exc.code, request.url.path, **_extra(exc))
    if status == 401:
        response.headers["WWW-Authenticate"] = WWW_AUTHENTICATE
    return response


def describe_validation_errors(errors: list[dict[str, Any]]) -> str:
    parts = []
    for err in errors[:10]:
        where = ".".join(str(p) for p in err.get("loc", ()) if p != "body") or "body"
        parts.append(f"{where}: {err.get('msg', 'invalid')}")
    more = f" (and {len(errors) - 10} more)" if len(errors) > 10 else ""
    return "; ".join(parts) + more


async def on_validation_error(request: Request, exc: Exception) -> JSONResponse:
    assert isinstance(exc, RequestValidationError)
    errors = [
        {"loc": list(e.get("loc", ())), "msg": e.get("msg"), "type": e.get("type")}
        for e in exc.errors()
    ]
    return problem(
        422,
        "Invalid request",
        describe_validation_errors(errors),
        "validation_error",
        request.url.path,
        errors=errors,
    )


async def on_http_error(request: Request, exc: Exception) -> JSONResponse:
    assert isinstance(exc, StarletteHTTPException)
    codes = {404: "not_found", 405: "method_not_allowed", 413: "payload_too_large"}
    code = codes.get(exc.status_code, "http_error")
    response = problem(exc.status_code, str(exc.detail), str(exc.detail), code, request.url.path)
    if exc.headers:
        response.headers.update(exc.headers)
    return response


async def on_integrity_error(request: Request, exc: Exception) -> JSONResponse:
    """The domain checks first, so this is a race the database caught: a conflict, not a 500."""
    assert isinstance(exc, IntegrityError)
    log.warning("database refused a write on %s: %s", request.url.path, exc.orig)
    return problem(
        409,
        "Conflict",
        f"the database refused the change ({exc.orig}); reload and retry",
        "conflict",
        request.url.path,
    )


def is_busy(exc: OperationalError) -> bool:
    """The database could not take the write in time: SQLite's lock held past the busy
    timeout, or PostgreSQL breaking a deadlock or a serialisation conflict."""
    message = str(exc.orig).lower()
    sqlstate = getattr(exc.orig, "sqlstate", None)
    return (
        "database is locked" in message
        or "database table is locked" in message
        or sqlstate in ("40001", "40P01", "55P03")
    )


async def on_operational_error(request: Request, exc: Exception) -> JSONResponse:
    """A busy database is a 503 the client may retry (the write rolled back), not a 500."""
    assert isinstance(exc, OperationalError)
    if not is_busy(exc):
        return await on_unexpected_error(request, exc)
    log.warning("database busy on %s %s: %s", request.method, request.url.path, exc.orig)
    response = problem(
        503,
        "Database busy",
        "the database could not take this request in time (another write held it); "
        "nothing was changed: retry after a moment",
        "database_busy",
        request.url.path,
    )
    response.headers["Retry-After"] = "1"
    return response


async def on_unexpected_error(request: Request, exc: Exception) -> JSONResponse:
    request_id = uuid.uuid4().hex
    log.exception("unhandled error %s on %s %s", request_id, request.method, request.url.path)
    return problem(
        500,
        "Internal error",
        f"the service failed unexpectedly; report request id {request_id}",
        "internal_error",
        request.url.path,
        request_id=request_id,
    )


def install(app: FastAPI) -> None:
    app.add_exception_handler(RworldError, on_rworld_error)
    app.add_exception_handler(RequestValidationError, on_validation_error)
    app.add_exception_handler(StarletteHTTPException, on_http_error)
    app.add_exception_handler(IntegrityError, on_integrity_error)
    app.add_exception_handler(OperationalError, on_operational_error)
    app.add_exception_handler(Exception, on_unexpected_error)
