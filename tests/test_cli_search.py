"""``vexm run --search``, ``vexm train search`` and ``vexm eval search``: wiring, run logs and one-line errors."""

from __future__ import annotations

import json
from pathlib import Path

import pytest

pytest.importorskip("torch")

from tests.test_cli import assert_one_line_error, run_main  # noqa: E402
from vexm_bt.cli import EXIT_OK  # noqa: E402
from vexm_bt.search.agent import DEFAULT_PATH  # noqa: E402

ROOT = Path(__file__).resolve().parents[1]
BRING = ROOT / "trees" / "bring_object.yaml"


def run_sim(capsys, tmp_path: Path, seed: int, *extra: str) -> tuple[int, dict, list[dict], str]:
    folder = tmp_path / f"run-{seed}-{'-'.join(x.replace('/', '_') for x in extra)}"
    code, out, err = run_main(capsys, "run", str(BRING), "--world", "sim", "--checks", "oracle", "--faults", "grasp_slip:0.5",
                              "--seed", str(seed), "--rate", "0", "--json", "--log", str(folder), *extra)
    events = [json.loads(line) for line in (folder / "events.jsonl").read_text().splitlines()]
    return code, json.loads(out.strip().splitlines()[-1]), events, err


@pytest.mark.parametrize("seed", [0, 2])
def test_run_with_the_policy_names_it_in_the_log_and_each_search_ends(capsys, tmp_path, seed):
    # the policy drives every search, each ends found or with its budget spent (how often it finds the target is
    # measured by `vexm eval search --world sim`, not here), and a run fails only on a search that found nothing
    pytest.importorskip("pybullet")
    code, summary, events, err = run_sim(capsys, tmp_path, seed, "--search", "policy")
    assert err == ""
    starts = [e for e in events if e["event"] == "search_start"]
    assert starts and all(e["policy"] == "a3c-lstm" for e in starts)
    ends = [e for e in events if e["event"] == "search_end"]
    assert len(ends) == len(starts) == summary["searches"]
    assert all(e["found"] or e["reason"] == f"{e['target']} not found in 30 search steps" for e in ends)
    assert (code == EXIT_OK and summary["success"]) or (not summary["success"] and not ends[-1]["found"]), summary["status"]
    steps = [e for e in events if e["event"] == "search_step"]
    assert steps and all(e["action"] in ("", "look-left", "look-right", "look-up", "look-down", "move-forward", "move-backward",
                                          "turn-left", "turn-right") for e in steps)


def test_run_with_the_scan_names_it_and_the_default_is_the_policy(capsys, tmp_path):
    pytest.importorskip("pybullet")
    code, summary, events, _ = run_sim(capsys, tmp_path, 0, "--search", "scan")
    assert code == EXIT_OK and summary["success"]
    starts = [e for e in events if e["event"] == "search_start"]
    assert starts and all(e["policy"] == "scan" for e in starts)
    code, summary, events, err = run_sim(capsys, tmp_path, 0, "--policy", str(DEFAULT_PATH))
    assert err == "" and "status" in summary
    assert {e["policy"] for e in events if e["event"] == "search_start"} == {"a3c-lstm"}


def test_run_search_errors(capsys, tmp_path):
    code, _, err = run_main(capsys, "run", str(BRING), "--search", "policy")
    assert_one_line_error(code, err, "--search and --policy apply to --world sim only")
    code, _, err = run_main(capsys, "run", str(BRING), "--policy", str(DEFAULT_PATH))
    assert_one_line_error(code, err, "--world sim")
    code, _, err = run_main(capsys, "run", str(BRING), "--world", "sim", "--search", "learned")
    assert_one_line_error(code, err, "--search", "policy", "scan")
    code, _, err = run_main(capsys, "run", str(BRING), "--world", "sim", "--search", "scan", "--policy", str(DEFAULT_PATH))
    assert_one_line_error(code, err, "--policy applies to --search policy only")
    bad = tmp_path / "broken.pt"
    bad.write_bytes(b"\x00garbage")
    bad.with_suffix(".json").write_text(DEFAULT_PATH.with_suffix(".json").read_text())
    code, _, err = run_main(capsys, "run", str(BRING), "--world", "sim", "--search", "policy", "--policy", str(bad))
    assert_one_line_error(code, err, str(bad), "python -m vexm_bt.search.train")


def test_eval_search_json_is_one_line_with_the_three_policies(capsys):
    code, out, err = run_main(capsys, "eval", "search", "--seeds", "1000000:1000002", "--json")
    assert code == EXIT_OK and err == ""
    lines = out.splitlines()
    assert len(lines) == 1
    data = json.loads(lines[0])
    assert set(data) == {"policy", "random", "scan", "episodes"} and data["episodes"] == 8  # 2 layouts x 4 start kinds
    for name in ("policy", "random", "scan"):
        part = data[name]
        assert {"success", "mean_steps", "by_start"} <= set(part)
        assert set(part["by_start"]) == {"fell", "base_short", "base_turned", "person_moved"}
        assert 0.0 <= part["success"] <= 1.0


def test_eval_search_table(capsys):
    code, out, _ = run_main(capsys, "eval", "search", "--seeds", "1000000:1000001")
    assert code == EXIT_OK
    assert "4 episodes on layout seeds 1000000:1000001" in out
    assert "policy  all:" in out and "random  all:" in out and "scan    all:" in out


@pytest.mark.parametrize("seeds", ["5:3", "3:3", "a:b", "3", "1.5:4", "-2:4", ":4", "1:2:3"])
def test_eval_search_bad_seeds(capsys, seeds):
    code, _, err = run_main(capsys, "eval", "search", f"--seeds={seeds}")
    assert_one_line_error(code, err, "--seeds", "A:B")


def test_eval_search_bad_policy(capsys, tmp_path):
    code, _, err = run_main(capsys, "eval", "search", "--seeds", "0:1", "--policy", str(tmp_path / "none.pt"))
    assert_one_line_error(code, err, str(tmp_path / "none.pt"), "not found")


def test_train_search_calls_train_with_the_config(capsys, tmp_path, monkeypatch):
    from vexm_bt.search import train as train_module

    calls = []

    def fake_train(config, out_dir, progress=True, resume=True, log=None, init=None):
        calls.append((config, Path(out_dir), progress, resume, init))
        return {"steps": config.total_steps, "wall_s": 0.0, "history": []}

    monkeypatch.setattr(train_module, "train", fake_train)
    code, _, err = run_main(capsys, "train", "search", "--out", str(tmp_path / "m"), "--seed", "7", "--set", "total_steps=1000",
                            "--set", "show_floor=true", "--set", "starts=[\"fell\"]", "--no-test", "--no-resume",
                            "--init", str(tmp_path / "start.pt"))
    assert code == EXIT_OK, err
    (config, out, progress, resume, init), = calls
    assert init == str(tmp_path / "start.pt")  # a fine-tune starts from the weights it is given
    assert out == tmp_path / "m" and not resume and not progress  # not a terminal under pytest
    assert config.seed == 7 and config.total_steps == 1000 and config.show_floor is True and config.starts == ("fell",)
    assert "trained 1000 steps" in err


@pytest.mark.parametrize(("args", "words"), [
    (["--set", "nonsense=1"], ["--set", "KEY=VALUE"]),
    (["--set", "total_steps"], ["--set", "KEY=VALUE"]),
    (["--set", "hidden=wide"], ["--set", "hidden"]),
    (["--seed", "x"], ["--seed", "invalid int"]),
])
def test_train_search_bad_arguments(capsys, tmp_path, monkeypatch, args, words):
    from vexm_bt.search import train as train_module

    monkeypatch.setattr(train_module, "train", lambda *a, **k: pytest.fail("train ran on bad arguments"))
    code, _, err = run_main(capsys, "train", "search", "--out", str(tmp_path), *args)
    assert_one_line_error(code, err, *words)
