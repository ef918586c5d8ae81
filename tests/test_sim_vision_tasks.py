"""The lab tasks in the simulator with the visual stream answering every check: both task classes over
a few seeds with faults off, and each fault kind detected from pixels, checked against the injected
ground truth (no missed fault; false alarms counted in the summary). The 20-seed acceptance runs are
`vexm experiment --checks vision` (README, "The visual stream"); these keep CI within its budget."""

from __future__ import annotations

import json
import re
from pathlib import Path

import pytest

from tests.test_lab_tasks import _check_log, _shared_session
from tests.test_sim_tasks import _run
from vexm_bt import trees
from vexm_bt.fault_tally import score_faults

SEEDS = 4
OBJECTS = {"bring_object": ("spraybottle", "screwdriver", "hammer", "cup"), "put_away": ("screwdriver", "hammer", "spanner")}


@pytest.mark.parametrize("tree", ["bring_object", "put_away"])
def test_both_task_classes_with_vision_checks(tree, tmp_path, capsys, monkeypatch):
    monkeypatch.setattr(trees, "PlanningSession", _shared_session)
    for seed in range(SEEDS):
        objects = OBJECTS[tree]
        params = {"object": objects[seed % len(objects)], "source": "table" if seed % 2 == 0 else "shelf"}
        folder = tmp_path / f"s{seed}"
        code, summary = _run(tree, params, seed, "", folder, capsys, checks="vision")
        assert code == 0 and summary["success"], (seed, params, summary["status"])
        assert summary["faults_injected"] == 0
        # faults off: every failing check is a false alarm, and the summary counts each one
        assert summary["false_alarms"] == len(_failing_checks(folder)), seed


def _events(folder: Path) -> list[dict]:
    return [json.loads(line) for line in (folder / "events.jsonl").read_text().splitlines()]


def _failing_checks(folder: Path) -> list[dict]:
    return [e for e in _events(folder) if e["event"] == "check" and not e["holds"]]


def _objects(atom_text: str) -> set[str]:
    """The arguments of an atom written "(pred a b)", "(not (pred a b))" or "+(pred a b)", less the robot."""
    inner = re.search(r"\(([a-z-]+)((?: [a-z0-9_-]+)*)\)", atom_text)
    return set(inner.group(2).split()) - {"robot"} if inner else set()


def _detected_from_its_atoms(folder: Path) -> None:
    """The check that detected each fault failed on an atom about what the fault changed."""
    events = _events(folder)
    detections = score_faults(events).detections
    for fault in events:
        if fault["event"] != "fault" or not fault["effective"]:
            continue
        check = next(c for c, ids in detections if fault["id"] in ids)
        changed = set().union(*(_objects(c) for c in fault["changed"]))
        failing = [a for a, p in check["atoms"].items() if (p < 0.5) != a.startswith("(not ")]
        assert any(_objects(a) & changed for a in failing), (fault, check["atoms"])


FAULT_CASES = [
    pytest.param("grasp_slip", "bring_object", "spraybottle", id="grasp_slip-bring_object-spraybottle"),
    pytest.param("base_short", "put_away", "screwdriver", id="base_short-put_away-screwdriver"),
]


@pytest.mark.parametrize(("kind", "tree", "obj"), FAULT_CASES)
def test_each_fault_kind_is_detected_from_pixels(kind, tree, obj, tmp_path, capsys, monkeypatch):
    monkeypatch.setattr(trees, "PlanningSession", _shared_session)
    injected = 0
    for seed in range(2):
        folder = tmp_path / f"s{seed}"
        code, summary = _run(tree, {"object": obj}, seed, f"{kind}:0.5", folder, capsys, checks="vision")
        assert code == 0 and summary["success"], (seed, summary["status"])
        logged = _check_log(folder)  # every effective fault is followed by a failing check naming it: none missed
        assert logged["faults_detected"] == logged["faults_injected"] == summary["faults_injected"]
        _detected_from_its_atoms(folder)
        injected += summary["faults_injected"]
    assert injected >= 1, f"{kind} never fired in 2 seeds at 0.5"


@pytest.mark.parametrize(("tree", "obj", "seed"), [("put_away", "screwdriver", 0), ("put_away", "spanner", 2)])
def test_the_tasks_that_succeed_with_vision_checks_keep_succeeding(tree, obj, seed, tmp_path, capsys, monkeypatch):
    """A regression guard: the runs that succeed with every check answered from pixels (the place from odometry
    and the map, the hand's crop for what it holds and for the person's hand at a hand-over) must keep
    succeeding, with no false alarm (faults off)."""
    monkeypatch.setattr(trees, "PlanningSession", _shared_session)
    code, summary = _run(tree, {"object": obj, "source": "table"}, seed, "", tmp_path, capsys, checks="vision")
    assert code == 0 and summary["success"], summary["status"]
    assert summary["false_alarms"] == 0 == len(_failing_checks(tmp_path))
    checks = [e for e in _events(tmp_path) if e["event"] == "check"]
    # the supply action's post-check was read: the item in the toolbox, or in the person's hand
    read = "(inside " + obj + " toolbox)" if tree == "put_away" else "(holding person " + obj + ")"
    assert any(read in c["atoms"] for c in checks)
