"""Known-answer tests of the fits on null-space reference sets (see ``nullspace.py``).

Every parameter of the fitted feature must match the least-squares answer (the
truth the set was built around) within 1e-9 (metres for positions and radii,
radians — as unit-vector differences — for directions).
"""

from __future__ import annotations

import numpy as np
import pytest

from rworld.geometry.fitting import fit_feature
from tests.reference.metrology.nullspace import CASES, Case, build

TOL = 1e-9


def _aligned(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    return a if float(a @ b) >= 0 else -a


@pytest.mark.parametrize("case", CASES, ids=[c.name for c in CASES])
def test_fit_recovers_the_least_squares_answer(case: Case) -> None:
    P, truth = build(case)
    fit = fit_feature(case.kind, P)
    f = fit.feature
    if case.kind == "plane":
        n = _aligned(f.normal, truth.normal)
        np.testing.assert_allclose(n, truth.normal, rtol=0, atol=TOL)
        c = f.offset if float(f.normal @ truth.normal) >= 0 else -f.offset
        assert abs(c - truth.offset) <= TOL
    elif case.kind == "line":
        np.testing.assert_allclose(f.direction, truth.direction, rtol=0, atol=TOL)
        assert float(f.distance(truth.point[None])[0]) <= TOL
    elif case.kind == "sphere":
        np.testing.assert_allclose(f.center, truth.center, rtol=0, atol=TOL)
        assert abs(f.radius - truth.radius) <= TOL
    elif case.kind == "cylinder":
        np.testing.assert_allclose(
            _aligned(f.direction, truth.direction), truth.direction, rtol=0, atol=TOL
        )
        np.testing.assert_allclose(f.point, truth.point, rtol=0, atol=TOL)
        assert abs(f.radius - truth.radius) <= TOL
    else:
        np.testing.assert_allclose(f.center, truth.center, rtol=0, atol=TOL)
        np.testing.assert_allclose(_aligned(f.normal, truth.normal), truth.normal, rtol=0, atol=TOL)
        assert abs(f.radius - truth.radius) <= TOL
    # the residuals are the ones the set was built with: their RMS is the noise level
    assert fit.rms == pytest.approx(case.noise, rel=1e-6)
    assert fit.n_points == case.n
