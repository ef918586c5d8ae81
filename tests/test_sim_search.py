"""The scripted scan search: one egocentric step per poll until the target is in view, or the budget is spent."""

from __future__ import annotations

import pytest

pytest.importorskip("pybullet")

from tests.lab_problems import init_of  # noqa: E402
from vexm_bt.atoms import Atom  # noqa: E402
from vexm_bt.drivers.goals import GoalStatus  # noqa: E402
from vexm_bt.planning.steps import ActionKind, Step  # noqa: E402
from vexm_bt.worlds.sim import SimConfig, SimWorld  # noqa: E402

R, H = "robot", "robothand"


def run(world: SimWorld, action: str, *args: str) -> None:
    handle = world.start(Step(action, args, ActionKind.EGOCENTRIC, None, (), ()))
    while handle.poll() is GoalStatus.RUNNING:
        pass
    assert handle.status is GoalStatus.SUCCEEDED, handle.reason


@pytest.mark.parametrize("seed", [0, 5])
def test_scan_finds_an_object_that_fell_to_the_floor_and_it_can_be_picked_up(seed):
    world = SimWorld(SimConfig(seed=seed, faults="grasp_slip:1", checks="oracle"), init_of("bring-hammer-table"))
    try:
        for s in [("approach", R, "door", "table"), ("turn", R, "table"), ("look-down", R, "hammer", "table"),
                  ("grasp", R, H, "hammer", "table")]:
            run(world, *s)
        assert world.sense([Atom("on", ("hammer", "floor")), Atom("found", (R, "hammer"))]) == [1.0, 0.0]
        search = world.search("hammer", 30)
        statuses = []
        while (status := search.poll()) is GoalStatus.RUNNING:
            statuses.append(status)
            assert search.feedback.startswith("searching hammer: step")
        assert status is GoalStatus.SUCCEEDED, search.reason
        assert 1 <= search.steps <= 30 and len(statuses) == search.steps - 1  # one step per poll
        assert search.perceived[Atom("on", ("hammer", "floor"))] == 1.0
        assert search.perceived[Atom("found", (R, "hammer"))] == 1.0 and search.target_probability == 1.0
        assert world.sense([Atom("found", (R, "hammer")), Atom("closeto", (R, "floor"))]) == [1.0, 1.0]
        world.injector.probabilities = {}  # the retry goes right
        run(world, "grasp", R, H, "hammer", "floor")
        assert world.sense([Atom("holding", (R, "hammer"))]) == [1.0]
    finally:
        world.close()


def test_scan_gives_up_after_its_budget():
    world = SimWorld(SimConfig(seed=1, checks="oracle"), init_of("putaway-spanner-table") + [Atom("inside", ("screwdriver", "toolbox"))])
    try:
        search = world.search("screwdriver", 6)  # in the shut toolbox: no view finds it
        polls = 0
        while search.poll() is GoalStatus.RUNNING:
            polls += 1
        assert search.status is GoalStatus.FAILED and "6 search steps" in search.reason
        assert search.steps == 6 and search.perceived == {}
    finally:
        world.close()


def test_scan_that_starts_in_view_succeeds_at_once():
    world = SimWorld(SimConfig(seed=2, checks="oracle"), init_of("bring-cup-table"))
    try:
        assert world.sense([Atom("found", (R, "table"))]) == [1.0]
        search = world.search("table", 10)
        assert search.poll() is GoalStatus.SUCCEEDED and search.steps == 0
        assert Atom("found", (R, "table")) in search.perceived
    finally:
        world.close()
