"""`vexm sim serve`: the simulated lab behind the real protocols, driven by the real drivers.

One served lab (seed 3) for most tests, in a subprocess: the Pioneer (P2OS on a pty), the PTU-46
(its ASCII protocol on a pty), the Jaco (kinova-ros over rosbridge), the Xtion's topics and the
ground truth on the same rosbridge server. A second one with a fault armed checks injection,
its record on /vexm/faults and that SIGTERM stops it at once.
"""

from __future__ import annotations

import json
import math
import os
import select
import signal
import subprocess
import sys
import threading
import time
from pathlib import Path

import pytest
import yaml

pytest.importorskip("serial")
roslibpy = pytest.importorskip("roslibpy")
pytest.importorskip("websockets")

from vexm_bt import cli  # noqa: E402
from vexm_bt.drivers.base import ArmLimits, BaseLimits  # noqa: E402
from vexm_bt.drivers.goals import GoalStatus  # noqa: E402
from vexm_bt.errors import VexmError  # noqa: E402

SEED = 3
SHOULDER = (0.15, -0.14, 0.71)  # the arm's base frame in the robot's (vexm_bt.sim.robot.SHOULDER)
ROOT = Path(__file__).resolve().parents[1]


# ---------------------------------------------------------------- helpers


def start_server(robot: Path, *extra: str, timeout: float = 60.0) -> subprocess.Popen:
    env = {**os.environ, "PYTHONPATH": str(ROOT)}
    proc = subprocess.Popen([sys.executable, "-m", "vexm_bt.cli", "sim", "serve", "--seed", str(SEED),
                             "--write-robot", str(robot), *extra], stdout=subprocess.PIPE, stderr=subprocess.PIPE,
                            text=True, cwd=ROOT, env=env)
    ready, _, _ = select.select([proc.stdout], [], [], timeout)
    line = proc.stdout.readline() if ready else ""
    if line.strip() != f"ready {robot}":
        proc.kill()
        raise AssertionError(f"no ready line ({line!r}): {proc.stderr.read()[-2000:]}")
    return proc


def stop_server(proc: subprocess.Popen) -> tuple[int, float, str]:
    t = time.monotonic()
    proc.send_signal(signal.SIGTERM)
    try:
        rc = proc.wait(10)
    except subprocess.TimeoutExpired:
        proc.kill()
        rc = proc.wait()
    return rc, time.monotonic() - t, proc.stderr.read()


def wait(handle, timeout: float = 20.0) -> GoalStatus:
    deadline = time.monotonic() + timeout
    while not handle.poll().done and time.monotonic() < deadline:
        time.sleep(0.01)
    return handle.status


def devices(robot: Path) -> dict:
    """The real drivers for the served robot: from the registry, else from the file's values."""
    from vexm_bt.drivers.registry import load_robot

    try:
        return load_robot(robot)
    except VexmError:
        from vexm_bt.drivers.jaco_rosbridge import JacoConfig, JacoRosbridge
        from vexm_bt.drivers.p2os import P2OSBase, P2OSConfig
        from vexm_bt.drivers.ptu46 import PTU46, PTU46Config

        cfg = yaml.safe_load(robot.read_text())
        b, a, h = cfg["base"], cfg["arm"], cfg["pan_tilt"]
        return {"base": P2OSBase(P2OSConfig(port=b["port"], limits=BaseLimits(**b["limits"]), move_linear=b["move_linear"],
                                            move_angular=b["move_angular"])),
                "arm": JacoRosbridge(JacoConfig(host=a["host"], port=a["port"], limits=ArmLimits(**a["limits"]))),
                "pan_tilt": PTU46(PTU46Config(port=h["port"], speed=h["speed"]))}


class Listener:
    """A roslibpy subscriber keeping every message of a String topic, decoded."""

    def __init__(self, port: int, topic: str):
        self.ros = roslibpy.Ros("127.0.0.1", port, transport="asyncio")
        self.ros.run(timeout=5)
        self.messages: list[dict] = []
        self._lock = threading.Lock()
        self.topic = roslibpy.Topic(self.ros, topic, "std_msgs/String")
        self.topic.subscribe(self._on)

    def _on(self, message: dict) -> None:
        with self._lock:
            self.messages.append({**json.loads(message["data"]), "received": time.monotonic()})

    def latest(self, predicate=lambda m: True, after: float = 0.0, timeout: float = 5.0) -> dict:
        deadline = time.monotonic() + timeout
        while time.monotonic() < deadline:
            with self._lock:
                hits = [m for m in self.messages if m["received"] > after and predicate(m)]
            if hits:
                return hits[-1]
            time.sleep(0.02)
        raise AssertionError(f"no message on {self.topic.name} as wanted within {timeout} s")

    def close(self) -> None:
        self.topic.unsubscribe()
        self.ros.close()


def wrap(a: float) -> float:
    return math.atan2(math.sin(a), math.cos(a))


def to_arm(base, point) -> tuple[float, float, float]:
    """A world point in the arm's base frame, by the odometry (the world frame of the served robot)."""
    o = base.odometry()
    c, s = math.cos(o.theta), math.sin(o.theta)
    dx, dy = point[0] - o.x, point[1] - o.y
    return c * dx + s * dy - SHOULDER[0], -s * dx + c * dy - SHOULDER[1], point[2] - SHOULDER[2]


def go_to(base, x: float, y: float, yaw: float) -> None:
    o = base.odometry()
    assert wait(base.move_relative(math.hypot(x - o.x, y - o.y), wrap(math.atan2(y - o.y, x - o.x) - o.theta))) \
        is GoalStatus.SUCCEEDED
    assert wait(base.move_relative(0.0, wrap(yaw - base.odometry().theta))) is GoalStatus.SUCCEEDED


# ---------------------------------------------------------------- fixtures


@pytest.fixture(scope="module")
def served(tmp_path_factory):
    robot = tmp_path_factory.mktemp("served") / "robot.yaml"
    proc = start_server(robot)
    cfg = yaml.safe_load(robot.read_text())
    devs = devices(robot)
    for role in ("base", "pan_tilt", "arm"):
        devs[role].connect()
    truth = Listener(cfg["truth"]["port"], cfg["truth"]["topic"])
    yield {"robot": robot, "cfg": cfg, "proc": proc, "truth": truth, **devs}
    truth.close()
    for role in ("base", "pan_tilt", "arm"):
        devs[role].disconnect()
    rc, took, err = stop_server(proc)
    assert rc == 0, err[-2000:]


# ---------------------------------------------------------------- tests


def test_bad_arguments_are_one_line_errors(tmp_path, capsys):
    cases = [["--write-robot", str(tmp_path / "missing" / "r.yaml")], ["--write-robot", str(tmp_path)],
             ["--write-robot", str(tmp_path / "r.yaml"), "--rate", "0"],
             ["--write-robot", str(tmp_path / "r.yaml"), "--faults", "bogus:0.5"],
             ["--write-robot", str(tmp_path / "r.yaml"), "--faults", "grasp_slip:2"],
             ["--write-robot", str(tmp_path / "r.yaml"), "--param", "object=cup"], []]
    for args in cases:
        assert cli.main(["sim", "serve", *args]) == 2, args
        err = capsys.readouterr().err.strip().splitlines()
        assert len(err) == 1 and err[0].startswith("vexm: error:"), (args, err)
    assert not (tmp_path / "r.yaml").exists()


def test_robot_file_and_map(served):
    cfg, robot = served["cfg"], served["robot"]
    assert cfg["base"]["type"] == "p2os" and cfg["base"]["port"].startswith("/dev/")
    assert cfg["pan_tilt"]["type"] == "ptu46" and cfg["pan_tilt"]["port"] != cfg["base"]["port"]
    port = cfg["arm"]["port"]
    assert cfg["arm"]["type"] == "jaco-rosbridge" and cfg["arm"]["host"] == "127.0.0.1" and port > 0
    assert cfg["camera"] == {"type": "xtion-rosbridge", "host": "127.0.0.1", "port": port}
    assert cfg["truth"] == {"host": "127.0.0.1", "port": port, "topic": "/vexm/truth"}
    assert cfg["map"] == "robot.map.yaml"
    lab = yaml.safe_load((robot.parent / cfg["map"]).read_text())
    assert set(lab) == {"robot_start", "walls", "landmarks", "person"}
    # the room's walls, the south one in two either side of the doorway: the relocalisation's map
    assert len(lab["walls"]) == 5 and all(len(w) == 4 for w in lab["walls"])
    assert {abs(v) for w in lab["walls"] for v in (w[1], w[3])} >= {3.0}
    assert {"table", "shelf", "toolbox", "door", "floor"} <= set(lab["landmarks"])
    table, toolbox = lab["landmarks"]["table"], lab["landmarks"]["toolbox"]
    assert set(table) == {"pose", "half", "height", "approach", "look", "supports", "zones", "inner", "openable"}
    assert table["height"] == 0.75 and table["supports"][0]["z"] == 0.75 and table["inner"] is None
    assert toolbox["openable"] and set(toolbox["inner"]) == {"centre", "half", "yaw", "z0", "z1"}
    assert lab["landmarks"]["floor"]["approach"] is None
    assert len(lab["person"]["pose"]) == 3 and len(lab["person"]["look"]) == 3
    # the odometry's frame is the map's: the base starts at robot_start
    odom = served["base"].odometry()
    x, y, yaw = lab["robot_start"]
    assert (odom.x, odom.y) == pytest.approx((x, y), abs=0.002) and wrap(odom.theta - yaw) == pytest.approx(0, abs=0.003)


def test_base_moves_and_odometry_is_the_world_pose(served):
    base, truth = served["base"], served["truth"]
    before = base.odometry()
    assert wait(base.move_relative(0.4, 0.5)) is GoalStatus.SUCCEEDED
    after = base.odometry()
    assert wrap(after.theta - before.theta) == pytest.approx(0.5, abs=0.03)
    dx, dy = after.x - before.x, after.y - before.y
    assert math.hypot(dx, dy) == pytest.approx(0.4, abs=0.03)
    assert math.atan2(dy, dx) == pytest.approx(after.theta, abs=0.05)  # it drove along its new heading
    t = time.monotonic()
    seen = truth.latest(after=t + 0.3)["robot"]  # computed after the move ended
    assert seen[:2] == pytest.approx([after.x, after.y], abs=0.01) and wrap(seen[2] - after.theta) == pytest.approx(0, abs=0.01)
    assert base.battery == pytest.approx(12.5) and not base.stalled


def test_pan_tilt_turns_the_head(served):
    head = served["pan_tilt"]
    assert wait(head.move_to(0.3, -0.2), 5) is GoalStatus.SUCCEEDED
    state = head.state()
    assert (state.pan, state.tilt) == pytest.approx((0.3, -0.2), abs=0.002)
    assert wait(head.move_to(0.0, -0.35), 5) is GoalStatus.SUCCEEDED


def test_jaco_joints_and_fingers(served):
    arm, truth = served["arm"], served["truth"]
    start = arm.state()
    assert math.degrees(start.joints[0]) == pytest.approx(-90, abs=0.5) and not start.hand_closed  # stowed, open
    hand0 = truth.latest()["poses"]["robothand"]
    goal = (start.joints[0] + 0.2, *start.joints[1:])
    assert wait(arm.move_joints(goal), 10) is GoalStatus.SUCCEEDED
    deadline = time.monotonic() + 2
    while time.monotonic() < deadline and abs(arm.state().joints[0] - goal[0]) > 0.005:
        time.sleep(0.02)
    assert arm.state().joints == pytest.approx(goal, abs=0.005)
    assert truth.latest(lambda m: m["poses"]["robothand"] != hand0)
    assert wait(arm.set_hand(True), 5) is GoalStatus.SUCCEEDED
    deadline = time.monotonic() + 2
    while time.monotonic() < deadline and not arm.state().hand_closed:
        time.sleep(0.02)
    assert arm.state().hand_closed
    assert wait(arm.set_hand(False), 5) is GoalStatus.SUCCEEDED
    assert wait(arm.move_joints(start.joints), 10) is GoalStatus.SUCCEEDED


def test_truth_topic(served):
    truth = served["truth"]
    t = time.monotonic()
    message = truth.latest(after=t + 0.9)
    recent = [m for m in truth.messages if m["received"] > t]
    assert len(recent) >= 4  # about 10 Hz
    assert "(free robot robothand)" in message["atoms"] and "(free person hand)" in message["atoms"]
    assert any(a.startswith("(on ") for a in message["atoms"])
    poses = message["poses"]
    assert {"person", "hand", "robothand", "cup", "hammer"} <= set(poses) and all(len(v) == 3 for v in poses.values())
    assert set(message["boxes"]) == set(poses) - {"person", "hand", "robothand"}
    assert message["stamp"] == pytest.approx(time.time(), abs=2.0)


def test_camera_frame(served):
    pytest.importorskip("vexm_bt.drivers.xtion_rosbridge")
    from vexm_bt.drivers.xtion_rosbridge import XtionConfig, XtionRosbridge

    cfg = served["cfg"]["camera"]
    camera = XtionRosbridge(XtionConfig(host=cfg["host"], port=cfg["port"]))
    camera.connect()
    try:
        frame = camera.read()
    finally:
        camera.disconnect()
    assert frame.rgb.shape == (240, 320, 3) and frame.depth.shape == (240, 320)
    k = frame.intrinsics
    assert (k.fx, k.cx, k.cy) == pytest.approx((320 / (2 * math.tan(math.radians(29))), 160, 120))
    assert frame.rgb.std() > 5 and (frame.depth > 0).mean() > 0.2 and frame.depth.max() <= 3.5 + 1e-6


def test_grasp_lift_and_place_on_the_table(served):
    base, arm, truth, cfg = served["base"], served["arm"], served["truth"], served["cfg"]
    lab = yaml.safe_load((served["robot"].parent / cfg["map"]).read_text())
    go_to(base, *lab["landmarks"]["table"]["approach"])
    seen = truth.latest(after=time.monotonic() + 0.2)
    on_table = [a.split()[1] for a in seen["atoms"] if a.startswith("(on ") and a.endswith(" table)")]
    assert on_table
    assert wait(arm.set_hand(False)) is GoalStatus.SUCCEEDED
    for item in sorted(on_table, key=lambda n: math.dist(seen["poses"][n][:2], (base.odometry().x, base.odometry().y))):
        x0, y0, z0, x1, y1, z1 = seen["boxes"][item]
        grip = ((x0 + x1) / 2, (y0 + y1) / 2, z1 - min(0.04, (z1 - z0) / 2))  # a top grasp, as the sim's
        above = (grip[0], grip[1], grip[2] + 0.1)
        if wait(arm.move_cartesian(to_arm(base, above))) is GoalStatus.SUCCEEDED:
            break
    else:
        pytest.fail(f"none of {on_table} within the arm's reach from the table's approach pose")
    assert wait(arm.move_cartesian(to_arm(base, grip))) is GoalStatus.SUCCEEDED
    assert wait(arm.set_hand(True)) is GoalStatus.SUCCEEDED
    assert truth.latest(lambda m: f"(holding robot {item})" in m["atoms"], timeout=3)
    assert wait(arm.move_cartesian(to_arm(base, above))) is GoalStatus.SUCCEEDED  # lifted: it comes along
    lifted = truth.latest(lambda m: m["poses"][item][2] > seen["poses"][item][2] + 0.07, timeout=3)
    assert f"(on {item} table)" not in lifted["atoms"]
    assert wait(arm.move_cartesian(to_arm(base, (grip[0], grip[1], grip[2] + 0.005)))) is GoalStatus.SUCCEEDED
    assert wait(arm.set_hand(False)) is GoalStatus.SUCCEEDED
    placed = truth.latest(lambda m: f"(on {item} table)" in m["atoms"] and f"(holding robot {item})" not in m["atoms"],
                          timeout=5)
    assert placed["poses"][item] == pytest.approx(seen["poses"][item], abs=0.03)


def test_base_fault_is_injected_recorded_and_sigterm_stops(tmp_path):
    robot = tmp_path / "faulty.yaml"
    proc = start_server(robot, "--faults", "base_turned:1.0", "--rate", "40")
    base = None
    try:
        cfg = yaml.safe_load(robot.read_text())
        base = devices(robot)["base"]
        base.connect()
        faults = Listener(cfg["truth"]["port"], "/vexm/faults")
        truth = Listener(cfg["truth"]["port"], "/vexm/truth")
        assert wait(base.move_relative(0.6, 0.0)) is GoalStatus.SUCCEEDED
        record = faults.latest(timeout=5)
        assert record["fault"] == "base_turned" and record["effective"] and record["changed"]
        assert all(c[0] in "+-" and c[1] == "(" for c in record["changed"])
        odom = base.odometry()
        seen = truth.latest(after=time.monotonic() + 0.2)["robot"]
        assert math.degrees(abs(wrap(seen[2] - odom.theta))) == pytest.approx(130, abs=21)  # the odometry never knew
        assert seen[:2] == pytest.approx([odom.x, odom.y], abs=0.01)
        faults.close()
        truth.close()
    finally:
        rc, took, err = stop_server(proc)  # with the Pioneer still connected
    if base is not None:
        base.disconnect()
    assert rc == 0 and took < 1.0, (rc, took, err[-2000:])
    lines = [json.loads(line) for line in err.splitlines() if line.startswith("{")]
    assert [r["fault"] for r in lines] == ["base_turned"] and lines[0]["changed"] == record["changed"]


def test_a_turned_base_is_found_again_from_the_served_depth_against_the_map(tmp_path):
    """The whole path of a relocalisation on the served robot: the wheels slip (base_turned), the odometry does not
    know; RobotCheckRig.localize reads the served camera through the Xtion driver in a sweep of the PTU and puts the
    localizer's pose back where the truth topic says the base is."""
    from vexm_bt.robot.rig import RobotRig
    from vexm_bt.worlds.check_rig import HandRecord, RobotCheckRig

    robot = tmp_path / "slips.yaml"
    proc = start_server(robot, "--faults", "base_turned:1.0")
    rig = None
    try:
        cfg = yaml.safe_load(robot.read_text())
        rig = RobotRig.from_file(robot)
        rig.connect()
        checks = RobotCheckRig(rig, HandRecord(rig.devices.arm, rig.localizer), lambda name: None)
        truth = Listener(cfg["truth"]["port"], "/vexm/truth")
        start = checks.localize()  # the first look checks the start pose: it was right
        assert start is not None and start.pose is not None
        assert math.dist(rig.localizer.pose()[:2], truth.latest()["robot"][:2]) < 0.05
        faults = Listener(cfg["truth"]["port"], "/vexm/faults")
        assert wait(rig.devices.base.move_relative(0.8, 0.0)) is GoalStatus.SUCCEEDED
        assert faults.latest(timeout=5)["fault"] == "base_turned"
        seen = truth.latest(after=time.monotonic() + 0.2)["robot"]
        assert abs(wrap(rig.localizer.pose()[2] - seen[2])) > math.radians(90)  # the odometry never knew
        fix = checks.localize()
        assert fix is not None and fix.pose is not None and fix.views > 1, fix
        now = rig.localizer.pose()
        assert math.dist(now[:2], seen[:2]) < 0.06 and math.degrees(abs(wrap(now[2] - seen[2]))) < 2.5, (now, seen, fix)
        faults.close()
        truth.close()
    finally:
        if rig is not None:
            rig.close()
        rc, took, err = stop_server(proc)
    assert rc == 0, err[-2000:]
