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

    from vexm_bt.sim.vision_checks import share_in_box

    box = Rect(2.0, 0.0, 0.2, 0.1)  # a container's inside, 2 m along x, its floor at 0.1 m and top at 0.3 m
    ahead = np.array([[2.0, 0.0, 0.2], [2.1, 0.05, 0.15], [1.95, -0.05, 0.25], [2.0, 0.0, 0.6]])  # the last above the rim
    assert share_in_box(ahead, (0.0, 0.0, 0.0), box, 0.1, 0.3) == 0.75
    # a robot at (4, 0) facing -x sees the same box 2 m ahead; one at the origin facing -x has it behind
    assert share_in_box(ahead, (4.0, 0.0, math.pi), box, 0.1, 0.3) == 0.75
    assert share_in_box(ahead, (0.0, 0.0, math.pi), box, 0.1, 0.3) == 0.0
    assert share_in_box(np.zeros((0, 3)), (0.0, 0.0, 0.0), box, 0.1, 0.3) == 0.0
