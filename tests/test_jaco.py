"""Jaco driver through roslibpy against the local rosbridge emulator of kinova-ros."""

from __future__ import annotations

import math
import time

import pytest

pytest.importorskip("roslibpy")
pytest.importorskip("websockets")

from tests.emulators.rosbridge import KinovaRosbridgeEmulator  # noqa: E402
from vexm_bt.drivers.base import ArmLimits  # noqa: E402
from vexm_bt.drivers.goals import GoalStatus  # noqa: E402
from vexm_bt.drivers.jaco_rosbridge import JacoConfig, JacoRosbridge  # noqa: E402
from vexm_bt.errors import DriverError  # noqa: E402

P = "/j2n6s300_driver"
GOOD = tuple(math.radians(d) for d in (10, 170, 90, 0, 45, -30))


def wait(handle, timeout=3.0):
    deadline = time.monotonic() + timeout
    while not handle.poll().done and time.monotonic() < deadline:
        time.sleep(0.01)
    return handle.status


@pytest.fixture(scope="module")
def emu():
    with KinovaRosbridgeEmulator() as e:
        yield e


@pytest.fixture
def arm(emu):
    emu.accepting, emu.hang, emu.abort_next = True, False, None
    emu.joints_deg = [180.0, 180.0, 180.0, 0.0, 0.0, 0.0]
    a = JacoRosbridge(JacoConfig(port=emu.port, connect_timeout=3.0, goal_timeout=2.0))
    a.connect()
    yield a
    a.disconnect()


def test_connect_subscribes_the_kinova_interfaces(emu, arm):
    assert emu.wait_for(lambda: arm._joint_state is not None)
    subscribed = {m["topic"] for m in emu.log if m["op"] == "subscribe"}
    for server in ("joints_action/joint_angles", "pose_action/tool_pose", "fingers_action/finger_positions"):
        assert {f"{P}/{server}/status", f"{P}/{server}/result"} <= subscribed
    assert f"{P}/out/joint_state" in subscribed
    advertised = {m["topic"]: m["type"] for m in emu.log if m["op"] == "advertise"}
    assert advertised[f"{P}/joints_action/joint_angles/goal"] == "kinova_msgs/ArmJointAnglesActionGoal"
    assert arm.state().joints == pytest.approx((math.pi,) * 3 + (0.0,) * 3)


def test_move_joints_sends_degrees_and_succeeds(emu, arm):
    n = len(emu.goals)
    h = arm.move_joints(GOOD)
    assert h.status is GoalStatus.RUNNING
    assert wait(h) is GoalStatus.SUCCEEDED, h.reason
    kind, goal = emu.goals[n]
    assert kind == "joints"
    assert h.goal.feedback == {"angles": {f"joint{i}": 180.0 if i < 4 else 0.0 for i in range(1, 7)}}  # the start
    assert goal["angles"] == pytest.approx({"joint1": 10, "joint2": 170, "joint3": 90, "joint4": 0,
                                            "joint5": 45, "joint6": -30, "joint7": 0})
    assert emu.wait_for(lambda: arm.state().joints == pytest.approx(GOOD))


def test_joint_goal_outside_limits_refused_before_sending(emu, arm):
    n = len(emu.log)
    h = arm.move_joints(tuple(math.radians(d) for d in (0, 20, 90, 0, 0, 0)))  # joint 2 lower limit is 47 deg
    assert h.status is GoalStatus.FAILED and "joint 2" in h.reason and "refused" in h.reason
    assert arm.move_joints((0.0,) * 5).status is GoalStatus.FAILED
    time.sleep(0.05)
    assert not [m for m in emu.log[n:] if m["op"] == "publish" and m["topic"].endswith("/goal")]


def test_yaml_limits_are_enforced(emu):
    lim = ArmLimits(reach=0.5)
    a = JacoRosbridge(JacoConfig(port=emu.port, limits=lim))
    a.connect()
    try:
        assert a.move_cartesian((0.4, 0.3, 0.2)).status is GoalStatus.FAILED  # 0.539 m > 0.5 m
        assert wait(a.move_cartesian((0.3, 0.1, 0.2))) is GoalStatus.SUCCEEDED
    finally:
        a.disconnect()


def test_move_cartesian_pose_goal(emu, arm):
    h = arm.move_cartesian((0.3, -0.2, 0.25))
    assert wait(h) is GoalStatus.SUCCEEDED, h.reason
    kind, goal = emu.goals[-1]
    assert kind == "pose"
    assert goal["pose"]["header"]["frame_id"] == "j2n6s300_link_base"
    assert goal["pose"]["pose"]["position"] == {"x": 0.3, "y": -0.2, "z": 0.25}
    assert goal["pose"]["pose"]["orientation"] == {"x": 1.0, "y": 0.0, "z": 0.0, "w": 0.0}
    assert arm.move_cartesian((0.2, 0.0, -0.3)).status is GoalStatus.FAILED  # below the workspace floor


def test_hand_close_and_open(emu, arm):
    assert wait(arm.set_hand(True)) is GoalStatus.SUCCEEDED
    assert emu.goals[-1] == ("fingers", {"fingers": {"finger1": 6000.0, "finger2": 6000.0, "finger3": 6000.0}})
    assert emu.wait_for(lambda: arm.state().hand_closed)
    assert emu.wait_for(lambda: arm.state().closure == pytest.approx(1.0))  # the fingers' encoder units over the closed command's
    assert wait(arm.set_hand(False)) is GoalStatus.SUCCEEDED
    assert emu.wait_for(lambda: not arm.state().hand_closed)


def test_abort_becomes_failed(emu, arm):
    emu.abort_next = "trajectory aborted: joint limit"
    h = arm.move_joints(GOOD)
    assert wait(h) is GoalStatus.FAILED
    assert "aborted by the kinova driver: trajectory aborted: joint limit" in h.reason


def test_cancel_publishes_actionlib_cancel(emu, arm):
    emu.hang = True
    h = arm.move_joints(GOOD)
    assert emu.wait_for(lambda: emu.goals and emu.goals[-1][0] == "joints")
    h.cancel()
    assert h.status is GoalStatus.CANCELLED
    assert emu.wait_for(lambda: ("joints", h.goal.goal_id) in emu.cancels)


def test_timeout_cancels_and_fails(emu):
    emu.hang = True
    a = JacoRosbridge(JacoConfig(port=emu.port, goal_timeout=0.3))
    a.connect()
    try:
        h = a.move_joints(GOOD)
        assert wait(h) is GoalStatus.FAILED and "timed out after 0.3 s" in h.reason
        assert emu.wait_for(lambda: ("joints", h.goal.goal_id) in emu.cancels)
    finally:
        a.disconnect()
        emu.hang = False


def test_stop_calls_stop_then_start_before_next_goal(emu, arm):
    emu.hang = True
    running = arm.move_joints(GOOD)
    assert emu.wait_for(lambda: emu.goals and emu.goals[-1][0] == "joints")
    n = len(emu.service_calls)
    arm.stop()
    assert running.status is GoalStatus.CANCELLED
    assert emu.service_calls[n:] == [f"{P}/in/stop"]
    emu.hang = False
    g = len(emu.goals)
    assert wait(arm.set_hand(False)) is GoalStatus.SUCCEEDED
    assert emu.service_calls[n:] == [f"{P}/in/stop", f"{P}/in/start"]
    assert len(emu.goals) == g + 1


def test_lost_connection_fails_running_goal(emu, arm):
    emu.hang = True
    h = arm.move_joints(GOOD)
    assert emu.wait_for(lambda: emu.goals and emu.goals[-1][0] == "joints")
    emu.drop()
    assert wait(h) is GoalStatus.FAILED
    assert "connection to rosbridge" in h.reason and "lost" in h.reason
    assert not arm.is_connected
    late = arm.move_joints(GOOD)
    assert late.status is GoalStatus.FAILED and "not connected" in late.reason
    arm.stop()  # cannot reach the arm; must not raise or hang


def test_connect_waits_for_the_first_joint_state(emu):
    emu.accepting, emu.hang = True, False
    a = JacoRosbridge(JacoConfig(port=emu.port, connect_timeout=3.0))
    a.connect()
    try:
        assert a.state().joints  # answers at once: connect() returned only with a joint state in hand
    finally:
        a.disconnect()
    emu.joint_state_on = False
    try:
        b = JacoRosbridge(JacoConfig(port=emu.port, connect_timeout=0.5))
        with pytest.raises(DriverError, match="no joint state on /j2n6s300_driver/out/joint_state"):
            b.connect()
        assert not b.is_connected
    finally:
        emu.joint_state_on = True


def test_connect_without_rosbridge_raises(emu):
    emu.accepting = False
    a = JacoRosbridge(JacoConfig(port=emu.port, connect_timeout=0.5))
    t = time.monotonic()
    with pytest.raises(DriverError, match="cannot reach rosbridge"):
        a.connect()
    assert time.monotonic() - t < 2.0
    emu.accepting = True
