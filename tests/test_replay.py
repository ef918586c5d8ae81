"""vexm replay: one plain line per event, pacing by the timestamps, step mode, the live screen, bad logs."""

from __future__ import annotations

import io
import json
import re
import time
from pathlib import Path

import pytest
from rich.console import Console

from vexm_bt.cli import EXIT_BAD_INPUT, EXIT_OK, main
from vexm_bt.replay import ReplayState, replay
from vexm_bt.view import format_event, render

ROOT = Path(__file__).resolve().parents[1]
GRASP = "grasp(robot, robothand, cup, table)"


def write_log(folder: Path, events: list[dict]) -> Path:
    folder.mkdir(parents=True, exist_ok=True)
    (folder / "events.jsonl").write_text("".join(json.dumps(e) + "\n" for e in events))
    return folder


def small_log(t_step: float = 0.0) -> list[dict]:
    kinds = [
        {"event": "run_start", "tree": "t.yaml", "seed": 0},
        {"event": "plan", "plan": 0, "goal": ["(holding robot cup)"], "steps": [GRASP], "kinds": ["supply"]},
        {"event": "check", "plan": 0, "step": GRASP, "phase": "pre", "atoms": {"(on cup table)": 0.93}, "loss": 0.07, "holds": True},
        {"event": "action_start", "plan": 0, "step": GRASP, "kind": "supply"},
        {"event": "action_end", "plan": 0, "step": GRASP, "status": "succeeded", "reason": ""},
        {"event": "check", "plan": 0, "step": GRASP, "phase": "post", "atoms": {"(holding robot cup)": 0.12}, "loss": 0.88,
         "holds": False, "faults": [0]},
        {"event": "search_start", "plan": 0, "target": "cup", "budget": 30, "policy": "scan"},
        {"event": "task_end", "status": "failure", "ticks": 9, "wall_s": 0.1},
    ]
    return [{"t": round(i * t_step, 4), **e} for i, e in enumerate(kinds)]


def run(capsys, *argv) -> tuple[int, str, str]:
    code = main(list(argv))
    out, err = capsys.readouterr()
    return code, out, err


def test_plain_mode_prints_one_line_per_event_of_a_real_run(capsys, tmp_path):
    log = tmp_path / "run"
    code, _, _ = run(capsys, "run", str(ROOT / "trees" / "bring_object.yaml"), "--faults", "noop:0.3,flip:0.3", "--seed", "3",
                     "--rate", "0", "--quiet", "--log", str(log))
    assert code in (0, 1)
    events = [json.loads(x) for x in (log / "events.jsonl").read_text().splitlines()]
    code, out, err = run(capsys, "replay", str(log), "--speed", "0")
    assert code == EXIT_OK and err == ""
    assert out.splitlines() == [format_event(e) for e in events]
    assert len(events) > 20


def test_speed_scales_the_timestamps(tmp_path):
    folder = write_log(tmp_path / "paced", small_log(t_step=0.1))  # 0.7 s of log
    started = time.perf_counter()
    assert replay(folder, speed=0.0, out=io.StringIO()) == 8
    fast = time.perf_counter() - started
    started = time.perf_counter()
    assert replay(folder, speed=1.0, out=io.StringIO()) == 8
    real = time.perf_counter() - started
    started = time.perf_counter()
    assert replay(folder, speed=2.0, out=io.StringIO()) == 8
    double = time.perf_counter() - started
    assert fast < 0.2 and real >= 0.69 and 0.345 <= double < 0.6


def test_step_mode_waits_for_a_line_per_event_and_q_stops(tmp_path, monkeypatch):
    folder = write_log(tmp_path / "step", small_log())
    monkeypatch.setattr("sys.stdin", io.StringIO("\n\n\nq\n"))
    out = io.StringIO()
    assert replay(folder, step=True, out=out) == 3
    assert len(out.getvalue().splitlines()) == 3
    monkeypatch.setattr("sys.stdin", io.StringIO("\n"))  # end of input: the rest plays without waiting
    assert replay(folder, step=True, out=io.StringIO()) == 8


def test_the_live_screen_shows_step_check_atoms_search_and_plan(tmp_path):
    state = ReplayState("vexm replay test")
    for e in small_log()[:6]:
        state.apply(e)
    console = Console(record=True, width=120, file=io.StringIO())
    console.print(render(state.snapshot()))
    screen = console.export_text()
    assert "plan 0: (holding robot cup)" in screen and GRASP in screen
    assert "(holding robot cup) 0.12" in screen and "fails" in screen and "loss" in screen and "0.88" in screen
    assert "failures=1" in screen and "checks=2" in screen
    state.apply(small_log()[6])
    console = Console(record=True, width=120, file=io.StringIO())
    console.print(render(state.snapshot()))
    assert "scan search for cup: started, budget 30" in console.export_text()


@pytest.mark.parametrize("line, words", [
    ('{"t": 0.3, "event": "check", "pla', "not a JSON line"),
    ('[1, 2]', "not an event"),
    ('{"t": 0.3, "event": "check", "plan": 0, "step": "x", "phase": "pre", "holds": true, "loss": 0}', "without atoms"),
    ('{"t": 0.3, "event": "check", "plan": 0, "step": "x", "phase": "pre", "holds": true, "loss": 0, "atoms": {"a": null}}',
     "not numbers"),
])
def test_a_malformed_line_is_one_error_naming_file_and_line(capsys, tmp_path, line, words):
    folder = tmp_path / "bad"
    folder.mkdir()
    good = [json.dumps(e) for e in small_log()[:2]]
    (folder / "events.jsonl").write_text("\n".join([*good, line, *good]) + "\n")
    code, out, err = run(capsys, "replay", str(folder), "--speed", "0")
    assert code == EXIT_BAD_INPUT and out == ""  # nothing is played from a bad log
    assert err.splitlines() == [err.strip()] and f"{folder / 'events.jsonl'}:3:" in err and words in err


def test_a_missing_log_or_a_negative_speed_is_one_line(capsys, tmp_path):
    code, _, err = run(capsys, "replay", str(tmp_path), "--speed", "0")
    assert code == EXIT_BAD_INPUT and "no events.jsonl here" in err and str(tmp_path) in err
    folder = write_log(tmp_path / "ok", small_log())
    code, _, err = run(capsys, "replay", str(folder), "--speed", "-1")
    assert code == EXIT_BAD_INPUT and "--speed" in err and len(err.splitlines()) == 1


# ---------------------------------------------------------------- the live view and the replay agree


@pytest.fixture(scope="module")
def live_run(tmp_path_factory):
    """A faulty bring run with the live view's snapshot taken after every tick: (snapshots by tick, events, summary)."""
    from vexm_bt.run import task as running
    from vexm_bt.run.config import RunConfig
    from vexm_bt.view import take_snapshot

    log = tmp_path_factory.mktemp("live") / "run"
    snaps = {}

    def in_view(executive, view, runlog, title):
        executive.on_tick = lambda ex: snaps.__setitem__(ex.ticks, take_snapshot(title, ex.ticks, ex.root, ex.runtime))
        return executive.run()

    config = RunConfig(tree=str(ROOT / "trees" / "bring_object.yaml"), faults="noop:0.3,flip:0.3", seed=3, rate=0.0, log=str(log))
    monkey = pytest.MonkeyPatch()
    monkey.setattr(running, "run_in_view", in_view)
    try:
        summary = running.run_task(config, view="live")
    finally:
        monkey.undo()
    events = [json.loads(x) for x in (log / "events.jsonl").read_text().splitlines()]
    assert summary["searches"] > 0 and summary["faults_injected"] > 0  # the run exercises what is compared
    return snaps, events, summary


def screen(snap) -> str:
    console = Console(record=True, width=200, file=io.StringIO())
    console.print(render(snap))
    return console.export_text()


def test_replay_shows_the_runs_tick_and_footer_after_every_tick(live_run):
    from vexm_bt.view import footer

    snaps, events, summary = live_run
    state, after = ReplayState("replay"), {}
    for e in events:
        state.apply(e)
        after[state.tick] = state.snapshot()  # the replay's screen after the last event of each tick
    assert state.tick == summary["ticks"] == max(snaps)
    compared = [tick for tick in after if tick in snaps]
    assert len(compared) > len(snaps) / 2  # most ticks write events: the replay stops at each of them
    for tick in compared:
        assert footer(after[tick].stats) == footer(snaps[tick].stats), tick
    counts = after[state.tick].stats
    assert (counts["actions"], counts["checks"], counts["failures"], counts["searches"], counts["replans"], counts["faults"]) == (
        summary["actions_executed"], summary["checks"], summary["failures_detected"], summary["searches"], summary["replans"],
        summary["faults_injected"])


def test_the_search_is_named_by_kind_and_target_and_cleared_when_it_ends(live_run):
    snaps, events, _ = live_run
    last = {}
    for e in events:
        if e["event"].startswith("search_"):
            last[e["tick"]] = e
    assert last
    for tick, e in last.items():
        shown = screen(snaps[tick])
        if e["event"] == "search_end":
            assert snaps[tick].search is None and "search for" not in shown, shown
        else:
            assert f"reveal search for {e['target']}: step {e['step']}/" in shown
    text = "\n".join(format_event(e) for e in events) + "".join(screen(s) for s in snaps.values())
    assert not re.search(r"_?[A-Z]\w*Search", text)  # no class name such as _RevealSearch


def test_each_literal_shows_its_own_probability_and_the_goal_check_its_plan(live_run):
    snaps, events, _ = live_run
    held = [e for e in events if e["event"] == "check" and e["holds"]]
    assert any(a.startswith("(not ") for e in held for a in e["atoms"])
    for e in held:  # a check holds only when every literal does: none may read as below 0.5
        for literal in e["atoms"]:
            value = float(format_event(e).split(f"{literal}=", 1)[1][:4])
            assert value >= 0.5, (literal, format_event(e))
    goals = [e for e in events if e["event"] == "check" and e["phase"] == "goal"]
    assert goals and all(f"check goal of plan {e['plan']}: " in format_event(e) for e in goals)
    final = screen(snaps[max(snaps)])
    assert "goal goal" not in final and "goal of plan" in final
    negated = {"t": 0.0, "event": "check", "plan": 0, "step": GRASP, "phase": "post", "holds": True, "loss": 0.0,
               "atoms": {"(not (free robot robothand))": 0.02}}
    state = ReplayState("x")
    state.apply(negated)
    assert "(not (free robot robothand)) 0.98" in screen(state.snapshot())
    assert format_event(negated).endswith("(not (free robot robothand))=0.98")
