"""The PUMA 560 reference table: hand-computed pose at q = 0, and the source it came from."""

from __future__ import annotations

import warnings

import numpy as np
import pytest

from rworld.model.kinematics import forward_kinematics
from tests.reference.devices import puma560_chain, puma560_data


def test_the_zero_pose_is_the_hand_computed_one():
    T = forward_kinematics(puma560_chain(), np.zeros(6))
    np.testing.assert_allclose(
        T[:3, 3], puma560_data()["checks"]["fk_at_zero_translation"], atol=1e-15
    )
    np.testing.assert_allclose(T[:3, :3], np.eye(3), atol=1e-15)


def test_the_table_is_the_one_roboticstoolbox_ships():
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        rtb = pytest.importorskip("roboticstoolbox")
        robot = rtb.models.DH.Puma560()
    data = puma560_data()
    for link, joint, ref in zip(robot.links, data["joints"], data["links"], strict=True):
        assert (link.d, link.a, link.alpha, link.offset) == pytest.approx(
            (joint["d"], joint["a"], joint["alpha"], joint["theta"]), abs=1e-15
        )
        np.testing.assert_allclose(link.qlim, joint["qlim"], atol=1e-15)
        assert link.m == ref["mass"]
        np.testing.assert_allclose(link.r, ref["center_of_mass"], atol=0)
        np.testing.assert_allclose(link.I, np.diag(ref["inertia_diagonal"]), atol=0)
