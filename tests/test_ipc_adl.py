"""The ADL part of the outside suite: IPC domains with conditional effects, quantifiers and
disjunctions run to their goal in the symbolic world with faults, every effective fault detected
and recovered. The files are under tests/fixtures/ipc-adl (see its README); the STRIPS ones are
read from ../shared/pddl-ipc by test_ipc_suite.py.

Each run goes through the real command line,
``vexm run --domain D --problem P --world symbolic --faults noop:0.2 --seed S``.
"""

from __future__ import annotations

import json
from pathlib import Path

import pytest

from tests.test_ipc_suite import run_to_goal

ADL = Path(__file__).parent / "fixtures" / "ipc-adl"
SEEDS = range(2)  # 5 seeds measured (tests/fixtures/ipc-adl/README.md); 2 keep CI in its budget


def _pairs() -> list[tuple[Path, Path]]:
    pairs = []
    for domain in sorted(ADL.glob("*/domain.pddl")):
        pairs.extend((domain, p) for p in sorted(domain.parent.glob("*.pddl")) if p != domain)
    return pairs


PAIRS = _pairs()


def test_the_adl_suite_is_there():
    assert len({d.parent.name for d, _ in PAIRS}) >= 3
    readme = (ADL / "README.md").read_text()
    assert all(f"| {d.parent.name} |" in readme for d, _ in PAIRS)  # every domain names its source


@pytest.mark.parametrize("seed", SEEDS)
@pytest.mark.parametrize(("domain", "problem"), PAIRS, ids=[f"{d.parent.name}/{p.stem}" for d, p in PAIRS])
def test_runs_to_its_goal_with_noop_faults(domain, problem, seed, tmp_path, capsys, monkeypatch):
    summary, world, log = run_to_goal(domain, problem, seed, tmp_path, capsys, monkeypatch)
    session = world.session
    assert session.adl_actions  # the domain is ADL: its steps are read in a state
    # the tree and the log show the domain's own actions
    events = [json.loads(line) for line in (log / "events.jsonl").read_text().splitlines() if line.strip()]
    started = [e["step"] for e in events if e["event"] == "action_start"]
    assert started and {name.split("(")[0] for name in started} <= set(session.actions)
