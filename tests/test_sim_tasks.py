"""The lab tasks in the simulator with oracle checks: every object over several seeds with faults off,
and each simulator fault kind detected, recovered and logged (issue 3's acceptance runs)."""

from __future__ import annotations

import json
from pathlib import Path

import pytest

from tests.test_lab_tasks import _check_log, _shared_session
from vexm_bt import cli, trees

ROOT = Path(__file__).resolve().parents[1]
NO_FAULT_SEEDS = 2  # the 20-seed acceptance runs are measured (docs/measurements.md); 2 keep CI within its budget
OBJECTS = [("bring_object", o) for o in ("spraybottle", "screwdriver", "hammer", "cup")]
OBJECTS += [("put_away", o) for o in ("screwdriver", "hammer", "spanner")]


def _run(tree: str, params: dict, seed: int, faults: str, folder: Path, capsys, checks: str = "oracle") -> tuple[int, dict]:
    args = [x for k, v in params.items() for x in ("--param", f"{k}={v}")]
    code = cli.main(
        [
            "run",
            str(ROOT / "trees" / f"{tree}.yaml"),
            *args,
            "--world",
            "sim",
            "--checks",
            checks,
            "--faults",
            faults,
            "--seed",
            str(seed),
            "--json",
            "--rate",
            "0",
            "--log",
            str(folder),
        ]
    )
    out, err = capsys.readouterr()
    assert err == ""
    return code, json.loads(out.strip().splitlines()[-1])


@pytest.mark.parametrize(("tree", "obj"), OBJECTS, ids=[f"{t}-{o}" for t, o in OBJECTS])
def test_every_object_over_several_seeds_without_faults(tree, obj, tmp_path, capsys, monkeypatch):
    monkeypatch.setattr(trees, "PlanningSession", _shared_session)
    for seed in range(NO_FAULT_SEEDS):
        params = {"object": obj, "source": "table" if seed % 2 == 0 else "shelf"}
        code, summary = _run(tree, params, seed, "", tmp_path / f"s{seed}", capsys)
        assert code == 0 and summary["success"], (seed, params, summary["status"])
        assert summary["faults_injected"] == 0 and summary["failures_detected"] == 0, (seed, summary)
        assert summary["world"] == "sim"


# each fault kind, on the task whose actions it can hit
FAULT_CASES = [
    ("grasp_slip", "bring_object", "spraybottle"),
    ("grasp_slip", "put_away", "hammer"),
    ("place_miss", "put_away", "screwdriver"),
    ("base_short", "bring_object", "cup"),
    ("base_turned", "put_away", "spanner"),
    ("person_moved", "bring_object", "hammer"),
    ("lid_stuck", "put_away", "hammer"),
]


@pytest.mark.parametrize(("kind", "tree", "obj"), FAULT_CASES, ids=[f"{k}-{t}-{o}" for k, t, o in FAULT_CASES])
def test_each_fault_kind_is_detected_and_recovered(kind, tree, obj, tmp_path, capsys, monkeypatch):
    monkeypatch.setattr(trees, "PlanningSession", _shared_session)
    injected = 0
    for seed in range(4):
        folder = tmp_path / f"s{seed}"
        code, summary = _run(tree, {"object": obj}, seed, f"{kind}:0.5", folder, capsys)
        assert code == 0 and summary["success"], (seed, summary["status"])
        logged = _check_log(folder)  # every effective fault is followed by a failing check naming it
        assert logged["faults_detected"] == logged["faults_recovered"] == logged["faults_injected"]
        assert all(f["kind"] == kind for f in summary["faults"])
        injected += summary["faults_injected"]
    assert injected >= 1, f"{kind} never fired in 4 seeds at 0.5"
