"""Integrity of a database after a crash: the engine's own checks and every foreign key.

SQLite: ``PRAGMA integrity_check`` (must answer ``ok``) and ``PRAGMA foreign_key_check``
(must answer nothing). PostgreSQL: ``amcheck``'s ``bt_index_check`` (with the heap
check) on every B-tree index of the schema. Both: for every foreign key of the
schema's tables, no row whose key names a row that is not there.
"""

from __future__ import annotations

from sqlalchemy import create_engine, text
from sqlalchemy.engine import make_url

from api.persistence.tables import Base


def orphan_queries() -> list[tuple[str, str]]:
    """(description, SELECT count(*) of the rows breaking it) for every foreign key."""
    queries = []
    for table in Base.metadata.sorted_tables:
        for fk in table.foreign_key_constraints:
            parent = fk.referred_table.name
            child_cols = [c.name for c in fk.columns]
            parent_cols = [e.column.name for e in fk.elements]
            alias = "p"
            match = " AND ".join(
                f"{alias}.{p} = c.{c}" for c, p in zip(child_cols, parent_cols, strict=True)
            )
            present = " AND ".join(f"c.{c} IS NOT NULL" for c in child_cols)
            queries.append(
                (
                    f"{table.name}({', '.join(child_cols)}) -> {parent}({', '.join(parent_cols)})",
                    f"SELECT count(*) FROM {table.name} c WHERE {present} AND NOT EXISTS "
                    f"(SELECT 1 FROM {parent} {alias} WHERE {match})",
                )
            )
    return queries


def integrity_problems(db_url: str) -> list[str]:
    """Everything wrong with the database at ``db_url``; empty when it is sound."""
    problems: list[str] = []
    engine = create_engine(db_url)
    try:
        with engine.connect() as conn:
            if make_url(db_url).get_backend_name() == "sqlite":
                result = [r[0] for r in conn.execute(text("PRAGMA integrity_check"))]
                if result != ["ok"]:
                    problems.append(f"integrity_check: {result[:5]}")
                broken = conn.execute(text("PRAGMA foreign_key_check")).all()
                if broken:
                    problems.append(f"foreign_key_check: {broken[:5]}")
            else:
                conn.execute(text("CREATE EXTENSION IF NOT EXISTS amcheck"))
                indexes = conn.execute(
                    text(
                        "SELECT c.oid::regclass::text FROM pg_index i "
                        "JOIN pg_class c ON c.oid = i.indexrelid "
                        "JOIN pg_am a ON a.oid = c.relam "
                        "JOIN pg_namespace n ON n.oid = c.relnamespace "
                        "WHERE a.amname = 'btree' AND n.nspname = current_schema()"
                    )
                ).scalars()
                checked = 0
                for index in indexes:
                    try:
                        conn.execute(
                            text("SELECT bt_index_check(:i ::regclass, true)"), {"i": index}
                        )
                        checked += 1
                    except Exception as exc:  # amcheck reports corruption as an error
                        problems.append(f"bt_index_check({index}): {exc}")
                        conn.rollback()
                if not checked and not problems:
                    problems.append("bt_index_check found no index to check")
                conn.commit()
            for what, query in orphan_queries():
                orphans = conn.execute(text(query)).scalar_one()
                if orphans:
                    problems.append(f"{orphans} rows break {what}")
    finally:
        engine.dispose()
    return problems
