"""The learned search inside the simulated lab: the policy's observation, its actions on the drivers, choosing it."""

from __future__ import annotations

import json
import math

import numpy as np
import pytest

pytest.importorskip("pybullet")
pytest.importorskip("torch")

from tests.lab_problems import init_of  # noqa: E402
from tests.test_sim_search import run  # noqa: E402
from vexm_bt.atoms import Atom  # noqa: E402
from vexm_bt.drivers.goals import GoalStatus  # noqa: E402
from vexm_bt.errors import ModelFileError, VexmError  # noqa: E402
from vexm_bt.search.agent import DEFAULT_PATH, SearchAgent  # noqa: E402
from vexm_bt.search.env import ACTIONS, SearchEnv  # noqa: E402
from vexm_bt.sim.geometry import wrap  # noqa: E402
from vexm_bt.vision.mental_map import CLASSES, PALETTE, brightness, class_index  # noqa: E402
from vexm_bt.worlds import sim_policy as policy_search  # noqa: E402
from vexm_bt.worlds.sim import SimConfig, SimWorld  # noqa: E402
from vexm_bt.worlds.sim_policy import PolicySearch, observation  # noqa: E402
from vexm_bt.worlds.sim_scan import ScanSearch  # noqa: E402

R, H = "robot", "robothand"


def drop(world: SimWorld, obj: str, source: str) -> None:
    """Approach, look and grasp: with grasp_slip at 1.0 the object lands on the floor, out of view."""
    for s in [("approach", R, "door", source), ("turn", R, source), ("look-down", R, obj, source), ("grasp", R, H, obj, source)]:
        run(world, *s)
    assert world.sense([Atom("on", (obj, "floor")), Atom("found", (R, obj))]) == [1.0, 0.0]


@pytest.mark.parametrize(("problem", "obj", "source", "seed"), [
    ("bring-hammer-table", "hammer", "table", 0), ("bring-hammer-table", "hammer", "table", 1),
    ("putaway-spanner-table", "spanner", "table", 3),
])
def test_policy_finds_a_dropped_object_within_the_budget(problem, obj, source, seed):
    world = SimWorld(SimConfig(seed=seed, faults="grasp_slip:1.0", search="policy", checks="oracle"), init_of(problem))
    try:
        drop(world, obj, source)
        search = world.search(obj, 30)
        assert isinstance(search, PolicySearch) and search.policy == "a3c-lstm"
        polls = 0
        while (status := search.poll()) is GoalStatus.RUNNING:
            polls += 1
            assert search.last_action in ACTIONS and search.target_probability == 0.0
            assert search.feedback.startswith(f"searching {obj}: step {search.steps}/30, {search.last_action}")
        assert status is GoalStatus.SUCCEEDED, search.reason
        assert 1 <= search.steps <= 30 and polls == search.steps - 1  # one policy step per poll
        assert search.target_probability == 1.0
        assert search.perceived[Atom("on", (obj, "floor"))] == 1.0 and search.perceived[Atom("found", (R, obj))] == 1.0
        assert world.sense([Atom("found", (R, obj))]) == [1.0]
    finally:
        world.close()


class Scripted:
    """An agent that plays given actions and keeps the observations it was shown."""

    def __init__(self, names):
        self.config = SearchAgent.load(DEFAULT_PATH).config
        self.actions = [ACTIONS.index(n) for n in names]
        self.seen, self.allowed = [], []

    def initial_state(self):
        return "state"

    def act(self, obs, state=None, info=None, allowed=None):
        self.seen.append(obs)
        self.allowed.append(allowed)
        return self.actions[len(self.seen) - 1], state


def test_observation_is_what_the_environment_gives_and_actions_move_by_the_env_quantities():
    world = SimWorld(SimConfig(seed=0, search="scan", checks="oracle"), init_of("putaway-spanner-table") + [Atom("inside", ("screwdriver", "toolbox"))])
    try:
        body, lab = world.scene.robot, world.lab
        names = ["look-left", "look-up", "look-right", "look-down", "turn-left", "turn-right", "move-backward", "move-forward"]
        agent = Scripted(names)
        search = PolicySearch(lab, "screwdriver", 20, world.perceive_about, agent)  # in the shut box: never found
        space = SearchEnv(**agent.config.env_kwargs()).observation_space
        for k, name in enumerate(names):
            pan, tilt = body.head()
            x, y, yaw = body.x, body.y, body.yaw
            assert search.poll() is GoalStatus.RUNNING and search.last_action == name and search.steps == k + 1
            obs = agent.seen[-1]
            assert space.contains(obs)
            assert obs["target"].argmax() == class_index("screwdriver")
            assert obs["prev_action"].sum() == (0 if k == 0 else 1) and (k == 0 or obs["prev_action"][ACTIONS.index(names[k - 1])] == 1)
            p2, t2 = body.head()
            moved = math.hypot(body.x - x, body.y - y)
            if name.startswith("look"):
                dp = {"look-left": 30, "look-right": -30}.get(name, 0)
                dt = {"look-up": 15, "look-down": -15}.get(name, 0)
                assert math.degrees(p2 - pan) == pytest.approx(dp, abs=0.1) and math.degrees(t2 - tilt) == pytest.approx(dt, abs=0.1)
                assert moved < 1e-9
            elif name.startswith("turn"):
                assert math.degrees(wrap(body.yaw - yaw)) == pytest.approx(45 if name == "turn-left" else -45, abs=0.01)
                assert moved < 1e-9
            else:
                assert moved == pytest.approx(0.4, abs=1e-6) and body.yaw == pytest.approx(yaw)
        assert obs["map"].shape == (agent.config.map_height, agent.config.map_width, 3) and obs["map"].any()
    finally:
        world.close()


def test_limits_and_obstacles_stop_an_action_and_the_budget_ends_the_search(monkeypatch):
    world = SimWorld(SimConfig(seed=1, search="scan", checks="oracle"), init_of("putaway-spanner-table") + [Atom("inside", ("screwdriver", "toolbox"))])
    try:
        body, lab = world.scene.robot, world.lab
        lim = world.rig.head.limits
        body.set_head(lim.pan_max - math.radians(10), 0.0)
        search = PolicySearch(lab, "screwdriver", 4, world.perceive_about, Scripted(["look-left"] * 2 + ["move-forward", "turn-left"]))
        search.poll()
        assert body.head()[0] == pytest.approx(lim.pan_max, abs=1e-3)  # clipped to the PTU's range
        search.poll()
        assert search.blocked == 1 and body.head()[0] == pytest.approx(lim.pan_max, abs=1e-3)
        monkeypatch.setattr(lab, "free_pose", lambda x, y, yaw: False)  # furniture all round
        pose = (body.x, body.y, body.yaw)
        t0 = world.scene.time
        assert search.poll() is GoalStatus.RUNNING and search.poll() is GoalStatus.FAILED
        assert (body.x, body.y, body.yaw) == pose and search.blocked == 3 and world.scene.time > t0
        assert search.steps == 4 and "4 search steps" in search.reason and search.perceived == {}
    finally:
        world.close()


def test_the_map_shows_the_ground_truth_the_camera_sees():
    world = SimWorld(SimConfig(seed=2, search="scan", checks="oracle"), init_of("bring-cup-table"))
    try:
        cfg = SearchAgent.load(DEFAULT_PATH).config
        dets, names = policy_search.ground_truth_detections(world.lab, cfg.min_pixels, cfg.show_floor)
        assert "table" in names and len(dets) == len(names)
        assert all(d.cls in CLASSES for d in dets)
        assert not {"robot", "robothand", "wall"} & set(names)
        depths = [d.median_depth() for d in dets]
        assert depths == sorted(depths)  # nearest first, as SearchEnv's look
        cam = world.truth.camera
        assert all(cam.min_depth <= d <= cam.max_depth for d in depths)
        obs = observation(world.lab, cfg, "cup", None)
        # the nearest thing is drawn last, in its class colour at its depth's brightness
        near = next(d for d in dets if d.cls != "floor")
        colour = (np.array(PALETTE[near.cls], float) * brightness(near.median_depth())).astype(np.uint8)
        assert (obs["map"].reshape(-1, 3) == colour).all(axis=1).any()
        assert obs["prev_action"].sum() == 0 and obs["target"][class_index("cup")] == 1
    finally:
        world.close()


def test_scan_is_named_and_the_search_is_chosen_by_name():
    world = SimWorld(SimConfig(seed=2, search="scan", checks="oracle"), init_of("bring-cup-table"))
    try:
        handle = world.search("cup", 5)
        assert isinstance(handle, ScanSearch) and handle.policy == "scan" and world.search_policy == "scan"
    finally:
        world.close()
    world = SimWorld(SimConfig(seed=2, checks="oracle"), init_of("bring-cup-table"))  # the scan by default: the policy is asked for by name
    try:
        assert world.search_policy == "scan" and isinstance(world.search("cup", 5), ScanSearch)
    finally:
        world.close()
    world = SimWorld(SimConfig(seed=2, search="policy", checks="oracle"), init_of("bring-cup-table"))
    try:
        assert world.search_policy == "a3c-lstm" and isinstance(world.search("cup", 5), PolicySearch)
    finally:
        world.close()
    with pytest.raises(VexmError, match="unknown search 'learned'"):
        SimWorld(SimConfig(seed=0, search="learned", checks="oracle"))
    with pytest.raises(VexmError, match="policy file applies to the learned search only"):
        SimWorld(SimConfig(seed=0, search="scan", policy_path=DEFAULT_PATH, checks="oracle"))


def test_a_corrupt_or_mismatched_model_file_is_one_line_naming_it_and_the_rebuild(tmp_path):
    bad = tmp_path / "bad.pt"
    bad.write_bytes(b"not a torch file")
    bad.with_suffix(".json").write_text(DEFAULT_PATH.with_suffix(".json").read_text())
    with pytest.raises(ModelFileError) as err:
        SimWorld(SimConfig(seed=0, policy_path=bad, checks="oracle"))
    text = err.value.render()
    assert "\n" not in text and str(bad) in text and "python -m vexm_bt.search.train" in text
    other = tmp_path / "other.pt"
    other.write_bytes(DEFAULT_PATH.read_bytes())
    cfg = json.loads(DEFAULT_PATH.with_suffix(".json").read_text())
    other.with_suffix(".json").write_text(json.dumps({**cfg, "hidden": cfg["hidden"] // 2}))
    with pytest.raises(ModelFileError, match="do not match") as err:
        SimWorld(SimConfig(seed=0, search="policy", policy_path=other, checks="oracle"))
    assert "\n" not in err.value.render() and str(other) in err.value.render()
    with pytest.raises(ModelFileError, match="not found"):
        SimWorld(SimConfig(seed=0, search="policy", policy_path=tmp_path / "missing.pt", checks="oracle"))


def test_without_the_default_model_the_scan_still_runs_and_the_policy_asked_for_is_an_error(tmp_path, monkeypatch, capsys):
    from vexm_bt.search import agent as search_agent

    monkeypatch.setattr(search_agent, "DEFAULT_PATH", tmp_path / "search_policy.pt")
    world = SimWorld(SimConfig(seed=0, checks="oracle"), init_of("bring-cup-table"))
    try:
        assert world.search_policy == "scan" and world.search("cup", 3).policy == "scan"
    finally:
        world.close()
    assert capsys.readouterr().err == ""
    with pytest.raises(ModelFileError, match="search_policy.pt"):  # asked for by name, it is an error
        SimWorld(SimConfig(seed=0, search="policy", checks="oracle"))



def test_a_refocus_moves_the_head_first_for_a_sweeps_worth_of_steps():
    """World.search(refocus=True): the policy chooses among the head's actions for as many steps as the scan sweeps
    the head before it turns; then as it likes."""
    from vexm_bt.robot.search import SWEEP
    from vexm_bt.worlds.sim_policy import HEAD_ACTIONS

    world = SimWorld(SimConfig(seed=0, search="policy", checks="oracle"), init_of("putaway-spanner-table") + [Atom("inside", ("screwdriver", "toolbox"))])
    try:
        assert {ACTIONS[k] for k in HEAD_ACTIONS} == {"look-left", "look-right", "look-up", "look-down"}
        for refocus, head_steps in ((True, len(SWEEP)), (False, 0)):
            agent = Scripted(["look-left", "look-right"] * 8)
            world.agent = agent
            search = world.search("screwdriver", 16, refocus=refocus)  # in the shut box: never found
            while not search.status.done:
                search.poll()
            assert agent.allowed == [HEAD_ACTIONS] * head_steps + [None] * (16 - head_steps)
    finally:
        world.close()
