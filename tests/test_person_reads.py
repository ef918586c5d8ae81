"""Where the vision checks read the person: no person where the map says no one can stand, their hand held out
apart from the one hanging at their side, and the way they face from either."""

from __future__ import annotations

import math
import types
from pathlib import Path

import numpy as np
import pytest

from tests.test_vision_units import cup_on_table_perception
from vexm_bt.robot.lab_map import load_map
from vexm_bt.robot.plane import Rect
from vexm_bt.robot.poses import HAND_AHEAD, HAND_ASIDE, HAND_HEIGHT, Poses
from vexm_bt.robot.poses import Perception as PosePerception
from vexm_bt.vision.geometry import CameraPose, ObjectGeometry
from vexm_bt.vision.perception import PerceivedObject, Perception
from vexm_bt.worlds.check_rig import CheckMap
from vexm_bt.worlds.sim_vision import HAND_BEYOND, HAND_HELD_OUT, VisionChecks

MAP = Path(__file__).parent / "fixtures" / "lab_map.yaml"
BOX = (150.0, 90.0, 170.0, 150.0)  # centred on the image's centre: its centre's ray is the optical axis
ROOM = Rect(0.0, 0.0, 5.0, 5.0)
SHELF = Rect(2.0, 0.0, 0.2, 0.45)


def _checks() -> VisionChecks:
    """The checks on a robot at the origin of a 10 m square room with a shelf 2 m ahead (the world is the base
    frame): only the map and the depth are read."""
    room = CheckMap({"shelf": SHELF}, {"floor": ([types.SimpleNamespace(rect=ROOM, z=0.0)], None)}, {})
    return VisionChecks(types.SimpleNamespace(map=room, to_world=lambda p: np.asarray(p, dtype=float)), stream=None)


def _camera(yaw: float = 0.0, tilt: float = 0.0) -> CameraPose:
    c, s = math.cos(yaw), math.sin(yaw)
    forward = np.array([c * math.cos(tilt), s * math.cos(tilt), -math.sin(tilt)])
    up = np.array([c * math.sin(tilt), s * math.sin(tilt), math.cos(tilt)])
    return CameraPose(290.0, 290.0, 160.0, 120.0, np.array([0.0, 0.0, 1.2]), forward, up)


def _person(pose: CameraPose, centre_depth, box=BOX, hand=None) -> Perception:
    seg = cup_on_table_perception().objects["cup"].segment
    none = ObjectGeometry(box, np.zeros((0, 3)), 0.0, 0.0)
    objects = {"person": PerceivedObject("person", 0.9, box, seg, none, centre_depth=centre_depth)}
    if hand is not None:
        hand_box, hand_depth = hand
        objects["hand"] = PerceivedObject("hand", 0.9, hand_box, seg, ObjectGeometry(hand_box, np.zeros((0, 3)), 0.0, 0.0),
                                          holding=0.1, centre_depth=(hand_depth, 0.0))
    return Perception(objects, pose, (320, 240))


@pytest.mark.parametrize("yaw, depth, kept", [
    (math.pi / 2, 2.0, True),  # free floor
    (0.0, 2.0, False),  # the box over the shelf: the depth reads the shelf
    (0.0, 1.85, False),  # its front, within PERSON_CLEAR of it
    (0.0, 1.5, True),  # a person before the shelf
    (math.pi, 4.97, False),  # the wall
    (math.pi, 5.5, False),  # beyond it
    (math.pi, 4.5, True)])
def test_a_person_read_inside_the_furniture_or_at_a_wall_is_no_person(yaw, depth, kept):
    checks = _checks()
    assert ("person" in checks.vet(_person(_camera(yaw), (depth, 0.0))).objects) is kept
    assert checks.vet(Perception({}, _camera(yaw), (320, 240))).objects == {}  # no person: nothing to vet


def test_a_person_box_without_depth_at_its_centre_is_none_where_its_feet_stand_within_the_sensors_range():
    """No depth at the centre of a box that does not fill the image's height: the body is beyond the sensor's far
    limit, which a person standing on the floor where the box's bottom meets it, well within that limit, is not."""
    checks = _checks()
    pose = _camera(yaw=math.pi / 2, tilt=0.3)
    rows = [(v, pose.on_floor(160.0, v - 1.0)) for v in range(130, 236)]
    near_v = next(v for v, pt in rows if pt is not None and math.hypot(pt[0], pt[1]) < 2.5)
    far_v = max(v for v, pt in rows if pt is not None and math.hypot(pt[0], pt[1]) > 3.4)
    unread = (0.0, 1.0)
    assert "person" not in checks.vet(_person(pose, unread, box=(140.0, 20.0, 180.0, float(near_v)))).objects
    assert "person" in checks.vet(_person(pose, unread, box=(140.0, 20.0, 180.0, float(far_v)))).objects  # out of range
    assert "person" in checks.vet(_person(pose, (2.0, 0.0), box=(140.0, 20.0, 180.0, float(near_v)))).objects  # read


def _project(pose: CameraPose, point) -> tuple[float, float, float]:
    """The pixel of a base-frame point and its depth along the camera's axis."""
    d = np.asarray(point, dtype=float) - pose.eye
    z = float(d @ pose.forward)
    return pose.cx - 0.5 + pose.fx * float(d @ pose.right) / z, pose.cy - 0.5 - pose.fy * float(d @ pose.up) / z, z


def test_a_hand_seen_low_is_the_one_hanging_at_their_side_not_the_one_held_out():
    checks = _checks()
    pose = _camera(yaw=math.pi / 2)
    for hand_z, key in [(HAND_HELD_OUT + 0.15, "hand"), (HAND_HELD_OUT - 0.15, "hanging hand")]:
        checks.located.clear()
        u, v, axial = _project(pose, (0.2, 1.8, hand_z))
        checks._remember(_person(pose, (2.0, 0.0), hand=((u - 4.0, v - 4.0, u + 4.0, v + 4.0), axial)))
        assert set(checks.located) == {"person", key}
        assert checks.located[key] == pytest.approx([0.2, 1.8, hand_z], abs=0.02)
    checks._remember(_person(_camera(yaw=-math.pi / 2), (2.0, 0.0)))  # the person seen again, 4 m from there
    assert set(checks.located) == {"person"}  # the hand seen where they were is not theirs any more


def test_a_hand_held_out_nearer_than_the_depth_reads_is_put_its_reach_before_their_body():
    """A hand held out 0.65 m from the camera reads no depth (the sensor's least range is 0.8 m): it is put on its
    ray HAND_AHEAD before the person's body, not at the ray's far end beside the body."""
    checks = _checks()
    pose = _camera(yaw=math.pi / 2)
    body = np.array([0.0, 1.0])
    for hand in ((0.1, 0.65, 1.1), (-0.15, 0.7, 1.05)):
        checks.located.clear()
        u, v, _ = _project(pose, hand)
        assert math.dist(hand[:2], body) == pytest.approx(HAND_AHEAD, abs=0.03)
        seen = _person(pose, (1.0, 0.0), hand=((u - 8.0, v - 8.0, u + 8.0, v + 8.0), 0.0))
        seen.objects["hand"].centre_depth = (0.0, 1.0)  # every pixel at its centre a hole
        checks._remember(seen)
        assert checks.located["person"][:2] == pytest.approx(body, abs=0.02)
        assert checks.located["hand"] == pytest.approx(hand, abs=0.03)


class _Seen(PosePerception):
    def __init__(self, where):
        self.where = where

    def pose(self, name):
        return self.where.get(name)


@pytest.mark.parametrize("facing", [0.3, 2.0, -1.65, -2.9])
def test_the_person_faces_their_hand_held_out_else_a_quarter_turn_clockwise_from_the_hanging_one(facing):
    at = np.array([1.0, -1.0, 0.9])
    front = np.array([math.cos(facing), math.sin(facing), 0.0])
    left = np.array([-math.sin(facing), math.cos(facing), 0.0])  # their left: a quarter turn anticlockwise
    poses = Poses(load_map(MAP), _Seen({"person": at, "hand": at + 0.35 * front + [0, 0, 0.2]}))
    assert poses.see_person()
    assert poses.person_seen[2] == pytest.approx(facing, abs=1e-6)
    hanging = Poses(load_map(MAP), _Seen({"person": at, "hand": at, "hanging hand": at + 0.25 * left - [0, 0, 0.1]}))
    assert hanging.see_person()  # the hand held out not seen (the pose of "hand" is their body's)
    assert hanging.person_seen[2] == pytest.approx(facing, abs=1e-6)
    approach = hanging.person_approach()
    assert math.cos(math.atan2(approach[1] - at[1], approach[0] - at[0]) - facing) > 0.99  # the robot goes to their front
    neither = Poses(load_map(MAP), _Seen({"person": at}))
    known = neither.person_seen[2]  # the map's
    assert neither.see_person() and neither.person_seen[2] == known  # nothing says: as last known


def test_the_hand_held_out_unseen_is_where_their_right_hand_would_be_held_out_once_a_hand_says_how_they_face():
    at, facing = np.array([1.0, -1.0, 0.9]), 0.7
    front = np.array([math.cos(facing), math.sin(facing), 0.0])
    left = np.array([-math.sin(facing), math.cos(facing), 0.0])
    hanging = Poses(load_map(MAP), _Seen({"person": at, "hand": at, "hanging hand": at + 0.25 * left - [0, 0, 0.1]}))
    hanging.see_person()
    expected = at + HAND_AHEAD * front - HAND_ASIDE * left
    assert hanging.person_hand() == pytest.approx([expected[0], expected[1], HAND_HEIGHT])
    held = at + 0.35 * front + [0, 0, 0.2]
    seen = Poses(load_map(MAP), _Seen({"person": at, "hand": held}))
    seen.see_person()
    assert seen.person_hand() is held  # seen: where it is
    neither = Poses(load_map(MAP), _Seen({"person": at, "hand": at}))
    neither.see_person()
    assert neither.person_hand() is at and not neither.facing_seen  # nothing says how they face: their body


def test_a_person_seen_away_from_where_they_were_with_no_hand_in_view_faces_the_robot():
    poses = Poses(load_map(MAP), _Seen({"person": np.array([-1.0, 1.5, 0.9])}))
    last = poses.person_seen
    assert math.dist(last[:2], (-1.0, 1.5)) > 1.0  # the map's place for them is elsewhere
    assert poses.see_person(robot_xy=(-1.0, -0.5))
    assert poses.person_seen[2] == pytest.approx(-math.pi / 2) and not poses.facing_seen
    still = Poses(load_map(MAP), _Seen({"person": np.array([last[0] + 0.2, last[1], 0.9])}))
    assert still.see_person(robot_xy=(last[0], last[1] - 1.5))
    assert still.person_seen[2] == pytest.approx(last[2])  # where they stood: as they faced there


def test_a_hand_held_out_read_beyond_their_body_is_held_out_beyond_them():
    """Seen from behind, beside their body, the hand held out reads beyond the body's depth: the robot is behind
    them, and the hand is put past them on the line of sight (their front is away from the robot). Read at about
    the body's depth, as from their side, it is their hand held out."""
    checks = _checks()
    pose = _camera(yaw=math.pi / 2)
    for hand_y, key in [(2.1, "hand beyond"), (1.99, "hand"), (1.7, "hand")]:
        checks.located.clear()
        u, v, axial = _project(pose, (0.2, hand_y, HAND_HELD_OUT + 0.15))
        checks._remember(_person(pose, (2.0, 0.0), hand=((u - 4.0, v - 4.0, u + 4.0, v + 4.0), axial)))
        assert set(checks.located) == {"person", key}
    assert checks.located["person"][:2] == pytest.approx([0.0, 2.0], abs=0.02)
    checks.located.clear()
    u, v, axial = _project(pose, (0.2, 2.1, HAND_HELD_OUT + 0.15))
    checks._remember(_person(pose, (2.0, 0.0), hand=((u - 4.0, v - 4.0, u + 4.0, v + 4.0), axial)))
    assert checks.located["hand beyond"][:2] == pytest.approx([0.0, 2.0 + HAND_BEYOND], abs=0.02)
    poses = Poses(load_map(MAP), _Seen({"person": checks.located["person"], "hand": checks.located["person"],
                                        "hand beyond": checks.located["hand beyond"]}))
    assert poses.see_person() and poses.facing_seen
    assert poses.person_seen[2] == pytest.approx(math.pi / 2, abs=0.02)  # they face away from the robot


@pytest.mark.parametrize("width, depth, kept", [
    (277.0, 3.19, False),  # a box over a shelf and the wall: 3 m across at the depth read at its centre
    (60.0, 3.19, True),  # a person there: 0.66 m
    (220.0, 1.2, True),  # a near person with an arm held out: 0.91 m
    (277.0, 1.2, True),  # the same box 1.2 m off: 1.15 m
    (277.0, 1.8, False)])  # 1.8 m off: 1.72 m
def test_a_person_box_wider_than_anyone_is_no_person(width, depth, kept):
    checks = _checks()
    box = (160.0 - width / 2, 20.0, 160.0 + width / 2, 220.0)
    assert ("person" in checks.vet(_person(_camera(math.pi / 2), (depth, 0.0), box=box)).objects) is kept


def test_a_wide_person_box_whose_centre_the_depth_mostly_misses_is_not_measured_by_it():
    """Nearer than the sensor reads, the few points read at a box's centre are what lies behind (a person filling the
    picture at 0.99, 1% of its centre read 3.2 m off): its width is not measured by them."""
    checks = _checks()
    box = (160.0 - 124.5, 20.0, 160.0 + 124.5, 220.0)
    assert "person" in checks.vet(_person(_camera(math.pi / 2), (3.2, 0.99), box=box)).objects
    assert "person" not in checks.vet(_person(_camera(math.pi / 2), (3.2, 0.1), box=box)).objects
