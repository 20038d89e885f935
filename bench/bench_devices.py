"""Devices in process: forward kinematics, Jacobian and inverse dynamics of the PUMA 560,
side by side with roboticstoolbox-python (``DHRobot.fkine``, ``jacob0``, ``rne``) on the
same arm, in one run; and a plain numpy product of DH matrices, the floor without a
library. Also a sensor reading against a scene of boxes.

rtb's ``rne`` is a C extension; ours is pure Python. Without roboticstoolbox-python
installed (``pip install -e '.[bench]'``) the rtb baselines are left out.
"""

from __future__ import annotations

import warnings

import numpy as np

from bench.harness import Result, median_time
from rworld.model.kinematics import forward_kinematics, inverse_dynamics, jacobian
from rworld.model.nodes import Box, SensorProperties, SensorType
from rworld.model.sensing import touch_reading
from tests.reference.devices import puma560_chain, puma560_data, random_values

REPEAT = 2000


def numpy_dh_product(table, q) -> np.ndarray:
    """What one writes without a library: one 4×4 DH matrix per joint, multiplied."""
    T = np.eye(4)
    for (d, a, alpha), theta in zip(table, q, strict=True):
        ct, st, ca, sa = np.cos(theta), np.sin(theta), np.cos(alpha), np.sin(alpha)
        T = T @ np.array(
            [
                [ct, -st * ca, st * sa, a * ct],
                [st, ct * ca, -ct * sa, a * st],
                [0.0, sa, ca, d],
                [0.0, 0.0, 0.0, 1.0],
            ]
        )
    return T


def rtb_puma():
    try:
        with warnings.catch_warnings():
            warnings.simplefilter("ignore")
            import roboticstoolbox as rtb

            robot = rtb.models.DH.Puma560().nofriction(coulomb=True, viscous=True)
    except ImportError:
        return None
    for link in robot.links:
        link.Jm = 0.0
    return robot


def run() -> list[Result]:
    rng = np.random.default_rng(2026)
    chain = puma560_chain()
    q = random_values(chain, rng)
    qd, qdd = rng.normal(size=6), rng.normal(size=6)
    g = np.array([0.0, 0.0, -9.81])
    table = [(j["d"], j["a"], j["alpha"]) for j in puma560_data()["joints"]]
    robot = rtb_puma()
    results = []

    fk = median_time(lambda: forward_kinematics(chain, q), REPEAT)
    floor = median_time(lambda: numpy_dh_product(table, q), REPEAT)
    results.append(
        Result(
            "PUMA 560 forward kinematics",
            fk * 1e6,
            "µs",
            "numpy product of 4×4 DH matrices",
            floor * 1e6,
            "<= 20 µs",
        )
    )
    if robot is not None:
        assert np.allclose(robot.fkine(q).A, forward_kinematics(chain, q), atol=1e-12)
        rtb_fk = median_time(lambda: robot.fkine(q), REPEAT)
        results.append(
            Result(
                "PUMA 560 forward kinematics",
                fk * 1e6,
                "µs",
                "roboticstoolbox DHRobot.fkine",
                rtb_fk * 1e6,
                "<= 20 µs",
            )
        )

    jac = median_time(lambda: jacobian(chain, q), REPEAT)
    if robot is not None:
        rtb_jac = median_time(lambda: robot.jacob0(q), REPEAT)
        results.append(
            Result(
                "PUMA 560 geometric Jacobian (6×6, base frame)",
                jac * 1e6,
                "µs",
                "roboticstoolbox DHRobot.jacob0",
                rtb_jac * 1e6,
            )
        )
    else:
        results.append(Result("PUMA 560 geometric Jacobian (6×6, base frame)", jac * 1e6, "µs"))

    rne = median_time(lambda: inverse_dynamics(chain, q, qd, qdd, g), REPEAT)
    if robot is not None:
        assert np.allclose(robot.rne(q, qd, qdd, gravity=g), inverse_dynamics(chain, q, qd, qdd, g))
        rtb_rne = median_time(lambda: robot.rne(q, qd, qdd, gravity=g), REPEAT)
        results.append(
            Result(
                "PUMA 560 inverse dynamics (Newton–Euler, pure Python)",
                rne * 1e6,
                "µs",
                "roboticstoolbox DHRobot.rne (C extension)",
                rtb_rne * 1e6,
            )
        )
    else:
        results.append(Result("PUMA 560 inverse dynamics (Newton–Euler)", rne * 1e6, "µs"))

    # A touch sensor against 100 scattered boxes, ~3 of which it touches.
    touch = SensorProperties(SensorType.TOUCH, Box((0, 0, 0), (0.2, 0.2, 0.2)))
    scene = []
    for i in range(100):
        T = np.eye(4)
        T[:3, 3] = rng.uniform(-1, 1, 3)
        scene.append((f"o{i}", T, Box((0, 0, 0), (0.1, 0.1, 0.1))))
    sense = median_time(lambda: touch_reading(np.eye(4), touch, scene), 200)
    results.append(Result("touch reading, 100 objects (separating axes)", sense * 1e3, "ms"))
    return results
