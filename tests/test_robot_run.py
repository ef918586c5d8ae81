"""``vexm run --robot``: the real drivers against the protocol emulators; a signal or a lost device stops everything.

The robot file names the P2OS emulator's pty, the PTU-46 emulator's pty and the kinova-ros
rosbridge emulator (which also carries a hand-written truth topic); the map is the test fixture.
"""

from __future__ import annotations

import json
import math
import os
import signal
import subprocess
import sys
import threading
import time
from pathlib import Path

import pytest

pytest.importorskip("serial")
pytest.importorskip("roslibpy")
pytest.importorskip("websockets")

from tests.emulators.p2os import P2OSEmulator  # noqa: E402
from tests.emulators.ptu46 import PTU46Emulator  # noqa: E402
from tests.emulators.rosbridge import KinovaRosbridgeEmulator  # noqa: E402

ROOT = Path(__file__).parents[1]
MAP = Path(__file__).parent / "fixtures" / "lab_map.yaml"
START = (-1.8, -2.3, math.pi / 2)
ATOMS = ["(closeto robot door)", "(free robot robothand)", "(free person hand)", "(empty toolbox)", "(on cup table)",
         "(on hammer shelf)", "(on spraybottle table)", "(on screwdriver table)", "(on spanner table)", "(on bottle shelf)"]
STOP = 29


class TruthPublisher:
    """Publishes a fixed truth on the rosbridge emulator at 10 Hz, as an emulated robot's backend would."""

    def __init__(self, bridge: KinovaRosbridgeEmulator, atoms=ATOMS):
        self.bridge, self.atoms = bridge, list(atoms)
        self.stop = threading.Event()
        self.thread = threading.Thread(target=self._run, daemon=True)

    def _run(self) -> None:
        t0 = time.monotonic()
        while not self.stop.wait(0.1):
            body = {"stamp": time.monotonic() - t0, "atoms": self.atoms, "poses": {"cup": [-0.3, 0.8, 0.7975]}}
            try:
                self.bridge.publish("/vexm/truth", {"data": json.dumps(body)})
            except Exception:  # the emulator is closing
                return

    def __enter__(self):
        self.thread.start()
        return self

    def __exit__(self, *exc) -> None:
        self.stop.set()
        self.thread.join(timeout=2)


@pytest.fixture
def robot(tmp_path):
    with P2OSEmulator(x_mm=START[0] * 1000, y_mm=START[1] * 1000, theta=START[2]) as base, PTU46Emulator() as ptu, \
            KinovaRosbridgeEmulator() as arm, TruthPublisher(arm):
        (tmp_path / "lab_map.yaml").write_text(MAP.read_text())
        path = tmp_path / "robot.yaml"
        path.write_text(f"""
base: {{type: p2os, port: {base.port}, limits: {{max_linear: 0.5, max_angular: 1.0, max_distance: 5.0}}, move_linear: 0.2}}
arm: {{type: jaco-rosbridge, host: 127.0.0.1, port: {arm.port}, limits: {{workspace_min_z: -0.7}}}}
pan_tilt: {{type: ptu46, port: {ptu.port}}}
map: lab_map.yaml
truth: {{host: 127.0.0.1, port: {arm.port}, topic: /vexm/truth}}
""")
        yield path, base, ptu, arm


def start_run(path: Path, log: Path) -> subprocess.Popen:
    cmd = [sys.executable, "-m", "vexm_bt.cli", "run", "trees/bring_object.yaml", "--param", "object=cup", "--robot", str(path),
           "--checks", "oracle", "--json", "--log", str(log), "--planner", "pyperplan"]
    env = dict(os.environ, PYTHONUNBUFFERED="1")
    return subprocess.Popen(cmd, cwd=ROOT, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True, env=env)


def wait_for(predicate, timeout: float) -> bool:
    deadline = time.monotonic() + timeout
    while time.monotonic() < deadline:
        if predicate():
            return True
        time.sleep(0.02)
    return False


@pytest.mark.parametrize("sig", [signal.SIGINT, signal.SIGTERM])
def test_a_signal_during_a_base_motion_stops_the_base(robot, tmp_path, sig):
    path, base, ptu, arm = robot
    proc = start_run(path, tmp_path / "run")
    try:
        assert wait_for(lambda: base.v != 0 or proc.poll() is not None, 90), "the base never moved"
        assert proc.poll() is None, proc.communicate()
        moved_at = len(base.packets)
        proc.send_signal(sig)
        out, err = proc.communicate(timeout=30)
    finally:
        if proc.poll() is None:
            proc.kill()
    assert proc.returncode == 1, err
    assert base.v == 0 and base.w == 0  # the wheels were told to stop
    assert STOP in [p[3] for p in base.packets[moved_at:]]
    assert "H" in [c.strip() for c in ptu.commands]  # the head halted
    assert any(s.endswith("/in/stop") for s in arm.service_calls)  # the arm was halted too
    summary = json.loads((tmp_path / "run" / "summary.json").read_text())
    assert summary["status"] == "interrupted" and summary["devices_stopped"]
    events = [json.loads(line) for line in (tmp_path / "run" / "events.jsonl").read_text().splitlines()]
    assert events[-1]["event"] == "task_end"
    robot_event = next(e for e in events if e["event"] == "robot")
    assert robot_event["devices"]["base"]["type"] == "p2os" and robot_event["devices"]["pan_tilt"]["type"] == "ptu46"
    assert robot_event["devices"]["arm"]["type"] == "jaco-rosbridge"
    assert json.loads(out.strip().splitlines()[-1])["status"] == "interrupted"


def test_a_lost_base_stops_the_run_with_one_line(robot, tmp_path):
    path, base, ptu, arm = robot
    proc = start_run(path, tmp_path / "run")
    try:
        assert wait_for(lambda: base.v != 0 or proc.poll() is not None, 90), "the base never moved"
        base.silent = True  # no more SIPs: the driver declares the link lost
        out, err = proc.communicate(timeout=30)
    finally:
        if proc.poll() is None:
            proc.kill()
    assert proc.returncode == 1
    lines = [line for line in err.splitlines() if line.startswith("vexm: error:")]
    assert len(lines) == 1 and "base" in lines[0] and "lost" in lines[0], err
    summary = json.loads((tmp_path / "run" / "summary.json").read_text())
    assert summary["status"] == "device lost" and "base" in summary["reason"]
    # this backend's truth tells of no faults: they are unknown, not zero
    assert summary["faults_scored"] is False and summary["faults_injected"] is None and summary["false_alarms"] is None
    assert any(s.endswith("/in/stop") for s in arm.service_calls)


def test_a_robot_that_cannot_connect_still_writes_its_log(tmp_path):
    (tmp_path / "lab_map.yaml").write_text(MAP.read_text())
    path = tmp_path / "robot.yaml"
    path.write_text("base: {type: p2os, port: /dev/nonexistent-pioneer}\narm: {type: jaco-rosbridge}\n"
                    "pan_tilt: {type: ptu46, port: /dev/nonexistent-ptu}\nmap: lab_map.yaml\n"
                    "truth: {host: 127.0.0.1, port: 9, topic: /vexm/truth}\n")
    from vexm_bt.cli import main

    assert main(["run", "trees/bring_object.yaml", "--robot", str(path), "--log", str(tmp_path / "run")]) == 2
    summary = json.loads((tmp_path / "run" / "summary.json").read_text())
    assert summary["status"] == "error" and "Pioneer" in summary["reason"]


def test_robot_file_errors_name_the_line(tmp_path):
    from vexm_bt.errors import VexmError
    from vexm_bt.robot.rig import RobotRig

    path = tmp_path / "robot.yaml"
    path.write_text("base: {type: p2os, port: /dev/null}\narm: {type: jaco-rosbridge}\npan_tilt: {type: ptu46}\n"
                    "map: missing.yaml\n")
    with pytest.raises(VexmError) as err:
        RobotRig.from_file(path)
    assert "map file not found" in err.value.render()
    path.write_text("base: {type: p2os}\narm: {type: jaco-rosbridge}\npan_tilt: {type: ptu46}\nodometry: sideways\n")
    with pytest.raises(VexmError) as err:
        RobotRig.from_file(path)
    assert err.value.line == 4
