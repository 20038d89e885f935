"""Fixture solver: time to all solutions, ours against the sympy Gröbner oracle.

Figures (one run, side by side, as BASELINES.md asks):
- Example 2 of document 000 through ``solve_fixture`` (request -> every real solution);
- the paper's own Example 2 system (eqs. 26, 29, 30, 31) through the Macaulay
  eigenvalue method ``solve_square_eigen`` (what ``solve_fixture`` uses) and through the
  homotopy ``solve_square`` (its fallback), against sympy ``groebner`` + eigenvalues of a
  multiplication matrix on the same system (exact rationals), and the solution counts;
- Example 1 (two spheres, the ≤ 5 ms target) through ``solve_fixture``, against the
  oracle on its two staged systems.
"""

from __future__ import annotations

import numpy as np
import sympy

from bench.fixture_oracle import distinct, example2_paper_equations, real, solve_groebner
from bench.harness import Result, median_time
from rworld.calibration.fixture import problem_from_dict, solve_fixture
from rworld.calibration.fixture.eigen import solve_square_eigen
from rworld.calibration.fixture.homotopy import solve_square
from rworld.calibration.fixture.polynomial import Polynomial

EXAMPLE_1 = {
    "elements": [
        {"id": "s1", "type": "sphere", "radius": 1.0},
        {"id": "s2", "type": "sphere", "radius": 1.0},
    ],
    "constraints": [
        {"type": "distance", "between": ["s1", "known_plane"], "value": 3.0},
        {"type": "distance", "between": ["s2", "known_plane"], "value": 3.0},
        {"type": "distance", "between": ["s1", "s2"], "value": 4.0},
    ],
    "contacts": [
        {"element": "s1", "probe": {"type": "point", "center": [1, 1, 4]}},
        {"element": "s1", "probe": {"type": "sphere", "center": [2.25, 1, 3], "radius": 0.25}},
        {"element": "s2", "probe": {"type": "line", "point": [2, 0, 0], "direction": [1, 0, 1]}},
    ],
}

EXAMPLE_2 = {
    "elements": [{"id": "c1", "type": "cylinder", "radius": 1.0}],
    "constraints": [{"type": "angle", "between": ["c1", "known_plane"], "degrees": 45.0}],
    "contacts": [
        {"element": "c1", "probe": {"type": "sphere", "center": c, "radius": 0.25}}
        for c in ([1, -1.25, 1], [2, -1.25, 2], [0.1161, 0, 1.8839])
    ],
}


def _example1_oracle() -> int:
    x, y, z = sympy.symbols("x y z")
    R = sympy.Rational
    s1 = [
        (1 - x) ** 2 + (1 - y) ** 2 + (4 - z) ** 2 - 1,
        (R(9, 4) - x) ** 2 + (1 - y) ** 2 + (3 - z) ** 2 - R(25, 16),
        z**2 - 9,
    ]
    sols1, d1 = solve_groebner([sympy.expand(e) for e in s1], [x, y, z])
    total = d1
    for c in distinct(sols1):
        if np.all(np.abs(c.imag) < 1e-6):
            cx, cy, cz = (R(round(float(v.real), 9)) for v in c)
            s2 = [
                2 * y**2 + (x - 2 - z) ** 2 - 2,
                z**2 - 9,
                (x - cx) ** 2 + (y - cy) ** 2 + (z - cz) ** 2 - 16,
            ]
            total += solve_groebner([sympy.expand(e) for e in s2], [x, y, z])[1]
    return total


def run() -> list[Result]:
    results: list[Result] = []
    p2 = problem_from_dict(EXAMPLE_2)
    t_ex2 = median_time(lambda: solve_fixture(p2), repeat=21)
    sol2 = solve_fixture(p2).to_dict()["stages"][0]

    eqs, gens = example2_paper_equations()
    polys = []
    for e in eqs:
        poly = sympy.Poly(e, *gens)
        polys.append(Polynomial(4, {m: float(c) for m, c in poly.terms()}))
    t_ours = median_time(lambda: solve_square(polys, np.random.default_rng(3)), repeat=7)
    ours = solve_square(polys, np.random.default_rng(3))
    line_groups = [[0, 1], [2, 3]]  # (x_o, y_o), (x, y): what solve_fixture uses for a line
    t_ours2 = median_time(
        lambda: solve_square(polys, np.random.default_rng(3), line_groups), repeat=7
    )
    ours2 = solve_square(polys, np.random.default_rng(3), line_groups)
    t_eig = median_time(
        lambda: solve_square_eigen(polys, np.random.default_rng(3), line_groups), repeat=15
    )
    eig = solve_square_eigen(polys, np.random.default_rng(3), line_groups)
    assert eig is not None, "the eigenvalue method did not certify Example 2"
    t_sympy = median_time(lambda: solve_groebner(eqs, gens), repeat=5)
    oracle, D = solve_groebner(eqs, gens)

    p1 = problem_from_dict(EXAMPLE_1)
    t_ex1 = median_time(lambda: solve_fixture(p1), repeat=31)
    t_ex1_sympy = median_time(_example1_oracle, repeat=3)

    results += [
        Result(
            "Example 2 solve_fixture (request -> all real solutions)",
            t_ex2 * 1e3,
            "ms",
            "sympy groebner+eig, paper eqs. 26/29/30/31",
            t_sympy * 1e3,
            "<= 10 ms",
        ),
        Result(
            f"Example 2 paper eqs., Macaulay eigenvalue method (null space {eig.paths}, "
            f"{eig.finite_paths} finite, {len(eig.roots)} distinct)",
            t_eig * 1e3,
            "ms",
            "sympy groebner+eig, same system",
            t_sympy * 1e3,
            ">= 10x faster than sympy",
        ),
        Result(
            "Example 2 paper eqs.: solutions with multiplicity / distinct / real (eigen)",
            float(eig.finite_paths),
            "count",
            "sympy: dimension of the quotient ring",
            float(D),
            f"{eig.finite_paths}/{len(eig.roots)}/{len(eig.real_roots())}"
            f" (sympy {D}/{len(distinct(oracle))}/{len(real(distinct(oracle)))})",
        ),
        Result(
            f"Example 2 paper eqs., 2-homogeneous homotopy ({ours2.paths} paths, "
            f"{ours2.finite_paths} finite, {len(ours2.roots)} distinct)",
            t_ours2 * 1e3,
            "ms",
            "sympy groebner+eig, same system",
            t_sympy * 1e3,
            ">= 10x faster than sympy",
        ),
        Result(
            f"Example 2 paper eqs., total-degree homotopy ({ours.paths} paths)",
            t_ours * 1e3,
            "ms",
            "sympy groebner+eig, same system",
            t_sympy * 1e3,
            ">= 10x faster than sympy",
        ),
        Result(
            "Example 2 solve_fixture: solutions with multiplicity / distinct / real",
            float(sol2["solutions_found"]),
            "count",
            None,
            None,
            f"{sol2['solutions_found']}/{sol2['distinct_solutions']}/{sol2['real_solutions']}"
            " (12/11/3 expected)",
        ),
        Result(
            "Example 2 paper eqs.: solutions with multiplicity (ours)",
            float(ours.finite_paths),
            "count",
            "sympy: dimension of the quotient ring",
            float(D),
            "12",
        ),
        Result(
            "Example 2 paper eqs.: distinct solutions (ours)",
            float(len(ours.roots)),
            "count",
            "sympy: distinct eigen-solutions",
            float(len(distinct(oracle))),
            "equal",
        ),
        Result(
            "Example 1 solve_fixture (two spheres)",
            t_ex1 * 1e3,
            "ms",
            "sympy groebner+eig, both stages",
            t_ex1_sympy * 1e3,
            "<= 5 ms",
        ),
    ]
    return results
