"""Tests for vexm_bt.planning: reading PDDL, planning, and the plan parser (H, K, kind, primal, S, T)."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

from vexm_bt.atoms import Atom, Literal, parse_literal
from vexm_bt.errors import PlanningError, VexmError
from vexm_bt.planning import pddl, planner, worker
from vexm_bt.planning.session import PlanningSession, apply_effects, holds
from vexm_bt.planning.steps import ActionKind

ROOT = Path(__file__).resolve().parents[1]
LAB = ROOT / "domains" / "pddl" / "lab"
LAB_DOMAIN = LAB / "domain.pddl"
IPC = ROOT.parent / "shared" / "pddl-ipc"

needs_ipc = pytest.mark.skipif(not IPC.is_dir(), reason="../shared/pddl-ipc is not here")


def lits(*texts: str) -> tuple[Literal, ...]:
    return tuple(parse_literal(t) for t in texts)


def atom(text: str) -> Atom:
    return parse_literal(text).atom


@pytest.fixture(scope="module")
def bring_cup_shelf() -> PlanningSession:
    return PlanningSession(LAB_DOMAIN, LAB / "problems" / "bring-cup-shelf.pddl")


@pytest.fixture(scope="module")
def bring_plans(bring_cup_shelf):
    return bring_cup_shelf.plan(bring_cup_shelf.goal)


@pytest.fixture(scope="module")
def putaway_hammer_table() -> PlanningSession:
    return PlanningSession(LAB_DOMAIN, LAB / "problems" / "putaway-hammer-table.pddl")


@pytest.fixture(scope="module")
def blocks() -> PlanningSession:
    return PlanningSession(IPC / "blocks" / "domain.pddl", IPC / "blocks" / "probBLOCKS-4-1.pddl")


def chain_is_valid(session: PlanningSession, plans, goal) -> bool:
    """Every step's preconditions hold where it runs, and the goal holds at the end."""
    state = plans[0].states[0]
    for plan in plans:
        assert plan.states[0] == state
        for step in plan.steps:
            if not all(holds(state, p) for p in (*step.pre, *step.internal_pre)):
                return False
            state = apply_effects(state, step.effects)
    return all(holds(state, g) for g in goal)


# ---------------------------------------------------------------- reading


def test_read_lab_problem(bring_cup_shelf):
    s = bring_cup_shelf
    assert s.language.declared and s.language.source.endswith("language.yaml")
    assert {"robot", "person", "robothand", "hand", "floor", "cup", "shelf", "toolbox"} <= set(s.objects)
    assert atom("(on cup shelf)") in s.initial_state
    assert atom("(armstowed robot)") in s.initial_state
    assert atom("(on cup table)") not in s.initial_state
    assert s.goal == [parse_literal("(holding person cup)"), parse_literal("(free robot robothand)")]
    assert s.language.internal == {"hashand", "armstowed"}
    assert s.language.action("grasp").kind is ActionKind.SUPPLY
    assert s.language.action("approach").kind is ActionKind.EGOCENTRIC


@needs_ipc
def test_read_ipc_problem(blocks):
    assert not blocks.language.declared
    assert set(blocks.objects) == {"a", "b", "c", "d"}
    assert atom("(handempty)") in blocks.initial_state
    assert blocks.goal == list(lits("(on d c)", "(on c a)", "(on a b)"))
    assert all(blocks.language.is_sensed(p) for p in blocks.fluents)


def test_initial_atoms_and_goal_literals_of_the_reader():
    problem = pddl.read_problem(LAB_DOMAIN, LAB / "problems" / "putaway-hammer-table.pddl")
    atoms = pddl.initial_atoms(problem)
    assert atom("(on hammer table)") in atoms and atom("(empty toolbox)") in atoms
    assert len(atoms) == 19
    assert pddl.goal_literals(problem) == [parse_literal("(inside hammer toolbox)")]


# ---------------------------------------------------------------- the plan parser (lab)


def test_bring_goal_is_split_per_supply_action(bring_plans, bring_cup_shelf):
    assert len(bring_plans) == 2
    for plan in bring_plans:
        assert len(plan.supply_steps) == 1
    assert [s.action for s in bring_plans[0].supply_steps] == ["grasp"]
    assert [s.action for s in bring_plans[1].supply_steps] == ["hand-over"]
    # the first part's goal is its supply action's K(a), the last part's the task goal
    assert bring_plans[0].goal == bring_plans[0].supply_steps[0].post
    assert bring_plans[1].goal == tuple(bring_cup_shelf.goal)
    assert chain_is_valid(bring_cup_shelf, bring_plans, bring_cup_shelf.goal)


def test_grasp_step_has_exactly_its_H_and_K(bring_plans):
    (grasp,) = [s for p in bring_plans for s in p.steps if s.action == "grasp"]
    assert grasp.args == ("robot", "robothand", "cup", "shelf")
    assert grasp.name == "grasp(robot, robothand, cup, shelf)"
    assert grasp.kind is ActionKind.SUPPLY
    assert grasp.primal == "cup"
    assert set(grasp.pre) == set(lits("(free robot robothand)", "(closeto robot shelf)", "(infront robot shelf)",
                                      "(found robot cup)", "(on cup shelf)"))
    assert len(grasp.pre) == 5
    # it ends as the skill does: the arm stowed, its hand away from the person's
    assert set(grasp.post) == set(lits("(holding robot cup)", "(not (free robot robothand))", "(not (on cup shelf))",
                                       "(not (closeto robothand hand))"))
    assert len(grasp.post) == 4
    # bookkeeping: whose hand is whose and whether the arm is stowed are read from the belief, never looked at
    assert grasp.internal_pre == lits("(hashand robot robothand)")
    assert grasp.internal_effects == lits("(armstowed robot)")
    assert set(grasp.effects) == set(grasp.post) | set(grasp.internal_effects)
    assert grasp.to_json()["pre"] == [str(p) for p in grasp.pre]


EGOCENTRIC = {"approach", "turn", "look-down", "look-in", "localize", "raise-arm", "lower-arm"}


def test_egocentric_steps(bring_plans, bring_cup_shelf):
    steps = [s for p in bring_plans for s in p.steps]
    for step in steps:
        expected = ActionKind.EGOCENTRIC if step.action in EGOCENTRIC else ActionKind.SUPPLY
        assert step.kind is expected, step.name
    assert {"approach", "look-down", "raise-arm"} <= {s.action for s in steps if s.kind is ActionKind.EGOCENTRIC}
    assert bring_cup_shelf.step("turn", ("robot", "shelf")).kind is ActionKind.EGOCENTRIC
    assert bring_cup_shelf.step("turn", ("robot", "shelf")).primal == "shelf"
    look = next(s for s in steps if s.action == "look-down")
    assert look.primal == "cup"
    assert look.post == lits("(found robot cup)")


def test_internal_predicates_stay_out_of_H_and_K(bring_plans):
    steps = [s for p in bring_plans for s in p.steps]
    for step in steps:
        for literal in (*step.pre, *step.post):
            assert literal.atom.predicate not in ("hashand", "armstowed"), step.name
        for literal in (*step.internal_pre, *step.internal_effects):
            assert literal.atom.predicate in ("hashand", "armstowed"), step.name
    approach = next(s for s in steps if s.action == "approach")
    assert approach.internal_pre == lits("(armstowed robot)")
    raise_arm = next(s for s in steps if s.action == "raise-arm")
    assert set(raise_arm.internal_pre) == set(lits("(hashand robot robothand)", "(hashand person hand)", "(armstowed robot)"))
    assert raise_arm.internal_effects == lits("(not (armstowed robot))")
    assert raise_arm.post == lits("(closeto robothand hand)")
    assert set(raise_arm.pre) == set(lits("(found robot person)", "(closeto robot person)"))


def test_states_chain_by_the_effects(bring_plans, bring_cup_shelf):
    assert bring_plans[0].states[0] == bring_cup_shelf.initial_state
    for plan in bring_plans:
        assert len(plan.states) == len(plan.steps) + 1
        for t, step in enumerate(plan.steps):
            assert plan.states[t + 1] == apply_effects(plan.states[t], step.effects)
    assert bring_plans[1].states[0] == bring_plans[0].states[-1]
    after_grasp = bring_plans[0].states[-1]
    assert atom("(holding robot cup)") in after_grasp
    assert atom("(on cup shelf)") not in after_grasp
    assert atom("(free robot robothand)") not in after_grasp
    final = bring_plans[1].states[-1]
    assert atom("(holding person cup)") in final and atom("(free robot robothand)") in final
    assert atom("(holding robot cup)") not in final


def test_T_is_a_0_1_right_stochastic_matrix_with_failure_state(bring_plans):
    for plan in bring_plans:
        n = len(plan.steps)
        T = plan.transition
        assert T.shape == (n + 2, n + 2)
        assert set(np.unique(T)) <= {0.0, 1.0}
        np.testing.assert_array_equal(T.sum(axis=1), np.ones(n + 2))
        for t in range(n):
            assert T[t, t + 1] == 1.0  # a_t leads from s_t to s_t+1
        assert T[n, n] == 1.0  # the goal is absorbing
        assert T[n + 1, n + 1] == 1.0  # and so is failure
        assert T[: n + 1, n + 1].sum() == 0.0  # nothing fails in the planner's belief
        assert plan.to_json()["T"] == T.tolist()


def test_goal_needing_several_supply_actions_is_split(putaway_hammer_table):
    s = putaway_hammer_table
    goal = lits("(inside hammer toolbox)")
    plans = s.plan(goal)
    assert len(plans) >= 3  # open the toolbox, grasp the hammer, dispose of it
    for plan in plans:
        assert len(plan.supply_steps) <= 1
    supply = [p.supply_steps[0].action for p in plans if p.supply_steps]
    assert sorted(supply) == ["dispose", "grasp", "open"]
    assert supply[-1] == "dispose"
    for plan in plans[:-1]:
        assert plan.steps[-1].kind is ActionKind.SUPPLY  # split right after the supply action
        assert plan.goal == plan.steps[-1].post
    assert plans[-1].goal == goal
    assert chain_is_valid(s, plans, goal)
    # a repair plans the same goal as one sequence
    one = s.plan_one(goal, s.initial_state)
    assert [x.name for x in one.steps] == [x.name for p in plans for x in p.steps]
    assert one.transition.shape == (len(one.steps) + 2,) * 2


def test_goal_that_already_holds_is_an_empty_plan(bring_cup_shelf):
    (plan,) = bring_cup_shelf.plan(lits("(on cup shelf)"))
    assert plan.steps == []
    assert plan.states == [bring_cup_shelf.initial_state]
    np.testing.assert_array_equal(plan.transition, np.eye(2))


def test_planning_from_another_state(bring_cup_shelf):
    s = bring_cup_shelf
    moved = (s.initial_state - {atom("(on cup shelf)")}) | {atom("(on cup floor)")}
    plans = s.plan(lits("(holding robot cup)"), frozenset(moved))
    (grasp,) = [x for p in plans for x in p.steps if x.action == "grasp"]
    assert grasp.args == ("robot", "robothand", "cup", "floor")


def test_a_regrasp_after_a_hand_over_raises_the_arm_again(bring_cup_shelf):
    """After the person dropped the cup at the hand-over the arm reads stowed, and the belief still says the robot's
    hand is by the person's (nothing sensed it since): grasp ends with it away (as the skill does), so the plan
    raises the arm to the person's hand again before handing over instead of a hand-over whose pre-check fails."""
    s = bring_cup_shelf
    after_drop = (s.initial_state - {atom("(on cup shelf)"), atom("(closeto robot door)")}) | {
        atom("(on cup floor)"), atom("(closeto robothand hand)"), atom("(closeto robot person)"),
        atom("(found robot person)")}
    plans = s.plan(lits("(holding person cup)"), frozenset(after_drop))
    names = [x.action for p in plans for x in p.steps]
    assert "grasp" in names and "hand-over" in names
    assert "raise-arm" in names[names.index("grasp"):names.index("hand-over")]
    assert chain_is_valid(s, plans, lits("(holding person cup)"))


# ---------------------------------------------------------------- IPC (no language file)


@needs_ipc
def test_ipc_domain_all_supply_all_sensed_one_sequence(blocks):
    plans = blocks.plan(blocks.goal)
    assert len(plans) == 1
    (plan,) = plans
    assert len(plan.steps) >= 6
    assert all(s.kind is ActionKind.SUPPLY for s in plan.steps)
    for step in plan.steps:
        assert step.internal_pre == () and step.internal_effects == ()
        assert set(step.post) == set(step.effects)
        assert step.primal in step.args
    pick = next(s for s in plan.steps if s.action in ("pick-up", "unstack"))
    pre, _ = pddl.ground_action(blocks.actions[pick.action], pick.args)
    assert set(pick.pre) == set(pre)  # every precondition is sensed
    assert chain_is_valid(blocks, plans, blocks.goal)


@needs_ipc
def test_ipc_primal_is_the_most_mentioned_argument(blocks):
    step = blocks.step("stack", ("a", "b"))
    assert step.primal == "a"  # holding a, clear a, on a b, handempty... a is mentioned most
    assert step.kind is ActionKind.SUPPLY


# ---------------------------------------------------------------- planners


@pytest.mark.parametrize("name", planner.PLANNERS)
def test_both_planners_solve_a_lab_goal(bring_cup_shelf, name):
    goal = lits("(holding robot cup)")
    plans = bring_cup_shelf.plan(goal, planner=name)
    assert plans[0].planner == name
    assert [s.action for s in plans[-1].steps][-1] == "grasp"
    assert chain_is_valid(bring_cup_shelf, plans, goal)


def test_unknown_planner():
    with pytest.raises(PlanningError, match="unknown planner"):
        planner.solve(None, "lama")


def test_ill_typed_goal_is_a_vexm_error(bring_cup_shelf):
    with pytest.raises(VexmError) as info:
        bring_cup_shelf.plan(lits("(holding person toolbox)"))
    assert not isinstance(info.value, PlanningError)
    assert "toolbox" in info.value.message and "holding" in info.value.message


@pytest.mark.parametrize(
    ("goal", "words"),
    [
        ("(holding robot kettle)", "unknown object 'kettle'"),
        ("(levitating cup)", "unknown predicate 'levitating'"),
        ("(on cup)", "on takes 2 arguments"),
    ],
)
def test_bad_goals_are_vexm_errors(bring_cup_shelf, goal, words):
    with pytest.raises(VexmError, match=words):
        bring_cup_shelf.plan(lits(goal))


def test_unreachable_lab_goal_is_a_planning_error(bring_cup_shelf):
    # nothing changes "left": a well-typed goal no plan reaches
    with pytest.raises(PlanningError, match="no plan reaches"):
        bring_cup_shelf.plan(lits("(left table toolbox)"))


@needs_ipc
@pytest.mark.parametrize("name", planner.PLANNERS)
def test_unreachable_blocks_goal_is_a_planning_error(blocks, name):
    # stacking a block on itself needs it held and clear at once: no state has both
    with pytest.raises(PlanningError, match="no plan reaches"):
        blocks.plan(lits("(on a a)"), planner=name)


@needs_ipc
@pytest.mark.parametrize("name", planner.PLANNERS)
def test_planner_timeout_is_a_planning_error(name):
    session = PlanningSession(IPC / "logistics98" / "domain.pddl", IPC / "logistics98" / "prob31.pddl", planner=name)
    session.timeout = 0.001  # read within the default limit, planned within this one
    with pytest.raises(PlanningError, match="found no plan within 0.001 s"):
        session.plan(session.goal)


def test_reading_is_bounded_by_the_planning_time_limit():
    with pytest.raises(PlanningError, match="reading the PDDL took longer than 0.001 s") as info:
        PlanningSession(LAB_DOMAIN, LAB / "problems" / "bring-cup-shelf.pddl", timeout=0.001)
    assert info.value.source.endswith("bring-cup-shelf.pddl") and "--plan-timeout" in info.value.fix


def test_engine_timeout_status_is_a_planning_error(bring_cup_shelf, monkeypatch):
    """However the engine reports it: a TIMEOUT result becomes a PlanningError, no fallback.

    Run here, not in the planner's child process, so that the engine can be replaced.
    """

    class Result:
        status = planner.Status.TIMEOUT
        plan = None

    calls = []

    def fake_solve(problem, name, timeout):
        calls.append(name)
        return Result()

    monkeypatch.setattr(planner, "_solve", fake_solve)
    problem = worker._Problem(bring_cup_shelf.problem).for_goal(lits("(holding robot spanner)"), bring_cup_shelf.initial_state)
    with pytest.raises(PlanningError, match="found no plan within 7 s") as info:
        planner.solve_with_fallback(problem, "fast-downward", 7.0)
    assert "--plan-timeout (now 7 s)" in info.value.fix
    assert calls == ["fast-downward"]


# ---------------------------------------------------------------- bad PDDL

DURATIVE = """(define (domain dur)
  (:requirements :strips :durative-actions)
  (:predicates (p) (q))
  (:durative-action a :parameters () :duration (= ?duration 1) :condition (at start (p)) :effect (at end (q))))
"""
NUMERIC = """(define (domain num)
  (:requirements :strips :numeric-fluents)
  (:predicates (p) (q))
  (:functions (fuel))
  (:action a :parameters () :precondition (and (p) (> (fuel) 0)) :effect (and (q) (decrease (fuel) 1))))
"""
SMALL_PROBLEM = """(define (problem one) (:domain {name})
  (:init (p){init})
  (:goal (q)))
"""


@pytest.mark.parametrize(
    ("domain", "name", "init", "words"),
    [(DURATIVE, "dur", "", "durative actions"), (NUMERIC, "num", " (= (fuel) 3)", "numeric fluents")],
)
def test_unsupported_pddl_feature(tmp_path, domain, name, init, words):
    (tmp_path / "domain.pddl").write_text(domain)
    (tmp_path / "problem.pddl").write_text(SMALL_PROBLEM.format(name=name, init=init))
    with pytest.raises(PlanningError) as info:
        PlanningSession(tmp_path / "domain.pddl", tmp_path / "problem.pddl")
    assert f"unsupported PDDL feature: {words}" in info.value.message
    assert info.value.source == str(tmp_path / "domain.pddl")


def _broken_copy(tmp_path, old: str, new: str, problem: bool = False) -> tuple[Path, Path]:
    domain_text = LAB_DOMAIN.read_text()
    problem_text = (LAB / "problems" / "bring-cup-shelf.pddl").read_text()
    if problem:
        assert old in problem_text
        problem_text = problem_text.replace(old, new, 1)
    else:
        assert old in domain_text
        domain_text = domain_text.replace(old, new, 1)
    (tmp_path / "domain.pddl").write_text(domain_text)
    (tmp_path / "problem.pddl").write_text(problem_text)
    return tmp_path / "domain.pddl", tmp_path / "problem.pddl"


def _line_of(path: Path, needle: str) -> int:
    return next(i for i, line in enumerate(path.read_text().splitlines(), 1) if needle in line)


def test_syntax_error_in_the_domain_names_file_and_line(tmp_path):
    domain, problem = _broken_copy(tmp_path, "(:action turn", "(:action")
    with pytest.raises(VexmError) as info:
        PlanningSession(domain, problem)
    assert info.value.source == str(domain)
    assert abs(info.value.line - _line_of(domain, ":parameters (?r - mobile ?l - landmark)")) <= 1
    assert str(domain) in str(info.value) and "PDDL error" in str(info.value)


def test_undeclared_predicate_in_the_domain(tmp_path):
    domain, problem = _broken_copy(tmp_path, ":effect (infront ?r ?l))", ":effect (infrontx ?r ?l))")
    with pytest.raises(VexmError) as info:
        PlanningSession(domain, problem)
    assert info.value.source == str(domain)
    assert info.value.line == _line_of(domain, "(infrontx ?r ?l)")
    assert "infrontx" in info.value.message


def test_syntax_error_in_the_problem_names_the_problem(tmp_path):
    domain, problem = _broken_copy(tmp_path, "(on cup shelf)", "(on cup shelf", problem=True)
    with pytest.raises(VexmError) as info:
        PlanningSession(domain, problem)
    assert info.value.source == str(problem)
    assert info.value.line is not None


def test_unknown_object_in_the_problem_names_the_problem_and_line(tmp_path):
    domain, problem = _broken_copy(tmp_path, "(on cup shelf)", "(on cupx shelf)", problem=True)
    with pytest.raises(VexmError) as info:
        PlanningSession(domain, problem)
    assert info.value.source == str(problem)
    assert info.value.line == _line_of(problem, "(on cupx shelf)")
    assert "cupx" in info.value.message


def test_missing_file(tmp_path):
    with pytest.raises(VexmError) as info:
        PlanningSession(tmp_path / "nope.pddl", LAB / "problems" / "bring-cup-shelf.pddl")
    assert info.value.source == str(tmp_path / "nope.pddl")
    assert "not found" in info.value.message
    with pytest.raises(VexmError, match="not found"):
        PlanningSession(LAB_DOMAIN, tmp_path / "nope.pddl")


# ---------------------------------------------------------------- the language file


def test_bad_language_file(tmp_path):
    (tmp_path / "domain.pddl").write_text(LAB_DOMAIN.read_text())
    (tmp_path / "language.yaml").write_text("predicates:\n  flying: sensed\n")
    with pytest.raises(VexmError) as info:
        PlanningSession(tmp_path / "domain.pddl", LAB / "problems" / "bring-cup-shelf.pddl")
    assert info.value.source == str(tmp_path / "language.yaml")
    assert "flying" in info.value.message


def test_fault_literals_are_bound(bring_cup_shelf):
    step = bring_cup_shelf.step("grasp", ("robot", "robothand", "cup", "shelf"))
    assert set(bring_cup_shelf.fault_literals(step)) == set(
        lits("(not (holding robot cup))", "(free robot robothand)", "(on cup floor)", "(not (found robot cup))")
    )
