"""The learned search on the robot: the policy's actions run through the PTU and the base drivers, each step looks
first, a refocus chooses among the head's actions, and the furniture the policy sees comes from the robot's map."""

from __future__ import annotations

import math

import numpy as np
import pytest

from tests.test_robot_skills import TABLE_STANCE, make
from vexm_bt.atoms import Atom
from vexm_bt.drivers.goals import DoneGoal, GoalStatus
from vexm_bt.search.env import ACTIONS
from vexm_bt.worlds.robot_policy import HEAD_ACTIONS, RobotPolicySearch, target_class

MAP = np.zeros((30, 40, 3), np.uint8)
CUP_ON_TABLE = {Atom("on", ("cup", "table")): 0.9}


class ScriptedAgent:
    """An agent that plays ``actions`` (names) in turn and records what it was offered."""

    def __init__(self, actions):
        self.actions = [ACTIONS.index(a) for a in actions]
        self.allowed, self.maps = [], []

    def initial_state(self):
        return None

    def act(self, obs, state, allowed=None):
        self.allowed.append(None if allowed is None else tuple(allowed))
        self.maps.append(obs["map"])
        return self.actions[len(self.allowed) - 1], state


class Sights:
    """Looks that see nothing until ``found_at`` looks have been taken (None: never)."""

    def __init__(self, found_at=None):
        self.found_at, self.looks = found_at, 0

    def __call__(self, target):
        self.looks += 1
        goal = DoneGoal(f"look for {target}")
        found = self.found_at is not None and self.looks >= self.found_at
        goal.result = (0.9, CUP_ON_TABLE, None) if found else (0.1, {}, MAP)
        return goal


def _run(search, polls=500):
    for _ in range(polls):
        if search.poll().done:
            return search.status
    raise AssertionError("still running")


def test_the_policys_actions_move_the_head_and_the_base_through_the_drivers():
    world, _ = make(pose=(0.2, -1.6, 0.0))
    agent = ScriptedAgent(["look-left", "look-down", "turn-left", "move-forward"])
    s = RobotPolicySearch(world.robot, "cup", 30, Sights(found_at=5), agent)
    assert _run(s) is GoalStatus.SUCCEEDED and s.steps == 4 and s.perceived == CUP_ON_TABLE
    head, base = world.rig.devices.head, world.rig.devices.base
    assert head.moves[0] == pytest.approx((math.radians(30), 0.0))
    assert head.moves[1] == pytest.approx((math.radians(30), math.radians(-15)))
    rotations = [r for f, r in base.moves if abs(r) > 1e-6]
    assert rotations and sum(rotations) == pytest.approx(math.radians(45), abs=1e-3)
    x, y, yaw = world.robot.pose()
    assert math.dist((x, y), (0.2, -1.6)) == pytest.approx(0.4, abs=0.02) and yaw == pytest.approx(math.radians(45), abs=1e-3)
    assert all(m is MAP for m in agent.maps)  # the observation is the look's map


def test_an_action_the_map_stops_is_a_step_all_the_same_and_the_budget_ends_the_search():
    world, _ = make(pose=TABLE_STANCE)  # before the table, facing it: room for half a move, then none
    s = RobotPolicySearch(world.robot, "cup", 3, Sights(), ScriptedAgent(["move-forward"] * 3))
    assert _run(s) is GoalStatus.FAILED and s.reason == "cup not found in 3 search steps"
    assert world.rig.devices.base.moves == [(pytest.approx(0.2), 0.0)] and s.blocked == 2
    assert world.robot.free_pose(*world.robot.pose())


def test_a_refocus_chooses_among_the_heads_actions_first():
    world, _ = make(pose=(0.2, -1.6, 0.0))
    agent = ScriptedAgent(["look-left", "look-right", "turn-left"])
    s = RobotPolicySearch(world.robot, "cup", 3, Sights(), agent, head_first=2)
    _run(s)
    assert agent.allowed == [HEAD_ACTIONS, HEAD_ACTIONS, None]


def test_it_looks_before_it_moves():
    world, _ = make(pose=(0.2, -1.6, 0.0))
    agent = ScriptedAgent(["turn-left"])
    s = RobotPolicySearch(world.robot, "cup", 30, Sights(found_at=1), agent)
    assert _run(s) is GoalStatus.SUCCEEDED and s.steps == 0 and agent.allowed == []


def test_the_policys_classes_of_targets():
    assert target_class("cup") == "cup" and target_class("table") == "table"
    assert target_class("hand") == "person" and target_class("person") == "person"
    assert target_class("floor") is None and target_class("nothing") is None


def _furniture_map(boxes, floor, pose, head):
    from vexm_bt.search.camera import CameraModel, look
    from vexm_bt.vision.mental_map import Detection, render_mental_map

    cam = CameraModel()
    dets = [Detection(s.name, s.box, 1.0, s.patch if s.patch is not None else s.depth)
            for s in look(boxes, cam, *pose, *head, floor) if s.pixels >= 30]
    return render_mental_map(dets, [], size=(40, 30), reference=(cam.width, cam.height),
                             depth_range=(cam.min_depth, cam.max_depth)).astype(float)


def test_the_furniture_from_the_map_draws_most_of_what_the_layouts_parts_draw(tmp_path):
    """The policy trained on the layout's parts; on a robot it sees one box per mapped landmark. Where either draws
    something, the two maps agree (within a tenth of the brightness) on most pixels (measured: 0.92 over 120 views)."""
    import yaml

    from vexm_bt.robot.lab_map import load_map
    from vexm_bt.search.camera import BoxSet
    from vexm_bt.search.map_boxes import floor_extent, map_things
    from vexm_bt.search.scene import build_scene, pose_free
    from vexm_bt.sim.lab_map_export import lab_map
    from vexm_bt.sim.layout import make_layout

    agree = []
    for seed in (11, 12):
        layout = make_layout(seed)
        scene = build_scene(layout)
        parts = BoxSet.of({n: t for n, t in scene.things.items() if n in layout.props and n not in ("person", "floor")})
        path = tmp_path / f"map{seed}.yaml"
        path.write_text(yaml.safe_dump(lab_map(layout)))
        the_map = load_map(path)
        assert floor_extent(the_map) == pytest.approx(scene.floor_extent)
        boxes = BoxSet.of(map_things(the_map))
        assert sorted(boxes.names) == sorted(n for n in parts.names if n in the_map.landmarks)
        rng = np.random.default_rng(seed)
        while len(agree) < 15 * (seed - 10):
            pose = (rng.uniform(-2, 2), rng.uniform(-2, 2), rng.uniform(-math.pi, math.pi))
            if not pose_free(scene, *pose):
                continue
            head = (rng.uniform(-1.2, 1.2), rng.uniform(-0.6, 0.1))
            a = _furniture_map(parts, scene.floor_extent, pose, head)
            b = _furniture_map(boxes, floor_extent(the_map), pose, head)
            drawn = (a.sum(-1) > 0) | (b.sum(-1) > 0)
            if drawn.any():
                agree.append(((np.abs(a - b).max(-1) <= 25.5) & drawn).sum() / drawn.sum())
    assert np.mean(agree) >= 0.85


def test_a_map_without_walls_draws_no_floor(tmp_path):
    from vexm_bt.robot.lab_map import load_map
    from vexm_bt.search.map_boxes import floor_extent

    path = tmp_path / "m.yaml"
    path.write_text("robot_start: [0, 0, 0]\nlandmarks:\n  table:\n    pose: [1, 0, 0]\n    half: [0.4, 0.3]\n    height: 0.75\n"
                    "    approach: [0.2, 0, 0]\n    look: [1, 0, 0.75]\n")
    assert floor_extent(load_map(path)) is None


def test_where_the_target_was_lost_it_goes_first_then_the_policy_takes_over():
    from vexm_bt.robot.search import Visit

    world, _ = make(pose=(0.2, -1.6, 0.0))
    agent = ScriptedAgent(["look-left"])
    visit = Visit("round where it fell", (0.8, -1.2, 0.0), ((1.4, -1.2, 0.0),))
    s = RobotPolicySearch(world.robot, "cup", 2, Sights(), agent, visits=[visit])
    assert _run(s, polls=5000) is GoalStatus.FAILED and s.steps == 2
    x, y, yaw = world.robot.pose()
    assert (x, y) == pytest.approx((0.8, -1.2), abs=0.05) and len(agent.allowed) == 1  # one visit, one policy step
    assert s.last_action == "look-left"
