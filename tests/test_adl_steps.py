"""ADL steps: H and K are read in the state where the step runs (vexm_bt/planning/adl.py).

The domains are the IPC files under tests/fixtures/ipc-adl (see its README).
"""

from __future__ import annotations

from pathlib import Path
from types import SimpleNamespace

import pytest

from vexm_bt import cli
from vexm_bt.atoms import Atom, Literal, parse_literal
from vexm_bt.bt.plan_node import PlanNode
from vexm_bt.drivers.goals import GoalStatus
from vexm_bt.errors import PlanningError, VexmError
from vexm_bt.planning.session import PlanningSession, apply_effects, holds
from vexm_bt.worlds.symbolic import SymbolicWorld

ADL = Path(__file__).parent / "fixtures" / "ipc-adl"


def lits(*texts: str) -> tuple[Literal, ...]:
    return tuple(parse_literal(t) for t in texts)


def state(*texts: str) -> frozenset[Atom]:
    return frozenset(parse_literal(t).atom for t in texts)


def session(domain: str, problem: str, planner: str = "fast-downward") -> PlanningSession:
    return PlanningSession(ADL / domain / "domain.pddl", ADL / domain / f"{problem}.pddl", planner=planner)


@pytest.fixture(scope="module")
def briefcase() -> PlanningSession:
    return session("briefcaseworld", "pfile3")


@pytest.fixture(scope="module")
def miconic() -> PlanningSession:
    return session("miconic-fulladl", "f2-0")


@pytest.fixture(scope="module")
def assembly() -> PlanningSession:
    return session("assembly", "prob02")


# ---------------------------------------------------------------- conditional effects


def test_a_conditional_add_is_in_k_only_when_its_condition_holds(briefcase):
    carried = briefcase.step("move", ("l0", "l1"), state("(is-at l0)", "(at o0 l0)", "(in o0)", "(at o1 l1)"))
    left = briefcase.step("move", ("l0", "l1"), state("(is-at l0)", "(at o0 l0)", "(at o1 l1)"))
    moves_o0 = set(lits("(at o0 l1)", "(not (at o0 l0))"))
    assert moves_o0 <= set(carried.post)
    assert not moves_o0 & set(left.post)
    assert not any(lit.atom.predicate == "at" for lit in left.post)  # o1 is not in the briefcase either
    for step in (carried, left):  # the unconditional effects and the precondition do not depend on it
        assert set(lits("(is-at l1)", "(not (is-at l0))")) <= set(step.post)
        assert step.pre == lits("(is-at l0)")


def test_a_conditional_effect_under_nested_quantifiers(assembly):
    """assemble completes the whole only when no other part is missing there."""
    before = set(assembly.initial_state) | state("(incorporated unit kludge)")
    last = assembly.step("assemble", ("device", "kludge"), frozenset(before))
    first = assembly.step("assemble", ("device", "kludge"), assembly.initial_state)
    assert set(lits("(complete kludge)", "(available kludge)")) <= set(last.post)
    assert not {lit.atom.predicate for lit in first.post} & {"complete"}
    assert set(lits("(incorporated device kludge)", "(not (available device))")) <= set(first.post)


def test_a_strips_action_of_an_adl_domain_is_read_once(briefcase):
    step = briefcase.step("take-out", ("o0",))
    assert briefcase.step("take-out", ("o0",), state("(in o0)")) is step
    assert briefcase.in_state(step, frozenset()) is step
    assert "take-out" not in briefcase.adl_actions and "move" in briefcase.adl_actions


def test_an_adl_step_needs_the_state_it_runs_in(briefcase):
    with pytest.raises(VexmError, match="ADL"):
        briefcase.step("move", ("l0", "l1"))
    assert briefcase.in_state_of("move", ("l1", "l0"), state("(is-at l0)")) is None  # it cannot run there


# ---------------------------------------------------------------- quantified and disjunctive preconditions


def test_a_universal_precondition_is_grounded_over_the_objects(miconic):
    here = state("(lift-at f0)", "(above f0 f1)")
    assert miconic.step("up", ("f0", "f1"), here).pre == lits(
        "(lift-at f0)", "(above f0 f1)", "(not (going_down p0))", "(not (going_down p1))"
    )
    # (imply (going_down p0) (not (boarded p0))): where p0 goes down, what the check needs is that it is not aboard
    down = miconic.step("up", ("f0", "f1"), here | state("(going_down p0)"))
    assert lits("(not (boarded p0))", "(not (going_down p1))") == down.pre[2:]
    assert miconic.in_state_of("up", ("f0", "f1"), here | state("(going_down p0)", "(boarded p0)")) is None


def test_an_existential_precondition_is_checked_by_its_witness(miconic):
    # p0 may never travel alone: stopping where p0 boards needs an attendant aboard
    alone = state("(lift-at f3)", "(never_alone p0)", "(origin p0 f3)", "(destin p0 f0)")
    assert miconic.in_state_of("stop", ("f3",), alone) is None
    attended = alone | state("(attendant p1)", "(boarded p1)", "(destin p1 f0)")
    step = miconic.step("stop", ("f3",), attended)
    assert set(lits("(attendant p1)", "(boarded p1)", "(not (destin p1 f3))")) <= set(step.pre)
    assert parse_literal("(boarded p0)") in step.post  # and p0 boards: a conditional effect


def test_a_disjunctive_precondition_expects_the_disjunct_that_holds(assembly):
    committed = apply_effects(assembly.initial_state, lits("(committed hammock doodad)", "(not (available hammock))"))
    transient = assembly.step("assemble", ("widget", "doodad"), committed)
    assert parse_literal("(transient-part widget doodad)") in transient.pre
    assert parse_literal("(part-of widget doodad)") not in transient.pre
    # valve is a part of doodad, to be assembled after widget: the other disjunct, and the order
    assert assembly.in_state_of("assemble", ("valve", "doodad"), committed) is None
    after = committed | state("(incorporated widget doodad)")
    part = assembly.step("assemble", ("valve", "doodad"), after)
    assert set(lits("(part-of valve doodad)", "(incorporated widget doodad)", "(committed hammock doodad)")) <= set(part.pre)
    assert parse_literal("(transient-part valve doodad)") not in part.pre


# ---------------------------------------------------------------- goals


def test_a_universal_goal_is_grounded_over_the_objects(miconic):
    assert miconic.goal == list(lits("(served p0)", "(served p1)"))


def test_a_disjunctive_goal_is_refused_with_one_line(tmp_path, capsys):
    problem = tmp_path / "or-goal.pddl"
    text = (ADL / "briefcaseworld" / "pfile3.pddl").read_text()
    problem.write_text(text.replace("(at o2 l2)", "(or (at o2 l2) (at o2 l3))"))
    with pytest.raises(PlanningError, match="unsupported goal") as info:
        PlanningSession(ADL / "briefcaseworld" / "domain.pddl", problem)
    assert info.value.source == str(problem)
    assert cli.main(["plan", str(ADL / "briefcaseworld" / "domain.pddl"), str(problem)]) == 2
    _, err = capsys.readouterr()
    assert len(err.strip().splitlines()) == 1 and str(problem) in err and "fix:" in err


# ---------------------------------------------------------------- plans


@pytest.mark.parametrize("planner", ["fast-downward", "pyperplan"])
def test_each_plan_step_is_read_where_the_plan_runs_it(planner):
    s = session("briefcaseworld", "pfile3", planner)
    plan = s.plan_one(s.goal, s.initial_state)
    assert plan.planner == planner  # pyperplan reads STRIPS only: ADL is compiled away for it, then mapped back
    assert {step.action for step in plan.steps} <= set(s.actions)
    for t, step in enumerate(plan.steps):
        assert s.in_state(step, plan.states[t]) == step
        assert all(holds(plan.states[t], p) for p in step.pre)
        assert plan.states[t + 1] == apply_effects(plan.states[t], step.effects)
    assert all(holds(plan.states[-1], g) for g in s.goal)
    carrying = [step for step in plan.steps if step.action == "move" and any(lit.atom.predicate == "at" for lit in step.post)]
    assert carrying  # the goal needs objects carried, so some move's K holds a conditional effect


def test_a_plan_is_stale_when_a_step_would_change_other_atoms(briefcase):
    start = state("(is-at l0)", "(at o0 l0)", "(at o1 l0)")
    steps = briefcase._steps_from([("put-in", ("o0", "l0")), ("move", ("l0", "l1"))], start)
    plan = briefcase._parsed(lits("(at o0 l1)"), steps, start, "given", 0.0)
    node = PlanNode(plan)
    node.runtime = SimpleNamespace(session=briefcase, belief=set(start | state("(at o2 l3)")))
    assert node._still_valid()  # an atom the steps do not read
    node.runtime.belief = set(start | state("(in o1)"))  # o1 would travel too: move's K would differ
    assert not node._still_valid()


# ---------------------------------------------------------------- the symbolic world


def _finish(world: SymbolicWorld, step) -> GoalStatus:
    handle = world.start(step)
    for _ in range(10):
        if handle.poll() is not GoalStatus.RUNNING:
            return handle.status
    raise AssertionError("the action did not end")


def test_the_world_applies_what_the_action_does_in_its_own_state(briefcase):
    believed = state("(is-at l0)", "(at o0 l0)", "(in o0)", "(at o1 l0)", "(in o1)")
    step = briefcase.step("move", ("l0", "l1"), believed)
    world = SymbolicWorld(briefcase)
    world.atoms = set(believed - state("(in o0)"))  # o0 is not in the briefcase after all
    assert _finish(world, step) is GoalStatus.SUCCEEDED
    assert state("(is-at l1)", "(at o1 l1)", "(at o0 l0)") <= world.atoms
    assert world.sense([parse_literal("(at o0 l1)").atom]) == [0.0]  # what K expects: its check fails


def test_the_world_refuses_an_adl_step_that_cannot_run_there(briefcase):
    step = briefcase.step("move", ("l0", "l1"), state("(is-at l0)"))
    world = SymbolicWorld(briefcase)
    world.atoms = set(state("(is-at l2)"))
    handle = world.start(step)
    while handle.poll() is GoalStatus.RUNNING:
        pass
    assert handle.status is GoalStatus.FAILED and "(is-at l0)" in handle.reason
