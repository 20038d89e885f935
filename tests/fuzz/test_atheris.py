"""Bounded runs of the atheris targets in ``atheris_targets.py``, each in its own process
(libFuzzer owns the process it fuzzes). A failing input is kept under the test's
tmp_path as ``crash-*`` and printed. Skipped where atheris has no wheel."""

from __future__ import annotations

import subprocess
import sys
from pathlib import Path

import pytest

pytest.importorskip("atheris")

ROOT = Path(__file__).parents[2]

#: libFuzzer executions per target (about 15 s for the cells); longer runs by hand:
#: python -m tests.fuzz.atheris_targets cells -runs=100000 DIR
RUNS = {"cells": 3_000, "points": 5_000}


def seeds(target: str, corpus: Path) -> None:
    corpus.mkdir()
    if target == "cells":
        for cell in (ROOT / "rworld/data/demo-cell.yaml", ROOT / "tests/fuzz/cell.yaml"):
            (corpus / cell.name).write_bytes(cell.read_bytes())
    else:
        (corpus / "three").write_bytes(bytes(72))
        (corpus / "odd").write_bytes(bytes(25))


@pytest.mark.parametrize("target", sorted(RUNS))
def test_atheris_target_survives(target: str, tmp_path: Path) -> None:
    corpus = tmp_path / "corpus"
    seeds(target, corpus)
    run = subprocess.run(
        [
            sys.executable,
            "-m",
            "tests.fuzz.atheris_targets",
            target,
            f"-runs={RUNS[target]}",
            "-seed=1",
            f"-artifact_prefix={tmp_path}/",
            str(corpus),
        ],
        capture_output=True,
        text=True,
        timeout=300,
        cwd=ROOT,
    )
    crashes = sorted(tmp_path.glob("crash-*"))
    assert run.returncode == 0 and not crashes, (
        f"{target}: libFuzzer exit {run.returncode}, inputs {crashes}\n{run.stderr[-4000:]}"
    )
    assert f"Done {RUNS[target]} runs" in run.stderr
