"""Sim faults: each kind fires when its probability is 1, changes the ground truth, and is recorded; bad specs are refused."""

from __future__ import annotations

import pytest

pytest.importorskip("pybullet")

from tests.lab_problems import init_of  # noqa: E402
from vexm_bt.atoms import Atom, parse_literal  # noqa: E402
from vexm_bt.drivers.goals import GoalStatus  # noqa: E402
from vexm_bt.errors import VexmError  # noqa: E402
from vexm_bt.planning.steps import ActionKind, Step  # noqa: E402
from vexm_bt.sim.drivers import TOP_PITCHES  # noqa: E402
from vexm_bt.sim.faults import FaultInjector, parse_faults  # noqa: E402
from vexm_bt.worlds.sim import SimConfig, SimWorld  # noqa: E402

R, H = "robot", "robothand"


def run(world: SimWorld, action: str, *args: str) -> GoalStatus:
    handle = world.start(Step(action, args, ActionKind.EGOCENTRIC, None, (), ()))
    for _ in range(400):
        if handle.poll() is not GoalStatus.RUNNING:
            break
    return handle.status


TO_TABLE = [("approach", R, "door", "table"), ("turn", R, "table")]
GRASP_CUP = [*TO_TABLE, ("look-down", R, "cup", "table"), ("grasp", R, H, "cup", "table")]
TO_PERSON = [*GRASP_CUP, ("approach", R, "table", "person")]

CASES = {
    # kind: (steps, the step it hits, atoms it must turn on (+) or off (-))
    "grasp_slip": (GRASP_CUP, "grasp(robot, robothand, cup, table)", ["+(on cup floor)", "-(holding robot cup)", "+(free robot robothand)"]),
    "place_miss": ([*GRASP_CUP, ("place", R, H, "cup", "table")], "place(robot, robothand, cup, table)",
                   ["+(on cup floor)", "-(on cup table)"]),
    "base_short": (TO_TABLE[:1], "approach(robot, door, table)", ["-(closeto robot table)"]),
    "base_turned": (TO_TABLE[:1], "approach(robot, door, table)", ["-(infront robot table)"]),
    "person_moved": (TO_PERSON, "approach(robot, table, person)", ["-(closeto robot person)"]),
    "lid_stuck": ([("approach", R, "door", "toolbox"), ("turn", R, "toolbox"), ("open", R, H, "toolbox")],
                  "open(robot, robothand, toolbox)", ["-(clear toolbox)"]),
}


@pytest.mark.parametrize("kind", sorted(CASES))
def test_each_fault_fires_changes_the_truth_and_is_recorded(kind):
    steps, hit, changes = CASES[kind]
    world = SimWorld(SimConfig(seed=4, faults=f"{kind}:1.0", checks="oracle"), init_of("bring-cup-table"))
    try:
        for s in steps:
            assert run(world, *s) is GoalStatus.SUCCEEDED, s
        records = world.drain_faults()
        assert records and all(r.kind == kind and r.effective for r in records)
        record = next(r for r in records if r.step == hit)
        assert set(changes) <= set(record.changed), record.changed
        truth = world.ground_truth()
        for change in changes:
            atom = parse_literal(change[1:]).atom
            assert (atom in truth) == (change[0] == "+"), change
        assert world.faults == []  # drained
    finally:
        world.close()


def test_faults_are_seeded_and_only_hit_their_actions():
    a = FaultInjector("grasp_slip:0.5,base_short:0.5", seed=9)
    b = FaultInjector("grasp_slip:0.5,base_short:0.5", seed=9)
    draws = [("grasp", (R, H, "cup", "table")), ("approach", (R, "door", "table")), ("turn", (R, "table"))] * 20
    seq_a = [a.draw(act, args) for act, args in draws]
    assert seq_a == [b.draw(act, args) for act, args in draws]
    assert {k for k in seq_a[2::3]} == {None}  # turn: nothing applies
    assert {"grasp_slip", None} >= set(seq_a[0::3]) and "grasp_slip" in seq_a[0::3]
    assert FaultInjector("person_moved:1").draw("approach", (R, "door", "table")) is None  # only approaches to the person
    assert FaultInjector("person_moved:1").draw("approach", (R, "door", "person")) == "person_moved"


def test_no_faults_without_a_spec():
    world = SimWorld(SimConfig(seed=4, checks="oracle"), init_of("bring-cup-table"))
    try:
        for s in GRASP_CUP:
            assert run(world, *s) is GoalStatus.SUCCEEDED
        assert world.faults == [] and world.sense([Atom("holding", (R, "cup"))]) == [1.0]
    finally:
        world.close()


@pytest.mark.parametrize("spec, bad", [("grasp_slip:0.3,teleport:0.2", "teleport"), ("place_miss:1.5", "place_miss:1.5"),
                                       ("base_short", "base_short"), ("grasp_slip:x", "grasp_slip:x")])
def test_bad_fault_spec_names_the_part_and_the_kinds(spec, bad):
    with pytest.raises(VexmError) as err:
        parse_faults(spec)
    text = str(err.value)
    assert bad in text and all(k in text for k in ("grasp_slip", "place_miss", "base_short", "base_turned", "person_moved"))
    with pytest.raises(VexmError, match="person_moved"):
        SimWorld(SimConfig(seed=0, faults="teleport:1", checks="oracle"))  # the kinds are listed, and nothing is built first


def test_bad_checks_are_refused():
    with pytest.raises(VexmError, match="oracle"):
        SimWorld(SimConfig(seed=0, checks="crystal-ball"))


# ------------------------------------------------------------------ recovering a dropped thing


def run_step(world: SimWorld, action: str, *args: str, fault: str | None = None) -> tuple[GoalStatus, str]:
    """One step, with a fault of our choosing (the world's injector draws none: it has no spec)."""
    from vexm_bt.sim.actions import start_action

    handle = start_action(world.lab, f"{action}({', '.join(args)})", action, args, fault)
    for _ in range(400):
        if handle.poll() is not GoalStatus.RUNNING:
            break
    return handle.status, handle.reason


def floor_is_close_for(world: SimWorld, item: str) -> bool:
    """closeto(robot, floor) holds, and because of the item on the floor (not because no landmark is near)."""
    from vexm_bt.sim.truth import FLOOR_REACH

    scene, truth = world.scene, world.truth
    near = scene.footprint(item).distance(scene.robot.x, scene.robot.y) <= FLOOR_REACH
    return truth.holds(Atom("on", (item, "floor"))) and truth.holds(Atom("closeto", (R, "floor"))) and near


SPANNER_TO_TABLE = [("approach", R, "door", "toolbox"), ("open", R, H, "toolbox"), ("approach", R, "toolbox", "table"),
                    ("look-down", R, "spanner", "table")]
SPANNER_DROPS = {
    # fault: (seed, steps before the faulted one, the faulted step); each drop needs the grasp to step closer
    "grasp_slip": (5, SPANNER_TO_TABLE, ("grasp", R, H, "spanner", "table")),
    "place_miss": (3, [*SPANNER_TO_TABLE, ("grasp", R, H, "spanner", "table"), ("approach", R, "table", "toolbox")],
                   ("dispose", R, H, "spanner", "toolbox")),
}


@pytest.mark.parametrize("kind", sorted(SPANNER_DROPS))
def test_a_dropped_spanner_is_picked_up_off_the_floor_without_an_approach(kind):
    # regression: the flat spanner's grasp point on the floor (5 mm up) lay below the arm's workspace floor,
    # so with (closeto robot floor) holding every repair grasp failed "out of the arm's reach"
    seed, before, faulted = SPANNER_DROPS[kind]
    world = SimWorld(SimConfig(seed=seed, checks="oracle"), init_of("putaway-spanner-table"))
    try:
        for s in before:
            assert run_step(world, *s) == (GoalStatus.SUCCEEDED, ""), s
        assert run_step(world, *faulted, fault=kind) == (GoalStatus.SUCCEEDED, "")
        assert [r.kind for r in world.drain_faults()] == [kind]
        assert floor_is_close_for(world, "spanner")  # so the repair plan is look-down and grasp, no approach
        body = world.scene.robot
        stood = (body.x, body.y, body.yaw)
        assert run_step(world, "look-down", R, "spanner", "floor") == (GoalStatus.SUCCEEDED, "")
        assert not world.lab.reachable(world.lab.grasp_point("spanner", front=False), TOP_PITCHES)  # it must step closer
        assert run_step(world, "grasp", R, H, "spanner", "floor") == (GoalStatus.SUCCEEDED, "")
        assert world.truth.holds(Atom("holding", (R, "spanner")))
        moved = ((body.x - stood[0]) ** 2 + (body.y - stood[1]) ** 2) ** 0.5
        assert moved < 0.05 and abs(body.yaw - stood[2]) < 0.05  # and back where it stood: the domain's grasp moves no base
        if kind == "place_miss":
            assert world.truth.holds(Atom("infront", (R, "toolbox")))  # so the plan's dispose needs no turn
            assert run_step(world, "dispose", R, H, "spanner", "toolbox") == (GoalStatus.SUCCEEDED, "")
            assert world.truth.holds(Atom("inside", ("spanner", "toolbox")))
    finally:
        world.close()


@pytest.mark.parametrize("item", ["spanner", "screwdriver", "hammer"])
def test_a_dropped_item_lands_where_a_grasp_picks_it_up(item):
    import math

    from vexm_bt.sim.lab import SIDEWAYS, STEP_CLOSER, ActionGoal

    world = SimWorld(SimConfig(seed=2, checks="oracle"), init_of(f"putaway-{item}-table"))
    lab, body = world.lab, world.scene.robot
    try:
        for where in ("table", "toolbox", "shelf"):
            for bearings in (SIDEWAYS, (math.radians(15), math.radians(60))):  # a slip; a miss
                body.set_pose(*world.scene.layout.props[where].approach_pose())
                drop = ActionGoal("drop", lab.drop_near_robot("grasp_slip", "test", item, bearings))
                for _ in range(100):
                    if drop.poll() is not GoalStatus.RUNNING:
                        break
                assert floor_is_close_for(world, item), (where, bearings)
                grip = lab.grasp_point(item, front=False)
                assert lab.reachable(grip, TOP_PITCHES) or lab.pose_to_reach(grip, TOP_PITCHES, STEP_CLOSER), (where, grip)
    finally:
        world.close()


def test_a_put_steps_back_in_when_the_hand_no_longer_reaches_the_box():
    # a grasp off the floor may leave the robot still close to the toolbox but out of the arm's reach of it
    import math


    world = SimWorld(SimConfig(seed=3, checks="oracle"), init_of("putaway-spanner-table"))
    lab, body = world.lab, world.scene.robot
    try:
        for s in [*SPANNER_TO_TABLE, ("grasp", R, H, "spanner", "table"), ("approach", R, "table", "toolbox")]:
            assert run_step(world, *s) == (GoalStatus.SUCCEEDED, ""), s
        x, y, yaw = body.x, body.y, body.yaw
        back, right = 0.3, 0.3  # where the approach left it, backed off and to the right, facing the same way
        body.set_pose(x - back * math.cos(yaw) + right * math.sin(yaw), y - back * math.sin(yaw) - right * math.cos(yaw), yaw)
        world.scene.sync()
        assert world.truth.holds(Atom("closeto", (R, "toolbox"))) and world.truth.holds(Atom("infront", (R, "toolbox")))
        assert lab.free_spot("spanner", "toolbox", TOP_PITCHES, lab.hold_height("spanner", False)) is None
        assert run_step(world, "dispose", R, H, "spanner", "toolbox") == (GoalStatus.SUCCEEDED, "")
        assert world.truth.holds(Atom("inside", ("spanner", "toolbox")))
    finally:
        world.close()
