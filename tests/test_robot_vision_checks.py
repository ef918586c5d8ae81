"""The vision checks on the robot (vexm_bt/worlds/check_rig.py): frames read newer than the last (and than a head
move), the grasp point where the fingers were told to close and to open, and the poses the skills go to."""

from __future__ import annotations

import math
import types

import numpy as np
import pytest

from vexm_bt.drivers.base import ArmState, Frame, Intrinsics, PanTiltState
from vexm_bt.drivers.goals import DoneGoal
from vexm_bt.errors import DriverError
from vexm_bt.robot import body as rb
from vexm_bt.robot.lab_map import LabMap, Landmark, Panel
from vexm_bt.worlds import check_rig
from vexm_bt.worlds.check_rig import CheckMap, HandRecord, RobotCheckRig
from vexm_bt.worlds.robot import SeenPerception


class Camera:
    def __init__(self):
        self.stamp = 100.0  # the camera's clock
        self.reads = 0

    def read(self) -> Frame:
        self.reads += 1
        return Frame(np.zeros((4, 4, 3), np.uint8), np.zeros((4, 4), np.float32), Intrinsics(4, 4, 2, 2, 2, 2), self.stamp)


class TickingCamera(Camera):
    """A new frame every third read."""

    def read(self) -> Frame:
        frame = super().read()
        if self.reads % 3 == 0:
            self.stamp += 0.033
        return frame


class Arm:
    def __init__(self, joints):
        self.joints, self.commands = joints, []

    def state(self) -> ArmState:
        return ArmState(rb.to_jaco(self.joints), False)

    def set_hand(self, closed: bool):
        self.commands.append(closed)
        return DoneGoal("hand")


class Head:
    limits = types.SimpleNamespace(pan_min=-2.7, pan_max=2.7, tilt_min=-0.82, tilt_max=0.54)

    def __init__(self):
        self.pan, self.tilt = 0.0, -0.5

    def state(self):
        return PanTiltState(self.pan, self.tilt)

    def move_to(self, pan, tilt):
        self.pan, self.tilt = pan, tilt
        return DoneGoal("head")


def robot_rig(camera, joints=rb.STOW, pose=(1.0, 2.0, math.pi / 2)):
    where = types.SimpleNamespace(pose=lambda: pose)
    table = Landmark("table", (3.0, 2.0, 0.0), (0.5, 0.3), 0.75, (2.2, 2.0, 0.0), (3.0, 2.0, 0.75))
    rig = types.SimpleNamespace(devices=types.SimpleNamespace(camera=camera, head=Head(), arm=Arm(joints)),
                                localizer=where, map=LabMap((0.0, 0.0, 0.0), {"table": table}, None))
    hand = HandRecord(rig.devices.arm, where)
    return RobotCheckRig(rig, hand, lambda name: None), hand


def test_grasp_point_is_the_inverse_of_solve_arm():
    for target, pitch in (((0.6, -0.1, 0.8), math.pi), ((0.5, 0.2, 0.6), math.pi / 2), ((0.7, -0.3, 1.0), 2.3)):
        sol = rb.solve_arm(np.array(target), pitch)
        assert sol is not None
        assert rb.grasp_point(sol.joints) == pytest.approx(target, abs=1e-9)


def test_a_read_gives_a_frame_taken_after_it_began():
    camera = TickingCamera()
    rig, _ = robot_rig(camera)
    newest = camera.read().stamp  # taken before the read: it may show the head or the arm still moving
    first = rig.read_frame()
    assert first.stamp > newest
    second = rig.read_frame()
    assert second.stamp > first.stamp  # the same frame is never read twice
    rig.move_head(0.3, -0.2)
    assert rig.head() == (0.3, -0.2) and rig.read_frame().stamp > second.stamp


def test_a_camera_that_gives_no_new_frame_stops_the_look(monkeypatch):
    monkeypatch.setattr(check_rig, "FRAME_TIMEOUT", 0.05)
    rig, _ = robot_rig(Camera())  # its newest frame never changes
    with pytest.raises(DriverError, match="no new frame"):
        rig.read_frame()


def test_the_hand_record_notes_where_the_fingers_were_told_to_close_and_to_open():
    pose = (1.0, 2.0, math.pi / 2)
    sol = rb.solve_arm(np.array((0.6, 0.0, 0.8)), math.pi)
    rig, hand = robot_rig(Camera(), sol.joints, pose)
    hand.set_hand(True)
    assert hand.closed_at == pytest.approx(rb.to_world(pose, (0.6, 0.0, 0.8)))  # the world point, by the odometry
    assert hand.opened_at is None and hand._arm.commands == [True]
    hand.set_hand(False)
    assert hand.closed_at is None and hand.opened_at == pytest.approx(rb.to_world(pose, (0.6, 0.0, 0.8)))
    assert rig.own_hand() == pytest.approx((0.6, 0.0, 0.8))
    assert rig.tcp() == pytest.approx(rb.to_world(pose, (0.6, 0.0, 0.8)))


def test_the_checks_map_from_a_map_file():
    corners = ((0.0, 0.0, 0.3), (0.0, 0.3, 0.3), (0.6, 0.0, 0.3), (0.6, 0.3, 0.3))
    lid = Panel(corners, tuple((x, y, z + 0.3) for x, y, z in corners), 0.01)
    box = Landmark("toolbox", (0.3, 0.15, 0.0), (0.3, 0.15), 0.3, None, (0.3, 0.15, 0.3), panel=lid)
    floor = Landmark("floor", (0.0, 0.0, 0.0), (3.0, 3.0), 0.0, None, (0.0, 0.0, 0.0))
    m = CheckMap.of_lab_map(LabMap((0.0, 0.0, 0.0), {"toolbox": box, "floor": floor}, None))
    assert set(m.footprints) == {"toolbox"} and m.has("floor") and m.inner("toolbox") is None
    closed, opened, half = m.panels["toolbox"]
    assert closed.shape == (21 * 11, 3) and half == 0.01  # 3 cm apart over 0.6 x 0.3 m
    assert closed[:, 2] == pytest.approx(0.3) and opened[:, 2] == pytest.approx(0.6)


def test_the_skills_go_where_the_checks_last_saw_things():
    checks = types.SimpleNamespace(seen={"cup": np.array([1.0, 2.0, 0.8]), "hammer": np.array([0.5, 0.5, 0.8])},
                                   centres={"cup": np.array([1.04, 2.0, 0.8])}, located={"person": np.array([3.0, 0.0, 1.0])},
                                   located_at=5.0)
    seen = SeenPerception(checks)
    assert seen.pose("cup") == pytest.approx((1.04, 2.0, 0.8))  # its middle, where a grasp aims
    assert seen.pose("hammer") == pytest.approx((0.5, 0.5, 0.8)) and seen.pose("bottle") is None
    assert seen.pose("hand") == pytest.approx((3.0, 0.0, 1.0))  # the hand not seen: where the person is
    checks.located["hand"] = np.array([2.8, 0.1, 1.1])
    assert seen.pose("hand") == pytest.approx((2.8, 0.1, 1.1)) and seen.stamp() == 5.0


def test_an_items_middle_lies_behind_the_surface_the_camera_sees():
    from vexm_bt.worlds.sim_vision import _centre_behind

    # the near half of a cup 8 cm across, its middle 1.2 m ahead of a camera at the origin
    a = np.linspace(-np.pi / 2, np.pi / 2, 60)
    ring = np.column_stack([1.2 - 0.04 * np.cos(a), 0.04 * np.sin(a)])
    points = np.column_stack([np.repeat(ring, 5, axis=0), np.tile(np.linspace(0.75, 0.85, 5), 60)])
    assert float(np.median(points[:, 0])) < 1.175  # the surface seen is 3 cm or more short of the middle
    assert _centre_behind(points, (0.0, 0.0, 1.2))[:2] == pytest.approx((1.2, 0.0), abs=0.012)
    flat = np.column_stack([np.full(20, 1.0), np.linspace(-0.1, 0.1, 20), np.full(20, 0.76)])  # no depth relief: no shift
    assert _centre_behind(flat, (0.0, 0.0, 1.2)) == pytest.approx(np.median(flat, axis=0), abs=1e-9)
    # a hammer across the view: its head (at y 0.1-0.15) shows four times the points of its handle (down to y -0.15)
    head = np.column_stack([np.full(80, 1.0), np.linspace(0.1, 0.15, 80), np.full(80, 0.78)])
    handle = np.column_stack([np.full(20, 1.0), np.linspace(-0.15, 0.1, 20), np.full(20, 0.77)])
    hammer = np.vstack([head, handle])
    assert float(np.median(hammer[:, 1])) > 0.09  # the median lies at the head
    assert _centre_behind(hammer, (0.0, 0.0, 1.2))[:2] == pytest.approx((1.0, 0.0), abs=0.02)  # the middle of its length
    # a spanner lying flat along the line of sight, 0.9-1.1 m ahead: all of it is seen, its middle is the middle of
    # its points (not behind their median, as a standing thing's)
    spanner = np.column_stack([np.linspace(0.9, 1.1, 50), np.zeros(50), np.full(50, 0.755)])
    assert _centre_behind(spanner, (0.0, 0.0, 1.2))[:2] == pytest.approx((1.0, 0.0), abs=0.005)


def _checks_over_a_table():
    from vexm_bt.robot.plane import Rect
    from vexm_bt.worlds.sim_vision import VisionChecks

    checks = object.__new__(VisionChecks)  # only the map and the base-to-world transform are read
    checks.rig = types.SimpleNamespace(to_world=lambda p: np.asarray(p, dtype=float))
    table = types.SimpleNamespace(rect=Rect(1.0, 0.0, 0.3, 0.5), z=0.75)
    checks.map = CheckMap({"table": table.rect}, {"table": ([table], None)}, {})
    return checks


def test_an_items_middle_is_as_high_as_its_box_shows_it_above_the_support():
    from vexm_bt.vision.geometry import CameraPose

    checks = _checks_over_a_table()
    camera = CameraPose(280.0, 280.0, 160.0, 120.0, np.array([0.2, 0.0, 1.25]), *_looking_down(0.5))
    # a cup 10 cm tall, 8 cm across, on the table 1 m ahead: its box from its far top rim to its near bottom rim
    top_v = camera.project((1.04, 0.0, 0.85))[1]
    bottom_v = camera.project((0.96, 0.0, 0.75))[1]
    box = (150.0, top_v, 170.0, bottom_v)
    # its points read as the table top just behind it: 2 mm above the table
    middle = checks._middle_height(box, camera, np.array([1.0, 0.0, 0.752]))
    assert middle[:2] == pytest.approx((1.0, 0.0)) and 0.79 <= middle[2] <= 0.82  # the cup's middle is at 0.80
    # points that reach higher than the box shows (the box is short of the item): they are kept
    assert checks._middle_height(box, camera, np.array([1.0, 0.0, 0.95]))[2] == pytest.approx(0.95)
    # nothing mapped under it (the floor is not in this map): the points' height
    assert checks._middle_height(box, camera, np.array([2.0, 1.0, 0.752]))[2] == pytest.approx(0.752)
    # the same cup seen from above (the camera 0.4 m behind it, 1.4 m up: its top edge's ray comes down at 60
    # degrees): the box's height is not trusted, the points' is kept
    steep = CameraPose(280.0, 280.0, 160.0, 120.0, np.array([0.6, 0.0, 1.45]), *_looking_down(1.0))
    box = (150.0, steep.project((1.04, 0.0, 0.85))[1], 170.0, steep.project((0.96, 0.0, 0.75))[1])
    assert checks._middle_height(box, steep, np.array([1.0, 0.0, 0.752]))[2] == pytest.approx(0.752)


def _looking_down(angle: float):
    forward = np.array([math.cos(angle), 0.0, -math.sin(angle)])
    up = np.cross(np.cross(forward, np.array([0.0, 0.0, 1.0])), forward)
    return forward, up / np.linalg.norm(up)
