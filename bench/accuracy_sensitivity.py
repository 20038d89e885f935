"""The accuracy and sensitivity analysis of document 001, end of section 4.1.3.3.

Both methods of defining T from planes are compared: the orthogonal one (rotation by
SVD, translation by least squares) and the unconstrained linear least-squares T.

Accuracy analysis (as the report lists it):
  - a random translation and 3 random Euler angles give T = [R t; 0 1];
  - 5 random planes give the measured rows Q' (world frame);
  - they are transformed into the nominal rows A' = Q'·T (Appendix 1: [a] = [q]·T);
  - both methods define T from A' and Q'; compare (t_est,ij − t_ij)·10⁶ and the
    orthogonality max |RᵀR − I|.
Sensitivity analysis:
  - as above, then a relative error ε with 0.1 % ≤ ε < 1.0 % (drawn per coefficient)
    is put on Q': Q_ε = (1 + ε)·Q'; both methods again; the same comparisons.

Run: ``python -m bench.accuracy_sensitivity [trials] [seed]`` (defaults 1000, 1989).
Prints, for each analysis and method, the median and maximum over the trials of
max_ij |t_est,ij − t_ij|·10⁶ and of max |RᵀR − I|, and the smallest det R.
"""

from __future__ import annotations

import sys

import numpy as np
from scipy.spatial.transform import Rotation

from rworld.calibration.register import register_features
from rworld.geometry.features import Plane


def _trial(rng: np.random.Generator, perturb: bool) -> dict[str, tuple[float, float, float]]:
    T = np.eye(4)
    T[:3, :3] = Rotation.from_euler("ZYX", rng.uniform(-np.pi, np.pi, 3)).as_matrix()
    T[:3, 3] = rng.uniform(-1.0, 1.0, 3)
    Qrows = []
    for _ in range(5):
        n = rng.normal(size=3)
        n /= np.linalg.norm(n)
        Qrows.append(np.append(n, rng.uniform(-1.0, 1.0)))
    Qp = np.array(Qrows)  # measured planes, world frame, one row [a b c d] each
    Ap = Qp @ T  # nominal planes in the object frame (Appendix 1)
    if perturb:
        Qp = Qp * (1.0 + rng.uniform(0.001, 0.01, Qp.shape))
    pairs = [(Plane(a[:3], a[3]), Plane(q[:3], q[3])) for a, q in zip(Ap, Qp, strict=True)]
    out = {}
    for method in ("orthogonal", "unconstrained"):
        reg = register_features(pairs, oriented=True, method=method)
        err = float(np.max(np.abs(reg.pose - T))) * 1e6
        R = reg.pose[:3, :3]
        out[method] = (err, reg.orthogonality_error, float(np.linalg.det(R)))
    return out


def analyse(
    trials: int = 1000, seed: int = 1989
) -> list[tuple[str, str, float, float, float, float, float]]:
    """Rows (analysis, method, median err·1e6, max err·1e6, median ortho, max ortho, min det)."""
    rng = np.random.default_rng(seed)
    rows = []
    for name, perturb in (("accuracy", False), ("sensitivity 0.1-1 %", True)):
        results = [_trial(rng, perturb) for _ in range(trials)]
        for method in ("orthogonal", "unconstrained"):
            e = np.array([r[method][0] for r in results])
            o = np.array([r[method][1] for r in results])
            d = np.array([r[method][2] for r in results])
            rows.append(
                (
                    name,
                    method,
                    float(np.median(e)),
                    float(e.max()),
                    float(np.median(o)),
                    float(o.max()),
                    float(d.min()),
                )
            )
    return rows


def main(argv: list[str]) -> int:
    trials = int(argv[0]) if argv else 1000
    seed = int(argv[1]) if len(argv) > 1 else 1989
    print(f"document 001, 4.1.3.3: 5 random planes, random T, {trials} trials, seed {seed}")
    header = (
        f"{'analysis':<22}{'method':<15}{'median |dT|*1e6':>17}{'max |dT|*1e6':>15}"
        f"{'median |RtR-I|':>16}{'max |RtR-I|':>13}{'min det R':>11}"
    )
    print(header)
    print("-" * len(header))
    for name, method, me, xe, mo, xo, dmin in analyse(trials, seed):
        print(f"{name:<22}{method:<15}{me:>17.4g}{xe:>15.4g}{mo:>16.3g}{xo:>13.3g}{dmin:>11.6f}")
    return 0


if __name__ == "__main__":
    sys.exit(main(sys.argv[1:]))
