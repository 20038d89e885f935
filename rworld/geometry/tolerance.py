"""The numerical tolerances of rworld, in one place.

Lengths are in metres, angles in radians. Every comparison against a small
number in the core goes through a name defined here, so a change of policy is
one edit and a reader sees why each value was chosen.
"""

from __future__ import annotations

#: A rotation block R with max |RᵀR − I| above this is refused as not a rotation;
#: below it, R is re-orthonormalised (the contract of API.md / issue 2).
ROTATION_ORTHONORMALITY = 1e-6

#: |det R − 1| allowed before re-orthonormalisation (a reflection has det −1).
ROTATION_DETERMINANT = 1e-6

#: The last row of a homogeneous transform must be (0, 0, 0, 1) to this.
HOMOGENEOUS_ROW = 1e-9

#: Quaternions must have a norm within this of 1 before normalisation... or
#: be at least this far from zero (a zero quaternion has no rotation).
QUATERNION_MIN_NORM = 1e-9

#: Relative length below which a vector is treated as zero (a direction from it is refused).
ZERO_LENGTH = 1e-12

#: Singular-value ratio below which a geometric configuration counts as degenerate
#: (collinear points for a plane, parallel directions for a frame).
DEGENERATE_RATIO = 1e-9

#: Iterative geometric fits stop when the step is below this (metres, relative to scale).
FIT_STEP = 1e-13

#: ... or after this many iterations, raising NotConvergedError.
FIT_MAX_ITERATIONS = 200

#: Singular-value ratio (σ_k / σ_1 of the centred point cloud) below which fitted points
#: count as collinear (plane, circle) or coplanar (sphere). Larger than DEGENERATE_RATIO
#: because the scatter-matrix eigenvalues carry absolute round-off of about eps·λ1, so an
#: exactly collinear set shows a ratio near sqrt(eps) ≈ 1.5e-8, not 0: 1e-7 means a
#: spread across the line below 1e-7 of its length (100 nm over 1 m), which defines nothing.
FIT_DEGENERATE_RATIO = 1e-7

#: Points whose RMS spread about their centroid is below this (metres, relative to
#: max(1, |centroid|)) are coincident: they define no direction at all.
COINCIDENT_SPREAD = 1e-12

#: When the iterative fit's trial step fails to lower the sum of squares and the step is
#: below this (relative to the data scale), the fit sits on the round-off floor of the
#: cost: it has converged as far as float64 allows (the step can no longer reach FIT_STEP).
FIT_STAGNATION_STEP = 1e-9

#: A plane's orientation point (outside_point) nearer to the plane than this (metres,
#: relative to the data scale) cannot say which side is outside.
ORIENTATION_DISTANCE = 1e-9

#: Sine of the angle below which two directions count as parallel in an intersection
#: (line-line, line-plane, plane-plane, three planes).
PARALLEL_SINE = 1e-9

#: Frames without orientation (C1) form an intersection point from nominal features only
#: when their directions make at least this sine (≈ 0.57°): nearer to parallel, the point
#: is far away and carries the measurement errors amplified by 1/sine.
C1_MIN_SINE = 1e-2

#: Two skew lines whose nominal closest distance is below this (metres) are treated as
#: intersecting in C1 (one point, the midpoint); otherwise both closest points are used.
INTERSECTING_LINES_DISTANCE = 1e-9

#: Relative rise of a least-squares cost that is round-off, not divergence: the sum of N
#: squares near its minimum is computed to about N·eps relative; 1e-12 covers N = 10⁴·⁵
#: with margin and is far below any real increase of a diverging step.
FIT_COST_ROUNDOFF = 1e-12

#: A step below this (relative to the data scale) ends an iterative fit early when the
#: next step, predicted from the last two as size²/previous, is below FIT_STEP. The
#: prediction can be optimistic where Gauss–Newton turns from quadratic to linear
#: convergence, so it is trusted only for steps this small: the remaining error is then
#: below ~1e-11 of the scale even at a slow linear rate (0.3 pm on a 30 mm feature).
FIT_PREDICTED_STEP = 1e-11
