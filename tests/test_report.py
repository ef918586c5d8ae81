"""vexm report: tables that match a hand count of the results, valid PNG figures, one self-contained HTML page."""

from __future__ import annotations

import base64
import contextlib
import io
import json
import re
import shutil
from collections import Counter
from pathlib import Path

import numpy as np
import pytest

from vexm_bt.cli import EXIT_BAD_INPUT, EXIT_OK, main
from vexm_bt.experiment import ExperimentConfig, run_experiment
from vexm_bt.experiment.faults import parse_shares
from vexm_bt.fault_tally import score_faults
from vexm_bt.report.figures import FIGURES
from vexm_bt.report.stats import attempts

PNG = b"\x89PNG\r\n\x1a\n"


@pytest.fixture(scope="module")
def experiment(tmp_path_factory):
    out = tmp_path_factory.mktemp("report") / "exp"
    config = ExperimentConfig(task="putaway", episodes=3, seeds=(0, 3), faults=parse_shares(None), checks="oracle")
    run_experiment(config, out)
    return out


def results(folder: Path) -> list[dict]:
    return [json.loads(x) for x in (folder / "results.jsonl").read_text().splitlines() if x.strip()]


def block(text: str, title: str) -> list[list[str]]:
    """The rows of one printed table (after its title and header line), split on whitespace."""
    lines = text.splitlines()
    start = next(i for i, line in enumerate(lines) if line.startswith(title))
    rows = []
    for line in lines[start + 2:]:
        if not line.strip():
            break
        rows.append(line.split())
    return rows


def run_report(folder: Path, *extra: str) -> tuple[int, str]:
    buf = io.StringIO()
    with contextlib.redirect_stdout(buf):
        code = main(["report", str(folder), *extra])
    return code, buf.getvalue()


@pytest.fixture(scope="module")
def reported(experiment, tmp_path_factory):
    """The experiment, plus three mental maps in an episode with a recovery and a relations.json; then reported."""
    import matplotlib.pyplot as plt

    folder = tmp_path_factory.mktemp("reported") / "exp"
    shutil.copytree(experiment, folder)
    records = results(folder)
    recovered = next(r for r in records if r["summary"]["failures_detected"])
    maps = folder / "episodes" / recovered["episode"] / "mental_maps"
    maps.mkdir()
    for i in range(3):
        plt.imsave(maps / f"{i:04d}-check.png", np.full((8, 8, 3), i / 3.0))
    (folder / "relations.json").write_text(json.dumps({"relations": {"on": 0.9124, "left": 0.75}, "average": 0.8312, "n": 80}))
    code, out = run_report(folder)
    assert code == EXIT_OK
    return folder, out, recovered["episode"]


def test_success_table_matches_a_hand_count(reported):
    folder, out, _ = reported
    records = results(folder)
    rows = {r[0]: r[1:] for r in block(out, "Task success")}
    for obj in {r["object"] for r in records}:
        mine = [r for r in records if r["object"] == obj]
        wins = sum(r["summary"]["success"] for r in mine)
        assert rows[obj][:2] == [str(len(mine)), str(wins)]
        assert float(rows[obj][2]) == pytest.approx(wins / len(mine), abs=1e-3)
    wins = sum(r["summary"]["success"] for r in records)
    assert rows["all"][:2] == ["3", str(wins)]
    assert f"success {wins}/3" in out


def test_fault_and_false_alarm_tables_match_a_hand_count(reported):
    folder, out, _ = reported
    records = results(folder)
    injected = Counter(f["kind"] for r in records for f in r["summary"]["faults"])
    detected = Counter(f["kind"] for r in records for f in r["summary"]["faults"] if f["detected"])
    recovered = Counter(f["kind"] for r in records for f in r["summary"]["faults"] if f["recovered"])
    armed = Counter(k for r in records for k in r["faults"])
    rows = {r[0]: [int(x) for x in r[1:]] for r in block(out, "Faults armed")}
    for kind in set(armed) | set(injected):
        assert rows[kind] == [armed[kind], injected[kind], detected[kind], recovered[kind]], kind
    assert rows["all"] == [sum(armed.values()), sum(injected.values()), sum(detected.values()), sum(recovered.values())]
    assert sum(injected.values()) >= 1
    alarms = {r[0]: [int(x) for x in r[1:]] for r in block(out, "Failed checks and false alarms")}
    assert alarms["all"] == [sum(r["summary"]["failures_detected"] for r in records), sum(r["summary"]["false_alarms"] for r in records)]


def test_failure_and_recovery_tables_agree_with_the_logs(reported):
    folder, out, _ = reported
    failures = block(out, "Failures per action and object")
    logged = [json.loads(line) for r in results(folder)
              for line in (folder / "episodes" / r["episode"] / "events.jsonl").read_text().splitlines()]
    # each failed post-check closes its execution, and each failed action is followed by a re-plan: one each
    assert sum(int(r[6]) for r in failures) == sum(e["event"] == "check" and e["phase"] == "post" and not e["holds"] for e in logged)
    assert sum(int(r[5]) for r in failures) == sum(e["event"] == "action_end" and e["status"] == "failed" for e in logged)
    assert sum(int(r[4]) for r in failures) <= sum(e["event"] == "check" and e["phase"] == "pre" and not e["holds"] for e in logged)
    assert sum(int(r[2]) for r in failures) >= sum(e["event"] == "action_start" for e in logged)
    assert sum(int(r[3]) for r in failures) >= 1
    for _action, _obj, n, failed, pre, exe, post, p in failures:
        assert int(failed) <= int(n) and max(int(pre), int(exe), int(post)) <= int(failed)
        assert float(p) == pytest.approx(int(failed) / int(n), abs=1e-3)
    per_action = Counter()
    for action, _, _, failed, *_ in failures:
        per_action[action] += int(failed)
    recovery = {r[0]: [int(r[1]), int(r[2])] for r in block(out, "Recovery success per action type")}
    assert {a: v[0] for a, v in recovery.items()} == {a: n for a, n in per_action.items() if n}
    assert all(0 <= v[1] <= v[0] for v in recovery.values())


def test_relation_table_comes_from_relations_json(reported):
    _, out, _ = reported
    rows = {r[0]: r[1] for r in block(out, "Relation accuracy")}
    assert rows == {"on": "0.912", "left": "0.75", "average": "0.831"}  # three places, trailing zeros dropped


def test_figures_are_pngs_and_the_page_inlines_them_and_the_mental_maps(reported):
    folder, _, episode = reported
    for name in FIGURES:
        data = (folder / "figures" / f"{name}.png").read_bytes()
        assert data.startswith(PNG) and len(data) > 1000, name
    page = (folder / "report.html").read_text()
    images = re.findall(r"src='data:image/png;base64,([A-Za-z0-9+/=]+)'", page)
    assert len(images) == len(FIGURES) + 3
    assert all(base64.b64decode(x).startswith(PNG) for x in images)
    assert base64.b64decode(images[0]) == (folder / "figures" / f"{FIGURES[0]}.png").read_bytes()
    assert f"episode {episode}" in page and "0002-check" in page
    assert "src='figures/" not in page and "<img src=\"" not in page  # nothing outside the page
    assert "Relation accuracy" in page


def test_json_numbers_are_the_printed_ones(reported):
    folder, out, _ = reported
    code, text = run_report(folder, "--json")
    assert code == EXIT_OK
    numbers = json.loads(text.strip().splitlines()[-1])
    records = results(folder)
    assert numbers["totals"]["episodes"] == 3
    assert numbers["totals"]["faults_injected"] == sum(r["summary"]["faults_injected"] for r in records)
    all_row = next(r for r in numbers["success"] if r["object"] == "all")
    assert all_row["successes"] == sum(r["summary"]["success"] for r in records)
    assert {"failures", "recovery", "faults", "false_alarms", "task_time", "check_time", "relations"} <= set(numbers)


def _logs(folder: Path) -> dict[str, list[dict]]:
    return {r["episode"]: [json.loads(line) for line in (folder / "episodes" / r["episode"] / "events.jsonl").read_text().splitlines()]
            for r in results(folder)}


def test_monitor_quality_block_agrees_with_the_logs_and_the_runtime(reported):
    folder, out, _ = reported
    code, text = run_report(folder, "--json")
    assert code == EXIT_OK
    mq = json.loads(text.strip().splitlines()[-1])["monitor_quality"]
    records, logs = results(folder), _logs(folder)
    c = mq["confusion"]
    posts = [e for evs in logs.values() for e in evs if e["event"] == "check" and e["phase"] == "post"]
    assert mq["post_checks"] == sum(c.values()) == len(posts)
    assert c["tp"] + c["fp"] == sum(not e["holds"] for e in posts)
    # the executions an effective fault hit: the next post-check of its (plan, step), unless that execution ends first
    hit = set()
    for name, evs in logs.items():
        for i, f in enumerate(evs):
            if f["event"] == "fault" and f["effective"]:
                ends = [j for j in range(i + 1, len(evs)) if (evs[j].get("plan"), evs[j].get("step")) == (f["plan"], f["step"])
                        and (evs[j]["event"] == "action_start" or evs[j].get("phase") == "post" or evs[j].get("status") == "failed")]
                if ends and evs[ends[0]].get("phase") == "post":
                    hit.add((name, ends[0]))
    assert c["tp"] + c["fn"] == len(hit) >= 1
    assert mq["faults"]["effective"] == sum(r["summary"]["faults_injected"] for r in records)
    assert mq["faults"]["detected"] == sum(r["summary"]["faults_detected"] for r in records)
    assert mq["faults"]["without_effect"] == sum(r["summary"]["faults_without_effect"] for r in records)
    assert mq["accuracy"] == pytest.approx((c["tp"] + c["tn"]) / mq["post_checks"], abs=1e-4)
    # oracle checks read the truth a fault changed: every true positive fails on one of its atoms
    assert mq["localisation"]["localised"] == c["tp"] == mq["localisation"]["true_positives"]
    # the latency in seconds, from the summary's record of which check caught which fault
    delays = []
    for evs in logs.values():
        at = {e["id"]: e["t"] for e in evs if e["event"] == "fault"}
        delays += [c["t"] - at[i] for c, ids in score_faults(evs).detections for i in ids]
    assert mq["latency"]["detected"] == len(delays)
    assert mq["latency"]["seconds"]["max"] == pytest.approx(max(delays), abs=1e-3)
    assert {k: v["effective"] for k, v in mq["per_kind"].items()} == dict(Counter(f["kind"] for r in records for f in r["summary"]["faults"]))
    assert set(mq["per_run"]) == {r["episode"] for r in records}
    rows = {r[0]: r[1:] for r in block(out, "Post-checks against the injected faults")}
    assert rows["fails"] == [str(c["tp"]), str(c["fp"]), str(c["tp"] + c["fp"])]
    assert rows["holds"] == [str(c["fn"]), str(c["tn"]), str(c["fn"] + c["tn"])]
    page = (folder / "report.html").read_text()
    assert "Post-checks against the injected faults" in page and "Failure detection by the post-checks" in page


def test_a_broken_fault_event_is_one_line(capsys, experiment, tmp_path):
    broken = tmp_path / "broken"
    shutil.copytree(experiment, broken)
    for log in sorted(broken.glob("episodes/*/events.jsonl")):
        lines = log.read_text().splitlines()
        at = next((i for i, x in enumerate(lines) if json.loads(x)["event"] == "fault"), None)
        if at is not None:
            bad = json.loads(lines[at])
            bad["changed"] = 3
            lines[at] = json.dumps(bad)
            log.write_text("\n".join(lines) + "\n")
            break
    else:
        pytest.fail("no fault in the experiment")
    err = one_line_error(capsys, "report", str(broken))
    assert f"{log}:{at + 1}:" in err and "'changed'" in err


def test_without_mental_maps_or_relations_the_page_says_so(experiment, tmp_path):
    folder = tmp_path / "plain"
    shutil.copytree(experiment, folder)
    code, out = run_report(folder)
    assert code == EXIT_OK and "Relation accuracy" not in out
    page = (folder / "report.html").read_text()
    assert "no episode with a recovery wrote mental maps" in page
    assert page.count("data:image/png;base64,") == len(FIGURES)


# ---------------------------------------------------------------- executions, by hand


def ev(kind, **fields):
    return {"t": 0.0, "event": kind, **fields}


def check(step, phase, holds, plan=0):
    return ev("check", plan=plan, step=step, phase=phase, atoms={}, loss=0.0 if holds else 1.0, holds=holds)


def test_executions_pre_failure_search_recheck_and_recovery():
    g = "grasp(robot, robothand, cup, table)"
    events = [
        ev("plan", plan=0, goal=["(holding robot cup)"], steps=[g], primals=["cup"]),
        check(g, "pre", False), ev("search_start", plan=0, target="cup"), check(g, "pre", True),
        ev("action_start", plan=0, step=g), ev("action_end", plan=0, step=g, status="succeeded"), check(g, "post", False),
        ev("replan", plan=0, goal=["(holding robot cup)"], steps=[g], primals=["cup"]),
        check(g, "pre", True), ev("action_start", plan=0, step=g), ev("action_end", plan=0, step=g, status="failed"),
        ev("replan", plan=0, goal=["(holding robot cup)"], steps=[g], primals=["cup"]),
        check(g, "pre", True), ev("action_start", plan=0, step=g), ev("action_end", plan=0, step=g, status="succeeded"),
        check(g, "post", True), check("goal", "goal", True),
    ]
    runs = attempts(events)
    assert [(a["action"], a["object"]) for a in runs] == [("grasp", "cup")] * 3
    assert [a["failed"] for a in runs] == [{"pre", "post"}, {"exec"}, set()]
    assert [a["recovered"] for a in runs] == [True, True, False]


def test_a_failure_whose_plan_never_reaches_its_goal_is_not_recovered():
    a = "approach(robot, table, person)"
    events = [ev("plan", plan=1, goal=["(closeto robot person)"], steps=[a], primals=["person"]),
              check(a, "pre", True, plan=1), ev("action_start", plan=1, step=a), ev("action_end", plan=1, step=a, status="succeeded"),
              check(a, "post", False, plan=1), check("goal", "goal", True, plan=2)]
    (run,) = attempts(events)
    assert run["object"] == "person" and run["failed"] == {"post"} and run["recovered"] is False


# ---------------------------------------------------------------- bad input


def one_line_error(capsys, *argv) -> str:
    code = main(list(argv))
    _, err = capsys.readouterr()
    assert code == EXIT_BAD_INPUT and len(err.splitlines()) == 1 and "Traceback" not in err, err
    return err


def test_bad_folders_are_one_line(capsys, experiment, tmp_path):
    assert "no results.jsonl here" in one_line_error(capsys, "report", str(tmp_path))
    assert "not a folder" in one_line_error(capsys, "report", str(tmp_path / "nothing"))
    broken = tmp_path / "broken"
    shutil.copytree(experiment, broken)
    first = results(broken)[0]["episode"]
    events = broken / "episodes" / first / "events.jsonl"
    text = events.read_text().splitlines()
    events.write_text("\n".join(text[:3] + ['{"t": 1.0, "event": "check", "pla'] + text[3:]) + "\n")
    assert f"{events}:4:" in one_line_error(capsys, "report", str(broken))
    shutil.rmtree(broken / "episodes" / first)
    err = one_line_error(capsys, "report", str(broken))
    assert first in err and "delete its line" in err
    shutil.rmtree(broken)
    shutil.copytree(experiment, broken)
    (broken / "relations.json").write_text("[1, 2]")
    assert "relations.json" in one_line_error(capsys, "report", str(broken))
