"""A run's true success: where the world knows the ground truth, the last goal check of every plan must hold there too
(a goal read as holding from pixels may not). The symbolic world tells no truth: None."""

from __future__ import annotations

import json
from pathlib import Path

from vexm_bt.experiment.results import aggregate
from vexm_bt.run.task import true_success


def _events(folder, *checks):
    folder.mkdir(parents=True, exist_ok=True)
    with open(folder / "events.jsonl", "w", encoding="utf-8") as f:
        for plan, truth in checks:
            f.write(json.dumps({"event": "check", "phase": "goal", "plan": plan, "holds": True, "truth": truth}) + "\n")
    return folder


def test_the_last_goal_check_of_each_plan_decides(tmp_path):
    assert true_success(True, _events(tmp_path / "a", (0, True), (1, True))) is True
    assert true_success(True, _events(tmp_path / "b", (0, True), (1, False))) is False  # read as held, it was not
    assert true_success(True, _events(tmp_path / "c", (0, False), (0, True), (1, True))) is True  # re-checked later
    assert true_success(False, _events(tmp_path / "d", (0, True))) is False
    assert true_success(False, _events(tmp_path / "f")) is False  # a failed run, whatever it checked
    assert true_success(True, _events(tmp_path / "e")) is None  # no truth told
    assert true_success(True, tmp_path / "missing") is None


def test_the_experiment_counts_true_successes():
    records = [{"object": "cup", "faults": [], "episode": f"e{i}", "summary": s} for i, s in enumerate([
        {"success": True, "true_success": True, "wall_s": 1, "actions_executed": 1, "checks": 1},
        {"success": True, "true_success": False, "wall_s": 1, "actions_executed": 1, "checks": 1},
        {"success": False, "true_success": False, "wall_s": 1, "actions_executed": 1, "checks": 1}])]
    totals = aggregate(records)
    assert totals["successes"] == 2 and totals["true_successes"] == 1
    assert aggregate([{**records[0], "summary": {**records[0]["summary"], "true_success": None}}])["true_successes"] is None


def test_a_sim_run_tells_its_true_success(tmp_path):
    import pytest

    pytest.importorskip("pybullet")
    from vexm_bt.run.config import RunConfig
    from vexm_bt.run.task import run_task

    summary = run_task(RunConfig(tree=str(Path(__file__).parents[1] / "trees" / "bring_object.yaml"), param=("object=cup", "source=table"), world="sim", seed=0,
                                 rate=0.0, log=str(tmp_path / "run"), checks="oracle"))
    assert summary["success"] is True and summary["true_success"] is True
    events = [json.loads(line) for line in (tmp_path / "run" / "events.jsonl").read_text().splitlines()]
    posts = [e for e in events if e["event"] == "check" and e["phase"] == "post"]
    # each post-check tells whether the action's effects really held (oracle checks read the truth: all agree)
    assert posts and all(e["truth"] is e["holds"] for e in posts)
    assert all("truth" not in e for e in events if e["event"] == "check" and e["phase"] == "pre")
    goal_checks = [json.loads(line) for line in (tmp_path / "run" / "events.jsonl").read_text().splitlines()
                   if '"phase": "goal"' in line]
    assert goal_checks and all(isinstance(e["truth"], bool) for e in goal_checks)
