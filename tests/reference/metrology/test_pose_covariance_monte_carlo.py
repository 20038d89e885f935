"""The 6×6 pose covariance of a registration against a Monte Carlo (JCGM 101 style).

A block like the object of document 001, section 6 (0.2 × 0.1 × 0.05 m, a slanted
chamfer), with two edge lines and two probed corner points, is placed at a known
pose in the world. Each repetition probes every feature with 10 µm of isotropic
noise, fits it (``fit_plane``, ``fit_line``, ``fit_point``, each with its covariance
from its residuals), and registers the frame with orientation (C2: planes, lines and
points) and without (C1: intersection points), passing the fits so that their
covariances are propagated to the pose. Over 500 seeded repetitions the scatter of
the pose errors (rotation vector of R R_trueᵀ in the world frame, t − t_true) must
match the mean reported covariance within 10 %: each standard deviation, and the
Frobenius norm (raw, and with both matrices scaled by the reported standard
deviations, unit-free, so radians and metres mix fairly).

With 500 repetitions a standard deviation is estimated to about 3 % (1σ), so 10 % is
a three-sigma bound. The Frobenius *distance* between the two matrices cannot be held
to 10 % at that size: sampling alone puts it near 0.1 (``_sampling_floor``), so it is
held to 1.5 times that floor. (Run offline with 4,000 repetitions, every standard
deviation agreed within 1.5 % and the scaled distance was 0.02-0.03.) The run prints
the figures (pytest -s).
"""

from __future__ import annotations

import numpy as np
import pytest
from scipy.spatial.transform import Rotation

from rworld.calibration.register import register_features
from rworld.geometry.features import Feature, Line, Plane, Point
from rworld.geometry.fitting import FitResult, fit_line, fit_plane, fit_point, perpendicular_basis

NOISE = 10e-6  # m, each coordinate of each probe point
REPEATS = 500

T_WORLD_OBJECT = np.eye(4)
T_WORLD_OBJECT[:3, :3] = Rotation.from_euler("ZYX", [31.0, -7.0, 4.0], degrees=True).as_matrix()
T_WORLD_OBJECT[:3, 3] = [1.2, -0.4, 0.85]

PLANES = {
    "bottom": (Plane([0, 0, -1], 0.0), [0.1, 0.05, 0.0]),
    "side x": (Plane([1, 0, 0], -0.2), [0.2, 0.05, 0.025]),
    "top": (Plane([0, 0, 1], -0.05), [0.1, 0.05, 0.05]),
    "side y": (Plane([0, -1, 0], 0.0), [0.1, 0.0, 0.025]),
    "chamfer": (Plane.from_point_normal([0.0, 0.1, 0.03], [-1, 1, 1]), [0.0, 0.1, 0.03]),
}
LINES = {
    "top edge": Line([0.1, 0.1, 0.05], [1, 0, 0]),
    "vertical edge": Line([0.2, 0.0, 0.025], [0, 0, 1]),
}
POINTS = {"corner": Point([0.2, 0.1, 0.0]), "dimple": Point([0.05, 0.02, 0.05])}

C2_FEATURES = ("bottom", "side x", "side y", "top edge", "corner", "dimple")
C1_FEATURES = ("bottom", "side x", "top", "side y", "chamfer", "top edge", "vertical edge")


def _measure(name: str, rng: np.random.Generator) -> tuple[Feature, FitResult]:
    """Probe feature ``name`` on the true object in the world; fit it (with orientation)."""
    T = T_WORLD_OBJECT
    if name in PLANES:
        nominal, centre = PLANES[name]
        world = nominal.transformed(T)
        c = T[:3, :3] @ np.asarray(centre) + T[:3, 3]
        u, v = perpendicular_basis(world.normal)
        s, t = rng.uniform(-0.02, 0.02, (2, 16))
        on = c + np.outer(s, u) + np.outer(t, v)
        P = on + rng.normal(0.0, NOISE, on.shape)
        return nominal, fit_plane(P, outside_point=c + 0.01 * world.normal)
    if name in LINES:
        nominal = LINES[name]
        world = nominal.transformed(T)
        s = np.linspace(-0.02, 0.02, 10)
        on = world.point + np.outer(s, world.direction)
        return nominal, fit_line(on + rng.normal(0.0, NOISE, on.shape))
    nominal = POINTS[name]
    c = T[:3, :3] @ nominal.center + T[:3, 3]
    return nominal, fit_point(c + rng.normal(0.0, NOISE, (5, 3)))


def _pose_error(pose: np.ndarray) -> np.ndarray:
    dR = pose[:3, :3] @ T_WORLD_OBJECT[:3, :3].T
    return np.concatenate(
        [Rotation.from_matrix(dR).as_rotvec(), pose[:3, 3] - T_WORLD_OBJECT[:3, 3]]
    )


def _monte_carlo(names: tuple[str, ...], oriented: bool, seed: int) -> dict[str, np.ndarray]:
    rng = np.random.default_rng(seed)
    errors, reported, residual_based = [], [], []
    for _ in range(REPEATS):
        fits = [_measure(name, rng) for name in names]
        reg = register_features(fits, oriented=oriented)  # (nominal, FitResult) pairs
        assert reg.covariance_source == "features"
        errors.append(_pose_error(reg.pose))
        reported.append(reg.covariance)
        plain = register_features([(n, f.feature) for n, f in fits], oriented=oriented)
        residual_based.append(plain.covariance)
    observed = np.cov(np.array(errors).T)
    return {
        "observed": observed,
        "reported": np.mean(reported, axis=0),
        "residual_based": np.mean(residual_based, axis=0),
        "errors": np.array(errors),
    }


def _scaled(C: np.ndarray, reported: np.ndarray) -> np.ndarray:
    """C divided by the reported standard deviations (unit-free: rad and m mix fairly)."""
    s = 1.0 / np.sqrt(np.diag(reported))
    return C * np.outer(s, s)


def _sampling_floor(C: np.ndarray, n: int) -> float:
    """Expected |S − C|_F / |C|_F of a sample covariance S of n Gaussian draws.

    E|S − C|²_F = (tr(C²) + (tr C)²)/(n − 1) for the unbiased S: the Frobenius
    distance that sampling alone produces (about 0.1 for a 6×6 at n = 500).
    """
    return float(np.sqrt((np.trace(C @ C) + np.trace(C) ** 2) / (n - 1)) / np.linalg.norm(C))


@pytest.mark.parametrize(
    ("names", "oriented", "seed"), [(C2_FEATURES, True, 501), (C1_FEATURES, False, 502)]
)
def test_pose_covariance_matches_monte_carlo(
    names: tuple[str, ...], oriented: bool, seed: int
) -> None:
    mc = _monte_carlo(names, oriented, seed)
    reported, observed = mc["reported"], mc["observed"]
    sd_reported = np.sqrt(np.diag(reported))
    sd_observed = np.sqrt(np.diag(observed))
    sd_residual = np.sqrt(np.diag(mc["residual_based"]))
    ratio = sd_reported / sd_observed
    A, B = _scaled(reported, reported), _scaled(observed, reported)
    norm_ratio = float(np.linalg.norm(reported) / np.linalg.norm(observed))
    scaled_norm_ratio = float(np.linalg.norm(A) / np.linalg.norm(B))
    distance = float(np.linalg.norm(A - B) / np.linalg.norm(A))
    floor = _sampling_floor(A, REPEATS)
    label = "C2" if oriented else "C1"
    print(f"\n{label} pose covariance, {REPEATS} repetitions, {NOISE * 1e6:g} µm noise")
    print("  param   reported sd      observed sd      ratio   residual-based sd (ratio)")
    for k, name in enumerate(("rot_x", "rot_y", "rot_z", "t_x", "t_y", "t_z")):
        unit = "µrad" if k < 3 else "µm"
        print(
            f"  {name:6s} {sd_reported[k] * 1e6:9.3f} {unit:4s} {sd_observed[k] * 1e6:9.3f} "
            f"{unit:4s}  {ratio[k]:6.3f}   {sd_residual[k] * 1e6:9.3f} "
            f"({sd_residual[k] / sd_observed[k]:.3f})"
        )
    print(
        f"  Frobenius norm reported/observed: {norm_ratio:.4f} (raw), "
        f"{scaled_norm_ratio:.4f} (scaled); |C_rep - C_obs|_F / |C_rep|_F scaled: "
        f"{distance:.4f}, sampling floor {floor:.4f}"
    )
    np.testing.assert_allclose(ratio, 1.0, atol=0.10)
    assert abs(norm_ratio - 1.0) <= 0.10
    assert abs(scaled_norm_ratio - 1.0) <= 0.10
    # element by element the two agree as closely as 500 draws can tell
    assert distance <= 1.5 * floor
    # the first-order estimator is unbiased: mean error within 4 standard errors of zero
    bias = np.abs(mc["errors"].mean(axis=0)) / (sd_observed / np.sqrt(REPEATS))
    assert np.all(bias < 4.0)
