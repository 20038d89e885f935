"""The fuzz tests' tally: how many generated cases each operation ran, printed at the end."""

from __future__ import annotations

from collections import Counter

import pytest

CASES: Counter[str] = Counter()
"""Cases sent per operation ("GET /api/v1/..."), filled by the fuzz tests."""

STATUSES: Counter[int] = Counter()
"""Responses per status code."""


def pytest_terminal_summary(terminalreporter: pytest.TerminalReporter) -> None:
    if not CASES:
        return
    total = sum(CASES.values())
    statuses = ", ".join(f"{code}: {n}" for code, n in sorted(STATUSES.items()))
    terminalreporter.section("schemathesis")
    terminalreporter.write_line(
        f"{total} generated cases over {len(CASES)} operations; responses by status: {statuses}"
    )
    for operation, n in sorted(CASES.items()):
        terminalreporter.write_line(f"  {n:5d}  {operation}")
