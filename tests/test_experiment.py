"""vexm experiment: the episode plan, the fault reading, the JSON contract, resume, workers, Ray, bad input."""

from __future__ import annotations

import json
import os
import shutil
import signal
import subprocess
import sys
import time
from collections import Counter
from pathlib import Path

import pytest

from vexm_bt.cli import EXIT_BAD_INPUT, EXIT_OK, main
from vexm_bt.experiment import ExperimentConfig, plan_episodes, run_experiment
from vexm_bt.experiment.faults import DEFAULT_SPEC, OnceInjector, armed_kinds, parse_shares
from vexm_bt.sim.faults import KINDS

VEXM = shutil.which("vexm", path=str(Path(sys.executable).parent)) or shutil.which("vexm")
ARGS = ["--task", "putaway", "--episodes", "3", "--seeds", "0:3", "--checks", "oracle"]


def config(**kw) -> ExperimentConfig:
    base = dict(task="putaway", episodes=3, seeds=(0, 3), faults=parse_shares(None), checks="oracle", search="scan")
    return ExperimentConfig(**{**base, **kw})


def lines(folder: Path) -> list[dict]:
    return [json.loads(x) for x in (folder / "results.jsonl").read_text().splitlines() if x.strip()]


def comparable(record: dict) -> dict:
    """A result without what the clock decides."""
    summary = {k: v for k, v in record["summary"].items() if k != "wall_s"}
    return {**record, "summary": summary}


@pytest.fixture(scope="module")
def finished(tmp_path_factory):
    """One 3-episode put-away experiment through the CLI, in this process: (folder, last stdout line)."""
    out = tmp_path_factory.mktemp("exp") / "run"
    import contextlib
    import io

    buf = io.StringIO()
    with contextlib.redirect_stdout(buf):
        code = main(["experiment", *ARGS, "--out", str(out), "--json"])
    assert code == EXIT_OK
    return out, buf.getvalue().strip().splitlines()[-1]


# ---------------------------------------------------------------- the plan


def test_episodes_cycle_objects_alternate_sources_and_cycle_seeds():
    plan = plan_episodes(config(task="bring", episodes=10, seeds=(5, 8), faults={}))
    assert [e["object"] for e in plan[:5]] == ["spraybottle", "screwdriver", "hammer", "cup", "spraybottle"]
    assert [e["source"] for e in plan[:4]] == ["table", "shelf", "table", "shelf"]
    assert {(e["object"], e["source"]) for e in plan[:8]} == {(o, s) for o in ("spraybottle", "screwdriver", "hammer", "cup")
                                                              for s in ("table", "shelf")}
    assert [e["seed"] for e in plan] == [5, 6, 7, 5, 6, 7, 5, 6, 7, 5]
    assert len({e["id"] for e in plan}) == 10
    putaway = plan_episodes(config(episodes=6, faults={}))
    assert {(e["object"], e["source"]) for e in putaway} == {(o, s) for o in ("screwdriver", "hammer", "spanner")
                                                             for s in ("table", "shelf")}


def test_each_fault_kind_hits_its_share_of_episodes_exactly_and_reproducibly():
    shares = parse_shares(None)
    assert set(shares) == set(KINDS) and set(shares.values()) == {0.3}
    assert DEFAULT_SPEC.count(":0.3") == len(KINDS)
    armed = armed_kinds(shares, 50, seed=0)
    per_kind = Counter(k for kinds in armed for k in kinds)
    assert per_kind == {k: 15 for k in KINDS}
    assert armed == armed_kinds(shares, 50, seed=0)
    assert armed != armed_kinds(shares, 50, seed=1)
    assert all(kinds == sorted(kinds, key=list(KINDS).index) for kinds in armed)
    assert armed_kinds(parse_shares("none"), 5, 0) == [[]] * 5
    assert Counter(k for ks in armed_kinds(parse_shares("grasp_slip:1,lid_stuck:0"), 7, 3) for k in ks) == {"grasp_slip": 7}


def test_an_armed_kind_fires_once_at_the_first_action_it_can_hit():
    injector = OnceInjector(["grasp_slip", "base_short"])
    assert injector.draw("look-down", ("robot", "hammer", "table")) is None
    assert injector.draw("approach", ("robot", "door", "table")) == "base_short"
    assert injector.draw("approach", ("robot", "table", "person")) is None
    assert injector.draw("grasp", ("robot", "robothand", "hammer", "table")) == "grasp_slip"
    assert injector.draw("grasp", ("robot", "robothand", "hammer", "floor")) is None


# ---------------------------------------------------------------- the run


def test_json_totals_are_the_sums_of_the_recorded_episodes(finished):
    out, last = finished
    totals = json.loads(last)
    assert {"episodes", "success_rate", "faults_injected", "faults_detected", "recoveries", "false_alarms", "mean_task_s"} <= set(totals)
    records = lines(out)
    assert totals["episodes"] == len(records) == 3
    summaries = [r["summary"] for r in records]
    assert totals["success_rate"] == pytest.approx(sum(s["success"] for s in summaries) / 3, abs=1e-4)
    for key, field in (("faults_injected", "faults_injected"), ("faults_detected", "faults_detected"),
                       ("recoveries", "faults_recovered"), ("false_alarms", "false_alarms")):
        assert totals[key] == sum(s[field] for s in summaries), key
    assert totals["mean_task_s"] == pytest.approx(sum(s["wall_s"] for s in summaries) / 3, abs=1e-3)
    assert totals["faults_injected"] >= 1  # the default mix at 0.3 over 3 episodes arms 6 kinds
    for r in records:
        folder = out / "episodes" / r["episode"]
        assert (folder / "events.jsonl").is_file() and (folder / "summary.json").is_file()
        assert json.loads((folder / "summary.json").read_text())["checks"] == r["summary"]["checks"]
        start = json.loads((folder / "events.jsonl").read_text().splitlines()[0])
        assert start["event"] == "run_start" and start["episode"] == r["episode"] and start["armed"] == r["faults"]
    config_json = json.loads((out / "experiment.json").read_text())
    assert config_json["task"] == "putaway" and config_json["checks"] == "oracle"
    assert "world" not in config_json  # the sim world's folders keep the configuration (and fingerprint) they had


def test_the_robot_world_in_process_arms_the_lab_device_level_faults(tmp_path, capsys):
    out = tmp_path / "robot"
    code = main(["experiment", "--task", "bring", "--episodes", "1", "--seeds", "1:2", "--checks", "oracle", "--faults",
                 "base_turned:1", "--world", "sim-robot", "--out", str(out), "--json"])
    totals = json.loads(capsys.readouterr().out.strip().splitlines()[-1])
    assert code == EXIT_OK and totals["episodes"] == 1
    assert json.loads((out / "experiment.json").read_text())["world"] == "sim-robot"
    for r in lines(out):
        s = r["summary"]
        assert s["world"] == "sim-robot" and s["faults_scored"]
        assert [f["kind"] for f in s["faults"]] == ["base_turned"]  # armed once: the first base motion it could hit
        events = [json.loads(x) for x in (out / "episodes" / r["episode"] / "events.jsonl").read_text().splitlines()]
        assert events[0]["event"] == "robot" and events[0]["devices"]["base"]["type"] == "loopback"
        assert sum(e["event"] == "fault" for e in events) == 1
    assert totals["faults_injected"] == 1


def test_workers_give_the_same_episodes_as_one_process(finished, tmp_path):
    out, _ = finished
    run_experiment(config(), tmp_path / "w2", workers=2)
    one = {r["episode"]: comparable(r) for r in lines(out)}
    two = {r["episode"]: comparable(r) for r in lines(tmp_path / "w2")}
    assert one == two


def test_ray_on_a_local_cluster_gives_the_same_episodes(tmp_path):
    pytest.importorskip("ray")
    run_experiment(config(episodes=2), tmp_path / "inline")
    run_experiment(config(episodes=2), tmp_path / "ray", ray_address="local")
    got = {r["episode"]: comparable(r) for r in lines(tmp_path / "ray")}
    assert got == {r["episode"]: comparable(r) for r in lines(tmp_path / "inline")}
    for r in got.values():  # the files came back from the Ray worker into the episode folder
        assert (tmp_path / "ray" / "episodes" / r["episode"] / "events.jsonl").is_file()
        assert r["summary"]["log"] == f"episodes/{r['episode']}"


# ---------------------------------------------------------------- resume


class Stop(Exception):
    pass


def test_a_stopped_experiment_resumes_with_every_episode_exactly_once(tmp_path):
    out = tmp_path / "resume"

    def stop_after_first(record, done, total):
        raise Stop

    with pytest.raises(Stop):
        run_experiment(config(), out, on_result=stop_after_first)
    assert len(lines(out)) == 1
    first = lines(out)[0]["episode"]
    # an episode that was running when the process died: a folder but no result line
    ids = [e["id"] for e in plan_episodes(config())]
    half = out / "episodes" / ids[2]
    half.mkdir(parents=True)
    (half / "junk.txt").write_text("from a killed run")
    started = []
    totals = run_experiment(config(), out, on_start=lambda done, total: started.append((done, total)))
    assert started == [(1, 3)]
    records = lines(out)
    assert Counter(r["episode"] for r in records) == Counter(ids)
    assert records[0]["episode"] == first
    assert not (half / "junk.txt").exists() and (half / "events.jsonl").is_file()
    assert totals["episodes"] == 3
    # a line lost (deleted by hand): only that episode runs again
    kept = [x for x in (out / "results.jsonl").read_text().splitlines() if ids[1] not in x]
    (out / "results.jsonl").write_text("\n".join(kept) + "\n")
    ran = []
    totals = run_experiment(config(), out, on_result=lambda record, done, total: ran.append(record["episode"]))
    assert ran == [ids[1]]
    assert Counter(r["episode"] for r in lines(out)) == Counter(ids)
    assert totals["episodes"] == 3


def test_a_killed_process_restarted_ends_with_every_episode_exactly_once(tmp_path):
    out = tmp_path / "killed"
    argv = [VEXM, "experiment", *ARGS, "--out", str(out), "--json"]
    env = {**os.environ, "PYTHONUNBUFFERED": "1"}
    proc = subprocess.Popen(argv, stdout=subprocess.PIPE, stderr=subprocess.PIPE, env=env)
    results = out / "results.jsonl"
    deadline = time.monotonic() + 120
    while time.monotonic() < deadline and proc.poll() is None:
        if results.exists() and results.read_text().count("\n") >= 1:
            break
        time.sleep(0.02)
    proc.send_signal(signal.SIGKILL)
    proc.wait()
    before = lines(out)
    assert 1 <= len(before) < 3, "the kill came too late to test anything"
    done = subprocess.run(argv, capture_output=True, text=True, env=env, timeout=300)
    assert done.returncode == 0, done.stderr
    ids = [e["id"] for e in plan_episodes(config())]
    assert Counter(r["episode"] for r in lines(out)) == Counter(ids)
    assert json.loads(done.stdout.strip().splitlines()[-1])["episodes"] == 3


# ---------------------------------------------------------------- bad input


def one_line_error(capsys, *argv) -> str:
    code = main(list(argv))
    _, err = capsys.readouterr()
    assert code == EXIT_BAD_INPUT, err
    assert len(err.splitlines()) == 1 and err.startswith("vexm: error: ") and "Traceback" not in err, err
    return err


@pytest.mark.parametrize("change, word", [
    (["--task", "fetch"], "invalid choice"),
    (["--episodes", "0"], "--episodes must be an integer from 1 to"),
    (["--seeds", "5:5"], "--seeds '5:5'"),
    (["--seeds", "a:b"], "expected A:B"),
    (["--faults", "slip:0.3"], "unknown fault kind"),
    (["--faults", "grasp_slip:1.5"], "probability"),
    (["--workers", "0"], "--workers must be an integer from 1 to"),
    (["--workers", "2", "--ray", "local"], "do not go together"),
])
def test_bad_arguments_are_one_line(capsys, tmp_path, change, word):
    base = dict(zip(ARGS[::2], ARGS[1::2]))
    extra = dict(zip(change[::2], change[1::2]))
    argv = [x for k, v in {**base, **extra}.items() for x in (k, v)]
    err = one_line_error(capsys, "experiment", *argv, "--out", str(tmp_path / "o"))
    assert word in err
    assert not (tmp_path / "o").exists()


def test_an_out_that_is_a_file_is_refused(capsys, tmp_path):
    path = tmp_path / "file"
    path.write_text("x")
    assert "is not a folder" in one_line_error(capsys, "experiment", *ARGS, "--out", str(path))


def test_a_folder_of_another_configuration_is_refused(capsys, finished):
    out, _ = finished
    before = (out / "results.jsonl").read_text()
    err = one_line_error(capsys, "experiment", *ARGS[:-2], "--checks", "vision", "--out", str(out))
    assert "experiment.json" in err and "different experiment configuration" in err and "checks" in err
    assert (out / "results.jsonl").read_text() == before


def test_a_results_line_of_another_configuration_names_the_line(capsys, finished, tmp_path):
    out, _ = finished
    copy = tmp_path / "copy"
    shutil.copytree(out, copy)
    records = lines(copy)
    records[1]["config"] = "0" * 16
    (copy / "results.jsonl").write_text("".join(json.dumps(r) + "\n" for r in records))
    err = one_line_error(capsys, "experiment", *ARGS, "--out", str(copy))
    assert "results.jsonl:2:" in err and "different experiment configuration" in err
    (copy / "results.jsonl").write_text('{"episode": "x"\n')
    assert "results.jsonl:1:" in one_line_error(capsys, "experiment", *ARGS, "--out", str(copy))


def test_ray_missing_is_one_line_with_the_fix(capsys, tmp_path, monkeypatch):
    monkeypatch.setitem(sys.modules, "ray", None)  # import ray -> ImportError
    err = one_line_error(capsys, "experiment", *ARGS, "--ray", "local", "--out", str(tmp_path / "o"))
    assert 'pip install -e ".[ray]"' in err
    assert not (tmp_path / "o").exists()
