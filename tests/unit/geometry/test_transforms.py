import numpy as np
import pytest
from scipy.spatial.transform import Rotation

from rworld.errors import InvalidGeometryError
from rworld.geometry import transforms as tf


def random_pose(rng: np.random.Generator) -> np.ndarray:
    return tf.pose_from_rotation_translation(
        Rotation.random(random_state=rng).as_matrix(), rng.normal(size=3)
    )


def test_invert_is_the_matrix_inverse():
    rng = np.random.default_rng(1)
    T = random_pose(rng)
    np.testing.assert_allclose(tf.invert(T), np.linalg.inv(T), atol=1e-14)


def test_as_pose_snaps_small_errors_to_a_rotation():
    rng = np.random.default_rng(2)
    T = random_pose(rng)
    noisy = T.copy()
    noisy[:3, :3] += 1e-8 * rng.normal(size=(3, 3))
    cleaned = tf.as_pose(noisy)
    assert tf.orthonormality_error(cleaned[:3, :3]) < 1e-14  # a few ulp
    np.testing.assert_allclose(cleaned, T, atol=1e-7)


def test_as_pose_refuses_a_rotation_further_than_the_tolerance():
    T = np.eye(4)
    T[0, 0] = 1 + 1e-5
    with pytest.raises(InvalidGeometryError, match="not a rotation"):
        tf.as_pose(T)


def test_as_pose_refuses_reflection_nan_bad_shape_and_last_row():
    reflection = np.diag([1.0, 1.0, -1.0, 1.0])
    with pytest.raises(InvalidGeometryError, match="reflection"):
        tf.as_pose(reflection)
    bad = np.eye(4)
    bad[0, 3] = np.nan
    with pytest.raises(InvalidGeometryError, match="NaN"):
        tf.as_pose(bad)
    with pytest.raises(InvalidGeometryError, match="shape"):
        tf.as_pose(np.eye(3))
    projective = np.eye(4)
    projective[3, 0] = 0.5
    with pytest.raises(InvalidGeometryError, match="last row"):
        tf.as_pose(projective)


def test_quaternion_round_trip_with_canonical_sign():
    rng = np.random.default_rng(3)
    T = random_pose(rng)
    p, q = tf.position_quaternion_from_pose(T)
    assert q[3] >= 0
    np.testing.assert_allclose(tf.pose_from_position_quaternion(p, q), T, atol=1e-14)
    np.testing.assert_allclose(tf.pose_from_position_quaternion(p, -q), T, atol=1e-14)


def test_zero_quaternion_is_refused():
    with pytest.raises(InvalidGeometryError, match="zero length"):
        tf.pose_from_position_quaternion([0, 0, 0], [0, 0, 0, 0])


def test_transform_points_matches_homogeneous_product():
    rng = np.random.default_rng(4)
    T = random_pose(rng)
    P = rng.normal(size=(5, 3))
    homogeneous = (T @ np.c_[P, np.ones(5)].T).T[:, :3]
    np.testing.assert_allclose(tf.transform_points(T, P), homogeneous, atol=1e-14)
    np.testing.assert_allclose(tf.transform_points(T, P[0]), homogeneous[0], atol=1e-14)


def test_quaternion_from_rotation_matches_scipy_on_every_branch():
    rng = np.random.default_rng(5)
    rotations = list(Rotation.random(2000, random_state=rng))
    # The branch boundaries: half-turns about each axis and the identity.
    rotations += [Rotation.from_rotvec(np.pi * axis) for axis in np.eye(3)]
    rotations += [Rotation.identity(), Rotation.from_rotvec([np.pi - 1e-9, 0, 0])]
    for r in rotations:
        ours = tf.quaternion_from_rotation(r.as_matrix())
        reference = tf.canonical_quaternion(r.as_quat())
        if abs(reference[3]) < 1e-12:  # w = 0: q and -q are both canonical
            ours = ours * np.sign(ours @ reference)
        np.testing.assert_allclose(ours, reference, atol=1e-12)


def test_compose_is_the_product_outer_to_inner():
    rng = np.random.default_rng(6)
    A, B, C = (random_pose(rng) for _ in range(3))
    np.testing.assert_allclose(tf.compose(A, B, C), A @ B @ C, atol=1e-14)
    np.testing.assert_array_equal(tf.compose(), np.eye(4))
