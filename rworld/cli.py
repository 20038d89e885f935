"""The ``rworld`` command: ``serve`` and ``db`` (upgrade, downgrade, check, current).

The service and database parts are imported inside the commands, so ``rworld
--help`` is instant and the core never depends on the web stack.
"""

from __future__ import annotations

import argparse
import os
import sys
from collections.abc import Sequence

from rworld import __version__

DEFAULT_DB = "sqlite:///rworld.db"


def _database_url(given: str | None) -> str:
    return given or os.environ.get("RWORLD_DATABASE_URL") or DEFAULT_DB


def cmd_serve(args: argparse.Namespace) -> int:
    import uvicorn

    from api.main import create_app
    from api.settings import Settings

    settings = Settings.from_env(database_url=_database_url(args.db))
    app = create_app(settings)
    base = f"http://{args.host}:{args.port}"
    print(
        f"rworld {__version__} serving {settings.database_url}\n"
        f"  API     {base}/api/v1\n  docs    {base}/docs\n  OpenAPI {base}/openapi.json",
        flush=True,
    )
    uvicorn.run(app, host=args.host, port=args.port, log_level=args.log_level)
    return 0


def cmd_db(args: argparse.Namespace) -> int:
    from alembic import command
    from alembic.util.exc import CommandError

    from api.persistence import db

    url = _database_url(args.db)
    try:
        if args.action == "upgrade":
            db.upgrade(url, args.revision or "head")
            print(f"{url}: at {args.revision or 'head'}")
        elif args.action == "downgrade":
            db.downgrade(url, args.revision or "base")
            print(f"{url}: at {args.revision or 'base'}")
        elif args.action == "check":
            db.check(url)
            print("no schema changes to migrate")
        else:
            command.current(db.alembic_config(url), verbose=False)
    except CommandError as exc:
        print(f"rworld db {args.action}: {exc}", file=sys.stderr)
        return 1
    return 0


def build_parser() -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(
        prog="rworld",
        description="World-model service for robot workcells, calibrated from touch measurements.",
    )
    parser.add_argument("--version", action="version", version=f"rworld {__version__}")
    commands = parser.add_subparsers(dest="command", metavar="COMMAND")

    db_help = "database URL (default: $RWORLD_DATABASE_URL or sqlite:///rworld.db)"
    serve = commands.add_parser("serve", help="start the HTTP service (migrates the database)")
    serve.add_argument("--host", default="127.0.0.1", help="address to bind (default 127.0.0.1)")
    serve.add_argument("--port", type=int, default=8000, help="port (default 8000)")
    serve.add_argument("--db", help=db_help)
    serve.add_argument(
        "--log-level", default="info", choices=["critical", "error", "warning", "info", "debug"]
    )
    serve.set_defaults(handler=cmd_serve)

    database = commands.add_parser("db", help="migrate the database (upgrade, downgrade, ...)")
    database.add_argument(
        "action",
        choices=["upgrade", "downgrade", "check", "current"],
        help="upgrade to head (default) / downgrade to base / check for unmigrated changes",
    )
    database.add_argument("revision", nargs="?", help="target revision (head / base by default)")
    database.add_argument("--db", help=db_help)
    database.set_defaults(handler=cmd_db)
    return parser


def main(argv: Sequence[str] | None = None) -> int:
    parser = build_parser()
    args = parser.parse_args(argv)
    if getattr(args, "handler", None) is None:
        parser.print_help()
        return 0
    return int(args.handler(args))


if __name__ == "__main__":
    sys.exit(main())
