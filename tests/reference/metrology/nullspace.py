"""Reference data sets for the fits, built by the null-space method.

The method of ISO 10360-6 and NIST's Algorithm Testing System: start from an exact
feature (the *truth*) and foot points on it; choose residuals that are orthogonal
to the columns of the fit's Jacobian at the truth, and displace each foot point by
its residual along the feature's normal space. The gradient of the sum of squares,
2 Jᵀr, is then zero at the truth, so the truth *is* the least-squares answer (for
residuals small against the feature's curvature radius, the only stationary point
nearby). The data sets are therefore known-answer tests of the least-squares
solution itself, not only of noise-free recovery.

The Jacobians here are written independently of :mod:`rworld.geometry.fitting`
(from the geometry of each feature, in a parametrisation of its own):

- plane: residual along n; Jacobian columns 1, and the in-plane coordinates s, t of
  the foot points (shift and two tilts);
- line: two residual components along u, v ⟂ d; columns (1, t) for each;
- sphere: radial residual; columns the unit radial vectors and 1 (independent of the
  residual size, so one projection is exact);
- cylinder: radial residual from the axis; columns the radial unit vector's u and v
  components, those times the axial coordinate, and 1 (also residual-independent);
- circle: two residual components (height h above the plane, in-plane radial ρ − R)
  per point; its Jacobian depends on the residuals, so it is formed by central
  differences of the circle's distance components and the projection is iterated
  until ‖Jᵀr‖ is at round-off (five rounds reach it).

Every set is produced from a seeded ``numpy.random.default_rng``; ``build(kind, ...)``
returns ``(points (N, 3), truth feature)``. ``CASES`` lists the sets the reference
tests run: 4 to 20,000 points, noise 1e-6 to 1e-4 m, offsets up to 100 m from the
origin, partial arcs (60° circle arc, 30° spherical cap, quarter and 40° cylinders).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from scipy.spatial.transform import Rotation

from rworld.geometry.features import Circle, Cylinder, Line, Plane, Sphere

Array = np.ndarray


@dataclass(frozen=True)
class Case:
    kind: str
    n: int
    noise: float  # RMS of the residuals, metres
    offset: float  # distance of the feature from the origin, metres
    extent: float  # angular extent in degrees (arc, cap aperture), or 0 for full/n.a.
    seed: int

    @property
    def name(self) -> str:
        return f"{self.kind}-n{self.n}-noise{self.noise:g}-off{self.offset:g}-ext{self.extent:g}"


def _frame(rng: np.random.Generator) -> tuple[Array, Array, Array]:
    R = Rotation.random(random_state=rng.integers(2**31)).as_matrix()
    return R[:, 0], R[:, 1], R[:, 2]


def _origin(rng: np.random.Generator, offset: float) -> Array:
    d = rng.normal(size=3)
    return offset * d / np.linalg.norm(d)


def _null_project(J: Array, e: Array) -> Array:
    """e minus its least-squares projection onto the column space of J."""
    Qm, _ = np.linalg.qr(J)
    return e - Qm @ (Qm.T @ e)


def _scaled(r: Array, noise: float, per_point: int = 1) -> Array:
    n_pts = len(r) // per_point
    return r * (noise / np.sqrt(np.sum(r * r) / n_pts))


def build_plane(case: Case) -> tuple[Array, Plane]:
    rng = np.random.default_rng(case.seed)
    u, v, n = _frame(rng)
    x0 = _origin(rng, case.offset)
    s, t = rng.uniform(-0.1, 0.1, size=(2, case.n))
    J = np.column_stack([np.ones(case.n), s, t])
    r = _scaled(_null_project(J, rng.normal(size=case.n)), case.noise)
    P = x0 + np.outer(s, u) + np.outer(t, v) + np.outer(r, n)
    return P, Plane.from_point_normal(x0, n)


def build_line(case: Case) -> tuple[Array, Line]:
    rng = np.random.default_rng(case.seed)
    u, v, d = _frame(rng)
    x0 = _origin(rng, case.offset)
    t = np.sort(rng.uniform(-0.2, 0.2, size=case.n))  # first -> last runs along +d
    J = np.column_stack([np.ones(case.n), t])
    a = _scaled(_null_project(J, rng.normal(size=case.n)), case.noise / np.sqrt(2))
    b = _scaled(_null_project(J, rng.normal(size=case.n)), case.noise / np.sqrt(2))
    P = x0 + np.outer(t, d) + np.outer(a, u) + np.outer(b, v)
    return P, Line(x0, d)


def build_sphere(case: Case) -> tuple[Array, Sphere]:
    rng = np.random.default_rng(case.seed)
    u, v, w = _frame(rng)
    c = _origin(rng, case.offset)
    R = 0.025
    half = np.radians(case.extent / 2.0) if case.extent else np.pi
    # uniform on the cap of polar half-angle `half` about w
    z = rng.uniform(np.cos(half), 1.0, size=case.n)
    phi = rng.uniform(0.0, 2 * np.pi, size=case.n)
    s = np.sqrt(1 - z * z)
    E = np.outer(s * np.cos(phi), u) + np.outer(s * np.sin(phi), v) + np.outer(z, w)
    J = np.column_stack([E, np.ones(case.n)])
    r = _scaled(_null_project(J, rng.normal(size=case.n)), case.noise)
    P = c + (R + r)[:, None] * E
    return P, Sphere(c, R)


def build_cylinder(case: Case) -> tuple[Array, Cylinder]:
    rng = np.random.default_rng(case.seed)
    u, v, a = _frame(rng)
    x0 = _origin(rng, case.offset)
    R = 0.02
    ext = np.radians(case.extent) if case.extent else 2 * np.pi
    theta = rng.uniform(0.0, ext, size=case.n)
    z = rng.uniform(-0.05, 0.05, size=case.n)
    cu, cv = np.cos(theta), np.sin(theta)
    J = np.column_stack([cu, cv, z * cu, z * cv, np.ones(case.n)])
    r = _scaled(_null_project(J, rng.normal(size=case.n)), case.noise)
    E = np.outer(cu, u) + np.outer(cv, v)
    P = x0 + np.outer(z, a) + (R + r)[:, None] * E
    # the canonical axis point: nearest the centroid of the points
    cyl = Cylinder(x0, a, R)
    return P, Cylinder(cyl.axis.project(P.mean(axis=0)), a, R)


def _circle_components(params: Array, P: Array, frame: tuple[Array, Array, Array]) -> Array:
    """(h_i, ρ_i − R) for params (c (3), tilt_u, tilt_v, R) about the base frame."""
    u, v, n = frame
    c = params[:3]
    nn = n + params[3] * u + params[4] * v
    nn = nn / np.linalg.norm(nn)
    Q = P - c
    h = Q @ nn
    rho = np.linalg.norm(Q - np.outer(h, nn), axis=1)
    return np.concatenate([h, rho - params[5]])


def build_circle(case: Case) -> tuple[Array, Circle]:
    rng = np.random.default_rng(case.seed)
    frame = _frame(rng)
    u, v, n = frame
    c = _origin(rng, case.offset)
    R = 0.03
    ext = np.radians(case.extent) if case.extent else 2 * np.pi
    theta = np.sort(rng.uniform(0.0, ext, size=case.n))
    E = np.outer(np.cos(theta), u) + np.outer(np.sin(theta), v)
    foot = c + R * E
    e0 = rng.normal(size=2 * case.n)
    truth = np.concatenate([c, [0.0, 0.0, R]])
    r = np.zeros(2 * case.n)
    for _ in range(6):
        P = foot + np.outer(r[: case.n], n) + r[case.n :, None] * E
        step = 1e-6
        J = np.empty((2 * case.n, 6))
        for k in range(6):
            dp = np.zeros(6)
            dp[k] = step * (R if k in (0, 1, 2, 5) else 1.0)
            J[:, k] = (
                _circle_components(truth + dp, P, frame) - _circle_components(truth - dp, P, frame)
            ) / (2 * dp[k])
        base = r if np.any(r) else e0
        r = _scaled(_null_project(J, base), case.noise, per_point=2)
    P = foot + np.outer(r[: case.n], n) + r[case.n :, None] * E
    return P, Circle(c, n, R)


BUILDERS = {
    "plane": build_plane,
    "line": build_line,
    "sphere": build_sphere,
    "cylinder": build_cylinder,
    "circle": build_circle,
}


def build(case: Case) -> tuple[Array, object]:
    return BUILDERS[case.kind](case)


def _cases() -> list[Case]:
    cases = []
    seed = 1000
    grid = {
        "plane": [(4, 0), (50, 0), (20000, 0)],
        "line": [(4, 0), (50, 0), (20000, 0)],
        "sphere": [(8, 0), (200, 30), (2000, 30), (20000, 60), (500, 0)],
        "cylinder": [(10, 0), (200, 90), (2000, 40), (20000, 90), (500, 0)],
        "circle": [(5, 0), (100, 60), (2000, 60), (20000, 120)],
    }
    for kind, shapes in grid.items():
        for n, ext in shapes:
            for noise in (1e-6, 1e-4):
                for offset in (0.0, 100.0):
                    seed += 1
                    cases.append(Case(kind, n, noise, offset, float(ext), seed))
    return cases


CASES = _cases()
