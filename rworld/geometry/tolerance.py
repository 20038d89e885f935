"""The numerical tolerances of rworld, in one place.

Lengths are in metres, angles in radians. Every comparison against a small
number in the core goes through a name defined here, so a change of policy is
one edit and a reader sees why each value was chosen.
"""

from __future__ import annotations

#: A rotation block R with max |RᵀR − I| above this is refused as not a rotation;
#: below it, R is re-orthonormalised (the contract of API.md / issue 2).
ROTATION_ORTHONORMALITY = 1e-6

#: Below this max |RᵀR − I| a rotation is orthonormal to round-off (a few ulp):
#: snapping it would change nothing that matters, so it is kept as given.
ROTATION_ROUNDOFF = 1e-15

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

#: Relative asymmetry (and negative eigenvalue) allowed in a link's inertia tensor,
#: relative to its largest entry: data typed from tables to 9-10 digits pass, a
#: transposed or mistyped off-diagonal term does not.
INERTIA_SYMMETRY = 1e-9

#: The scale below which an inertia tensor counts as zero (a massless link, kg·m²),
#: so the relative checks above never divide by zero.
INERTIA_FLOOR = 1e-300

#: Added to |R_ij| in the separating-axis test of two oriented boxes (Ericsson,
#: Real-Time Collision Detection, 4.4.1): with parallel edges their cross product is
#: near zero and round-off alone could report a separation. It widens each box by
#: about 1e-12 of its size: touching boxes count as touching, not apart.
SAT_PARALLEL = 1e-12

#: A direction whose norm is within this of 1 is a unit vector to round-off and is kept
#: as given (normalising it again would change its last bits on every round trip).
UNIT_ROUNDOFF = 1e-15
