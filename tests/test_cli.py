"""The ``vexm`` command line: JSON outputs, exit codes 0/1/2, one-line errors and no tracebacks."""

from __future__ import annotations

import json
import os
import shutil
import subprocess
import sys
from pathlib import Path

import pytest

from vexm_bt.cli import EXIT_BAD_INPUT, EXIT_FAILED, EXIT_OK, main

ROOT = Path(__file__).resolve().parents[1]
LAB = ROOT / "domains" / "pddl" / "lab"
DOMAIN = LAB / "domain.pddl"
PROBLEM = LAB / "problems" / "bring-spraybottle-table.pddl"
BRING = ROOT / "trees" / "bring_object.yaml"
VEXM = shutil.which("vexm", path=str(Path(sys.executable).parent)) or shutil.which("vexm")


def run_main(capsys, *argv: str) -> tuple[int, str, str]:
    code = main(list(argv))
    out, err = capsys.readouterr()
    return code, out, err


def assert_one_line_error(code: int, err: str, *words: str) -> str:
    assert code == EXIT_BAD_INPUT
    lines = err.splitlines()
    assert len(lines) == 1, err
    assert lines[0].startswith("vexm: error: ")
    assert "Traceback" not in err
    for word in words:
        assert word in lines[0], lines[0]
    return lines[0]


def write_tree(tmp_path: Path, root: str, name: str = "tree.yaml") -> Path:
    path = tmp_path / name
    path.write_text(f"domain: {DOMAIN}\nproblem: {PROBLEM}\nroot:\n{root}")
    return path


# ---------------------------------------------------------------- outputs


def test_plan_json(capsys):
    code, out, err = run_main(capsys, "plan", str(DOMAIN), str(PROBLEM), "--json")
    assert code == EXIT_OK and err == ""
    data = json.loads(out)
    assert {"steps", "states", "T", "goal", "plans", "planner"} <= set(data)
    steps = data["steps"]
    for step in steps:
        assert {"action", "args", "kind", "pre", "post", "primal"} <= set(step)
        assert step["kind"] in ("supply", "egocentric")
    grasp = next(s for s in steps if s["action"] == "grasp")
    assert grasp["args"] == ["robot", "robothand", "spraybottle", "table"]
    assert grasp["kind"] == "supply" and grasp["primal"] == "spraybottle"
    assert "(on spraybottle table)" in grasp["pre"] and "(holding robot spraybottle)" in grasp["post"]
    n = len(steps)
    assert len(data["states"]) == n + 1
    assert len(data["T"]) == n + 2 and all(len(row) == n + 2 for row in data["T"])
    assert data["T"][0][1] == 1.0 and data["T"][n + 1][n + 1] == 1.0
    assert len(data["plans"]) == 2  # grasp, then hand-over
    assert [s["action"] for p in data["plans"] for s in p["steps"]] == [s["action"] for s in steps]


def test_plan_text(capsys):
    code, out, _ = run_main(capsys, "plan", str(DOMAIN), str(PROBLEM), "--planner", "pyperplan")
    assert code == EXIT_OK
    assert "by pyperplan" in out and "2 plan(s)" in out
    assert "[supply    ] grasp(robot, robothand, spraybottle, table)   primal=spraybottle" in out
    assert "T (rows s_0..s_n, failure last):" in out


def test_goals_json(capsys):
    code, out, err = run_main(capsys, "goals", "bring the hammer from the shelf to the person", "--json")
    assert code == EXIT_OK and err == ""
    data = json.loads(out)
    assert data["class"] == "bring" and data["object"] == "hammer"
    assert data["goals"][-2:] == ["(holding person hammer)", "(free robot robothand)"]


def test_goals_text(capsys):
    code, out, _ = run_main(capsys, "goals", "put the spanner away in the toolbox")
    assert code == EXIT_OK
    assert out.startswith("class putaway, object spanner")
    assert "G3 (inside spanner toolbox)" in out


def test_tree_prints(capsys):
    code, out, err = run_main(capsys, "tree", str(BRING), "--param", "object=cup")
    assert code == EXIT_OK and err == ""
    assert out.splitlines()[0] == "{-} bring cup from the table"
    assert "supply grasp(robot, robothand, cup, table)" in out
    assert "execute hand-over(robot, robothand, cup, person, hand)" in out


def test_run_json_success(capsys, tmp_path):
    code, out, err = run_main(capsys, "run", str(BRING), "--json", "--rate", "0", "--log", str(tmp_path / "run"))
    assert code == EXIT_OK and err == ""
    summary = json.loads(out.strip().splitlines()[-1])
    for key in ("success", "actions_executed", "checks", "failures_detected", "searches", "replans", "ticks", "wall_s"):
        assert key in summary, key
    assert summary["success"] is True
    events = [json.loads(line) for line in (tmp_path / "run" / "events.jsonl").read_text().splitlines()]
    started = [e["step"] for e in events if e["event"] == "action_start"]
    assert summary["actions_executed"] == len(started) >= 6
    assert "grasp(robot, robothand, spraybottle, table)" in started
    assert summary["failures_detected"] == 0 and summary["replans"] == 0 and summary["searches"] == 0
    assert summary["checks"] == sum(e["event"] == "check" for e in events) >= 2 * len(started)
    assert summary["ticks"] >= 1 and summary["wall_s"] >= 0
    assert json.loads((tmp_path / "run" / "summary.json").read_text())["checks"] == summary["checks"]


def test_run_plain_prints_events_and_a_result_line(capsys, tmp_path):
    argv = ["run", "--domain", str(DOMAIN), "--problem", str(PROBLEM), "--rate", "0", "--log", str(tmp_path / "run")]
    code, out, _ = run_main(capsys, *argv)
    assert code == EXIT_OK
    lines = out.splitlines()
    assert any("] action_start " in line for line in lines)
    assert any("] check pre grasp(robot, robothand, spraybottle, table): holds" in line for line in lines)
    started = sum("] action_start " in line for line in lines)
    assert lines[-1].startswith(f"success: {started} actions, ")
    assert f"log {tmp_path / 'run'}" in lines[-1]


def test_failed_run_exits_1(capsys, tmp_path):
    argv = ["run", str(BRING), "--retries", "0", "--faults", "noop:1.0", "--json", "--rate", "0", "--log", str(tmp_path / "r")]
    code, out, err = run_main(capsys, *argv)
    assert code == EXIT_FAILED and err == ""
    summary = json.loads(out.strip().splitlines()[-1])
    assert summary["success"] is False and summary["status"] == "failure"
    assert summary["faults_injected"] == summary["faults_detected"] == 1
    assert summary["replans"] == 0


# ---------------------------------------------------------------- bad input: exit 2, one line


def test_malformed_yaml(capsys, tmp_path):
    path = write_tree(tmp_path, "  sequence:\n    children:\n      - check: {atoms: '(on cup table)'\n")
    code, _, err = run_main(capsys, "run", str(path), "--rate", "0", "--log", str(tmp_path / "r"))
    assert_one_line_error(code, err, str(path), "malformed YAML")


def test_unknown_node_type(capsys, tmp_path):
    path = write_tree(tmp_path, "  fallback:\n    children: []\n")
    code, _, err = run_main(capsys, "tree", str(path))
    assert_one_line_error(code, err, f"{path}:4:", "unknown node type 'fallback'")


def test_unknown_object(capsys, tmp_path):
    path = write_tree(tmp_path, "  check:\n    atoms: (on kettle table)\n")
    code, _, err = run_main(capsys, "tree", str(path))
    assert_one_line_error(code, err, f"{path}:5:", "unknown object 'kettle'")


def test_pddl_syntax_error(capsys, tmp_path):
    bad = tmp_path / "problem.pddl"
    bad.write_text(PROBLEM.read_text().replace("(on cup table)", "(on cup table"))
    code, _, err = run_main(capsys, "plan", str(DOMAIN), str(bad))
    assert_one_line_error(code, err, str(bad), "PDDL error")


def test_unsolvable_goal(capsys, tmp_path):
    problem = tmp_path / "problem.pddl"
    problem.write_text(
        PROBLEM.read_text().replace(
            "(:goal (and (holding person spraybottle) (free robot robothand)))", "(:goal (left table toolbox))"
        )
    )
    assert "(left table toolbox)" in problem.read_text()
    code, _, err = run_main(capsys, "plan", str(DOMAIN), str(problem))
    assert_one_line_error(code, err, "no plan reaches the goal")
    path = write_tree(tmp_path, "  plan: {goal: (left table toolbox)}\n")
    code, _, err = run_main(capsys, "run", str(path), "--rate", "0", "--log", str(tmp_path / "r"))
    assert_one_line_error(code, err, f"{path}:4:", "no plan reaches the goal")


def test_missing_files(capsys, tmp_path):
    code, _, err = run_main(capsys, "plan", str(DOMAIN), str(tmp_path / "nope.pddl"))
    assert_one_line_error(code, err, str(tmp_path / "nope.pddl"), "not found")
    code, _, err = run_main(capsys, "run", str(tmp_path / "nope.yaml"))
    assert_one_line_error(code, err, str(tmp_path / "nope.yaml"), "not found")


def test_nonsense_sentence(capsys):
    code, _, err = run_main(capsys, "goals", "colourless green ideas sleep furiously")
    assert_one_line_error(code, err, "could not map")


@pytest.mark.parametrize(
    ("spec", "words"),
    [
        ("noop:2", "needs a probability in [0, 1]"),
        ("bogus:0.1", "unknown fault kind 'bogus'"),
        ("noop", "needs a probability in [0, 1]"),
        ("noop:-0.1", "needs a probability"),
        ("noop:abc", "needs a probability"),
        ("noop:0.1,noop:0.2", "given twice"),
    ],
)
def test_bad_faults_spec(capsys, tmp_path, spec, words):
    code, _, err = run_main(capsys, "run", str(BRING), "--faults", spec, "--rate", "0", "--log", str(tmp_path / "r"))
    assert_one_line_error(code, err, "--faults", words)


@pytest.mark.parametrize(
    ("argv", "words"),
    [
        ([], "required: command"),
        (["fly"], "invalid choice"),
        (["plan"], "required: domain, problem"),
        (["plan", "a", "b", "--planner", "lama"], "invalid choice"),
        (["run", str(BRING), "--seed", "x"], "--seed must be an integer from 0 to"),
        (["run", str(BRING), "--bogus"], "unrecognized arguments"),
        (["run"], "nothing to run"),
        (["run", str(BRING), "--domain", str(DOMAIN)], "not both"),
        (["run", "--domain", str(DOMAIN), "--problem", str(PROBLEM), "--param", "object=cup"], "--param applies to tree files"),
        (["run", str(BRING), "--retries", "-1"], "--retries must be an integer from 0 to 1000"),
        (["run", str(BRING), "--checks", "vision"], "apply to --world sim only"),
        (["run", str(BRING), "--param", "object"], "bad --param"),
        (["run", str(BRING), "--param", "object=kettle"], "is not one of"),
        (["tree", str(BRING), "--param", "colour=red"], "unknown parameter 'colour'"),
    ],
)
def test_bad_arguments(capsys, tmp_path, argv, words):
    code, _, err = run_main(capsys, *argv, *(["--log", str(tmp_path / "r")] if argv[:1] == ["run"] else []))
    assert_one_line_error(code, err, words)


# ---------------------------------------------------------------- the real console script


@pytest.mark.skipif(VEXM is None, reason="the vexm console script is not installed")
@pytest.mark.parametrize(
    ("argv", "code", "words"),
    [
        (["goals", "colourless green ideas sleep furiously"], EXIT_BAD_INPUT, "could not map"),
        (["plan", str(DOMAIN), "missing.pddl"], EXIT_BAD_INPUT, "missing.pddl: file not found"),
        (["run", str(BRING), "--faults", "bogus:0.1"], EXIT_BAD_INPUT, "unknown fault kind"),
        (["run", str(BRING), "--faults", "noop:1.0", "--retries", "0", "--rate", "0", "--json"], EXIT_FAILED, None),
    ],
)
def test_console_script_exit_codes_and_no_traceback(tmp_path, argv, code, words):
    extra = ["--log", str(tmp_path / "r")] if argv[0] == "run" else []
    proc = subprocess.run(
        [VEXM, *argv, *extra], capture_output=True, text=True, timeout=120, cwd=tmp_path, env={**os.environ, "PYTHONWARNINGS": ""}
    )
    assert proc.returncode == code, proc.stderr
    assert "Traceback" not in proc.stderr
    if words is None:
        assert proc.stderr == ""
        assert json.loads(proc.stdout.strip().splitlines()[-1])["success"] is False
    else:
        assert proc.stderr.count("\n") == 1 and words in proc.stderr, proc.stderr
        assert proc.stdout == ""


@pytest.mark.skipif(VEXM is None, reason="the vexm console script is not installed")
def test_console_script_plan_json(tmp_path):
    proc = subprocess.run(
        [VEXM, "plan", str(DOMAIN), str(PROBLEM), "--json"], capture_output=True, text=True, timeout=120, cwd=tmp_path
    )
    assert proc.returncode == EXIT_OK, proc.stderr
    assert json.loads(proc.stdout)["steps"][0]["action"] == "approach"
