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


def test_scan_backs_away_once_to_see_the_floor_the_base_hides():
    """A cup dropped 0.3 m ahead of the base's centre is below the camera's lowest view; only backing away shows it."""
    import math

    from vexm_bt.robot.search import BACK_OFF, SWEEP
    from vexm_bt.worlds.sim_scan import ScanSearch

    class NoBackOff(ScanSearch):
        def _room_behind(self) -> bool:
            return False

    world = SimWorld(SimConfig(seed=0, checks="oracle"))
    try:
        scene, body = world.scene, world.scene.robot
        item = "cup"
        for d in (0.3, 0.32, 0.28):  # a spot ahead where the cup lands on the floor, clear of the base
            a = body.yaw + math.radians(30)
            scene.drop(item, body.x + d * math.cos(a), body.y + d * math.sin(a))
            scene.settle()
            if world.truth.holds(Atom("on", (item, "floor"))):
                break
        start = (body.x, body.y, body.yaw, *body.head())
        assert world.lab.free_pose(body.x - BACK_OFF * math.cos(body.yaw), body.y - BACK_OFF * math.sin(body.yaw), body.yaw)
        found = {}
        for scan in (NoBackOff, ScanSearch):
            body.set_pose(*start[:3])
            body.set_head(*start[3:])
            scene.sync()
            handle = scan(world.lab, item, len(SWEEP) + 4, lambda names: {})
            while handle.poll() is GoalStatus.RUNNING:
                pass
            found[scan.__name__] = (handle.status, handle.steps, handle.last_action)
        assert found["NoBackOff"][0] is GoalStatus.FAILED  # the sweep alone never shows it
        status, steps, _ = found["ScanSearch"]
        assert status is GoalStatus.SUCCEEDED and len(SWEEP) < steps <= len(SWEEP) + 4, found
        x, y, yaw = body.x, body.y, body.yaw
        assert math.dist((x, y), start[:2]) == pytest.approx(BACK_OFF, abs=1e-6) and yaw == pytest.approx(start[2])
    finally:
        world.close()
