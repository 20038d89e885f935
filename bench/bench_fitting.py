"""Fits: time and accuracy, side by side with scikit-spatial and a plain numpy floor.

Figures (all in one run, same data for both sides):

- plane fit of 10⁶ points: ours vs the numpy one-pass floor (mean, ``P.T @ P`` minus
  the mean's outer product, ``eigh``) and vs scikit-spatial ``Plane.best_fit`` (its
  defaults are tried first; on failure ``full_matrices=False`` is used and the
  failure is reported as its own figure);
- sphere fit of 10³ and 10⁵ points (60° cap, 10 µm noise) vs ``Sphere.best_fit``;
- circle fit in 3D of 10³ and 10⁵ points (60° arc, 10 µm noise), ours only
  (scikit-spatial's ``Circle.best_fit`` takes 2D points only);
- cylinder fit of 10³ points (half cylinder, 10 µm noise) vs ``Cylinder.best_fit``;
  10⁵ points ours only (scikit-spatial tries to allocate an N×N matrix there, see
  ../shared/BASELINES.md, so it is not run);
- accuracy on null-space reference sets (``tests/reference/metrology/nullspace.py``)
  with a known least-squares answer: a 30° spherical cap and a 40° cylinder arc,
  the largest parameter error in nanometres, ours vs scikit-spatial.

Run: ``python -m bench.run fitting`` (needs the ``bench`` extra: scikit-spatial).
"""

from __future__ import annotations

import numpy as np

from bench.harness import Result, median_time
from rworld.geometry.fitting import (
    fit_circle,
    fit_cylinder,
    fit_plane,
    fit_sphere,
    perpendicular_basis,
)
from tests.reference.metrology.nullspace import Case, build_cylinder, build_sphere

try:  # the bench extra
    import skspatial.objects as sk
except ImportError:  # pragma: no cover - reported in the table instead
    sk = None


def _sphere_points(n: int, rng: np.random.Generator) -> np.ndarray:
    z = rng.uniform(np.cos(np.radians(30)), 1, n)
    phi = rng.uniform(0, 2 * np.pi, n)
    s = np.sqrt(1 - z * z)
    E = np.column_stack([s * np.cos(phi), s * np.sin(phi), z])
    return np.array([0.3, -0.2, 0.5]) + (0.025 + rng.normal(0, 1e-5, n))[:, None] * E


def _cylinder_points(n: int, rng: np.random.Generator) -> np.ndarray:
    d = np.array([1.0, 2.0, 2.0]) / 3.0
    u, v = perpendicular_basis(d)
    a = rng.uniform(0, np.pi, n)
    z = rng.uniform(-0.05, 0.05, n)
    r = 0.02 + rng.normal(0, 1e-5, n)
    return (
        np.array([0.1, 0.2, 0.3])
        + np.outer(z, d)
        + r[:, None] * (np.outer(np.cos(a), u) + np.outer(np.sin(a), v))
    )


def _floor(P: np.ndarray) -> object:
    m = P.mean(axis=0)
    S = P.T @ P - len(P) * np.outer(m, m)
    return np.linalg.eigh(S)


def _plane(rng: np.random.Generator) -> list[Result]:
    P = rng.normal(size=(10**6, 3)) * [0.5, 0.5, 1e-4] + [1.0, 2.0, 3.0]
    ours = median_time(lambda: fit_plane(P), repeat=7)
    floor = median_time(lambda: _floor(P), repeat=7)
    out = [
        Result(
            "plane fit, 1e6 points",
            ours * 1e3,
            "ms",
            "numpy one-pass floor",
            floor * 1e3,
            "<= 2x floor",
        )
    ]
    if sk is None:
        return out
    try:
        sk.Plane.best_fit(P)
        default_ok = 1.0
    except Exception as exc:  # the failure itself is the figure
        default_ok = 0.0
        print(f"scikit-spatial Plane.best_fit with defaults failed: {type(exc).__name__}: {exc}")
    out.append(
        Result(
            "scikit-spatial Plane.best_fit defaults, 1e6 points: 1 ran, 0 failed",
            default_ok,
            "flag",
        )
    )
    theirs = median_time(lambda: sk.Plane.best_fit(P, full_matrices=False), repeat=3)
    out.append(
        Result(
            "plane fit, 1e6 points",
            ours * 1e3,
            "ms",
            "scikit-spatial Plane.best_fit(full_matrices=False)",
            theirs * 1e3,
            ">= 5x faster",
        )
    )
    return out


def _sphere(rng: np.random.Generator) -> list[Result]:
    out = []
    for n, repeat in ((10**3, 50), (10**5, 7)):
        P = _sphere_points(n, rng)
        ours = median_time(lambda P=P: fit_sphere(P), repeat=repeat)
        if sk is None:
            out.append(Result(f"sphere fit, {n:.0e} points", ours * 1e3, "ms"))
            continue
        theirs = median_time(lambda P=P: sk.Sphere.best_fit(P), repeat=repeat)
        out.append(
            Result(
                f"sphere fit, {n:.0e} points",
                ours * 1e3,
                "ms",
                "scikit-spatial Sphere.best_fit",
                theirs * 1e3,
                ">= 3x faster",
            )
        )
    return out


def _circle_points(n: int, rng: np.random.Generator) -> np.ndarray:
    normal = np.array([0.3, -0.4, 0.5]) / np.linalg.norm([0.3, -0.4, 0.5])
    u, v = perpendicular_basis(normal)
    a = rng.uniform(0, np.pi / 3, n)
    r = 0.02 + rng.normal(0, 1e-5, n)
    h = rng.normal(0, 1e-5, n)
    return (
        np.array([1.0, 2.0, 3.0])
        + r[:, None] * (np.outer(np.cos(a), u) + np.outer(np.sin(a), v))
        + np.outer(h, normal)
    )


def _circle(rng: np.random.Generator) -> list[Result]:
    out = []
    for n, repeat in ((10**3, 50), (10**5, 5)):
        P = _circle_points(n, rng)
        ours = median_time(lambda P=P: fit_circle(P), repeat=repeat)
        out.append(
            Result(
                f"circle fit in 3D, {n:.0e} points, 60° arc (scikit-spatial: 2D circles only)",
                ours * 1e3,
                "ms",
            )
        )
    return out


def _cylinder(rng: np.random.Generator) -> list[Result]:
    P = _cylinder_points(10**3, rng)
    ours = median_time(lambda: fit_cylinder(P), repeat=20)
    out = []
    if sk is not None:
        theirs = median_time(lambda: sk.Cylinder.best_fit(P), repeat=3)
        out.append(
            Result(
                "cylinder fit, 1e3 points",
                ours * 1e3,
                "ms",
                "scikit-spatial Cylinder.best_fit",
                theirs * 1e3,
                ">= 3x faster",
            )
        )
    P = _cylinder_points(10**5, rng)
    ours = median_time(lambda: fit_cylinder(P), repeat=5)
    out.append(
        Result(
            "cylinder fit, 1e5 points (scikit-spatial not run: N×N allocation)",
            ours * 1e3,
            "ms",
            target=">= 3x faster than scikit-spatial (which fails)",
        )
    )
    return out


def _accuracy() -> list[Result]:
    out = []
    case = Case("sphere", 2000, 1e-5, 1.0, 30.0, 7001)
    P, truth = build_sphere(case)
    ours = fit_sphere(P).feature
    err = max(np.max(np.abs(ours.center - truth.center)), abs(ours.radius - truth.radius))
    theirs = None
    if sk is not None:
        s = sk.Sphere.best_fit(P)
        theirs = max(
            np.max(np.abs(np.asarray(s.point) - truth.center)), abs(s.radius - truth.radius)
        )
    out.append(
        Result(
            "sphere 30° cap, 2000 pts, 10 µm noise: max parameter error",
            err * 1e9,
            "nm",
            "scikit-spatial Sphere.best_fit",
            None if theirs is None else theirs * 1e9,
            "<= 1 nm",
        )
    )
    case = Case("cylinder", 2000, 1e-5, 1.0, 40.0, 7002)
    P, truth = build_cylinder(case)
    ours = fit_cylinder(P).feature
    scale = 0.05  # direction error times the half length of the data, as a length

    def cyl_error(point, direction, radius) -> float:
        direction = np.asarray(direction, dtype=float)
        direction = direction / np.linalg.norm(direction)
        if direction @ truth.direction < 0:
            direction = -direction
        q = np.asarray(point, dtype=float) - truth.point
        axis_offset = np.linalg.norm(q - (q @ truth.direction) * truth.direction)
        return float(
            max(
                axis_offset,
                np.linalg.norm(direction - truth.direction) * scale,
                abs(radius - truth.radius),
            )
        )

    err = cyl_error(ours.point, ours.direction, ours.radius)
    theirs = None
    if sk is not None:
        c = sk.Cylinder.best_fit(P)
        theirs = cyl_error(c.point, c.vector, c.radius)
    out.append(
        Result(
            "cylinder 40° arc, 2000 pts, 10 µm noise: max parameter error",
            err * 1e9,
            "nm",
            "scikit-spatial Cylinder.best_fit",
            None if theirs is None else theirs * 1e9,
            "<= 1 nm",
        )
    )
    return out


def run() -> list[Result]:
    rng = np.random.default_rng(20261214)
    return _plane(rng) + _sphere(rng) + _circle(rng) + _cylinder(rng) + _accuracy()
