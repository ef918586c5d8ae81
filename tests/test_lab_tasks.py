"""Both lab task classes, from the YAML trees, with noop and flip faults over 8 seeds.

Each run goes through ``vexm run TREE --param ... --faults noop:0.3,flip:0.3``; the tree is
compiled afresh for every seed, but the planning session (PDDL read once, plans cached by
goal and state) is shared by all seeds of one (tree, params): ``load_tree`` is given the
session built for the first seed. That keeps 220 runs to about a minute or two.
"""

from __future__ import annotations

import json
from pathlib import Path

import pytest

from vexm_bt import cli, trees
from vexm_bt.fault_tally import score_faults
from vexm_bt.planning.session import PlanningSession

ROOT = Path(__file__).resolve().parents[1]
MEASURED_SEEDS = 20  # the full 20-seed runs of every case: docs/measurements.md
SEEDS_PER_CASE = 2  # CI keeps to its budget: each case runs its own 2 of those 20 seeds, so the 11 cases run all 20 once
FAULTS = "noop:0.3,flip:0.3"

CASES = [
    ("bring_object", {"object": o, "source": s})
    for o in ("spraybottle", "screwdriver", "hammer", "cup")
    for s in ("table", "shelf")
]
CASES += [("put_away", {"object": o}) for o in ("screwdriver", "hammer", "spanner")]

_SESSIONS: dict[tuple, PlanningSession] = {}


def _shared_session(domain, problem, **kwargs) -> PlanningSession:
    key = (str(Path(domain).resolve()), str(Path(problem).resolve()), tuple(sorted(kwargs.items())))
    if key not in _SESSIONS:
        _SESSIONS[key] = PlanningSession(domain, problem, **kwargs)
    return _SESSIONS[key]


def _check_log(folder: Path) -> dict:
    events = [json.loads(line) for line in (folder / "events.jsonl").read_text().splitlines()]
    assert events[0]["event"] == "run_start" and events[-1]["event"] == "task_end"
    assert events[-1]["status"] == "success"
    faults = [e["id"] for e in events if e["event"] == "fault"]
    assert len(faults) == len(set(faults)), f"fault ids logged twice: {faults}"
    effective = [e for e in events if e["event"] == "fault" and e["effective"]]
    score = score_faults(events)
    for fault in effective:
        by = [c for c, ids in score.detections if fault["id"] in ids]
        assert by, f"fault {fault['id']} ({fault['kind']} at {fault['step']}) is never detected by a check"
        assert by[0]["plan"] == fault["plan"]
    assert {f["id"] for f in score.faults if f["recovered"]} == {e["id"] for e in effective}
    summary = json.loads((folder / "summary.json").read_text())
    assert summary["faults_injected"] == len(effective)
    assert summary["faults"] == score.faults
    return summary


@pytest.mark.parametrize(("tree", "params"), CASES, ids=[f"{t}-{'-'.join(p.values())}" for t, p in CASES])
def test_task_recovers_from_every_fault(tree, params, tmp_path, capsys, monkeypatch):
    monkeypatch.setattr(trees, "PlanningSession", _shared_session)
    first = CASES.index((tree, params)) * SEEDS_PER_CASE
    seeds = [(first + k) % MEASURED_SEEDS for k in range(SEEDS_PER_CASE)]
    param_args = [x for k, v in params.items() for x in ("--param", f"{k}={v}")]
    injected_total = 0
    for seed in seeds:
        folder = tmp_path / f"seed{seed}"
        code = cli.main(
            ["run", str(ROOT / "trees" / f"{tree}.yaml"), *param_args, "--faults", FAULTS, "--seed", str(seed)]
            + ["--json", "--rate", "0", "--log", str(folder)]
        )
        out, err = capsys.readouterr()
        assert err == ""
        printed = json.loads(out.strip().splitlines()[-1])
        assert code == 0, (seed, printed)
        assert printed["success"] is True
        summary = _check_log(folder)
        assert summary["faults_detected"] == summary["faults_recovered"] == summary["faults_injected"], seed
        assert summary["replans"] >= summary["faults_injected"]
        assert summary["params"] == {"source": "table", **params}
        injected_total += summary["faults_injected"]
    assert injected_total >= len(seeds)  # at 0.3 and 0.3 the faults really happen
