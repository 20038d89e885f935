"""The oracle of the fixture solver: sympy Gröbner basis + eigenvalues of a multiplication matrix.

Used by the reference tests (an independent solver on exact rational coefficients)
and by ``bench/bench_fixture.py`` (the baseline of BASELINES.md). Not part of the
core: sympy is a development dependency only.
"""

from __future__ import annotations

from collections.abc import Sequence
from fractions import Fraction

import numpy as np
import sympy


def rational(x: float | int | Fraction | sympy.Rational) -> sympy.Rational:
    """A float as the decimal rational it prints as (so 0.1161 is 1161/10000)."""
    if isinstance(x, sympy.Rational):
        return x
    if isinstance(x, Fraction):
        return sympy.Rational(x.numerator, x.denominator)
    return sympy.Rational(repr(float(x))) if isinstance(x, float) else sympy.Rational(x)


def _standard_monomials(leading: list[tuple[int, ...]], n: int) -> list[tuple[int, ...]]:
    """Monomials divisible by no leading monomial (finite for a zero-dimensional ideal)."""

    def divisible(m: tuple[int, ...]) -> bool:
        return any(all(a >= b for a, b in zip(m, lm, strict=True)) for lm in leading)

    out: list[tuple[int, ...]] = []
    frontier = [(0,) * n]
    seen = set(frontier)
    while frontier:
        m = frontier.pop()
        if divisible(m):
            continue
        out.append(m)
        for i in range(n):
            nm = tuple(m[j] + (j == i) for j in range(n))
            if nm not in seen and sum(nm) <= 60:
                seen.add(nm)
                frontier.append(nm)
    return sorted(out, key=lambda m: (sum(m), m))


def solve_groebner(
    polys: Sequence[sympy.Expr], gens: Sequence[sympy.Symbol], seed: int = 0
) -> tuple[np.ndarray, int]:
    """All complex solutions of a zero-dimensional system, by the eigenvalue method.

    Returns the solutions (one row per eigenvector, shape (D, n), complex: D is the
    number of solutions counted with multiplicity) and D.
    """
    n = len(gens)
    G = sympy.groebner(list(polys), *gens, order="grevlex", domain="QQ")
    if G.exprs == [1]:
        return np.zeros((0, n), dtype=complex), 0
    leading = [sympy.Poly(g, *gens).monoms(order="grevlex")[0] for g in G.exprs]
    basis = _standard_monomials(leading, n)
    D = len(basis)
    index = {m: k for k, m in enumerate(basis)}
    rng = np.random.default_rng(seed)
    weights = [sympy.Rational(int(k), 97) for k in rng.integers(1, 97, size=n)]
    form = sum(w * g for w, g in zip(weights, gens, strict=True))

    def coords(expr: sympy.Expr) -> np.ndarray:
        _, rem = G.reduce(sympy.expand(expr))
        v = np.zeros(D, dtype=complex)
        for mono, c in sympy.Poly(rem, *gens).terms():
            v[index[mono]] = complex(c)
        return v

    monomial_exprs = [sympy.prod([g**k for g, k in zip(gens, m, strict=True)]) for m in basis]
    M = np.array([coords(form * m) for m in monomial_exprs])  # row k: l·m_k in the basis
    # M acts on coefficient vectors as rows: l·m_k = Σ_j M[k, j] m_j. Evaluating at a root p,
    # the vector v = (m_j(p)) satisfies M v = l(p) v.
    _, vecs = np.linalg.eig(M)
    one = index[(0,) * n]
    var_coords = [coords(g) for g in gens]
    sols = []
    for k in range(D):
        v = vecs[:, k] / vecs[one, k]
        sols.append([vc @ v for vc in var_coords])
    return np.array(sols, dtype=complex), D


def distinct(sols: np.ndarray, tol: float = 1e-5) -> list[np.ndarray]:
    """Cluster solutions closer than ``tol`` (relative), one representative each."""
    out: list[np.ndarray] = []
    for s in sols:
        if not any(np.linalg.norm(s - t) < tol * (1 + np.linalg.norm(t)) for t in out):
            out.append(s)
    return out


def real(sols: Sequence[np.ndarray], tol: float = 1e-6) -> list[np.ndarray]:
    """The real ones among ``sols`` (imaginary parts below ``tol``, relative)."""
    return [s.real for s in sols if np.all(np.abs(s.imag) < tol * (1 + np.abs(s)))]


def example2_paper_equations() -> tuple[list[sympy.Expr], list[sympy.Symbol]]:
    """Document 000's eqs. 26, 29, 30, 31 with their printed (decimal) coefficients."""
    xo, yo, x, y = sympy.symbols("x_o y_o x y")
    R = sympy.Rational
    e26 = (
        2 * x
        - x**2
        + 2 * xo
        - 2 * x * xo
        - xo**2
        - R("2.5") * y
        - R("2.5") * x * y
        + R("2.5") * x * xo * y
        - R("0.4375") * y**2
        + 2 * xo * y**2
        - xo**2 * y**2
        - R("2.5") * yo
        - R("2.5") * x**2 * yo
        - 2 * y * yo
        - 2 * x * y * yo
        + 2 * x * xo * y * yo
        - yo**2
        - x**2 * yo**2
        - 1
    )
    e29 = (
        6 * x
        - 3 * x**2
        + 2 * xo
        - 2 * x * xo
        - R("2.5") * y
        - R("2.5") * x * y
        - 6 * y**2
        + 2 * xo * y**2
        - 2 * y * yo
        - 2 * x * y * yo
        - 3
    )
    e30 = (
        -R("1.5625") * x
        - R("0.9865") * x**2
        - R("1.7678") * xo
        - R("1.7678") * x * xo
        + R("2.5") * y
        + R("2.5") * x * y
        - R("2.5") * x * xo * y
        - R("1.5625") * y**2
        - R("1.7678") * xo * y**2
        + R("2.5") * x**2 * yo
        + R("2.5") * yo
        - R("1.7678") * y * yo
        + R("1.7678") * x * y * yo
        + R("2.5490")
    )
    e31 = x**2 + y**2 - 1
    return [e26, e29, e30, e31], [xo, yo, x, y]
