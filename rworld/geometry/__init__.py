"""Geometry of rworld: rigid transforms, feature types, fits and intersections.

Notation (followed by every module of the core)
-----------------------------------------------
- ``T_a_b`` is the pose of frame b expressed in frame a: a 4×4 homogeneous
  transform acting on column vectors, ``p_a = T_a_b @ [p_b, 1]``. Compose
  ``T_a_c = T_a_b @ T_b_c``: inner names cancel (Drake's ``X_AB`` notation).
  pytransform3d's ``A2B`` reads the other way round; translate in one adapter.
- ``p_a`` is one point, shape (3,); ``P_a`` is N points, shape (N, 3), one row
  each. Point sets are transformed with :func:`transforms.transform_points`,
  never with transposes written by hand.
- SI units inside: metres and radians. Other units only at the boundary, named.
- Quaternions are scalar-last ``[x, y, z, w]`` (SciPy ``Rotation``'s default),
  with the canonical sign ``w >= 0`` when stored or returned.
- Euler angles only at the boundary, always with an explicit sequence.
- Every small number used in a comparison lives in :mod:`rworld.geometry.tolerance`.
"""
