"""Sim drivers: non-blocking goals that advance a bounded slice per poll, with the devices' limits enforced."""

from __future__ import annotations

import math
import time
from pathlib import Path

import numpy as np
import pytest

pytest.importorskip("pybullet")

from vexm_bt.drivers.base import BaseLimits  # noqa: E402
from vexm_bt.drivers.goals import GoalStatus  # noqa: E402
from vexm_bt.sim import robot as rb  # noqa: E402
from vexm_bt.sim.drivers import SimArm, SimBase, SimCamera, SimPanTilt, SimRig, to_jaco  # noqa: E402
from vexm_bt.sim.scene import build_scene  # noqa: E402


@pytest.fixture
def scene():
    s = build_scene(6)
    yield s
    s.close()


def finish(goal, limit: int = 500) -> int:
    polls = 0
    while goal.poll() is GoalStatus.RUNNING:
        polls += 1
        assert polls < limit
    return polls


def test_base_moves_a_bounded_slice_per_poll(scene):
    base = SimBase(scene, BaseLimits(max_linear=0.5), cruise_linear=0.8, poll_dt=0.25)
    assert base.cruise_linear == 0.5  # clipped to the limit
    start = base.odometry()
    goal = base.move_relative(2.0, 0.0)
    t0 = time.perf_counter()
    goal.poll()
    assert time.perf_counter() - t0 < 0.05  # a poll never blocks
    moved = math.hypot(base.odometry().x - start.x, base.odometry().y - start.y)
    assert moved == pytest.approx(0.5 * 0.25, abs=1e-6)
    polls = finish(goal)
    end = base.odometry()
    assert polls >= 14 and math.hypot(end.x - start.x, end.y - start.y) == pytest.approx(2.0, abs=1e-6)
    assert base.move_relative(6.0, 0.0).poll() is GoalStatus.FAILED  # beyond max_distance
    base.set_velocity(9.0, 9.0)
    assert base.velocity == (0.5, base.limits.max_angular)


def test_base_turns_then_drives_and_can_be_cancelled(scene):
    base = SimBase(scene, poll_dt=0.2)
    yaw0 = base.odometry().theta
    goal = base.move_relative(1.0, math.pi / 2)
    goal.poll()
    goal.cancel()
    pose = base.odometry()
    assert goal.status is GoalStatus.CANCELLED
    goal.poll()
    assert base.odometry() == pose and abs(pose.theta - yaw0) > 0.1


def test_arm_limits_and_joint_speed(scene):
    arm = SimArm(scene, poll_dt=0.5)
    bad = list(to_jaco(rb.STOW))
    bad[1] = math.radians(20)  # joint 2 below its 47 degrees
    assert arm.move_joints(tuple(bad)).poll() is GoalStatus.FAILED
    assert "reach" in arm.move_cartesian((1.2, 0.0, 0.0)).reason
    assert "below the workspace floor" in arm.move_cartesian((0.3, 0.0, -0.75)).reason
    q0 = np.array(arm.state().joints)
    goal = arm.move_cartesian((0.55, 0.0, 0.1))
    goal.poll()
    step = np.abs(np.array(arm.state().joints) - q0).max()
    assert step == pytest.approx(arm.limits.max_joint_speed * 0.5, rel=1e-6)  # the fastest joint at its limit
    finish(goal)
    tcp = scene.robot.to_base(scene.robot.tcp()) - np.array(rb.SHOULDER)
    assert np.allclose(tcp, (0.55, 0.0, 0.1), atol=1e-3)
    assert arm.closed_at is None
    finish(arm.set_hand(True))
    assert arm.state().hand_closed and arm.state().holding is None
    assert np.allclose(arm.closed_at, scene.robot.tcp())  # where the fingers closed, kept while they stay closed
    finish(arm.move_cartesian((0.45, 0.0, 0.2)))
    assert not np.allclose(arm.closed_at, scene.robot.tcp())
    finish(arm.set_hand(False))
    assert arm.closed_at is None


def test_pan_tilt_ranges_and_resolution(scene):
    head = SimPanTilt(scene)
    assert head.move_to(math.radians(170), 0.0).poll() is GoalStatus.FAILED
    assert head.move_to(0.0, math.radians(-50)).poll() is GoalStatus.FAILED
    goal = head.move_to(0.3, -0.2)
    assert head.state().moving
    finish(goal)
    pan = head.state().pan
    res = head.limits.resolution
    assert pan == pytest.approx(round(0.3 / res) * res) and abs(pan - 0.3) <= res
    head.set_speed(100.0)
    assert head.speed == head.limits.max_speed
    # the head at its lowest tilt reads back an angle a hair past the limit (set by a sim helper, or quantised):
    # turning back to what it read must work (a check that turned back there failed, and a grasp then missed)
    lim = head.limits
    scene.robot.set_head(lim.pan_max + 0.4 * lim.resolution, lim.tilt_min - 0.4 * lim.resolution)
    finish(head.move_to(0.0, 0.0))
    back = head.move_to(lim.pan_max + 0.4 * lim.resolution, lim.tilt_min - 0.4 * lim.resolution)
    finish(back)
    assert back.status is GoalStatus.SUCCEEDED
    assert lim.tilt_min <= head.state().tilt and head.state().pan <= lim.pan_max  # and it never goes past the range
    assert head.move_to(0.0, lim.tilt_min - 2 * lim.resolution).poll() is GoalStatus.FAILED


def test_camera_reads_a_frame_with_segmentation(scene):
    frame = SimCamera(scene, seed=3).read()
    assert frame.rgb.shape == (240, 320, 3) and frame.meta["segmentation"].shape == (240, 320)
    assert frame.stamp == scene.time


def test_rig_from_the_scene_config_and_the_robot_file(scene):
    rig = SimRig.create(scene)
    assert rig.base.limits.max_linear == 1.2 and rig.arm.limits.reach == 0.9
    from vexm_bt.drivers.registry import load_robot

    devices = load_robot(Path(__file__).resolve().parents[1] / "robots" / "lab_sim.yaml", scene=scene)
    assert isinstance(devices["base"], SimBase) and devices["base"].limits.max_linear == 0.5
    assert isinstance(devices["camera"], SimCamera) and devices["pan_tilt"].speed == 2.0
    with devices["arm"] as arm:
        assert arm.is_connected
    assert not arm.is_connected


def test_fingers_that_lose_their_item_close_on_nothing_and_the_arm_says_so(scene):
    arm = SimArm(scene)
    item = next(iter(scene.items))
    scene.put_in_hand(item, "robot")
    state = arm.state()
    assert state.hand_closed and state.closure == pytest.approx(0.6) and not state.holds_nothing  # stopped on the item
    body = scene.robot
    scene.drop(item, body.x + 0.7, body.y)  # it slips out
    state = arm.state()
    assert state.closure == pytest.approx(1.0) and state.holds_nothing
    finish(arm.set_hand(False))
    assert arm.state().holds_nothing  # open fingers hold nothing either


def test_holds_nothing_reads_the_fingers_where_the_arm_reports_them():
    from vexm_bt.drivers.base import ArmState

    assert ArmState((0.0,), hand_closed=False).holds_nothing
    assert not ArmState((0.0,), hand_closed=True).holds_nothing  # closed, no closure told: it may hold something
    assert not ArmState((0.0,), hand_closed=True, closure=0.6).holds_nothing
    assert ArmState((0.0,), hand_closed=True, closure=0.99).holds_nothing


def test_closing_fingers_stop_on_what_lies_between_them(scene):
    arm = SimArm(scene)
    item = next(iter(scene.items))
    arm.between_fingers = lambda: item  # the lab's grasp rule says so (sim/lab.py Lab.graspable)
    finish(arm.set_hand(True))
    assert arm.state().closure == pytest.approx(0.6) and not arm.state().holds_nothing
    finish(arm.set_hand(False))
    arm.between_fingers = lambda: None
    finish(arm.set_hand(True))
    assert arm.state().closure == pytest.approx(1.0) and arm.state().holds_nothing  # closed on nothing
