"""Every lab action runs in the simulator and changes the ground truth as its PDDL effects say.

The plans are written by hand; each step's effects are read from domains/pddl/lab/domain.pddl
with a small s-expression reader, grounded, and checked against the simulator's ground truth.
"""

from __future__ import annotations

import re
import time
from pathlib import Path

import numpy as np
import pytest

pytest.importorskip("pybullet")

from tests.lab_problems import init_of  # noqa: E402
from vexm_bt.atoms import Atom, Literal  # noqa: E402
from vexm_bt.drivers.goals import GoalStatus  # noqa: E402
from vexm_bt.planning.steps import ActionKind, Step  # noqa: E402
from vexm_bt.worlds.sim import SimConfig, SimWorld  # noqa: E402

LAB = Path(__file__).resolve().parents[1] / "domains" / "pddl" / "lab"
R, H = "robot", "robothand"
SUPPLY = {"grasp", "lift", "place", "dispose", "hand-over", "open", "close", "push"}


def _sexp(text: str):
    tokens = re.findall(r"\(|\)|[^\s()]+", re.sub(r";[^\n]*", "", text.lower()))
    stack: list[list] = [[]]
    for tok in tokens:
        if tok == "(":
            stack.append([])
        elif tok == ")":
            done = stack.pop()
            stack[-1].append(done)
        else:
            stack[-1].append(tok)
    return stack[0][0]


def _actions() -> dict[str, tuple[list[str], list]]:
    out = {}
    for part in _sexp((LAB / "domain.pddl").read_text()):
        if isinstance(part, list) and part and part[0] == ":action":
            fields = dict(zip(part[2::2], part[3::2]))
            params = [p for p in fields[":parameters"] if p.startswith("?")]
            effect = fields[":effect"]
            out[part[1]] = (params, effect[1:] if effect[0] == "and" else [effect])
    return out


ACTIONS = _actions()


def effects(action: str, args: tuple[str, ...]) -> list[Literal]:
    params, raw = ACTIONS[action]
    bind = dict(zip(params, args))
    out = []
    for e in raw:
        positive = e[0] != "not"
        atom = e[1] if not positive else e
        out.append(Literal(Atom(atom[0], tuple(bind.get(a, a) for a in atom[1:])), positive))
    return out


def step(action: str, *args: str) -> Step:
    kind = ActionKind.SUPPLY if action in SUPPLY else ActionKind.EGOCENTRIC
    return Step(action, args, kind, None, (), (), effects=tuple(effects(action, args)))


def run(world: SimWorld, s: Step, max_polls: int = 400) -> int:
    handle = world.start(s)
    polls = 0
    while handle.poll() is GoalStatus.RUNNING:
        polls += 1
        assert polls < max_polls, f"{s.name} did not finish"
    assert handle.status is GoalStatus.SUCCEEDED, f"{s.name}: {handle.reason}"
    return polls


def unmet_effects(world: SimWorld, s: Step) -> list[str]:
    return [str(e) for e in s.effects if world.truth.holds(e.atom) != e.positive]


EVERY_ACTION = [
    step("turn", R, "door"), step("push", R, H, "door"),
    step("approach", R, "door", "toolbox"), step("turn", R, "toolbox"), step("open", R, H, "toolbox"),
    step("approach", R, "toolbox", "table"), step("turn", R, "table"), step("look-down", R, "screwdriver", "table"),
    step("grasp", R, H, "screwdriver", "table"),
    step("approach", R, "table", "toolbox"), step("turn", R, "toolbox"), step("dispose", R, H, "screwdriver", "toolbox"),
    step("look-in", R, "screwdriver", "toolbox"), step("lift", R, H, "screwdriver", "toolbox"),
    step("approach", R, "toolbox", "table"), step("turn", R, "table"), step("place", R, H, "screwdriver", "table"),
    step("approach", R, "table", "toolbox"), step("turn", R, "toolbox"), step("close", R, H, "toolbox"),
    step("approach", R, "toolbox", "shelf"), step("turn", R, "shelf"), step("look-down", R, "hammer", "shelf"),
    step("grasp", R, H, "hammer", "shelf"),
    step("approach", R, "shelf", "person"), step("localize", R, "person"), step("raise-arm", R, H, "person", "hand"),
    step("hand-over", R, H, "hammer", "person", "hand"), step("lower-arm", R, H, "person", "hand"),
]


@pytest.mark.parametrize("seed", [3, 8])
def test_every_action_has_its_pddl_effects(seed):
    world = SimWorld(SimConfig(seed=seed, checks="oracle"), init_of("putaway-screwdriver-table"))
    scene = world.scene
    try:
        assert {s.action for s in EVERY_ACTION} == set(ACTIONS)
        for s in EVERY_ACTION:
            run(world, s)
            assert unmet_effects(world, s) == [], s.name
            x = s.args[2] if s.action in ("grasp", "lift", "place", "dispose", "hand-over") else None
            if s.action in ("grasp", "lift"):  # the object went with the hand
                lo, hi = scene.aabb(x)
                assert np.linalg.norm((lo + hi) / 2 - scene.robot.tcp()) < 0.15 and scene.holder_of(x) == "robot"
            if s.action == "hand-over":  # it is in the person's hand
                lo, hi = scene.aabb(x)
                assert np.linalg.norm((lo + hi) / 2 - scene.person_hand()) < 0.1 and scene.holder_of(x) == "person"
            if s.action in ("open", "close", "push"):
                assert scene.opening(s.args[2]) == pytest.approx(0.0 if s.action == "close" else 1.0)
        assert world.faults == []
    finally:
        world.close()


def test_a_bring_task_runs_quickly_step_by_step():
    plan = [step("approach", R, "door", "table"), step("turn", R, "table"), step("look-down", R, "spraybottle", "table"),
            step("grasp", R, H, "spraybottle", "table"), step("approach", R, "table", "person"), step("localize", R, "person"),
            step("raise-arm", R, H, "person", "hand"), step("hand-over", R, H, "spraybottle", "person", "hand"),
            step("lower-arm", R, H, "person", "hand")]
    t0 = time.perf_counter()
    world = SimWorld(SimConfig(seed=0, checks="oracle"), init_of("bring-spraybottle-table"))
    try:
        polls = [run(world, s) for s in plan]
        assert world.sense([Atom("holding", ("person", "spraybottle")), Atom("free", (R, H))]) == [1.0, 1.0]
        assert all(p <= 60 for p in polls)  # each action is a handful of ticks
    finally:
        world.close()
    assert time.perf_counter() - t0 < 20


def test_actions_act_on_the_world_as_it_is():
    world = SimWorld(SimConfig(seed=1, checks="oracle"), init_of("bring-cup-table"))
    try:
        # grasping what is not in view fails, and says so; so does grasping what is in view but far
        for what, where, why in (("hammer", "shelf", "not in view"), ("cup", "table", "out of the arm's reach")):
            handle = world.start(step("grasp", R, H, what, where))
            while handle.poll() is GoalStatus.RUNNING:
                pass
            assert handle.status is GoalStatus.FAILED and why in handle.reason
        # placing what the hand does not hold fails
        handle = world.start(step("place", R, H, "cup", "table"))
        while handle.poll() is GoalStatus.RUNNING:
            pass
        assert handle.status is GoalStatus.FAILED and "does not hold" in handle.reason
        handle = world.start(Step("fly", (R,), ActionKind.EGOCENTRIC, None, (), ()))
        assert handle.poll() is GoalStatus.FAILED and "no action 'fly'" in handle.reason
    finally:
        world.close()


def test_a_goal_can_be_cancelled_mid_way():
    world = SimWorld(SimConfig(seed=2, checks="oracle"), init_of("bring-cup-table"))
    try:
        handle = world.start(step("approach", R, "door", "shelf"))
        handle.poll()
        handle.poll()
        x0 = (world.scene.robot.x, world.scene.robot.y)
        handle.cancel()
        assert handle.status is GoalStatus.CANCELLED
        handle.poll()
        assert (world.scene.robot.x, world.scene.robot.y) == x0
    finally:
        world.close()
