"""Frames from features: ``T_world_object`` from nominal and measured features.

Document 001, section 4. Each pair holds one feature's nominal equation in the
object frame and its measured equation in the world frame (planes, lines, points).

- **C2, with orientation** (``oriented=True``), ``method='orthogonal'``: the rotation
  from the direction correspondences (plane normals, line directions, and the
  centred point positions) by the SVD of M = Σ qᵢ aᵢ'ᵀ in the Kabsch/Umeyama form,
  with the reflection case handled (R = U diag(1, 1, det UVᵀ) Vᵀ); this is the
  solution 4.1.3.1 derives with Lagrange multipliers. The translation then solves the
  stacked linear equations (plane offsets, line perpendicular offsets, point
  positions) by SVD least squares (``numpy.linalg.lstsq``), never the normal equations
  (4.1.3.2). In the rotation, unit normals and directions weigh 1 and centred
  point positions their length in metres (a point set spread over 1 m counts about
  as much as one plane). Two lines are handled directly (two directions give R; their four
  perpendicular equations give t), which is what the three planes of 4.1.4 encode.
- **C1, without orientation** (``oriented=False``): intersection points are formed
  from the features (4.2: given points; closest points of two lines — both ends of
  the common perpendicular when the nominal lines are skew, the midpoint when they
  intersect; line–plane points; three-plane points), then a point registration.
  Which intersections are formed is decided on the nominal geometry, so nominal and
  measured points correspond one to one.
- ``method='unconstrained'``: the linear least-squares T of 4.1.3.3 without the
  orthogonality constraint, kept for comparison: plane rows ``[n c]·T = [n' c']``,
  point rows ``T·[p', 1] = p``; lines enter as planes containing them (4.1.4/4.1.5).
  The 12 entries of T's upper 3×4 block are solved by SVD least squares; the last
  row is fixed to (0, 0, 0, 1).

Degenerate or insufficient information is decided from singular values against
``tolerance.DEGENERATE_RATIO`` and refused with a :class:`DegenerateGeometryError`
(or :class:`UnderdeterminedError`) that says what is missing.
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from dataclasses import dataclass
from itertools import combinations
from typing import Any

import numpy as np
from numpy.typing import NDArray

from rworld.errors import DegenerateGeometryError, InvalidGeometryError, UnderdeterminedError
from rworld.geometry import tolerance
from rworld.geometry.features import Feature, Line, Plane, Point, feature_from_dict
from rworld.geometry.fitting import COVARIANCE_PARAMETERS, FitResult, perpendicular_basis
from rworld.geometry.intersect import (
    line_line_closest_points,
    line_plane_intersection,
    three_planes_intersection,
)
from rworld.geometry.transforms import (
    matrix_rows,
    nearest_rotation,
    orthonormality_error,
    quaternion_from_rotation,
)

Array = NDArray[np.float64]

METHODS = ("orthogonal", "unconstrained")

#: A pair given to the registration: ``(nominal, measured)``, or with the measured
#: feature's parameter covariance ``(nominal, measured, covariance)``; ``measured`` may
#: be a :class:`~rworld.geometry.fitting.FitResult` (its covariance is then used).
FeaturePair = tuple[Feature, Any] | tuple[Feature, Any, Any]

#: Parametrisation of :attr:`Registration.covariance` for the orthogonal method.
POSE_COVARIANCE_PARAMETERS = ("rot_x", "rot_y", "rot_z", "t_x", "t_y", "t_z")


@dataclass(frozen=True, eq=False)
class Registration:
    """A frame from features.

    Attributes
    ----------
    pose : ndarray, shape (4, 4)
        ``T_world_object``. For ``method='unconstrained'`` the rotation block is the
        raw linear solution, not exactly orthonormal (see ``orthogonality_error``);
        derive a quaternion from ``nearest_rotation(pose[:3, :3])`` if one is needed.
    rms : float
        sqrt(mean(residuals²)), metres.
    residuals : ndarray, shape (K,)
        Positional misfit after registration, metres, one per entry of
        ``residual_labels``: with orientation one per pair (plane: signed offset
        difference c(T·nominal) − c(measured); line: distance of the transformed
        nominal line point to the measured line; point: distance); without
        orientation one per intersection point (distance). For ``unconstrained`` the
        norm of each pair's equation residual (plane rows mix unit normals and
        metres).
    angular_residuals : tuple of (float or None)
        With orientation, per pair: the angle (rad) between the transformed nominal
        direction and the measured one; None for point pairs and without orientation.
    residual_labels : tuple of str
    orthogonality_error : float
        max |RᵀR − I| of the returned rotation block.
    covariance : ndarray or None
        Orthogonal method: 6×6 covariance of the pose in the parametrisation
        ``POSE_COVARIANCE_PARAMETERS``: R ← exp([δθ]×) R (a small rotation vector δθ
        in radians, expressed in the world frame) and t ← t + δt (metres).

        When every measured feature carries its parameter covariance (a pair
        ``(nominal, measured, covariance)`` or a ``FitResult`` as ``measured``), those
        covariances (independent between features) are propagated to first order
        through the solve as computed: C2 through the Kabsch rotation and the
        least-squares translation (implicit differentiation of both), C1 through the
        intersection points (analytic derivatives) and the point registration
        (``covariance_source='features'``; checked against 500 Monte Carlo repeats
        within 10 %). Otherwise it is estimated as σ̂² (JᵀJ)⁻¹ from all residual rows
        (direction rows dimensionless, the rest metres, one common σ̂² = SSR/(rows −
        6)): a rough figure only, off by up to a factor 2 per component
        (``covariance_source='residuals'``). Unconstrained: 12×12 covariance of the
        entries of T[:3, :] row-major, from its residuals. None without redundancy.
    method, oriented, n_pairs, n_points
        What was asked; ``n_points`` is the number of intersection points for C1.
    covariance_source : {'features', 'residuals'} or None
        Where ``covariance`` came from (None when there is none).
    """

    pose: Array
    rms: float
    residuals: Array
    angular_residuals: tuple[float | None, ...]
    residual_labels: tuple[str, ...]
    orthogonality_error: float
    covariance: Array | None
    method: str
    oriented: bool
    n_pairs: int
    n_points: int = 0
    covariance_source: str | None = None

    def to_dict(self) -> dict[str, Any]:
        """JSON-ready body of ``POST /geometry/register``.

        ``pose`` holds ``matrix`` (row-major 4×4 as computed), ``position`` and
        ``quaternion`` ([x, y, z, w], w >= 0; for the unconstrained method that of the
        nearest rotation, since the raw block is not one); then ``rms``,
        ``residuals``, ``angular_residuals``, ``residual_labels``,
        ``orthogonality_error``, ``covariance`` (+ ``covariance_parameters``),
        ``method``, ``oriented``, ``n_pairs``, ``n_points``.
        """
        R = self.pose[:3, :3]
        if self.method != "orthogonal":
            R = nearest_rotation(R)
        params = (
            list(POSE_COVARIANCE_PARAMETERS)
            if self.method == "orthogonal"
            else [f"T{i}{j}" for i in range(3) for j in range(4)]
        )
        return {
            "pose": {
                "matrix": matrix_rows(self.pose),
                "position": [float(x) for x in self.pose[:3, 3]],
                "quaternion": [float(x) for x in quaternion_from_rotation(R)],
            },
            "rms": self.rms,
            "residuals": [float(x) for x in self.residuals],
            "angular_residuals": list(self.angular_residuals),
            "residual_labels": list(self.residual_labels),
            "orthogonality_error": self.orthogonality_error,
            "covariance": None if self.covariance is None else self.covariance.tolist(),
            "covariance_parameters": params,
            "method": self.method,
            "oriented": self.oriented,
            "n_pairs": self.n_pairs,
            "n_points": self.n_points,
            "covariance_source": self.covariance_source,
        }


# --------------------------------------------------------------------------- helpers


def _skew(v: Array) -> Array:
    return np.array([[0.0, -v[2], v[1]], [v[2], 0.0, -v[0]], [-v[1], v[0], 0.0]])


def _angle(a: Array, b: Array) -> float:
    return float(np.arctan2(np.linalg.norm(np.cross(a, b)), a @ b))


def kabsch(A: Array, Q: Array, weights: Array | None = None) -> tuple[Array, Array]:
    """The rotation R minimising Σ wᵢ |R aᵢ − qᵢ|² (Kabsch/Umeyama, reflection handled).

    Parameters
    ----------
    A, Q : ndarray, shape (N, 3)
        Nominal vectors aᵢ (object frame) and measured ones qᵢ (world frame).
    weights : ndarray, shape (N,), optional

    Returns
    -------
    R : ndarray, shape (3, 3)
        A proper rotation (det +1).
    singular_values : ndarray, shape (3,)
        Of M = Σ wᵢ qᵢ aᵢᵀ, descending; σ₂/σ₁ ≈ 0 means R is not determined.
    """
    w = np.ones(len(A)) if weights is None else np.asarray(weights, dtype=float)
    M = (Q * w[:, None]).T @ A
    U, S, Vt = np.linalg.svd(M)
    D = np.diag([1.0, 1.0, float(np.sign(np.linalg.det(U @ Vt))) or 1.0])
    return U @ D @ Vt, S


def _pose(R: Array, t: Array) -> Array:
    T = np.eye(4)
    T[:3, :3] = R
    T[:3, 3] = t
    return T


#: Number of canonical parameters of a measured feature's covariance, by kind (the
#: order of ``rworld.geometry.fitting.COVARIANCE_PARAMETERS``: plane normal, offset;
#: line point, direction; point centre).
FEATURE_PARAMETERS = {"plane": 4, "line": 6, "point": 3}


def _feature_covariance(value: Any, kind: str, i: int) -> Array:
    p = FEATURE_PARAMETERS[kind]
    try:
        C = np.asarray(value, dtype=float)
    except (TypeError, ValueError) as exc:
        raise InvalidGeometryError(f"pair {i}: covariance must be numbers: {exc}") from exc
    if C.shape != (p, p):
        raise InvalidGeometryError(
            f"pair {i}: the covariance of a {kind} is {p}×{p} (its canonical parameters "
            f"{', '.join(COVARIANCE_PARAMETERS[kind])}), got shape {C.shape}"
        )
    if not np.all(np.isfinite(C)):
        raise InvalidGeometryError(f"pair {i}: covariance contains NaN or infinite values")
    scale = max(float(np.max(np.abs(C))), np.finfo(float).tiny)
    if float(np.max(np.abs(C - C.T))) > tolerance.COVARIANCE_SYMMETRY * scale or np.any(
        np.diag(C) < 0.0
    ):
        raise InvalidGeometryError(
            f"pair {i}: covariance must be symmetric with a non-negative diagonal"
        )
    return 0.5 * (C + C.T)


def _parse_pairs(
    pairs: Sequence[Any],
) -> tuple[list[tuple[Feature, Feature]], list[Array | None]]:
    """(nominal, measured) pairs and each measured feature's covariance (or None).

    A pair is ``(nominal, measured)`` or ``(nominal, measured, covariance)``; the
    measured element may be a :class:`~rworld.geometry.fitting.FitResult`, whose
    feature and covariance are used (an explicit third element wins).
    """
    out: list[tuple[Feature, Feature]] = []
    covs: list[Array | None] = []
    for i, pair in enumerate(pairs):
        try:
            items = tuple(pair)
        except TypeError:
            items = ()
        if len(items) not in (2, 3):
            raise InvalidGeometryError(
                f"pair {i} must be (nominal, measured) or (nominal, measured, covariance)"
            )
        nominal, measured = items[0], items[1]
        cov: Any = items[2] if len(items) == 3 else None
        if isinstance(measured, FitResult):
            if cov is None:
                cov = measured.covariance
            measured = measured.feature
        if not isinstance(nominal, (Plane, Line, Point)) or type(nominal) is not type(measured):
            raise InvalidGeometryError(
                f"pair {i}: frames are registered from plane, line or point pairs of one kind, "
                f"got {getattr(nominal, 'kind', type(nominal).__name__)} / "
                f"{getattr(measured, 'kind', type(measured).__name__)}"
            )
        out.append((nominal, measured))
        covs.append(None if cov is None else _feature_covariance(cov, nominal.kind, i))
    if not out:
        raise UnderdeterminedError(
            "no feature pairs given; a frame needs e.g. 3 planes, 2 lines or 3 points"
        )
    return out, covs


def _check_pairs(pairs: Sequence[Any]) -> list[tuple[Feature, Feature]]:
    return _parse_pairs(pairs)[0]


def _counts(pairs: Sequence[tuple[Feature, Feature]]) -> str:
    kinds = [p[0].kind for p in pairs]
    return ", ".join(
        f"{kinds.count(k)} {k}{'s' if kinds.count(k) != 1 else ''}"
        for k in ("plane", "line", "point")
        if k in kinds
    )


# --------------------------------------------------------------------------- C2 orthogonal


def _rotation_oriented(pairs: list[tuple[Feature, Feature]]) -> Array:
    A, Q = [], []
    nominal_points = [p[0].center for p in pairs if isinstance(p[0], Point)]
    measured_points = [p[1].center for p in pairs if isinstance(p[1], Point)]
    for nominal, measured in pairs:
        if isinstance(nominal, Plane):
            A.append(nominal.normal)
            Q.append(measured.normal)  # type: ignore[union-attr]
        elif isinstance(nominal, Line):
            A.append(nominal.direction)
            Q.append(measured.direction)  # type: ignore[union-attr]
    if len(nominal_points) >= 2:
        Pn = np.array(nominal_points)
        Pm = np.array(measured_points)
        A.extend(Pn - Pn.mean(axis=0))
        Q.extend(Pm - Pm.mean(axis=0))
    if not A:
        raise UnderdeterminedError(
            f"{_counts(pairs)} give no direction to fix the rotation; add planes, lines or "
            "points (3 non-collinear points, 2 non-parallel lines or 3 planes)"
        )
    R, S = kabsch(np.array(A), np.array(Q))
    if S[1] <= tolerance.DEGENERATE_RATIO * S[0]:
        raise DegenerateGeometryError(
            f"the rotation is not determined by {_counts(pairs)}: all their directions are "
            "parallel (one plane, parallel planes, parallel lines, collinear points); add a "
            "plane or line in another direction, or a point off the line",
            missing="rotation about the common direction",
        )
    return R


def _translation_rows(
    pairs: list[tuple[Feature, Feature]], R: Array
) -> tuple[Array, Array, list[int]]:
    rows, rhs, owner = [], [], []
    for i, (nominal, measured) in enumerate(pairs):
        if isinstance(nominal, Plane):
            a = R @ nominal.normal
            rows.append(a)
            rhs.append(nominal.offset - measured.offset)  # type: ignore[union-attr]
            owner.append(i)
        elif isinstance(nominal, Line):
            u, v = perpendicular_basis(measured.direction)  # type: ignore[union-attr]
            x = R @ nominal.point
            for e in (u, v):
                rows.append(e)
                rhs.append(float(e @ (measured.point - x)))  # type: ignore[union-attr]
                owner.append(i)
        else:
            x = R @ nominal.center  # type: ignore[union-attr]
            for k in range(3):
                rows.append(np.eye(3)[k])
                rhs.append(float(measured.center[k] - x[k]))  # type: ignore[union-attr]
                owner.append(i)
    return np.array(rows), np.array(rhs), owner


def _solve_translation(pairs: list[tuple[Feature, Feature]], R: Array) -> Array:
    A, b, _ = _translation_rows(pairs, R)
    _, S, Vt = np.linalg.svd(A, full_matrices=False)
    if len(S) < 3 or S[-1] <= tolerance.DEGENERATE_RATIO * S[0]:
        free = Vt[-1] if len(S) == 3 else np.cross(Vt[0], Vt[1]) if len(S) == 2 else None
        where = f" along {np.round(free, 6).tolist()} (world frame)" if free is not None else ""
        raise DegenerateGeometryError(
            f"the translation is not determined{where} by {_counts(pairs)} (e.g. 2 planes, "
            "or a line parallel to the only plane); add a plane whose normal, or a line or "
            "point, fixes that direction",
            missing="translation",
        )
    return np.asarray(np.linalg.lstsq(A, b, rcond=None)[0], dtype=float)


def _pose_covariance(
    pairs: list[tuple[Feature, Feature]], R: Array, t: Array, point_rows_only: bool = False
) -> tuple[Array | None, float]:
    J_rows: list[Array] = []
    r_rows: list[float] = []
    for nominal, measured in pairs:
        if isinstance(nominal, (Plane, Line)) and not point_rows_only:
            a = R @ (nominal.normal if isinstance(nominal, Plane) else nominal.direction)
            q = measured.normal if isinstance(measured, Plane) else measured.direction  # type: ignore[union-attr]
            J_rows.extend(np.hstack([-_skew(a), np.zeros((3, 3))]))
            r_rows.extend(a - q)
        if isinstance(nominal, Plane):
            a = R @ nominal.normal
            J_rows.append(np.concatenate([-np.cross(a, t), -a]))
            r_rows.append(float(nominal.offset - a @ t - measured.offset))  # type: ignore[union-attr]
        elif isinstance(nominal, Line):
            x = R @ nominal.point
            for e in perpendicular_basis(measured.direction):  # type: ignore[union-attr]
                J_rows.append(np.concatenate([np.cross(x, e), e]))
                r_rows.append(float(e @ (x + t - measured.point)))  # type: ignore[union-attr]
        else:
            x = R @ nominal.center  # type: ignore[union-attr]
            J_rows.extend(np.hstack([-_skew(x), np.eye(3)]))
            r_rows.extend(x + t - measured.center)  # type: ignore[union-attr]
    J = np.array(J_rows)
    r = np.array(r_rows)
    ssr = float(r @ r)
    dof = len(r) - 6
    if dof <= 0:
        return None, ssr
    JtJ = J.T @ J
    if np.linalg.cond(JtJ) > 1.0 / tolerance.DEGENERATE_RATIO**2:
        return None, ssr
    cov = (ssr / dof) * np.linalg.inv(JtJ)
    return 0.5 * (cov + cov.T), ssr


# --------------------------------------------------------------------------- propagation


def _feature_parameters(f: Feature) -> Array:
    """The canonical parameter vector of a plane, line or point (fit covariance order)."""
    if isinstance(f, Plane):
        return np.append(f.normal, f.offset)
    if isinstance(f, Line):
        return np.concatenate([f.point, f.direction])
    return np.array(f.center, dtype=float)  # type: ignore[union-attr]


def _feature_from_parameters(kind: str, y: Array) -> Feature:
    if kind == "plane":
        return Plane(y[:3], float(y[3]))
    if kind == "line":
        return Line(y[:3], y[3:])
    return Point(y)


def _offsets(pairs: list[tuple[Feature, Feature]]) -> tuple[list[int], int]:
    offsets, n = [], 0
    for nominal, _ in pairs:
        offsets.append(n)
        n += FEATURE_PARAMETERS[nominal.kind]
    return offsets, n


def _rotation_jacobian(a: Array, q: Array, dq: Array) -> Array:
    """dθ/dy of the Kabsch rotation maximising Σ qₖ·(R aₖ), by implicit differentiation.

    ``a`` (K, 3) the rotated nominal vectors R aₖ, ``q`` (K, 3) the measured ones,
    ``dq`` (K, 3, m) their derivatives with respect to the measured parameters y.
    The optimum satisfies Σ âₖ × qₖ = 0; with R ← exp([δθ]×) R that gives
    (Σ (âₖ·qₖ) I − âₖ qₖᵀ) δθ = Σ âₖ × δqₖ.
    """
    K = np.einsum("ki,ki->", a, q) * np.eye(3) - a.T @ q
    G = np.zeros((3, dq.shape[2]))
    for ak, dqk in zip(a, dq, strict=True):
        G += _skew(ak) @ dqk
    return np.asarray(np.linalg.solve(K, G), dtype=float)


def _block_diagonal(covs: list[Array | None], n: int) -> Array:
    S = np.zeros((n, n))
    k = 0
    for C in covs:
        assert C is not None
        m = len(C)
        S[k : k + m, k : k + m] = C
        k += m
    return S


def _propagate(L: Array, covs: list[Array | None]) -> Array:
    cov = L @ _block_diagonal(covs, L.shape[1]) @ L.T
    return np.asarray(0.5 * (cov + cov.T), dtype=float)


def _pose_jacobian_oriented(pairs: list[tuple[Feature, Feature]], R: Array, t: Array) -> Array:
    """d(δθ, δt)/dy (6, m) of the C2 solve with respect to the measured parameters y.

    First order through both steps as computed: the Kabsch rotation (directions and
    centred points), then the least-squares translation, whose normal equations
    Σ aₖ(aₖ·t − bₖ) = 0 are differentiated implicitly in t, in the rotation (through
    the rotated nominal normals and points) and in the measured offsets, points and
    line directions (through the projector I − d dᵀ of each line's two rows).
    """
    offsets, m = _offsets(pairs)
    I3 = np.eye(3)
    A, Q, dQ = [], [], []
    for (nominal, measured), k in zip(pairs, offsets, strict=True):
        if isinstance(nominal, (Plane, Line)):
            plane = isinstance(nominal, Plane)
            A.append(R @ (nominal.normal if plane else nominal.direction))  # type: ignore[union-attr]
            Q.append(measured.normal if plane else measured.direction)  # type: ignore[union-attr]
            d = np.zeros((3, m))
            # the measured unit vector moves only across itself (normalisation)
            tangent = I3 - np.outer(Q[-1], Q[-1])
            if plane:
                d[:, k : k + 3] = tangent
            else:
                d[:, k + 3 : k + 6] = tangent
            dQ.append(d)
    points = [i for i, (n, _) in enumerate(pairs) if isinstance(n, Point)]
    if len(points) >= 2:
        Pn = np.array([pairs[i][0].center for i in points])  # type: ignore[union-attr]
        Pm = np.array([pairs[i][1].center for i in points])  # type: ignore[union-attr]
        mean_d = np.zeros((3, m))
        for i in points:
            mean_d[:, offsets[i] : offsets[i] + 3] += I3 / len(points)
        for j, i in enumerate(points):
            A.append(R @ (Pn[j] - Pn.mean(axis=0)))
            Q.append(Pm[j] - Pm.mean(axis=0))
            d = -mean_d.copy()
            d[:, offsets[i] : offsets[i] + 3] += I3
            dQ.append(d)
    L_rot = _rotation_jacobian(np.array(A), np.array(Q), np.array(dQ))
    M = np.zeros((3, 3))
    C_rot = np.zeros((3, 3))
    C_y = np.zeros((3, m))
    for (nominal, measured), k in zip(pairs, offsets, strict=True):
        if isinstance(nominal, Plane):
            a = R @ nominal.normal
            s = float(a @ t) - (nominal.offset - measured.offset)  # type: ignore[union-attr]
            M += np.outer(a, a)
            C_rot += -s * _skew(a) + np.outer(a, np.cross(a, t))
            C_y[:, k + 3] += a
            # Plane(n, c) divides c by |n|: a change of n along itself rescales c
            C_y[:, k : k + 3] -= measured.offset * np.outer(a, measured.normal)  # type: ignore[union-attr]
        elif isinstance(nominal, Line):
            d = measured.direction  # type: ignore[union-attr]
            P = I3 - np.outer(d, d)
            x = R @ nominal.point
            w = t + x - measured.point  # type: ignore[union-attr]
            M += P
            C_rot -= P @ _skew(x)
            C_y[:, k : k + 3] -= P
            C_y[:, k + 3 : k + 6] -= (float(d @ w) * I3 + np.outer(d, w)) @ P
        else:
            x = R @ nominal.center  # type: ignore[union-attr]
            M += I3
            C_rot -= _skew(x)
            C_y[:, k : k + 3] -= I3
    L_t = -np.linalg.solve(M, C_rot @ L_rot + C_y)
    return np.vstack([L_rot, L_t])


def _intersection_derivatives(op: str, features: Sequence[Feature]) -> list[Array]:
    """d(measured intersection point)/d(parameters) (3, p) of each feature taking part.

    Parameters in the fit covariance order (plane: normal, offset; line: point,
    direction; point: centre). Analytic; every one is unchanged by the normalisation
    of a normal or direction (a change of n or d along itself moves nothing), so a
    covariance with a radial part propagates as through the features' constructors.
    """
    I3 = np.eye(3)
    if op == "point":
        return [I3]
    if op == "planes":
        N = np.array([f.normal for f in features])  # type: ignore[union-attr]
        x = _measured_intersection(op, features)
        Ninv = np.linalg.inv(N)
        # N x = −c: δx = −N⁻¹ (δN x + δc), row m of δN is δn_m
        return [np.hstack([-np.outer(Ninv[:, m], x), -Ninv[:, m : m + 1]]) for m in range(3)]
    if op == "line_plane":
        line, plane = features
        d, n = line.direction, plane.normal  # type: ignore[union-attr]
        p, c = line.point, plane.offset  # type: ignore[union-attr]
        g = float(n @ d)
        f = float(n @ p) + c
        x = p - d * (f / g)
        A = I3 - np.outer(d, n) / g
        return [np.hstack([A, -(f / g) * A]), np.hstack([-np.outer(d, x) / g, -d[:, None] / g])]
    # two lines: closest points a1 = p1 + s d1, a2 = p2 + t d2 with (a1 − a2)·d1 = 0 and
    # (a1 − a2)·d2 = 0, differentiated implicitly in (s, t)
    l1, l2 = features
    p1, d1, p2, d2 = l1.point, l1.direction, l2.point, l2.direction  # type: ignore[union-attr]
    b1, b2 = line_line_closest_points(l1, l2)  # type: ignore[arg-type]
    s = float((b1 - p1) @ d1)
    t = float((b2 - p2) @ d2)
    w = b1 - b2
    bb = float(d1 @ d2)
    # dF/d(p1, d1, p2, d2), F = (F1, F2)
    dF = np.zeros((2, 12))
    dF[0, 0:3], dF[0, 3:6], dF[0, 6:9], dF[0, 9:12] = d1, w + s * d1, -d1, -t * d1
    dF[1, 0:3], dF[1, 3:6], dF[1, 6:9], dF[1, 9:12] = d2, s * d2, -d2, w - t * d2
    dst = -np.linalg.solve(np.array([[1.0, -bb], [bb, -1.0]]), dF)  # d(s, t)/dy
    da1 = np.outer(d1, dst[0])
    da1[:, 0:3] += I3
    da1[:, 3:6] += s * I3
    da2 = np.outer(d2, dst[1])
    da2[:, 6:9] += I3
    da2[:, 9:12] += t * I3
    for D in (da1, da2):  # directions move only across themselves
        D[:, 3:6] = D[:, 3:6] @ (I3 - np.outer(d1, d1))
        D[:, 9:12] = D[:, 9:12] @ (I3 - np.outer(d2, d2))
    full = 0.5 * (da1 + da2) if op == "lines_mid" else da1 if op == "lines_1" else da2
    return [full[:, :6], full[:, 6:]]


def _intersection_jacobian(
    pairs: list[tuple[Feature, Feature]],
    plan: list[tuple[str, tuple[int, ...], Array, str]],
) -> Array:
    """d(measured intersection points)/dy (3K, m) of the C1 plan, analytic."""
    offsets, m = _offsets(pairs)
    J = np.zeros((3 * len(plan), m))
    for e, (op, idx, _, _) in enumerate(plan):
        parts = _intersection_derivatives(op, [pairs[i][1] for i in idx])
        for i, D in zip(idx, parts, strict=True):
            J[3 * e : 3 * e + 3, offsets[i] : offsets[i] + D.shape[1]] += D
    return J


def _intersection_jacobian_numeric(
    pairs: list[tuple[Feature, Feature]],
    plan: list[tuple[str, tuple[int, ...], Array, str]],
) -> Array:
    """:func:`_intersection_jacobian` by central differences (the check of the analytic one)."""
    offsets, m = _offsets(pairs)
    J = np.zeros((3 * len(plan), m))
    measured = [f for _, f in pairs]
    for e, (op, idx, _, _) in enumerate(plan):
        for pos, i in enumerate(idx):
            y = _feature_parameters(measured[i])
            kind = measured[i].kind
            for k in range(len(y)):
                h = tolerance.INTERSECTION_DIFFERENCE_STEP * max(1.0, abs(float(y[k])))
                values = []
                for sign in (1.0, -1.0):
                    yk = y.copy()
                    yk[k] += sign * h
                    feats = [measured[j] for j in idx]
                    feats[pos] = _feature_from_parameters(kind, yk)
                    values.append(_measured_intersection(op, feats))
                J[3 * e : 3 * e + 3, offsets[i] + k] = (values[0] - values[1]) / (2.0 * h)
    return J


def _pose_jacobian_points(Pn: Array, Pm: Array, R: Array, J_points: Array) -> Array:
    """d(δθ, δt)/dy (6, m) of the point registration (Kabsch on centred points)."""
    K = len(Pn)
    dX = J_points.reshape(K, 3, -1)
    mean_d = dX.mean(axis=0)
    cn = Pn.mean(axis=0)
    L_rot = _rotation_jacobian((Pn - cn) @ R.T, Pm - Pm.mean(axis=0), dX - mean_d)
    L_t = mean_d + _skew(R @ cn) @ L_rot
    return np.vstack([L_rot, L_t])


def _pair_residuals(
    pairs: list[tuple[Feature, Feature]], R: Array, t: Array
) -> tuple[Array, tuple[float | None, ...], tuple[str, ...]]:
    res: list[float] = []
    ang: list[float | None] = []
    labels: list[str] = []
    for i, (nominal, measured) in enumerate(pairs):
        labels.append(f"pair {i} ({nominal.kind})")
        if isinstance(nominal, Plane):
            a = R @ nominal.normal
            res.append(nominal.offset - float(a @ t) - measured.offset)  # type: ignore[union-attr]
            ang.append(_angle(a, measured.normal))  # type: ignore[union-attr]
        elif isinstance(nominal, Line):
            res.append(float(measured.distance((R @ nominal.point + t)[None])[0]))  # type: ignore[union-attr]
            ang.append(_angle(R @ nominal.direction, measured.direction))  # type: ignore[union-attr]
        else:
            res.append(float(np.linalg.norm(R @ nominal.center + t - measured.center)))  # type: ignore[union-attr]
            ang.append(None)
    return np.array(res), tuple(ang), tuple(labels)


def _result(
    R: Array,
    t: Array,
    residuals: Array,
    angular: tuple[float | None, ...],
    labels: tuple[str, ...],
    covariance: Array | None,
    method: str,
    oriented: bool,
    n_pairs: int,
    n_points: int = 0,
    covariance_source: str = "residuals",
) -> Registration:
    return Registration(
        pose=_pose(R, t),
        rms=float(np.sqrt(np.mean(residuals**2))) if len(residuals) else 0.0,
        residuals=residuals,
        angular_residuals=angular,
        residual_labels=labels,
        orthogonality_error=orthonormality_error(R),
        covariance=covariance,
        method=method,
        oriented=oriented,
        n_pairs=n_pairs,
        n_points=n_points,
        covariance_source=covariance_source if covariance is not None else None,
    )


def register_oriented(pairs: Sequence[FeaturePair]) -> Registration:
    """C2: ``T_world_object`` from oriented planes, lines and points (orthogonal method).

    Parameters
    ----------
    pairs : sequence of (nominal, measured)
        Nominal features in the object frame, measured ones in the world frame, of
        the same kind (:class:`Plane`, :class:`Line` or :class:`Point`); normals and
        directions signed consistently (measured with orientation, section 4).

    Raises
    ------
    DegenerateGeometryError
        The directions are all parallel (rotation undetermined) or the offsets leave
        a direction of translation free.
    UnderdeterminedError
        No direction at all (a single point).
    """
    pairs, covs = _parse_pairs(pairs)
    R = _rotation_oriented(pairs)
    t = _solve_translation(pairs, R)
    residuals, angular, labels = _pair_residuals(pairs, R, t)
    if all(c is not None for c in covs):
        cov: Array | None = _propagate(_pose_jacobian_oriented(pairs, R, t), covs)
        source = "features"
    else:
        cov, _ = _pose_covariance(pairs, R, t)
        source = "residuals"
    return _result(R, t, residuals, angular, labels, cov, "orthogonal", True, len(pairs), 0, source)


# --------------------------------------------------------------------------- C1


def _intersection_plan(
    nominals: Sequence[Feature],
) -> list[tuple[str, tuple[int, ...], Array, str]]:
    """Which intersection points C1 forms, decided on the nominal features only.

    Each entry is (operation, pair indices, nominal point, label); the measured point
    is the same operation on the measured features (:func:`_measured_intersection`).
    """
    plan: list[tuple[str, tuple[int, ...], Array, str]] = []
    planes = [i for i, f in enumerate(nominals) if isinstance(f, Plane)]
    lines = [i for i, f in enumerate(nominals) if isinstance(f, Line)]
    for i, n in enumerate(nominals):
        if isinstance(n, Point):
            plan.append(("point", (i,), n.center, f"point {i}"))
    for i, j in combinations(lines, 2):
        li, lj = nominals[i], nominals[j]
        sine = float(np.linalg.norm(np.cross(li.direction, lj.direction)))  # type: ignore[union-attr]
        if sine < tolerance.C1_MIN_SINE:
            continue
        a1, a2 = line_line_closest_points(li, lj)  # type: ignore[arg-type]
        if float(np.linalg.norm(a1 - a2)) <= tolerance.INTERSECTING_LINES_DISTANCE:
            plan.append(("lines_mid", (i, j), 0.5 * (a1 + a2), f"line {i} x line {j}"))
        else:
            plan.append(("lines_1", (i, j), a1, f"line {i} nearest line {j}"))
            plan.append(("lines_2", (i, j), a2, f"line {j} nearest line {i}"))
    for i in lines:
        for j in planes:
            li, pj = nominals[i], nominals[j]
            if abs(float(li.direction @ pj.normal)) < tolerance.C1_MIN_SINE:  # type: ignore[union-attr]
                continue
            plan.append(
                ("line_plane", (i, j), line_plane_intersection(li, pj), f"line {i} x plane {j}")  # type: ignore[arg-type]
            )
    for i, j, k in combinations(planes, 3):
        N = np.vstack([nominals[x].normal for x in (i, j, k)])  # type: ignore[union-attr]
        if abs(float(np.linalg.det(N))) < tolerance.C1_MIN_SINE:
            continue
        x = three_planes_intersection(*(nominals[x] for x in (i, j, k)))  # type: ignore[arg-type]
        plan.append(("planes", (i, j, k), x, f"planes {i}, {j}, {k}"))
    return plan


def _measured_intersection(op: str, features: Sequence[Feature]) -> Array:
    """The intersection point ``op`` of :func:`_intersection_plan` on ``features``."""
    if op == "point":
        return features[0].center  # type: ignore[union-attr]
    if op.startswith("lines"):
        b1, b2 = line_line_closest_points(*features)  # type: ignore[arg-type]
        return 0.5 * (b1 + b2) if op == "lines_mid" else b1 if op == "lines_1" else b2
    if op == "line_plane":
        return line_plane_intersection(*features)  # type: ignore[arg-type]
    return three_planes_intersection(*features)  # type: ignore[arg-type]


def intersection_points(
    pairs: Sequence[Any],
) -> tuple[Array, Array, tuple[str, ...]]:
    """Corresponding nominal and measured points from features without orientation (4.2).

    Formed: each point pair; for each two lines, their closest points (one midpoint
    when the nominal lines intersect, to ``INTERSECTING_LINES_DISTANCE``, else both
    ends of the common perpendicular); each line with each plane; each three planes.
    An intersection is formed only when the nominal features make an angle with
    sine at least ``tolerance.C1_MIN_SINE`` (for three planes: |det(n1, n2, n3)|).

    Returns
    -------
    nominal : ndarray, shape (K, 3)
        Object frame, metres.
    measured : ndarray, shape (K, 3)
        World frame, metres.
    labels : tuple of str
        Which features each point came from.
    """
    pairs = _check_pairs(pairs)
    plan = _intersection_plan([n for n, _ in pairs])
    nom = [x for _, _, x, _ in plan]
    mea = [_measured_intersection(op, [pairs[i][1] for i in idx]) for op, idx, _, _ in plan]
    labels = tuple(label for *_, label in plan)
    return np.array(nom).reshape(-1, 3), np.array(mea).reshape(-1, 3), labels


def register_points(nominal: Array, measured: Array) -> tuple[Array, Array]:
    """Rigid (R, t) minimising Σ |R pᵢ' + t − pᵢ|² (Kabsch on centred points).

    Raises
    ------
    UnderdeterminedError
        Fewer than 3 points.
    DegenerateGeometryError
        Collinear (or coincident) points.
    """
    nominal = np.asarray(nominal, dtype=float)
    measured = np.asarray(measured, dtype=float)
    if len(nominal) < 3:
        raise UnderdeterminedError(
            f"only {len(nominal)} point(s); a frame from points needs at least 3 non-collinear"
        )
    cn, cm = nominal.mean(axis=0), measured.mean(axis=0)
    R, S = kabsch(nominal - cn, measured - cm)
    if S[1] <= tolerance.DEGENERATE_RATIO * S[0]:
        raise DegenerateGeometryError(
            f"the {len(nominal)} points are collinear, so the rotation about their line is "
            "not determined; add a point off the line"
        )
    return R, cm - R @ cn


def register_unoriented(pairs: Sequence[FeaturePair]) -> Registration:
    """C1: ``T_world_object`` without orientation, via intersection points (4.2).

    Raises
    ------
    UnderdeterminedError
        Fewer than 3 intersection points can be formed.
    DegenerateGeometryError
        The intersection points are collinear.
    """
    pairs, covs = _parse_pairs(pairs)
    plan = _intersection_plan([n for n, _ in pairs])
    Pn = np.array([x for _, _, x, _ in plan]).reshape(-1, 3)
    Pm = np.array(
        [_measured_intersection(op, [pairs[i][1] for i in idx]) for op, idx, _, _ in plan]
    ).reshape(-1, 3)
    labels = tuple(label for *_, label in plan)
    if len(Pn) < 3:
        raise UnderdeterminedError(
            f"{_counts(pairs)} yield only {len(Pn)} intersection point(s); without "
            "orientation a frame needs 3 non-collinear ones: e.g. 4 planes in general "
            "position, 2 skew lines and a third line, or 3 points",
            missing="intersection points",
        )
    R, t = register_points(Pn, Pm)
    residuals = np.linalg.norm(Pn @ R.T + t - Pm, axis=1)
    if all(c is not None for c in covs):
        L = _pose_jacobian_points(Pn, Pm, R, _intersection_jacobian(pairs, plan))
        cov: Array | None = _propagate(L, covs)
        source = "features"
    else:
        point_pairs = [(Point(a), Point(b)) for a, b in zip(Pn, Pm, strict=True)]
        cov, _ = _pose_covariance(point_pairs, R, t)  # type: ignore[arg-type]
        source = "residuals"
    return _result(
        R,
        t,
        residuals,
        (None,) * len(labels),
        labels,
        cov,
        "orthogonal",
        False,
        len(pairs),
        len(Pn),
        source,
    )


# --------------------------------------------------------------------------- unconstrained


def _planes_from_lines(
    pairs: list[tuple[Feature, Feature]],
) -> list[tuple[Plane, Plane, str]]:
    """Planes containing each line (4.1.4/4.1.5), rigidly consistent nominal/measured.

    For a line with direction d and each other line or plane with direction e not
    parallel to it: the plane through the line with normal m1 = d × e / |d × e|, and
    the one with normal d × m1 (both contain the line).
    """
    out = []
    for i, (nl, ml) in enumerate(pairs):
        if not isinstance(nl, Line):
            continue
        for j, (no, mo) in enumerate(pairs):
            if j == i or isinstance(no, Point):
                continue
            en = no.normal if isinstance(no, Plane) else no.direction  # type: ignore[union-attr]
            em = mo.normal if isinstance(mo, Plane) else mo.direction  # type: ignore[union-attr]
            cn = np.cross(nl.direction, en)
            if float(np.linalg.norm(cn)) < tolerance.C1_MIN_SINE:
                continue
            cm = np.cross(ml.direction, em)  # type: ignore[union-attr]
            for fn, fm, tag in (
                (cn, cm, "parallel"),
                (np.cross(nl.direction, cn), np.cross(ml.direction, cm), "normal"),  # type: ignore[union-attr]
            ):
                out.append(
                    (
                        Plane.from_point_normal(nl.point, fn),
                        Plane.from_point_normal(ml.point, fm),  # type: ignore[union-attr]
                        f"line {i} plane {tag} to {j}",
                    )
                )
    return out


def register_unconstrained(pairs: Sequence[FeaturePair], oriented: bool = True) -> Registration:
    """The linear least-squares T of 4.1.3.3, without the orthogonality constraint.

    Unknowns: the 12 entries of T[:3, :]. A plane pair gives the 4 equations
    ``[n c]_world · T = [n' c']_object`` (Appendix 1), a point pair the 3 equations
    ``T · [p', 1] = p``; lines enter as planes containing them. Without orientation
    the intersection points of :func:`intersection_points` are used. Solved by SVD
    least squares.

    Raises
    ------
    UnderdeterminedError
        The equations do not fix all 12 entries (fewer than 3 planes with independent
        normals, 2 non-parallel lines or 4 non-coplanar points). With the last row of T
        fixed, 3 such planes already fix T (the report's 16-unknown form needs 4).
    """
    pairs = _check_pairs(pairs)
    groups: list[tuple[str, Feature, Feature]] = []
    if oriented:
        groups += [
            (f"pair {i} ({n.kind})", n, m)
            for i, (n, m) in enumerate(pairs)
            if not isinstance(n, Line)
        ]
        groups += [(lab, n, m) for n, m, lab in _planes_from_lines(pairs)]
    else:
        Pn, Pm, labels = intersection_points(pairs)
        groups += [(lab, Point(a), Point(b)) for lab, a, b in zip(labels, Pn, Pm, strict=True)]
    rows, rhs, owner = [], [], []
    for g, (_, n, m) in enumerate(groups):
        if isinstance(n, Plane):
            q = np.append(m.normal, m.offset)  # type: ignore[union-attr]
            a = np.append(n.normal, n.offset)
            for k in range(4):  # column k of T: Σ_j q_j T[j, k] = a_k (T[3] = 0 0 0 1)
                row = np.zeros(12)
                row[k::4][:3] = q[:3]
                rows.append(row)
                rhs.append(a[k] - (q[3] if k == 3 else 0.0))
                owner.append(g)
        else:
            ph = np.append(n.center, 1.0)  # type: ignore[union-attr]
            for j in range(3):
                row = np.zeros(12)
                row[4 * j : 4 * j + 4] = ph
                rows.append(row)
                rhs.append(float(m.center[j]))  # type: ignore[union-attr]
                owner.append(g)
    if not rows:
        raise UnderdeterminedError(f"{_counts(pairs)} give no equations for T")
    A, b = np.array(rows), np.array(rhs)
    S = np.linalg.svd(A, compute_uv=False)
    if len(S) < 12 or S[-1] <= tolerance.DEGENERATE_RATIO * S[0]:
        rank = int(np.count_nonzero(S / S[0] > tolerance.DEGENERATE_RATIO))
        raise UnderdeterminedError(
            f"the unconstrained method cannot fix the 12 entries of T from {_counts(pairs)} "
            f"(rank {rank} of 12): it needs at "
            "least 3 planes with independent normals, 2 non-parallel lines or 4 non-coplanar "
            "points; use method 'orthogonal'",
            missing="equations for T",
        )
    x = np.linalg.lstsq(A, b, rcond=None)[0]
    T = np.eye(4)
    T[:3, :] = x.reshape(3, 4)
    e = A @ x - b
    owner_arr = np.array(owner)
    residuals = np.array([float(np.linalg.norm(e[owner_arr == g])) for g in range(len(groups))])
    dof = len(b) - 12
    cov: Array | None = None
    if dof > 0:
        raw = (float(e @ e) / dof) * np.linalg.inv(A.T @ A)
        cov = np.asarray(0.5 * (raw + raw.T), dtype=float)
    return Registration(
        pose=T,
        rms=float(np.sqrt(np.mean(residuals**2))),
        residuals=residuals,
        angular_residuals=(None,) * len(groups),
        residual_labels=tuple(g[0] for g in groups),
        orthogonality_error=orthonormality_error(T[:3, :3]),
        covariance=cov,
        method="unconstrained",
        oriented=oriented,
        n_pairs=len(pairs),
        n_points=0 if oriented else len(groups),
        covariance_source=None if cov is None else "residuals",
    )


def pairs_from_dicts(pairs: Sequence[Mapping[str, Any]]) -> list[FeaturePair]:
    """(nominal, measured) features from the request body's ``pairs``.

    Each item is ``{"kind": "plane" | "line" | "point", "nominal": {...},
    "measured": {...}}`` with canonical geometry (API.md), and optionally the measured
    feature's parameter covariance: ``"covariance"`` in the item, or in ``measured``
    (so the body of ``POST /geometry/fit`` can be passed as ``measured`` unchanged).
    A pair with a covariance comes back as ``(nominal, measured, covariance)``.

    Raises
    ------
    InvalidGeometryError
        A missing field, an unsupported kind, invalid geometry or covariance (with the
        pair index).
    """
    out: list[FeaturePair] = []
    for i, item in enumerate(pairs):
        if not isinstance(item, Mapping) or not {"kind", "nominal", "measured"} <= item.keys():
            raise InvalidGeometryError(f"pair {i} needs 'kind', 'nominal' and 'measured'")
        kind = item["kind"]
        if kind not in ("plane", "line", "point"):
            raise InvalidGeometryError(
                f"pair {i}: frames are registered from planes, lines and points, not {kind!r}"
            )
        try:
            nominal = feature_from_dict(kind, item["nominal"])
            measured = feature_from_dict(kind, item["measured"])
        except InvalidGeometryError as exc:
            raise InvalidGeometryError(f"pair {i}: {exc.message}") from exc
        cov = item.get("covariance")
        if cov is None and isinstance(item["measured"], Mapping):
            cov = item["measured"].get("covariance")
        if cov is None:
            out.append((nominal, measured))
        else:
            out.append((nominal, measured, _feature_covariance(cov, kind, i)))
    return out


def register_features(
    pairs: Sequence[FeaturePair],
    oriented: bool = True,
    method: str = "orthogonal",
) -> Registration:
    """``T_world_object`` from (nominal, measured) feature pairs.

    What ``POST /api/v1/geometry/register`` calls.

    Parameters
    ----------
    pairs : sequence of (nominal, measured) or (nominal, measured, covariance)
        :class:`Plane`, :class:`Line` or :class:`Point` pairs; nominal in the object
        frame, measured in the world frame (metres). ``measured`` may be the
        :class:`~rworld.geometry.fitting.FitResult` of its fit. The optional
        covariance is that of the measured feature's canonical parameters
        (``fitting.COVARIANCE_PARAMETERS``: plane 4×4 (normal, offset), line 6×6
        (point, direction), point 3×3), as ``FitResult.covariance`` holds it; when
        every pair has one, the pose covariance is propagated from them (see
        :attr:`Registration.covariance`), else estimated from the residuals.
    oriented : bool
        True for condition type C2 (signed normals/directions used), False for C1
        (intersection points).
    method : {'orthogonal', 'unconstrained'}

    Raises
    ------
    InvalidGeometryError
        Unknown method, pairs of different or unsupported kinds.
    DegenerateGeometryError, UnderdeterminedError
        Too little or degenerate information, with what is missing.
    """
    if method not in METHODS:
        raise InvalidGeometryError(f"method must be one of {list(METHODS)}, got {method!r}")
    if method == "unconstrained":
        return register_unconstrained(pairs, oriented)
    return register_oriented(pairs) if oriented else register_unoriented(pairs)
