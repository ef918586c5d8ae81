"""Bad input on the command line, generated from seeds: one line, exit 2 (130 for Ctrl-C), bounded time, no traceback.

Families: numbers at the parser; the run folder on every way out of a run; ``vexm plan --json``'s
stdout; the planning time limit (generated problems too large to read or to plan in time); Ctrl-C
while ``vexm`` starts.
"""

from __future__ import annotations

import json
import math
import random
import shutil
import signal
import subprocess
import sys
import time
from pathlib import Path

import pytest

from tests.test_lab_tasks import _shared_session
from vexm_bt import trees
from vexm_bt.__main__ import main as entry
from vexm_bt.cli import build_parser, main
from vexm_bt.errors import PlanningError
from vexm_bt.executive import Executive
from vexm_bt.planning.session import PlanningSession

ROOT = Path(__file__).resolve().parents[1]
LAB = ROOT / "domains" / "pddl" / "lab"
DOMAIN = LAB / "domain.pddl"
PROBLEMS = sorted((LAB / "problems").glob("*.pddl"))
BRING = ROOT / "trees" / "bring_object.yaml"
VEXM = shutil.which("vexm", path=str(Path(sys.executable).parent)) or shutil.which("vexm")
needs_vexm = pytest.mark.skipif(VEXM is None, reason="the vexm console script is not installed")

GRIPPER = """(define (domain gripper-strips)
  (:requirements :strips)
  (:predicates (room ?r) (ball ?b) (gripper ?g) (at-robby ?r) (at ?b ?r) (free ?g) (carry ?o ?g))
  (:action move :parameters (?from ?to)
    :precondition (and (room ?from) (room ?to) (at-robby ?from))
    :effect (and (at-robby ?to) (not (at-robby ?from))))
  (:action pick :parameters (?obj ?room ?gripper)
    :precondition (and (ball ?obj) (room ?room) (gripper ?gripper) (at ?obj ?room) (at-robby ?room) (free ?gripper))
    :effect (and (carry ?obj ?gripper) (not (at ?obj ?room)) (not (free ?gripper))))
  (:action drop :parameters (?obj ?room ?gripper)
    :precondition (and (ball ?obj) (room ?room) (gripper ?gripper) (carry ?obj ?gripper) (at-robby ?room))
    :effect (and (at ?obj ?room) (free ?gripper) (not (carry ?obj ?gripper)))))
"""


def gripper(folder: Path, balls: int, goal_balls: int | None = None) -> tuple[Path, Path]:
    """The gripper domain and a problem with ``balls`` balls, ``goal_balls`` of them in room a and wanted in room b."""
    domain = folder / "gripper-domain.pddl"
    domain.write_text(GRIPPER)
    names = [f"ball{i}" for i in range(balls)]
    wanted = names[: balls if goal_balls is None else goal_balls]
    problem = folder / f"gripper-{balls}-{len(wanted)}.pddl"
    problem.write_text(
        f"(define (problem gripper-{balls}) (:domain gripper-strips)\n"
        f"  (:objects rooma roomb left right {' '.join(names)})\n"
        "  (:init (room rooma) (room roomb) (at-robby rooma) (free left) (free right) (gripper left) (gripper right)\n"
        + "".join(f"    (ball {b}) (at {b} rooma)\n" for b in wanted)
        + f"  )\n  (:goal (and {' '.join(f'(at {b} roomb)' for b in wanted)})))\n"
    )
    return domain, problem


def one_error_line(err: str) -> str:
    lines = err.splitlines()
    assert len(lines) == 1, err
    assert lines[0].startswith("vexm: error: ") and "Traceback" not in err
    return lines[0]


# ---------------------------------------------------------------- numbers at the parser

# (command before the option, option, low, high, integer?, 0 allowed, the option the error names)
NUMBERS = [
    (["run", str(BRING)], "--rate", 0.01, 1000, False, True, "--rate"),
    (["run", str(BRING)], "--max-ticks", 1, 10**9, True, False, "--max-ticks"),
    (["run", str(BRING)], "--retries", 0, 1000, True, False, "--retries"),
    (["run", str(BRING)], "--search-steps", 1, 10_000, True, False, "--search-steps"),
    (["run", str(BRING)], "--plan-timeout", 0.01, 86_400, False, False, "--plan-timeout"),
    (["run", str(BRING), "--world", "sim"], "--buffer", 1, 100, True, False, "--buffer"),
    (["run", str(BRING), "--world", "sim"], "--seed", 0, 2**32 - 1, True, False, "--seed"),
    (["plan", str(DOMAIN), str(PROBLEMS[0])], "--timeout", 0.01, 86_400, False, False, "--plan-timeout"),
    (["tree", str(BRING)], "--plan-timeout", 0.01, 86_400, False, False, "--plan-timeout"),
    (["sim", "dataset", "--out", "data"], "--n", 1, 10**6, True, False, "--n"),
    (["sim", "view", "--out", "views"], "--seed", 0, 2**32 - 1, True, False, "--seed"),
    (["sim", "serve", "--write-robot", "served.yaml"], "--port", 0, 65535, True, False, "--port"),
    (["sim", "serve", "--write-robot", "served.yaml"], "--rate", 1, 1000, False, False, "--rate"),
    (["experiment", "--task", "bring", "--seeds", "0:2", "--out", "exp"], "--episodes", 1, 100_000, True, False, "--episodes"),
    (["experiment", "--task", "bring", "--seeds", "0:2", "--out", "exp", "--episodes", "2"], "--workers", 1, 256, True, False,
     "--workers"),
]


def bad_number(rng: random.Random, low: float, high: float, integer: bool, zero: bool) -> str:
    """A value the option must refuse: not a number, not finite, out of range, or a fraction for an integer."""
    families = ["word", "nonfinite", "below", "above", "overflow"] + (["fraction"] if integer else ["tiny"])
    family = rng.choice(families)
    if family == "word":
        return rng.choice(["", "abc", "1x", "0x10", "1,5", "二"])
    if family == "nonfinite":
        return rng.choice(["nan", "inf", "-inf", "NaN", "Infinity"])
    if family == "below":
        if integer:
            return str(low - rng.randint(1, 10**6))
        value = -rng.uniform(1e-6, 1e6) if low <= 0 or zero else low * rng.uniform(0.01, 0.99)
        return repr(value)
    if family == "above":
        return str(high + rng.randint(1, 10**9)) if integer else repr(high * rng.uniform(1.01, 1e6))
    if family == "overflow":
        return rng.choice(["1e309", "-1e309", "9" * 400])
    if family == "fraction":
        return rng.choice([f"{rng.randint(low, min(high, 1000))}.5", "1e3", "2.0"])
    return f"1e-{rng.randint(10, 320)}"  # tiny: the 1e-300 that once overflowed the tick period


@pytest.mark.parametrize("seed", range(48))
def test_a_bad_number_is_one_line_at_the_parser(capsys, seed):
    rng = random.Random(seed)
    before, option, low, high, integer, zero, named = rng.choice(NUMBERS)
    value = bad_number(rng, low, high, integer, zero)
    started = time.perf_counter()
    code = main([*before, f"{option}={value}"])
    line = one_error_line(capsys.readouterr().err)
    assert code == 2
    assert f"{named} must be" in line and repr(value) in line, line
    assert time.perf_counter() - started < 5  # refused before anything loads or runs


@pytest.mark.parametrize("option", ["--rate", "--seed", "--search-steps"])
def test_an_option_given_the_separator_as_its_value(capsys, option):
    assert main(["run", str(BRING), f"{option}=--"]) == 2
    assert "expected one argument" in one_error_line(capsys.readouterr().err)


@pytest.mark.parametrize("seed", range(12))
def test_a_number_in_range_is_taken(seed):
    rng = random.Random(1000 + seed)
    before, option, low, high, integer, zero, _ = rng.choice(NUMBERS)
    value = rng.choice([low, high, rng.randint(low, high) if integer else rng.uniform(low, high)] + ([0] if zero else []))
    args = build_parser().parse_args([*before, f"{option}={value!r}"])
    got = vars(args)["timeout" if option == "--timeout" else option[2:].replace("-", "_")]
    assert got == value and isinstance(got, int if integer else float) and math.isfinite(got)


@needs_vexm
@pytest.mark.parametrize("argv", [["run", str(BRING), "--rate", "1e-300"], ["run", str(BRING), "--world", "sim", "--seed", "-1"]])
def test_the_console_script_answers_a_bad_number_in_one_line(argv, tmp_path):
    done = subprocess.run([VEXM, *argv, "--log", str(tmp_path / "run")], capture_output=True, text=True, timeout=120)
    assert done.returncode == 2
    assert argv[-2] in one_error_line(done.stderr)
    assert not (tmp_path / "run").exists()  # refused before a run folder is made


@pytest.mark.parametrize("seeds", ["-1:3", "3:3", "0:4294967297", "a:b", "5"])
def test_bad_seed_ranges_of_eval_and_experiment(capsys, tmp_path, seeds):
    for argv in (["eval", "search", "--seeds", seeds],
                 ["experiment", "--task", "bring", "--episodes", "1", "--seeds", seeds, "--out", str(tmp_path / "exp")]):
        assert main(argv) == 2
        assert "--seeds" in one_error_line(capsys.readouterr().err)


# ---------------------------------------------------------------- the run folder on every way out

def _raise_at_tick(monkeypatch, at: int, error: BaseException) -> None:
    tick = Executive.tick

    def failing(self):
        if self.ticks + 1 == at:
            raise error
        return tick(self)

    monkeypatch.setattr(Executive, "tick", failing)


@pytest.mark.parametrize("seed", range(6))
def test_a_run_that_raises_still_ends_its_folder(capsys, monkeypatch, tmp_path, seed):
    rng = random.Random(seed)
    monkeypatch.setattr(trees, "PlanningSession", _shared_session)
    kind = ["planning", "overflow", "interrupt in setup"][seed % 3]
    at = rng.randint(1, 6)
    if kind == "planning":  # a replan past its time limit, raised from inside a tick
        _raise_at_tick(monkeypatch, at, PlanningError("pyperplan found no plan within 1 s", fix="raise --plan-timeout"))
    elif kind == "overflow":  # what --rate 1e-300 once did inside the tick loop
        _raise_at_tick(monkeypatch, at, OverflowError("timestamp out of range for platform time_t"))
    else:
        monkeypatch.setattr(Executive, "setup", lambda self: (_ for _ in ()).throw(KeyboardInterrupt()))
    folder = tmp_path / "run"
    argv = ["run", str(BRING), "--rate", "0", "--seed", str(rng.randint(0, 99)), "--log", str(folder), "--quiet"]
    if kind == "overflow":
        with pytest.raises(OverflowError):  # a bug keeps its traceback; the folder still ends
            entry(argv)
    else:
        assert entry(argv) == (2 if kind == "planning" else 130)
        assert len(capsys.readouterr().err.splitlines()) == 1
    events = [json.loads(line) for line in (folder / "events.jsonl").read_text().splitlines()]
    status = "interrupted" if kind.startswith("interrupt") else "error"
    assert events[0]["event"] == "run_start"
    assert events[-1]["event"] == "task_end" and events[-1]["status"] == status and events[-1]["reason"]
    summary = json.loads((folder / "summary.json").read_text())
    assert summary["success"] is False and summary["status"] == status and summary["log"] == str(folder)
    assert summary["ticks"] == (0 if kind.startswith("interrupt") else at - 1)


# ---------------------------------------------------------------- vexm plan --json: one line on stdout


@pytest.mark.parametrize("seed", range(6))
def test_plan_json_is_exactly_one_line(capfd, tmp_path, seed):
    rng = random.Random(seed)
    if seed % 2:
        domain, problem = gripper(tmp_path, rng.randint(1, 4))
    else:
        domain, problem = DOMAIN, rng.choice(PROBLEMS)
    planner = rng.choice(["fast-downward", "pyperplan"])
    assert main(["plan", str(domain), str(problem), "--planner", planner, "--json"]) == 0
    out, err = capfd.readouterr()  # file-descriptor level: a planner's banner would show here
    assert err == ""
    lines = out.splitlines()
    assert len(lines) == 1, out[:500]
    assert json.loads(lines[0])["steps"]


# ---------------------------------------------------------------- the planning time limit


def test_planning_stops_at_the_time_limit_and_the_next_plan_works(tmp_path):
    domain, problem = gripper(tmp_path, 120)  # read in a second or two; pyperplan plans it in minutes
    session = PlanningSession(domain, problem, planner="pyperplan")
    session.plan(session.goal[:1], planner="fast-downward")  # the planner's process reads the pair here, unhurried
    session.timeout = 2.0
    started = time.perf_counter()
    with pytest.raises(PlanningError) as info:
        session.plan(session.goal)
    elapsed = time.perf_counter() - started
    assert "found no plan within 2 s" in info.value.message and "--plan-timeout (now 2 s)" in info.value.fix
    assert elapsed < 2.0 + 3.0, elapsed
    small = PlanningSession(*gripper(tmp_path, 2))  # the killed planner process is replaced
    assert small.plan(small.goal)[-1].steps[-1].action == "drop"


def test_reading_a_problem_of_40000_objects_stops_at_the_time_limit(tmp_path):
    domain, problem = gripper(tmp_path, 40_000, goal_balls=1)
    started = time.perf_counter()
    with pytest.raises(PlanningError, match="reading the PDDL took longer than 2 s") as info:
        PlanningSession(domain, problem, timeout=2.0)
    assert time.perf_counter() - started < 2.0 + 3.0
    assert info.value.source == str(problem) and "--plan-timeout" in info.value.fix


def _wall(argv: list[str]) -> tuple[subprocess.CompletedProcess, float]:
    started = time.perf_counter()
    done = subprocess.run([VEXM, *argv], capture_output=True, text=True, timeout=180)
    return done, time.perf_counter() - started


@needs_vexm
def test_vexm_plan_of_a_large_problem_exits_2_within_the_limit(tmp_path):
    domain, problem = gripper(tmp_path, random.Random(7).randint(100, 160))
    # the same command on a missing file: what starting vexm and unified-planning costs on this machine
    missing, startup = _wall(["plan", str(domain), str(tmp_path / "missing.pddl")])
    assert missing.returncode == 2
    limit = 3.0
    done, wall = _wall(["plan", str(domain), str(problem), "--planner", "pyperplan", "--plan-timeout", f"{limit:g}"])
    assert done.returncode == 2 and done.stdout == ""
    assert "--plan-timeout (now 3 s)" in one_error_line(done.stderr)
    assert wall < startup + 2 * limit + 5.0, (wall, startup)  # reading within the limit, then planning within it


# ---------------------------------------------------------------- Ctrl-C while starting


def _interpreter_start_s() -> float:
    """How long this Python takes to reach a script's first line: an interrupt before that is no Python code's to catch."""
    times = []
    for _ in range(3):
        started = time.perf_counter()
        subprocess.run([sys.executable, "-c", "pass"], check=True)
        times.append(time.perf_counter() - started)
    return max(times)


@needs_vexm
@pytest.mark.parametrize("seed", range(4))
def test_ctrl_c_while_starting_is_one_line_and_130(tmp_path, seed):
    rng = random.Random(seed)
    domain, problem = gripper(tmp_path, 60)  # busy for far longer than the interrupt takes to come
    delay = 2 * _interpreter_start_s() + rng.uniform(0.05, 0.8)  # twice: the load of a shared machine varies
    proc = subprocess.Popen([VEXM, "plan", str(domain), str(problem), "--planner", "pyperplan"],
                            stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
    time.sleep(delay)
    proc.send_signal(signal.SIGINT)
    out, err = proc.communicate(timeout=60)
    assert proc.returncode == 130, (delay, proc.returncode, signal.getsignal(signal.SIGINT), out[-500:], err[-2000:])
    assert len(err.splitlines()) <= 2 and "Traceback" not in err, err
    assert "interrupted" in err and out == ""
