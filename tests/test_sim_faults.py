"""Sim faults: each kind fires when its probability is 1, changes the ground truth, and is recorded; bad specs are refused."""

from __future__ import annotations

import pytest

pytest.importorskip("pybullet")

from tests.lab_problems import init_of  # noqa: E402
from vexm_bt.atoms import Atom, parse_literal  # noqa: E402
from vexm_bt.drivers.goals import GoalStatus  # noqa: E402
from vexm_bt.errors import VexmError  # noqa: E402
from vexm_bt.planning.steps import ActionKind, Step  # noqa: E402
from vexm_bt.sim.faults import FaultInjector, parse_faults  # noqa: E402
from vexm_bt.worlds.sim import SimWorld  # noqa: E402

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
    world = SimWorld(4, init_of("bring-cup-table"), faults=f"{kind}:1.0", checks="oracle")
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
    world = SimWorld(4, init_of("bring-cup-table"), checks="oracle")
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
        SimWorld(0, faults="teleport:1", checks="oracle")  # the kinds are listed, and nothing is built first


def test_bad_checks_are_refused():
    with pytest.raises(VexmError, match="oracle"):
        SimWorld(0, checks="crystal-ball")
