"""Coverage-guided fuzz targets (atheris/libFuzzer) for the two parsers of raw input:
cell files (``rworld.cells.load_cell``) and the binary fit body
(``api.routers.geometry.points_from_bytes``).

Run one as ``python -m tests.fuzz.atheris_targets cells -runs=20000`` (any libFuzzer
flag after the target's name); ``tests/fuzz/test_atheris.py`` does, bounded. A target
fails on any exception but the error it documents for bad input.
"""

from __future__ import annotations

import sys

import atheris
import numpy as np

with atheris.instrument_imports(include=["rworld", "yaml", "api.routers.geometry"]):
    from api.routers.geometry import points_from_bytes
    from rworld.cells import CellFileError, load_cell
    from rworld.errors import InvalidGeometryError


def cells(data: bytes) -> None:
    """Bad text is a CellFileError naming file:line:col, never anything else."""
    text = data.decode("utf-8", errors="replace")
    try:
        load_cell(text, source="fuzz.yaml")
    except CellFileError as exc:
        if not str(exc).startswith("fuzz.yaml"):
            raise AssertionError(f"a cell-file error without its place: {exc}") from exc


def points(data: bytes) -> None:
    """Bytes are N×3 finite points or an InvalidGeometryError, never anything else."""
    try:
        P = points_from_bytes(data)
    except InvalidGeometryError:
        return
    if P.shape != (len(data) // 24, 3) or not np.all(np.isfinite(P)):
        raise AssertionError(f"points_from_bytes gave {P.shape} from {len(data)} bytes")


TARGETS = {"cells": cells, "points": points}


def main() -> None:
    target, flags = sys.argv[1], sys.argv[2:]
    atheris.Setup([sys.argv[0], *flags], TARGETS[target])
    atheris.Fuzz()


if __name__ == "__main__":
    main()
