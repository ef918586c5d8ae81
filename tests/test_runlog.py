"""The run folder (events flushed as written, summary.json), the terminal view, and Ctrl-C."""

from __future__ import annotations

import io
import json
from pathlib import Path

import numpy as np
import pytest
from rich.console import Console

from vexm_bt.atoms import parse_literal
from vexm_bt.bt.compiler import compile_goals
from vexm_bt.drivers.goals import GoalHandle, GoalStatus
from vexm_bt.errors import VexmError
from vexm_bt.executive import Executive
from vexm_bt.planning.session import PlanningSession
from vexm_bt.planning.steps import ActionKind
from vexm_bt.runlog import RunLog, read_events
from vexm_bt.runtime import Runtime
from vexm_bt.view import format_event, render, take_snapshot
from vexm_bt.worlds.symbolic import SymbolicWorld

ROOT = Path(__file__).resolve().parents[1]
LAB = ROOT / "domains" / "pddl" / "lab"


@pytest.fixture(scope="module")
def session() -> PlanningSession:
    return PlanningSession(LAB / "domain.pddl", LAB / "problems" / "bring-cup-table.pddl")


def open_toolbox_tree(session):
    root, _ = compile_goals(session, [[parse_literal("(clear toolbox)")]], name="open the toolbox")
    return root


def read_lines(folder: Path) -> list[dict]:
    return [json.loads(line) for line in (folder / "events.jsonl").read_text().splitlines()]


# ---------------------------------------------------------------- the run log


def test_events_are_on_disk_while_the_log_is_open(tmp_path):
    log = RunLog(tmp_path / "run")
    log.event("plan", plan=0, steps=["a", "b"])
    assert read_lines(tmp_path / "run") == [{"t": pytest.approx(0.0, abs=1.0), "event": "plan", "plan": 0, "steps": ["a", "b"]}]
    log.event("check", holds=False, loss=np.float64(0.25), row=np.array([0.0, 0.5, 0.5]))
    lines = read_lines(tmp_path / "run")
    assert len(lines) == 2
    assert lines[1]["loss"] == 0.25 and lines[1]["row"] == [0.0, 0.5, 0.5]  # numpy as JSON numbers
    assert log.counts == {"plan": 1, "check": 1}
    assert [e["event"] for e in log.recent] == ["plan", "check"]
    log.close()
    assert read_events(tmp_path / "run") == lines


def test_listeners_see_every_event(tmp_path):
    log = RunLog(None)
    seen = []
    log.listeners.append(seen.append)
    log.event("repair", ok=True)
    assert [e["event"] for e in seen] == ["repair"]
    assert not list(tmp_path.iterdir())  # no folder, no files


def test_summary_is_written_whole(tmp_path):
    log = RunLog(tmp_path / "run")
    log.write_summary({"success": True, "faults_injected": np.int64(2)})
    log.close()
    assert json.loads((tmp_path / "run" / "summary.json").read_text()) == {"success": True, "faults_injected": 2}
    assert sorted(p.name for p in (tmp_path / "run").iterdir()) == ["events.jsonl", "summary.json"]


def test_read_events_of_a_folder_with_no_log(tmp_path):
    with pytest.raises(VexmError, match="no events.jsonl"):
        read_events(tmp_path)


def test_unwritable_run_folder_is_a_vexm_error(tmp_path):
    (tmp_path / "file").write_text("not a folder")
    with pytest.raises(VexmError) as info:
        RunLog(tmp_path / "file" / "run")
    assert info.value.source == str(tmp_path / "file" / "run")
    assert "--log" in info.value.fix


# ---------------------------------------------------------------- the view


def test_render_shows_the_step_and_the_T_row(session):
    root = open_toolbox_tree(session)
    runtime = Runtime(session, SymbolicWorld(session), RunLog(None))
    executive = Executive(root, runtime, rate_hz=0, max_ticks=1)
    executive.setup()
    executive.run()  # one tick: the egocentric steps done, open running (a durable supply action)
    (node,) = root.children
    n = len(node.plan.steps)
    assert node.plan.steps[-1].name == "open(robot, robothand, toolbox)"
    row = " ".join("1.00" if j == n else "0.00" for j in range(n + 2))  # s_n-1 -> s_n under open, failure last

    snap = take_snapshot("vexm run test", executive.ticks, root, runtime)
    assert snap.step == "open(robot, robothand, toolbox)"
    console = Console(record=True, file=io.StringIO(), width=160)
    console.print(render(snap))
    text = console.export_text()
    assert "vexm run test" in text
    assert "open(robot, robothand, toolbox)" in text
    assert "T row" in text
    assert row in text
    assert "pre open(robot, robothand, toolbox)" in text  # the last check
    assert "(clear toolbox)" in text


def test_format_event_of_a_check():
    line = format_event(
        {
            "t": 1.5,
            "event": "check",
            "phase": "post",
            "step": "grasp(robot, robothand, cup, table)",
            "holds": False,
            "loss": 1.0,
            "atoms": {"(holding robot cup)": 0.0},
        }
    )
    assert line == "[   1.500] check post grasp(robot, robothand, cup, table): FAILS loss=1.00 (holding robot cup)=0.00"
    assert format_event({"t": 0.0, "event": "repair", "ok": True}) == "[   0.000] repair ok=True"


# ---------------------------------------------------------------- Ctrl-C


class InterruptingGoal(GoalHandle):
    """A durable action during which the user presses Ctrl-C (at its ``at``-th poll)."""

    def __init__(self, name: str, at: int):
        super().__init__(name)
        self.at, self.polls, self.cancel_calls = at, 0, 0

    def _poll(self) -> None:
        self.polls += 1
        if self.polls >= self.at:
            raise KeyboardInterrupt

    def _cancel(self) -> None:
        self.cancel_calls += 1


class InterruptingWorld(SymbolicWorld):
    def __init__(self, session, at: int):
        super().__init__(session)
        self.at = at
        self.interrupted: list[InterruptingGoal] = []

    def start(self, step):
        if step.kind is ActionKind.SUPPLY:
            handle = InterruptingGoal(step.name, self.at)
            self.interrupted.append(handle)
            return handle
        return super().start(step)


@pytest.mark.parametrize("at", [1, 3], ids=["first-poll", "while-running"])
def test_ctrl_c_stops_cleanly(session, tmp_path, at):
    root = open_toolbox_tree(session)
    world = InterruptingWorld(session, at)
    log = RunLog(tmp_path / "run")
    runtime = Runtime(session, world, log)
    executive = Executive(root, runtime, rate_hz=0)
    executive.setup()

    result = executive.run()  # no KeyboardInterrupt escapes
    assert result.interrupted is True
    assert result.success is False
    assert result.status == "interrupted"
    assert result.ticks == at - 1
    (handle,) = world.interrupted
    assert handle.polls == at
    assert handle.cancel_calls == 1  # the running action was told to stop
    assert handle.status is GoalStatus.CANCELLED

    events = read_lines(tmp_path / "run")  # flushed: the log is still open
    assert [e["step"] for e in events if e["event"] == "action_cancelled"] == ["open(robot, robothand, toolbox)"]
    assert events[-1]["event"] == "task_end"
    assert events[-1]["status"] == "interrupted"
    assert events[-1]["ticks"] == at - 1
    log.close()
