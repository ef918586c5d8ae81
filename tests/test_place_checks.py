"""The robot's own place read from its odometry against the map (vexm_bt/robot/place.py): the same
readings as the simulator's ground truth, on footprints."""

from __future__ import annotations

import math

import pytest

from vexm_bt.atoms import Atom
from vexm_bt.robot import place
from vexm_bt.robot.plane import Rect

# a 1.2 x 0.8 table at the origin, a door 3 m away along x
FOOTPRINTS = {"table": Rect(0.0, 0.0, 0.6, 0.4), "door": Rect(3.0, 0.0, 0.05, 0.45)}


def p(pred, target, pose):
    return place.probability(Atom(pred, ("robot", target)), pose, FOOTPRINTS)


@pytest.mark.parametrize(("x", "expected"), [(0.6 + 0.5, 1.0), (0.6 + place.CLOSE - 0.01, 1.0), (0.6 + place.CLOSE + 0.01, 0.0)])
def test_close_to_is_the_distance_to_the_footprint(x, expected):
    assert p("closeto", "table", (x, 0.0, math.pi)) == expected


def test_in_front_needs_the_heading_and_the_range():
    facing_table = (1.2, 0.0, math.pi)
    assert p("infront", "table", facing_table) == 1.0
    assert p("infront", "table", (1.2, 0.0, math.pi + place.FACING + 0.05)) == 0.0  # turned away a little too far
    assert p("infront", "table", (1.2, 0.0, 0.0)) == 0.0  # its back to the table
    assert p("infront", "door", (0.5, 0.0, 0.0)) == 0.0  # facing it, 2.45 m from its footprint: out of range
    assert p("infront", "door", (1.5, 0.0, 0.0)) == 1.0


def test_floor_is_close_where_nothing_mapped_is():
    assert p("closeto", "floor", (1.6, 2.0, 0.0)) == 1.0
    assert p("closeto", "floor", (1.0, 0.0, 0.0)) == 0.0


def test_answers_only_the_robots_place_relative_to_mapped_landmarks():
    assert place.answers(Atom("closeto", ("robot", "table")), FOOTPRINTS)
    assert place.answers(Atom("infront", ("robot", "floor")), FOOTPRINTS)
    assert not place.answers(Atom("closeto", ("robot", "person")), FOOTPRINTS)  # the person moves: pixels find them
    assert not place.answers(Atom("closeto", ("robot", "cup")), FOOTPRINTS)
    assert not place.answers(Atom("closeto", ("robothand", "hand")), FOOTPRINTS)
    assert not place.answers(Atom("on", ("cup", "table")), FOOTPRINTS)


def test_the_simulators_truth_reads_the_same_thresholds():
    from vexm_bt.sim import truth

    assert (truth.CLOSE, truth.FACING, truth.FACING_RANGE) == (place.CLOSE, place.FACING, place.FACING_RANGE)


def test_share_in_box_places_the_points_by_the_pose():
    import numpy as np

    from vexm_bt.robot.map_reads import share_in_box

    box = Rect(2.0, 0.0, 0.2, 0.1)  # a container's inside, 2 m along x, its floor at 0.1 m and top at 0.3 m
    ahead = np.array([[2.0, 0.0, 0.2], [2.1, 0.05, 0.15], [1.95, -0.05, 0.25], [2.0, 0.0, 0.6]])  # the last above the rim
    assert share_in_box(ahead, (0.0, 0.0, 0.0), box, 0.1, 0.3) == 0.75
    # a robot at (4, 0) facing -x sees the same box 2 m ahead; one at the origin facing -x has it behind
    assert share_in_box(ahead, (4.0, 0.0, math.pi), box, 0.1, 0.3) == 0.75
    assert share_in_box(ahead, (0.0, 0.0, math.pi), box, 0.1, 0.3) == 0.0
    assert share_in_box(np.zeros((0, 3)), (0.0, 0.0, 0.0), box, 0.1, 0.3) == 0.0


def test_rests_on_reads_the_points_median_against_each_support():
    import numpy as np

    from vexm_bt.robot import map_reads

    class Support:
        def __init__(self, rect, z):
            self.rect, self.z = rect, z

    table, floor = Support(Rect(2.0, 0.0, 0.5, 0.3), 0.75), Support(Rect(0.0, 0.0, 3.0, 3.0), 0.0)
    rng = np.random.default_rng(0)

    def item(x, y, bottom, n=30):  # a 0.2 m tall item's visible points, in the base frame of a robot at the origin
        return np.column_stack([x + rng.normal(0, 0.02, n), y + rng.normal(0, 0.02, n), bottom + rng.uniform(0, 0.2, n)])

    on_table, on_floor, held = item(2.0, 0.1, 0.75), item(1.0, -0.4, 0.0), item(1.9, 0.0, 1.05)
    assert map_reads.rests_on(on_table, (0, 0, 0), [table]) and not map_reads.rests_on(on_table, (0, 0, 0), [floor])
    assert map_reads.rests_on(on_floor, (0, 0, 0), [floor]) and not map_reads.rests_on(on_floor, (0, 0, 0), [table])
    assert not map_reads.rests_on(held, (0, 0, 0), [table, floor])  # 0.3 m over the table: in the air
    assert not map_reads.rests_on(on_table[:5], (0, 0, 0), [table])  # too few points to say
    # the odometry places the points: a robot at (4, 0) facing -x sees the same table 2 m ahead; at the origin facing
    # -x the points lie 2 m behind the table, over bare floor
    assert map_reads.rests_on(on_table, (4.0, 0.0, math.pi), [table]) and not map_reads.rests_on(on_table, (0, 0, math.pi), [table])
    assert map_reads.distance_to(on_floor, (0, 0, 0), (0.0, 0.0)) == pytest.approx(math.hypot(1.0, 0.4), abs=0.03)
    assert map_reads.distance_to(on_floor[:3], (0, 0, 0), (0.0, 0.0)) == math.inf


def test_the_floor_reach_is_the_truths():
    from vexm_bt.sim import truth

    assert truth.FLOOR_REACH == place.FLOOR_REACH
