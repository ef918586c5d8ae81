"""Fault-started searches in the lab (``vexm eval search --world sim``): path units, the shortest path, SPL, replayed starts."""

from __future__ import annotations

import json
import math

import numpy as np
import pytest

pytest.importorskip("pybullet")
pytest.importorskip("torch")

from tests.test_cli import assert_one_line_error, run_main  # noqa: E402
from vexm_bt.atoms import Atom  # noqa: E402
from vexm_bt.cli import EXIT_OK  # noqa: E402
from vexm_bt.experiment import lab_search as lab_eval  # noqa: E402
from vexm_bt.search.agent import load_agent  # noqa: E402
from vexm_bt.search.camera import BoxSet, sees  # noqa: E402
from vexm_bt.search.env import ACTIONS, Motion, SearchEnv, apply_action  # noqa: E402
from vexm_bt.search.shortest import shortest_path  # noqa: E402

M = Motion()
_D = math.radians


def test_path_cost_counts_in_policy_actions():
    s = (0.0, 0.0, 0.0, 0.0, 0.0)
    assert lab_eval.path_cost(s, (0, 0, 0, _D(30), 0), M) == pytest.approx(1.0)
    assert lab_eval.path_cost(s, (0, 0, 0, 0, _D(-15)), M) == pytest.approx(1.0)
    # both head axes move at once: the longer one counts
    assert lab_eval.path_cost(s, (0, 0, 0, _D(90), _D(-15)), M) == pytest.approx(3.0)
    assert lab_eval.path_cost(s, (0, 0, _D(45), 0, 0), M) == pytest.approx(1.0)
    assert lab_eval.path_cost((0, 0, _D(170), 0, 0), (0, 0, _D(-175), 0, 0), M) == pytest.approx(15 / 45)  # the short way round
    assert lab_eval.path_cost(s, (0.3, 0.4, 0, 0, 0), M) == pytest.approx(0.5 / 0.4)
    assert lab_eval.path_cost(s, s, M) == 0.0


def _in_view(scene, pose, head, target) -> bool:
    return sees(BoxSet.of(scene.things), SearchEnv().camera, pose, head, target, 30, scene.floor_extent)


@pytest.mark.parametrize("kind", ["fell", "base_short", "base_turned", "person_moved"])
def test_shortest_path_reaches_a_view_and_none_is_shorter(kind):
    env = SearchEnv(layout_seeds=range(1_000_000, 1_000_004))
    for seed in range(3):
        env.reset(seed=seed, options={"start": kind, "layout_seed": 1_000_000 + seed})
        path = shortest_path(env.scene, env.pose, env.head, env.target, camera=env.camera, motion=env.motion)
        assert path is not None and path, (kind, seed)  # starts have the target out of view
        pose, head = env.pose, env.head
        for a in path:
            pose, head, moved = apply_action(env.scene, pose, head, a, env.motion)
            assert moved
        assert _in_view(env.scene, pose, head, env.target)
        if len(path) <= 2:  # no shorter sequence sees it (checked exhaustively for short paths)
            frontier = [(env.pose, env.head)]
            for _ in range(len(path) - 1):
                frontier = [apply_action(env.scene, p, h, a, env.motion)[:2] for p, h in frontier for a in range(len(ACTIONS))]
                assert not any(_in_view(env.scene, p, h, env.target) for p, h in frontier)


def test_shortest_path_gives_up_at_the_limit():
    env = SearchEnv(layout_seeds=range(1_000_000, 1_000_001))
    env.reset(seed=0, options={"start": "base_turned", "layout_seed": 1_000_000})
    full = shortest_path(env.scene, env.pose, env.head, env.target)
    assert full is not None and len(full) >= 1
    assert shortest_path(env.scene, env.pose, env.head, env.target, limit=len(full) - 1) is None


def _row(shortest, **runs):
    return {"shortest": shortest, "start": "fell", **{m: runs.get(m, {"found": False, "false_find": False, "steps": 30, "path": 30.0})
                                                     for m in lab_eval.METHODS}}


def test_summary_spl_and_false_finds():
    rows = [
        _row(2, policy={"found": True, "false_find": False, "steps": 4, "path": 4.0}),
        _row(3, policy={"found": True, "false_find": False, "steps": 2, "path": 2.0}),  # the lab saw it sooner than the boxes
        _row(None, policy={"found": True, "false_find": False, "steps": 5, "path": 5.0}),  # the box model knows no path
        _row(1, policy={"found": False, "false_find": True, "steps": 3, "path": 3.0}),  # a find the truth does not confirm
    ]
    s = lab_eval.summary(rows, "policy", 30)
    assert s["success"] == 0.75 and s["false_finds"] == 1 and s["episodes"] == 4
    assert s["spl"] == pytest.approx((0.5 + 1.0 + 1.0 + 0.0) / 4)
    assert s["mean_steps"] == pytest.approx(11 / 3) and s["mean_path"] == pytest.approx(11 / 3)
    empty = lab_eval.summary([], "scan", 30)
    assert empty["episodes"] == 0 and empty["success"] == 0.0


@pytest.mark.parametrize("kind", ["fell", "person_moved"])
def test_a_drawn_start_is_replayed_in_the_lab(kind):
    from vexm_bt.search.camera import CameraModel
    from vexm_bt.worlds.sim import SimConfig, SimWorld

    drawn = lab_eval.draw_start(lambda: SimWorld(SimConfig(seed=3001, checks="oracle", search="scan")), kind, np.random.default_rng(5), CameraModel())
    assert drawn is not None
    world, start = drawn
    try:
        body = world.scene.robot
        assert (body.x, body.y) == pytest.approx(start.pose[:2], abs=1e-6)
        assert body.head() == pytest.approx(start.head, abs=1e-6)
        assert not lab_eval._in_view(world, start.target)
        name, x, y, _ = start.moved
        if kind == "fell":
            assert world.truth.holds(Atom("on", (name, "floor")))
            centre = world.scene.centre(name)
        else:
            centre = (world.scene.person.x, world.scene.person.y)
        assert math.hypot(centre[0] - x, centre[1] - y) < 0.1
    finally:
        world.close()


def test_an_episode_runs_every_method_from_the_same_start():
    row = lab_eval.episode(3002, "base_turned", load_agent(None, 0), "oracle", budget=12)
    assert row is not None and row["start"] == "base_turned"
    for method in lab_eval.METHODS:
        run = row[method]
        assert 0 <= run["steps"] <= 12 and run["path"] >= 0.0
        assert not (run["found"] and run["false_find"])
        assert run["found"] or run["steps"] == 12 or run["false_find"]
    assert row["shortest"] is None or row["shortest"] >= 1


def test_cli_lab_search_json_and_errors(capsys):
    code, out, err = run_main(capsys, "eval", "search", "--world", "sim", "--checks", "oracle", "--seeds", "3003:3004",
                              "--search-steps", "6", "--json")
    assert code == EXIT_OK, err
    result = json.loads(out.strip().splitlines()[-1])
    assert result["episodes"] == 4 and result["world"] == "sim" and result["checks"] == "oracle"
    for method in lab_eval.METHODS:
        part = result[method]
        assert {"success", "mean_steps", "spl"} <= set(part) and 0.0 <= part["spl"] <= part["success"] <= 1.0
        assert set(part["by_start"]) == {"fell", "base_short", "base_turned", "person_moved"}
    code, _, err = run_main(capsys, "eval", "search", "--seeds", "0:1", "--checks", "oracle")
    assert_one_line_error(code, err, "--checks", "--world sim")
    code, _, err = run_main(capsys, "eval", "search", "--seeds", "0:1", "--world", "lab")
    assert_one_line_error(code, err, "--world")
    code, _, err = run_main(capsys, "eval", "search", "--seeds", "0:1", "--world", "sim", "--methods", "policy,greedy")
    assert_one_line_error(code, err, "--methods", "greedy", "policy, scan, random")
    code, out, err = run_main(capsys, "eval", "search", "--world", "sim", "--checks", "oracle", "--seeds", "3003:3004",
                              "--search-steps", "4", "--methods", "scan", "--json")
    result = json.loads(out.strip().splitlines()[-1])
    assert code == EXIT_OK and result["methods"] == ["scan"] and "policy" not in result and result["steps_ratio_vs_scan"] is None
