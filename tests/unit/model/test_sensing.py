"""Sensing by interference: the separating-axis test against linear programming, and the
four sensors' readings as objects enter and leave their boxes."""

from __future__ import annotations

import numpy as np
import pytest
from scipy.optimize import linprog
from scipy.spatial.transform import Rotation

from rworld.errors import InputError, InvalidGeometryError
from rworld.model.nodes import Box, SensorProperties, SensorType
from rworld.model.sensing import (
    OrientedBox,
    PresenceReading,
    ProximityReading,
    TactileReading,
    TouchReading,
    boxes_intersect,
    presence_reading,
    proximity_reading,
    sensor_reading,
    tactile_reading,
    touch_reading,
)


def pose(xyz=(0, 0, 0), rotvec=(0, 0, 0)) -> np.ndarray:
    T = np.eye(4)
    T[:3, :3] = Rotation.from_rotvec(rotvec).as_matrix()
    T[:3, 3] = xyz
    return T


def obb(xyz=(0, 0, 0), rotvec=(0, 0, 0), half=(0.5, 0.5, 0.5)) -> OrientedBox:
    return OrientedBox(pose(xyz, rotvec), np.array(half, dtype=float))


# --------------------------------------------------------------------------- separating axes


def lp_margin(a: OrientedBox, b: OrientedBox) -> float:
    """The largest s with a point inside both boxes shrunk by s (linear programming):
    positive when they overlap, negative when apart. Independent of the SAT code."""
    rows, rhs = [], []
    for box in (a, b):
        for k in range(3):
            n = box.axes[:, k]
            c = n @ box.center
            for sign in (1.0, -1.0):
                rows.append(np.r_[sign * n, 1.0])  # sign·n·x + s <= sign·c + h
                rhs.append(sign * c + box.half_sizes[k])
    result = linprog(
        c=[0, 0, 0, -1], A_ub=np.array(rows), b_ub=np.array(rhs), bounds=[(None, None)] * 4
    )
    assert result.status == 0
    return float(result.x[3])


def random_box(rng) -> OrientedBox:
    return OrientedBox(
        pose(rng.uniform(-1, 1, 3), Rotation.random(random_state=rng).as_rotvec()),
        rng.uniform(0.05, 0.8, 3),
    )


def test_the_separating_axis_test_agrees_with_linear_programming():
    rng = np.random.default_rng(40)
    checked = {True: 0, False: 0}
    for _ in range(400):
        a, b = random_box(rng), random_box(rng)
        margin = lp_margin(a, b)
        if abs(margin) < 1e-6:
            continue  # tangent to within the LP's own tolerance
        assert boxes_intersect(a, b) == (margin > 0)
        assert boxes_intersect(b, a) == (margin > 0)
        checked[margin > 0] += 1
    assert checked[True] > 50 and checked[False] > 50


def test_edge_against_edge_needs_a_cross_product_axis():
    # Two boxes rotated 45° about different axes: no face normal separates them,
    # only an edge-edge cross product does.
    a = obb(rotvec=(0, 0, np.pi / 4))
    b = obb((1.3, 0, 0.0), rotvec=(np.pi / 4, 0, 0))
    b_near = obb((1.0, 0, 0.0), rotvec=(np.pi / 4, 0, 0))
    assert lp_margin(a, b) < 0 and not boxes_intersect(a, b)
    assert lp_margin(a, b_near) > 0 and boxes_intersect(a, b_near)


@pytest.mark.parametrize("rotvec", [(0, 0, 0), (0.3, -1.1, 0.7), (0, 0, np.pi / 2)])
def test_parallel_boxes_touching_or_apart(rotvec):
    # Same orientation: all nine cross products of parallel edges are degenerate.
    R = Rotation.from_rotvec(rotvec).as_matrix()
    a = obb(rotvec=rotvec)
    for direction in np.eye(3):
        offset = R @ direction
        assert boxes_intersect(a, obb(offset * 1.0, rotvec))  # faces touch
        assert boxes_intersect(a, obb(offset * 0.999, rotvec))
        assert not boxes_intersect(a, obb(offset * 1.000001, rotvec))
        edge = R @ (direction + np.roll(direction, 1))  # edges touch
        assert boxes_intersect(a, obb(edge, rotvec))
        assert not boxes_intersect(a, obb(edge * 1.000001, rotvec))


def test_a_box_inside_another_and_identical_boxes_intersect():
    assert boxes_intersect(obb(), obb((0.1, 0, 0), (0.2, 0.1, 0), (0.1, 0.1, 0.1)))
    assert boxes_intersect(obb(), obb())


def test_from_box_places_the_box_centre_in_its_frame():
    T = pose((1, 2, 3), (0, 0, np.pi / 2))
    world = OrientedBox.from_box(T, Box((0.5, 0, 0), (1, 2, 3)))
    np.testing.assert_allclose(world.center, [1, 2.5, 3], atol=1e-15)
    np.testing.assert_allclose(world.half_sizes, [0.5, 1, 1.5])
    assert world.corners().shape == (8, 3)


# --------------------------------------------------------------------------- sensors


CUBE = Box((0, 0, 0), (0.1, 0.1, 0.1))


def sensor(kind, size=(0.02, 0.02, 0.01), **extra) -> SensorProperties:
    return SensorProperties(SensorType(kind), Box((0, 0, 0), size), **extra)


def test_touch_changes_as_an_object_enters_and_leaves():
    touch = sensor("touch")
    readings = [
        touch_reading(np.eye(4), touch, [("part", pose((x, 0, 0)), CUBE)])
        for x in (0.2, 0.06, 0.0, -0.06, -0.2)
    ]
    assert [r.contact for r in readings] == [False, True, True, True, False]
    assert readings[2] == TouchReading(True, ("part",))
    assert readings[0] == TouchReading(False, ())


def test_touch_follows_the_sensor_pose_and_names_every_object():
    touch = sensor("touch")
    objects = [("a", pose((1, 0, 0)), CUBE), ("b", pose((1, 0.2, 0)), CUBE)]
    assert touch_reading(np.eye(4), touch, objects).objects == ()
    assert touch_reading(pose((1, 0.055, 0)), touch, objects).objects == ("a",)
    big = sensor("touch", size=(0.1, 0.4, 0.1))
    assert touch_reading(pose((1, 0.1, 0)), big, objects).objects == ("a", "b")


def test_tactile_reports_cell_by_cell():
    # A 0.04 × 0.04 pad split 4 × 4 (cells of 0.01); a cube's corner covers the +x, +y quarter.
    pad = sensor("tactile", size=(0.04, 0.04, 0.005), cells=(4, 4))
    corner = ("block", pose((0.0515, 0.0515, 0)), CUBE)  # covers x, y >= 0.0015
    reading = tactile_reading(np.eye(4), pad, [corner])
    assert isinstance(reading, TactileReading) and reading.contact
    assert reading.active == tuple(tuple(r >= 2 and c >= 2 for c in range(4)) for r in range(4))
    assert reading.cells[3][3] == ("block",) and reading.cells[0][0] == ()
    assert reading.objects == ("block",)
    away = tactile_reading(np.eye(4), pad, [("block", pose((0.2, 0, 0)), CUBE)])
    assert not away.contact and away.active == ((False,) * 4,) * 4


def test_tactile_rows_run_along_x_and_columns_along_y():
    pad = sensor("tactile", size=(0.04, 0.02, 0.005), cells=(4, 2))
    thin = Box((0, 0, 0), (0.004, 0.1, 0.1))  # a wall across y at x = +0.015
    reading = tactile_reading(np.eye(4), pad, [("wall", pose((0.015, 0, 0)), thin)])
    assert reading.active == ((False, False), (False, False), (False, False), (True, True))


def test_proximity_reports_the_nearest_segment_and_its_distance():
    # Range 0.1 m beyond the +z face (z = 0.005), in 10 segments of 0.01 m.
    prox = sensor("proximity", range=0.1, segments=10)
    at = [(0.005 + 0.05 + d, d) for d in (0.0305, 0.0705, 0.2)]  # cube's near face at d
    readings = [
        proximity_reading(np.eye(4), prox, [("part", pose((0, 0, z)), CUBE)]) for z, _ in at
    ]
    assert (readings[0].segment, readings[0].distance) == (3, pytest.approx(0.03))
    assert (readings[1].segment, readings[1].distance) == (7, pytest.approx(0.07))
    assert readings[2] == ProximityReading(False, None, None, (), ((),) * 10)
    assert readings[0].objects == ("part",)
    assert readings[0].segments[3:] == (("part",),) * 7 and readings[0].segments[:3] == ((),) * 3


def test_proximity_picks_the_nearest_of_two_objects_and_looks_along_its_own_z():
    prox = sensor("proximity", range=0.1, segments=5)
    # The face is at z = 0.005; segments of 0.02 m: segment k spans 0.005 + 0.02 k ...
    far = ("far", pose((0, 0, 0.1)), CUBE)  # starts at z = 0.05: segment 2
    near = ("near", pose((0, 0, 0.08)), CUBE)  # starts at z = 0.03: segment 1
    reading = proximity_reading(np.eye(4), prox, [far, near])
    assert (reading.segment, reading.distance, reading.objects) == (1, 0.02, ("near",))
    assert reading.segments[2] == ("far", "near")
    # Turned to look along world −z, it sees neither.
    flipped = proximity_reading(pose(rotvec=(np.pi, 0, 0)), prox, [far, near])
    assert not flipped.detected
    behind = proximity_reading(np.eye(4), prox, [("behind", pose((0, 0, -0.1)), CUBE)])
    assert not behind.detected


def test_proximity_without_segments_is_one_segment():
    prox = sensor("proximity", range=0.1)
    reading = proximity_reading(np.eye(4), prox, [("p", pose((0, 0, 0.1)), CUBE)])
    assert (reading.detected, reading.segment, reading.distance) == (True, 0, 0.0)


def test_presence_of_a_part_between_the_fingers():
    beam = sensor("presence", size=(0.08, 0.002, 0.002))
    empty = presence_reading(np.eye(4), beam, [("part", pose((0, 0.1, 0)), CUBE)])
    held = presence_reading(np.eye(4), beam, [("part", pose((0, 0.03, 0)), CUBE)])
    assert empty == PresenceReading(False, ())
    assert held == PresenceReading(True, ("part",))


def test_sensor_reading_dispatches_by_type():
    objects = [("part", np.eye(4), CUBE)]
    assert isinstance(sensor_reading(np.eye(4), sensor("touch"), objects), TouchReading)
    assert isinstance(sensor_reading(np.eye(4), sensor("presence"), objects), PresenceReading)
    assert isinstance(
        sensor_reading(np.eye(4), sensor("tactile", cells=(2, 2)), objects), TactileReading
    )
    assert isinstance(
        sensor_reading(np.eye(4), sensor("proximity", range=0.1), objects), ProximityReading
    )


def test_bad_sensor_input_is_refused():
    objects = [("part", np.eye(4), CUBE)]
    with pytest.raises(InputError, match="for a touch sensor, the sensor is a presence one"):
        touch_reading(np.eye(4), sensor("presence"), objects)
    with pytest.raises(InputError, match="needs its range"):
        proximity_reading(np.eye(4), sensor("proximity"), objects)
    with pytest.raises(InputError, match="needs cells"):
        tactile_reading(np.eye(4), sensor("tactile"), objects)
    with pytest.raises(InvalidGeometryError, match="NaN"):
        touch_reading(np.eye(4), sensor("touch"), [("part", np.full((4, 4), np.nan), CUBE)])
    with pytest.raises(InvalidGeometryError, match="not a rotation"):
        touch_reading(np.diag([2.0, 1, 1, 1]), sensor("touch"), objects)
