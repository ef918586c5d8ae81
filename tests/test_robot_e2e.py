"""End to end: ``vexm sim serve`` (the pybullet lab behind the real protocols), then ``vexm run --robot``.

Minutes per run: marked slow (``python -m pytest -m slow tests/test_robot_e2e.py``).
"""

from __future__ import annotations

import json
import subprocess
import sys
import threading
from pathlib import Path

import pytest

ROOT = Path(__file__).parents[1]


def _serve_available() -> bool:
    out = subprocess.run([sys.executable, "-m", "vexm_bt.cli", "sim", "serve", "--help"], cwd=ROOT, capture_output=True, text=True)
    return out.returncode == 0


@pytest.mark.slow
@pytest.mark.parametrize("seed", [1])
# CI runs one task (put-away covers every skill bring uses but the hand-over, and the toolbox); the
# measured seeds of both tasks are in docs/robot.md
@pytest.mark.parametrize(("tree", "obj"), [("put_away", "hammer")])
def test_a_lab_task_on_the_served_robot(tmp_path, seed, tree, obj):
    pytest.importorskip("pybullet")
    if not _serve_available():
        pytest.skip("vexm sim serve is not available")
    robot = tmp_path / "robot.yaml"
    serve = subprocess.Popen([sys.executable, "-m", "vexm_bt.cli", "sim", "serve", "--seed", str(seed), "--write-robot", str(robot)],
                             cwd=ROOT, stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True)
    try:
        ready = threading.Event()
        threading.Thread(target=lambda: [ready.set() for line in serve.stdout if line.startswith("ready")], daemon=True).start()
        assert ready.wait(120), "vexm sim serve did not say ready"
        run = subprocess.run([sys.executable, "-m", "vexm_bt.cli", "run", f"trees/{tree}.yaml", "--param", f"object={obj}",
                              "--robot", str(robot), "--checks", "oracle", "--json", "--log", str(tmp_path / "run")],
                             cwd=ROOT, capture_output=True, text=True, timeout=900)
    finally:
        serve.terminate()
        try:
            serve.wait(timeout=20)
        except subprocess.TimeoutExpired:
            serve.kill()
    summary = json.loads(run.stdout.strip().splitlines()[-1])
    assert summary["success"], (summary.get("status"), summary.get("reason"), run.stderr[-2000:])
    devices = summary["devices"]
    assert (devices["base"]["type"], devices["pan_tilt"]["type"], devices["arm"]["type"]) == ("p2os", "ptu46", "jaco-rosbridge")
    assert summary["devices_stopped"] and not summary["stop_problems"]
