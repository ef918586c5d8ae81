"""The served lab's robot in-process (``--world sim-robot``): the loopback devices over the served lab's
bridges, its truth and its faults, and a tree ticked on it through the robot world's skills."""

from __future__ import annotations

import json
import math
from pathlib import Path

import pytest

from vexm_bt import cli
from vexm_bt.drivers.goals import GoalStatus
from vexm_bt.robot.faults import FaultFeed
from vexm_bt.serve.loopback import LoopbackLab
from vexm_bt.sim.geometry import wrap

pytest.importorskip("pybullet")

ROOT = Path(__file__).resolve().parents[1]


def wait(goal, polls: int = 400) -> GoalStatus:
    for _ in range(polls):
        if goal.poll().done:
            return goal.status
    return goal.status


@pytest.fixture(scope="module")
def lab():
    lab = LoopbackLab(3)
    yield lab
    lab.close()


@pytest.fixture(scope="module")
def rig(lab):
    rig = lab.rig()
    rig.connect()
    return rig


def test_base_moves_on_sim_time_and_odometry_is_the_world_pose(lab, rig):
    base, scene = rig.devices.base, lab.core.scene
    before, t0 = base.odometry(), scene.time
    assert wait(base.move_relative(0.4, 0.5)) is GoalStatus.SUCCEEDED
    after = base.odometry()
    assert wrap(after.theta - before.theta) == pytest.approx(0.5, abs=0.03)
    assert math.hypot(after.x - before.x, after.y - before.y) == pytest.approx(0.4, abs=0.02)
    body = scene.robot
    assert (body.x, body.y) == pytest.approx((after.x, after.y), abs=0.005)
    # at the served robot's 0.5 m/s and 1 rad/s the move takes about 1.3 s of sim time, however fast it computed
    assert 1.0 < scene.time - t0 < 4.0


def test_base_stalls_against_a_wall_and_the_move_fails(lab, rig):
    base = rig.devices.base
    o = base.odometry()
    # face the nearest wall squarely and drive through it
    room = rig.map.room
    gaps = {0.0: room.cx + room.hx - o.x, math.pi: o.x - (room.cx - room.hx),
            math.pi / 2: room.cy + room.hy - o.y, -math.pi / 2: o.y - (room.cy - room.hy)}
    heading, gap = min(gaps.items(), key=lambda kv: kv[1])
    goal = base.move_relative(min(gap + 1.0, base.limits.max_distance), wrap(heading - o.theta))
    assert wait(goal, 600) is GoalStatus.FAILED
    assert "stalled" in goal.reason
    assert wait(base.move_relative(-0.3, 0.0)) is GoalStatus.SUCCEEDED  # it backs out


def test_head_moves_to_whole_steps_at_its_speed(lab, rig):
    head, scene = rig.devices.head, lab.core.scene
    t0 = scene.time
    assert wait(head.move_to(0.3, -0.2)) is GoalStatus.SUCCEEDED
    state = head.state()
    assert (state.pan, state.tilt) == pytest.approx((0.3, -0.2), abs=head.limits.resolution)
    assert scene.robot.head() == pytest.approx((state.pan, state.tilt), abs=1e-9)
    assert scene.time - t0 >= 0.3 / 2.0 - 1e-9  # 0.3 rad at 2 rad/s
    assert wait(head.move_to(9.0, 0.0)) is GoalStatus.FAILED  # beyond the unit's pan limit: refused


def test_arm_joints_and_fingers_through_kinova_goals(lab, rig):
    arm = rig.devices.arm
    start = arm.state()
    assert not start.hand_closed
    goal = (start.joints[0] + 0.2, *start.joints[1:])
    assert wait(arm.move_joints(goal)) is GoalStatus.SUCCEEDED
    assert arm.state().joints == pytest.approx(goal, abs=0.005)
    assert wait(arm.set_hand(True)) is GoalStatus.SUCCEEDED and arm.state().hand_closed
    assert wait(arm.set_hand(False)) is GoalStatus.SUCCEEDED and not arm.state().hand_closed
    assert wait(arm.move_joints(start.joints)) is GoalStatus.SUCCEEDED
    far = arm.move_cartesian((2.0, 0.0, 0.0))  # beyond the reach: refused before it is sent
    assert far.status is GoalStatus.FAILED and "reach" in far.reason


def test_camera_and_truth():
    lab = LoopbackLab(3)  # as built: the module's lab has driven its base against a wall
    rig = lab.rig()
    rig.connect()
    frame = rig.devices.camera.read()
    assert frame.rgb.shape == (240, 320, 3) and frame.depth.shape == (240, 320)
    assert (frame.depth > 0).mean() > 0.2
    assert frame.depth[frame.depth > 0] * 1000 == pytest.approx(frame.depth[frame.depth > 0].round(3) * 1000, abs=1e-3)
    assert rig.devices.camera.read().stamp > frame.stamp
    snap = rig.truth.latest()
    names = {str(a) for a in snap.atoms}
    assert "(free robot robothand)" in names and any(n.startswith("(on ") for n in names)
    assert snap.robot[:2] == pytest.approx((lab.core.scene.robot.x, lab.core.scene.robot.y), abs=1e-3)
    assert snap.faults is not None and not snap.faults.pending
    lab.close()


def test_a_base_fault_is_recorded_once_the_motion_has_ended():
    lab = LoopbackLab(5, "base_turned:1.0")
    try:
        rig = lab.rig()
        rig.connect()
        feed = FaultFeed.attach(rig.truth)
        assert feed is not None
        base = rig.devices.base
        yaw0 = lab.core.scene.robot.yaw
        assert wait(base.move_relative(0.8, 0.0)) is GoalStatus.SUCCEEDED
        for _ in range(40):  # the motion counts as ended after the base rests 1 s: each truth message moves time on
            if feed.caught_up(rig.truth.latest()) and feed.seen:
                break
        records = feed.take()
        assert [r.kind for r in records] == ["base_turned"] and records[0].effective
        turned = abs(wrap(lab.core.scene.robot.yaw - yaw0))
        assert math.radians(100) < turned < math.radians(160)
        assert abs(wrap(base.odometry().theta - yaw0)) < 0.05  # the wheels slipped: the odometry did not see it
    finally:
        lab.close()


def test_a_bring_runs_on_the_robot_world_over_the_loopback_devices(tmp_path, capsys):
    code = cli.main(["run", str(ROOT / "trees" / "bring_object.yaml"), "--param", "object=spraybottle", "--world", "sim-robot",
                     "--checks", "oracle", "--faults", "grasp_slip:0.5", "--seed", "0", "--rate", "0", "--json", "--log", str(tmp_path / "run")])
    summary = json.loads(capsys.readouterr().out.strip().splitlines()[-1])
    assert code == 0 and summary["success"] and summary["true_success"], summary.get("reason")
    assert summary["world"] == "sim-robot" and summary["devices_stopped"]
    assert {d["driver"].split(":")[1] for d in summary["devices"].values()} == {
        "LoopbackBase", "LoopbackArm", "LoopbackHead", "LoopbackCamera", "LoopbackTruth"}
    events = [json.loads(line) for line in (tmp_path / "run" / "events.jsonl").read_text().splitlines()]
    assert events[0]["event"] == "robot" and any(e["event"] == "connected" for e in events)
    # seed 0 slips the spray bottle: drawn when the fingers close, dropped as it is lifted, found and taken again
    assert summary["faults_injected"] >= 1 and {f["kind"] for f in summary["faults"]} == {"grasp_slip"}
    assert summary["faults_detected"] == summary["faults_recovered"] == summary["faults_injected"]


def test_robot_and_sim_robot_exclude_each_other(tmp_path, capsys):
    code = cli.main(["run", str(ROOT / "trees" / "bring_object.yaml"), "--world", "sim-robot", "--robot", str(tmp_path / "r.yaml")])
    _, err = capsys.readouterr()
    assert code == 2 and "exclude each other" in err and len(err.strip().splitlines()) == 1


@pytest.mark.parametrize(("kind", "tree", "obj"), [("base_short", "bring_object", "cup"), ("base_turned", "put_away", "spanner")])
def test_faults_drawn_at_the_devices_are_detected_and_recovered(kind, tree, obj, tmp_path, capsys):
    """As tests/test_sim_tasks.py's cases, in the robot world on the lab in-process (seed 0 hits each at least once)."""
    code = cli.main(["run", str(ROOT / "trees" / f"{tree}.yaml"), "--param", f"object={obj}", "--world", "sim-robot", "--checks",
                     "oracle", "--faults", f"{kind}:0.5", "--seed", "0", "--rate", "0", "--json", "--log", str(tmp_path / "run")])
    summary = json.loads(capsys.readouterr().out.strip().splitlines()[-1])
    assert code == 0 and summary["success"], summary.get("reason")
    assert summary["faults_injected"] >= 1 and {f["kind"] for f in summary["faults"]} == {kind}
    assert summary["faults_detected"] == summary["faults_recovered"] == summary["faults_injected"]


def test_the_learned_search_with_oracle_checks_is_refused_in_the_robot_world_with_one_line(capsys):
    code = cli.main(["run", str(ROOT / "trees" / "bring_object.yaml"), "--param", "object=cup", "--world", "sim-robot",
                     "--search", "policy"])  # the robot world's checks default to oracle: the policy needs the stream's maps
    _, err = capsys.readouterr()
    assert code == 2 and "reads the visual stream" in err and "--checks vision" in err
    assert len(err.strip().splitlines()) == 1
