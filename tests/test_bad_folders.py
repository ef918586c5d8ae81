"""Malformed run folders and experiment folders, generated from a real run with a seed: one error line, exit 2.

Each case breaks one thing of a real log or result line (a field of the wrong type, a missing key,
a line that is no object, a huge timestamp, bytes that are no UTF-8). ``vexm replay`` and ``vexm
report`` must then print one ``vexm: error:`` line naming the file and the line, with a fix, and
exit 2; a change that no reader relies on may pass, but then nothing downstream may raise.
"""

from __future__ import annotations

import io
import json
import random
import shutil
import time
from pathlib import Path

import pytest
from rich.console import Console

from vexm_bt.cli import EXIT_BAD_INPUT, EXIT_OK, main
from vexm_bt.eventlog import load_events
from vexm_bt.replay import ReplayState
from vexm_bt.report.stats import attempts
from vexm_bt.view import format_event, render

ROOT = Path(__file__).resolve().parents[1]

# values of the wrong type for a field of each type
WRONG = {
    "number": ["x", None, [], {}, True, "1.5"],
    "int": ["x", None, 1.5, [], True],
    "count": [-1, "3", 2.5, None],
    "bool": ["yes", None, 1, [], "true"],
    "str": [3, None, [], {}, True],
    "strs": ["x", 3, [1, 2], {}, None],
    "list": ["x", 3, {}, None],
    "object": ["x", 3, [], None],
}
# what the readers use of a result line and of its summary (the report's tables and totals)
RECORD = {"episode": "str", "object": "str", "summary": "object", "index": "int", "faults": "strs"}
SUMMARY = {"success": "bool", "wall_s": "number", "ticks": "number", "actions_executed": "number", "checks": "number",
           "faults": "list", "faults_injected": "count", "faults_recovered": "count", "false_alarms": "count"}
# what the replay and the report use of each event kind
EVENT = {"t": "number", "event": "str"}
FIELDS = {
    "check": {"plan": "int", "step": "str", "phase": "str", "atoms": "object", "holds": "bool", "loss": "number"},
    "action_start": {"plan": "int", "step": "str"},
    "action_end": {"plan": "int", "step": "str", "status": "str"},
    "plan": {"plan": "int", "goal": "strs", "steps": "strs", "primals": "list"},
    "replan": {"plan": "int", "goal": "strs", "steps": "strs"},
    "search_step": {"step": "int", "p": "number"},
    "task_end": {"ticks": "count"},
}
REQUIRED = {"check": ["plan", "step", "phase", "atoms", "holds", "loss"], "action_start": ["plan", "step"],
            "action_end": ["plan", "step", "status"], "plan": ["plan", "goal", "steps"], "replan": ["plan", "goal", "steps"]}
NOT_EVENTS = ["[1, 2]", "3", '"check"', "null", '{"t": 1.0}', '{"event": "check"}', '{"t": "1", "event": "plan"}',
              '{"t": 1.0, "event": 7}', '{"t": 0.1, "event": "check", "pla', "[" * 100_000, "1" * 5000]
HUGE_T = ["1e300", "1e400", "Infinity", "-Infinity", "NaN", "1" * 400, "-1e12"]


@pytest.fixture(scope="module")
def real_run(tmp_path_factory) -> Path:
    folder = tmp_path_factory.mktemp("real") / "run"
    code = main(["run", str(ROOT / "trees" / "bring_object.yaml"), "--faults", "noop:0.3,flip:0.3", "--seed", "3",
                 "--rate", "0", "--quiet", "--log", str(folder)])
    assert code in (EXIT_OK, 1)
    return folder


@pytest.fixture(scope="module")
def real_experiment(real_run, tmp_path_factory) -> Path:
    """An experiment folder of two episodes made of the real run (what vexm experiment writes, without the sim)."""
    folder = tmp_path_factory.mktemp("exp") / "exp"
    summary = json.loads((real_run / "summary.json").read_text())
    lines = []
    for i, source in enumerate(("table", "shelf")):
        episode = f"{i:04d}-spraybottle-{source}-s3"
        shutil.copytree(real_run, folder / "episodes" / episode)
        lines.append(json.dumps({"episode": episode, "index": i, "object": "spraybottle", "source": source, "seed": 3,
                                 "faults": ["noop"], "config": "c0ffee", "summary": {**summary, "log": f"episodes/{episode}"}}))
    (folder / "results.jsonl").write_text("\n".join(lines) + "\n")
    return folder


def one_error_line(capsys, argv: list[str], *words: str) -> str:
    code = main(argv)
    out, err = capsys.readouterr()
    assert code == EXIT_BAD_INPUT, (argv, out[-300:], err)
    assert out == "" and len(err.splitlines()) == 1 and "Traceback" not in err, err
    assert err.startswith("vexm: error: ") and "(fix: " in err, err
    for word in words:
        assert word in err, (word, err)
    return err


def break_event_line(lines: list[str], rng: random.Random) -> tuple[list[str], int]:
    """(the log's lines with one thing a reader relies on broken, the broken line's number)."""
    lines = list(lines)
    n = rng.randrange(len(lines))
    event = json.loads(lines[n])
    how = rng.choice(["wrong type", "wrong type", "missing", "not an event", "huge t"])
    fields = {**EVENT, **FIELDS.get(event["event"], {})}
    present = [f for f in fields if f in event]
    if how == "not an event":
        lines[n] = rng.choice(NOT_EVENTS)
    elif how == "huge t":
        lines[n] = lines[n].replace(f'"t": {json.dumps(event["t"])}', f'"t": {rng.choice(HUGE_T)}', 1)
    elif how == "missing":
        event.pop(rng.choice([*EVENT, *REQUIRED.get(event["event"], [])]))
        lines[n] = json.dumps(event)
    else:
        field = rng.choice(present)
        event[field] = rng.choice(WRONG[fields[field]])
        lines[n] = json.dumps(event)
    return lines, n + 1


def nothing_downstream_raises(folder: Path) -> None:
    """A log the reader accepted: the terminal replay's screens and the report's executions build without error."""
    events = load_events(folder)
    state = ReplayState("replay")
    for e in events:
        state.apply(e)
        format_event(e)
    Console(file=io.StringIO(), width=120).print(render(state.snapshot()))
    attempts(events)


@pytest.mark.parametrize("seed", range(30))
def test_a_broken_event_line_is_one_error_naming_the_line(capsys, tmp_path, real_run, seed):
    rng = random.Random(seed)
    lines = (real_run / "events.jsonl").read_text().splitlines()
    broken, n = break_event_line(lines, rng)
    folder = tmp_path / "run"
    folder.mkdir()
    (folder / "events.jsonl").write_text("\n".join(broken) + "\n")
    started = time.perf_counter()
    one_error_line(capsys, ["replay", str(folder), "--speed", "1"], f"{folder / 'events.jsonl'}:{n}:")
    assert time.perf_counter() - started < 5.0  # refused before any waiting


@pytest.mark.parametrize("seed", range(10))
def test_a_change_no_reader_uses_is_played_without_error(capsys, tmp_path, real_run, seed):
    rng = random.Random(1000 + seed)
    events = [json.loads(x) for x in (real_run / "events.jsonl").read_text().splitlines()]
    n = rng.randrange(len(events))
    unread = [k for k in events[n] if k not in {**EVENT, **FIELDS.get(events[n]["event"], {})}]
    if not unread:
        pytest.skip("every field of this event is read")
    events[n][rng.choice(unread)] = rng.choice([None, "x", [1, {"a": []}], {"deep": [[1]]}, -3])
    folder = tmp_path / "run"
    folder.mkdir()
    (folder / "events.jsonl").write_text("".join(json.dumps(e) + "\n" for e in events))
    code = main(["replay", str(folder), "--speed", "0"])
    _, err = capsys.readouterr()
    assert code in (EXIT_OK, EXIT_BAD_INPUT) and "Traceback" not in err and len(err.splitlines()) <= 1
    if code == EXIT_OK:
        nothing_downstream_raises(folder)


def test_a_jump_in_time_is_refused_at_speed_and_played_at_speed_0(capsys, tmp_path, real_run):
    events = [json.loads(x) for x in (real_run / "events.jsonl").read_text().splitlines()]
    events[-1]["t"] = 5e8  # 16 years after the previous event: a wait nobody means
    folder = tmp_path / "run"
    folder.mkdir()
    (folder / "events.jsonl").write_text("".join(json.dumps(e) + "\n" for e in events))
    one_error_line(capsys, ["replay", str(folder)], f"{folder / 'events.jsonl'}:{len(events)}:", "--speed 0")
    assert main(["replay", str(folder), "--speed", "0"]) == EXIT_OK
    assert len(capsys.readouterr().out.splitlines()) == len(events)
    for speed in ("nan", "-1"):
        one_error_line(capsys, ["replay", str(folder), "--speed", speed], "--speed")


def test_bytes_that_are_not_utf8_are_one_line(capsys, tmp_path, real_run):
    folder = tmp_path / "run"
    folder.mkdir()
    (folder / "events.jsonl").write_bytes((real_run / "events.jsonl").read_bytes()[:200] + b"\xff\xfe\x00garbage\n")
    one_error_line(capsys, ["replay", str(folder)], str(folder / "events.jsonl"))


def break_result_line(record: dict, rng: random.Random) -> dict | list | str | int | None:
    """A result line with one thing the report reads broken."""
    record = json.loads(json.dumps(record))
    how = rng.choice(["record", "summary", "summary", "missing", "fault", "shape", "episode"])
    if how == "shape":
        return rng.choice([[record], "summary", 3, None])
    if how == "episode":
        record["episode"] = rng.choice(["../..", "a/b", "", ".."])
    elif how == "record":
        field = rng.choice(list(RECORD))
        record[field] = rng.choice(WRONG[RECORD[field]])
    elif how == "summary":
        field = rng.choice(list(SUMMARY))
        record["summary"][field] = rng.choice(WRONG[SUMMARY[field]])
    elif how == "missing":
        inside = rng.random() < 0.5
        target = record["summary"] if inside else record
        target.pop(rng.choice(["success", "wall_s", "ticks", "checks"] if inside else ["episode", "object", "summary"]))
    else:
        record["summary"]["faults"] = [rng.choice([{"kind": 3, "detected": True, "recovered": False},
                                                   {"kind": "noop", "detected": "no", "recovered": False},
                                                   {"kind": "noop"}, "noop", None])]
    return record


@pytest.mark.parametrize("seed", range(20))
def test_a_broken_experiment_folder_is_one_error(capsys, tmp_path, real_experiment, seed):
    rng = random.Random(2000 + seed)
    folder = tmp_path / "exp"
    shutil.copytree(real_experiment, folder)
    results = folder / "results.jsonl"
    records = [json.loads(x) for x in results.read_text().splitlines()]
    k = rng.randrange(len(records))
    if rng.random() < 0.3:  # an episode's log instead of its result line
        events = folder / "episodes" / records[k]["episode"] / "events.jsonl"
        broken, n = break_event_line(events.read_text().splitlines(), rng)
        events.write_text("\n".join(broken) + "\n")
        one_error_line(capsys, ["report", str(folder)], f"{events}:{n}:")
        return
    lines = [json.dumps(r) for r in records]
    lines[k] = json.dumps(break_result_line(records[k], rng))
    results.write_text("\n".join(lines) + "\n")
    one_error_line(capsys, ["report", str(folder)], f"{results}:{k + 1}:")


def test_the_real_experiment_reports_and_a_config_of_the_wrong_shape_only_loses_the_title(capsys, tmp_path, real_experiment):
    folder = tmp_path / "exp"
    shutil.copytree(real_experiment, folder)
    (folder / "experiment.json").write_text("[1, 2]")
    assert main(["report", str(folder)]) == EXIT_OK
    capsys.readouterr()
    assert "vexm experiment exp<" in (folder / "report.html").read_text().replace("</title>", "<")
    (folder / "results.jsonl").write_bytes(b"\xff\xfe\n")
    one_error_line(capsys, ["report", str(folder)], str(folder / "results.jsonl"))
    shutil.rmtree(folder / "figures")
    (folder / "figures").write_text("in the way")
    (folder / "results.jsonl").write_text((real_experiment / "results.jsonl").read_text())
    one_error_line(capsys, ["report", str(folder)], "cannot write the report", "figures")
