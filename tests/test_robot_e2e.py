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

from vexm_bt.fault_tally import score_faults

ROOT = Path(__file__).parents[1]
FAULTS = "grasp_slip:0.5,base_turned:0.5"  # the faults


def _serve_available() -> bool:
    out = subprocess.run([sys.executable, "-m", "vexm_bt.cli", "sim", "serve", "--help"], cwd=ROOT, capture_output=True, text=True)
    return out.returncode == 0


def served_run(folder: Path, seed: int, tree: str, obj: str, *serve_args: str,
               checks: str = "oracle", run_args: tuple[str, ...] = ()) -> tuple[dict, list[dict], subprocess.CompletedProcess]:
    """Serve the lab (seed, extra options), run the tree on it (extra ``run_args``); its summary, its events and the
    run's process."""
    pytest.importorskip("pybullet")
    if not _serve_available():
        pytest.skip("vexm sim serve is not available")
    folder.mkdir(parents=True, exist_ok=True)
    robot = folder / "robot.yaml"
    serve = subprocess.Popen([sys.executable, "-m", "vexm_bt.cli", "sim", "serve", "--seed", str(seed), "--write-robot", str(robot),
                              *serve_args], cwd=ROOT, stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True)
    try:
        ready = threading.Event()
        threading.Thread(target=lambda: [ready.set() for line in serve.stdout if line.startswith("ready")], daemon=True).start()
        if not ready.wait(120):
            serve.kill()
            pytest.fail(f"vexm sim serve did not say ready (exit {serve.wait()})")
        run = subprocess.run([sys.executable, "-m", "vexm_bt.cli", "run", f"trees/{tree}.yaml", "--param", f"object={obj}",
                              "--robot", str(robot), "--checks", checks, "--json", "--log", str(folder / "run"), *run_args],
                             cwd=ROOT, capture_output=True, text=True, timeout=900)
    finally:
        serve.terminate()
        try:
            serve.wait(timeout=20)
        except subprocess.TimeoutExpired:
            serve.kill()
    summary = json.loads(run.stdout.strip().splitlines()[-1])
    events = [json.loads(line) for line in (folder / "run" / "events.jsonl").read_text().splitlines()]
    return summary, events, run


@pytest.mark.slow
# the seeds were chosen, by trying, so that faults fire on them (base_turned on put-away's, both kinds on bring's);
# what is asserted is what must hold on any seed where the task succeeds. Measured seeds: docs/robot.md
# CI runs one task (put-away covers every skill bring uses but the hand-over, and the toolbox): a served
# run takes minutes; bring's seeds (2 fires both kinds) and the fault-free runs are measured in docs/robot.md
@pytest.mark.parametrize(("tree", "obj", "seeds"), [("put_away", "hammer", (3,))])
def test_faults_on_the_served_robot_are_detected_and_recovered(tmp_path, tree, obj, seeds):
    injected = 0
    for seed in seeds:
        summary, events, run = served_run(tmp_path / f"s{seed}", seed, tree, obj, "--faults", FAULTS)
        assert summary["success"], (seed, summary.get("status"), summary.get("reason"), run.stderr[-2000:])
        assert summary["faults_scored"] and summary["devices_stopped"] and not summary["stop_problems"]
        devices = summary["devices"]  # every device command went through the real robot's drivers
        assert (devices["base"]["type"], devices["pan_tilt"]["type"], devices["arm"]["type"]) == ("p2os", "ptu46", "jaco-rosbridge")
        logged = [e for e in events if e["event"] == "fault" and e["effective"]]
        assert summary["faults_injected"] == len(logged) == len(summary["faults"])
        assert {e["kind"] for e in logged} <= {"grasp_slip", "base_turned"}
        score = score_faults(events)
        detected_by = {i for _, ids in score.detections for i in ids}
        recovered = {f["id"] for f in score.faults if f["recovered"]}
        for fault in summary["faults"]:
            assert fault["id"] in detected_by and fault["detected"], (seed, fault)  # a failing check detected it
            assert fault["id"] in recovered and fault["recovered"], (seed, fault)
        assert summary["faults_detected"] == summary["faults_recovered"] == summary["faults_injected"]
        injected += summary["faults_injected"]
    assert injected >= 1, "no fault fired on these seeds: pick others"


@pytest.mark.slow
# every check answered from the served camera's frames by the visual stream, as the sim world's are (one
# implementation, vexm_bt/worlds/check_rig.py); faults off. The measured seeds and tasks: docs/robot.md
def test_vision_checks_carry_a_bring_on_the_served_robot(tmp_path):
    # The served lab runs in real time, so a run's outcome varies with timing: this bring succeeded in 5 of 7 runs
    # on 2026-12-22; in both others every grasp closed and left the cup on the table (in the one traced, its middle
    # was read at the table top: its points were the table just behind it). Up to three attempts, each on a fresh
    # server and with three
    # repairs (the runs that succeeded needed none), so that a failing one ends in a minute or two; each failed
    # attempt's end is printed. Three failures in a row fail the test.
    for attempt in range(3):
        summary, events, run = served_run(tmp_path / f"vision{attempt}", 1, "bring_object", "cup", checks="vision",
                                          run_args=("--retries", "3"))
        if summary["success"]:
            break
        print(f"attempt {attempt + 1}: {summary.get('status')} ({summary.get('reason')})")
    assert summary["success"], (summary.get("status"), summary.get("reason"), run.stderr[-2000:])
    assert summary["true_success"]  # the goals read from pixels hold in the served lab's truth too
    start = next(e for e in events if e["event"] == "run_start")
    assert start["checks"] == "vision" and start["world"] == "robot"
    done = [e["step"] for e in events if e["event"] == "action_end" and e["status"] == "succeeded"]
    assert any(s.startswith("grasp(") for s in done) and any(s.startswith("hand-over(") for s in done)
    assert summary["devices_stopped"] and not summary["stop_problems"]
