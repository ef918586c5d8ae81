"""The IPC suite: every domain/problem pair plans, compiles and runs to its goal with faults.

The files are read where they lie (``../shared/pddl-ipc``), never copied. Each run goes
through the real command line, ``vexm run --domain D --problem P --faults noop:0.2``.
"""

from __future__ import annotations

import json
from pathlib import Path

import pytest

from vexm_bt import cli
from vexm_bt.planning.session import holds
from vexm_bt.worlds import symbolic

IPC = Path(__file__).parents[1].parent / "shared" / "pddl-ipc"
if not IPC.is_dir():
    pytest.skip("../shared/pddl-ipc is not here", allow_module_level=True)

SEEDS = range(2)  # 5 seeds measured (docs/measurements.md); 2 keep CI in its budget


def _pairs() -> list[tuple[Path, Path]]:
    pairs = []
    for folder in sorted(p for p in IPC.iterdir() if p.is_dir()):
        domain = folder / "domain.pddl"
        for problem in sorted(folder.glob("*.pddl")):
            if problem != domain:
                pairs.append((domain, problem))
    return pairs


PAIRS = _pairs()


def test_the_suite_is_there():
    assert len({d.parent.name for d, _ in PAIRS}) >= 11
    assert all(d.is_file() for d, _ in PAIRS)


class _RecordingWorld(symbolic.SymbolicWorld):
    """The symbolic world, remembered so the test can read its final atoms."""

    made: list[symbolic.SymbolicWorld] = []

    def __init__(self, *args, **kwargs):
        super().__init__(*args, **kwargs)
        _RecordingWorld.made.append(self)


def run_to_goal(domain: Path, problem: Path, seed: int, tmp_path: Path, capsys, monkeypatch):
    """``vexm run --domain D --problem P --faults noop:0.2`` in the symbolic world: it reaches the goal in the world
    itself (not only in the robot's belief), every effective fault detected and recovered; (summary, world, log)."""
    monkeypatch.setattr(symbolic, "SymbolicWorld", _RecordingWorld)
    _RecordingWorld.made = []
    log = tmp_path / "run"
    argv = ["run", "--domain", str(domain), "--problem", str(problem), "--world", "symbolic", "--faults", "noop:0.2"]
    code = cli.main([*argv, "--seed", str(seed), "--json", "--rate", "0", "--log", str(log)])
    out, err = capsys.readouterr()
    assert err == ""
    summary = json.loads(out.strip().splitlines()[-1])
    assert code == 0, summary
    assert summary["success"] is True and summary["status"] == "success"
    (world,) = _RecordingWorld.made
    final = frozenset(world.atoms)
    assert world.session.goal
    assert not [str(g) for g in world.session.goal if not holds(final, g)]
    injected = summary["faults_injected"]
    assert injected == summary["faults_detected"] == summary["faults_recovered"]
    assert summary["replans"] >= injected
    assert summary["false_alarms"] == 0
    assert summary["actions_executed"] >= 1
    assert json.loads((log / "summary.json").read_text())["faults_injected"] == injected
    return summary, world, log


@pytest.mark.parametrize("seed", SEEDS)
@pytest.mark.parametrize(("domain", "problem"), PAIRS, ids=[f"{d.parent.name}/{p.stem}" for d, p in PAIRS])
def test_runs_to_its_goal_with_noop_faults(domain, problem, seed, tmp_path, capsys, monkeypatch):
    run_to_goal(domain, problem, seed, tmp_path, capsys, monkeypatch)
