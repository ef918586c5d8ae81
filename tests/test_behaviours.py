"""Tiny trees of the monitored-action behaviours, ticked tick by tick against status doubles."""

from __future__ import annotations

from collections import Counter
from pathlib import Path

import py_trees
import pytest
from py_trees.common import Status

from vexm_bt.atoms import Atom, parse_literal
from vexm_bt.bt.behaviours import Check, Execute, Replan, Search
from vexm_bt.bt.idioms import StandaloneOwner
from vexm_bt.bt.plan_node import PlanNode
from vexm_bt.drivers.goals import GoalHandle, GoalStatus
from vexm_bt.planning.session import PlanningSession, apply_effects
from vexm_bt.planning.steps import ActionKind
from vexm_bt.records import SearchHandle
from vexm_bt.runlog import RunLog
from vexm_bt.runtime import Budgets, Runtime
from vexm_bt.trees import load_tree
from vexm_bt.worlds.base import World

ROOT = Path(__file__).resolve().parents[1]
LAB = ROOT / "domains" / "pddl" / "lab"


def lit(text: str):
    return parse_literal(text)


# ---------------------------------------------------------------- doubles


class DurableGoal(GoalHandle):
    """Finishes after ``polls`` polls; remembers being cancelled."""

    def __init__(self, name: str, polls: int, on_done):
        super().__init__(name)
        self.left, self.on_done = polls, on_done
        self.polls = 0
        self.cancel_calls = 0

    def _poll(self) -> None:
        self.polls += 1
        self.left -= 1
        if self.left <= 0:
            self.on_done()
            self.succeed()

    def _cancel(self) -> None:
        self.cancel_calls += 1


class RevealSearch(SearchHandle):
    def __init__(self, world: DoubleWorld, target: str, budget: int, polls: int):
        super().__init__(target, budget)
        self.world, self.polls = world, polls

    def _poll(self) -> None:
        self.steps += 1
        self.last_action = "look"
        if self.steps >= self.polls:
            self.perceived = self.world.perceive_about([self.target])
            self.target_probability = 1.0
            self.succeed()


class DoubleWorld(World):
    """Atoms the test controls; ``noop(step_name, attempt)`` says whether an action does nothing."""

    name = "double"

    def __init__(self, session: PlanningSession, supply_polls=2, egocentric_polls=1, search_polls=1, noop=None, sensed=None):
        super().__init__()
        self.session = session
        self.atoms = set(session.initial_state)
        self.supply_polls, self.egocentric_polls, self.search_polls = supply_polls, egocentric_polls, search_polls
        self.noop = noop or (lambda name, attempt: False)
        self.sensed = sensed or {}  # atom -> probability, overriding the atoms
        self.started: list[str] = []
        self.handles: list[DurableGoal] = []

    def start(self, step):
        self.started.append(step.name)
        attempt = self.started.count(step.name)
        polls = self.supply_polls if step.kind is ActionKind.SUPPLY else self.egocentric_polls

        def done():
            if not self.noop(step.name, attempt):
                self.atoms = set(apply_effects(frozenset(self.atoms), step.effects))

        handle = DurableGoal(step.name, polls, done)
        self.handles.append(handle)
        return handle

    def sense(self, atoms):
        return [self.sensed.get(a, 1.0 if a in self.atoms else 0.0) for a in atoms]

    def search(self, target, budget, refocus=False):
        return RevealSearch(self, target, budget, self.search_polls)

    def perceive_about(self, names):
        sensed = self.session.language.is_sensed
        return {a: 1.0 for a in self.atoms if sensed(a.predicate) and any(n in a.args for n in names)}


@pytest.fixture(scope="module")
def session() -> PlanningSession:
    return PlanningSession(LAB / "domain.pddl", LAB / "problems" / "bring-spraybottle-table.pddl")


def runtime_for(session, world, retries=10) -> Runtime:
    return Runtime(session, world, RunLog(None), Budgets(search_steps=5, retries=retries))


def setup_tree(root, rt) -> None:
    for node in root.iterate():
        node.setup(runtime=rt)


def tick_until_done(root, limit=200) -> list[Status]:
    statuses = []
    for _ in range(limit):
        root.tick_once()
        statuses.append(root.status)
        if root.status in (Status.SUCCESS, Status.FAILURE):
            return statuses
    raise AssertionError(f"still {root.status} after {limit} ticks")


def events(rt, name):
    return [e for e in rt.log.recent if e["event"] == name]


# ---------------------------------------------------------------- Execute


def test_execute_is_running_while_the_durable_action_runs(session):
    world = DoubleWorld(session, egocentric_polls=3)
    rt = runtime_for(session, world)
    step = session.step("raise-arm", ("robot", "robothand", "person", "hand"))
    execute = Execute("execute raise-arm", StandaloneOwner("t"), step)
    execute.setup(runtime=rt)
    assert Atom("armstowed", ("robot",)) in rt.belief

    statuses, feedback = [], []
    for _ in range(3):
        execute.tick_once()
        statuses.append(execute.status)
        feedback.append(execute.feedback_message)
    assert statuses == [Status.RUNNING, Status.RUNNING, Status.SUCCESS]
    assert feedback[:2] == ["running raise-arm(robot, robothand, person, hand)"] * 2
    assert world.started == ["raise-arm(robot, robothand, person, hand)"]  # started once, polled thrice
    assert world.handles[0].polls == 3
    assert rt.stats["actions_executed"] == 1
    # the internal effect is applied to the belief only once the action is done
    assert Atom("armstowed", ("robot",)) not in rt.belief
    assert [e["event"] for e in rt.log.recent] == ["action_start", "action_end"]


def test_preempting_a_running_execute_cancels_its_goal(session):
    world = DoubleWorld(session, supply_polls=5)
    rt = runtime_for(session, world)
    step = session.step("open", ("robot", "robothand", "toolbox"))
    execute = Execute("execute open", StandaloneOwner("t"), step)
    parent = py_trees.composites.Sequence("parent", memory=True, children=[execute])
    setup_tree(parent, rt)

    parent.tick_once()
    parent.tick_once()
    assert parent.status is Status.RUNNING and execute.status is Status.RUNNING
    handle = world.handles[0]

    parent.stop(Status.INVALID)
    assert handle.cancel_calls == 1
    assert handle.status is GoalStatus.CANCELLED
    assert execute.status is Status.INVALID
    assert execute.handle is None
    assert [e["step"] for e in events(rt, "action_cancelled")] == ["open(robot, robothand, toolbox)"]
    assert rt.stats["actions_executed"] == 0


def test_stopping_a_finished_execute_cancels_nothing(session):
    world = DoubleWorld(session, supply_polls=1)
    rt = runtime_for(session, world)
    execute = Execute("execute open", StandaloneOwner("t"), session.step("open", ("robot", "robothand", "toolbox")))
    parent = py_trees.composites.Sequence("parent", memory=True, children=[execute])
    setup_tree(parent, rt)
    parent.tick_once()
    assert parent.status is Status.SUCCESS
    parent.stop(Status.INVALID)
    assert world.handles[0].cancel_calls == 0
    assert world.handles[0].status is GoalStatus.SUCCEEDED
    assert events(rt, "action_cancelled") == []


def test_preempting_a_running_search_cancels_it(session):
    world = DoubleWorld(session, search_polls=4)
    rt = runtime_for(session, world)
    search = Search("search cup", StandaloneOwner("t"), "cup")
    parent = py_trees.composites.Selector("parent", memory=True, children=[search])
    setup_tree(parent, rt)
    parent.tick_once()
    assert search.status is Status.RUNNING
    assert search.feedback_message == "searching cup: step 1/5, look, p=0.00"
    handle = search.handle
    parent.stop(Status.INVALID)
    assert handle.status is GoalStatus.CANCELLED


# ---------------------------------------------------------------- Check


def test_check_fails_naming_the_atom_and_its_probability(session):
    atom = Atom("on", ("spraybottle", "table"))
    world = DoubleWorld(session, sensed={atom: 0.12})
    rt = runtime_for(session, world)
    check = Check("pre", StandaloneOwner("t"), 0, "pre", (lit("(closeto robot door)"), lit("(on spraybottle table)")))
    check.setup(runtime=rt)
    check.tick_once()
    assert check.status is Status.FAILURE
    assert check.feedback_message == "(on spraybottle table) p=0.12 < 0.5"
    (event,) = events(rt, "check")
    assert event["holds"] is False
    assert event["atoms"] == {"(closeto robot door)": 1.0, "(on spraybottle table)": 0.12}
    assert event["loss"] == pytest.approx(0.44)
    assert rt.stats["failures_detected"] == 1


def test_check_of_a_negated_atom_shows_the_probability_it_is_false(session):
    world = DoubleWorld(session, sensed={Atom("holding", ("robot", "cup")): 0.9})
    rt = runtime_for(session, world)
    check = Check("post", StandaloneOwner("t"), 0, "post", (lit("(not (holding robot cup))"),))
    check.setup(runtime=rt)
    check.tick_once()
    assert check.status is Status.FAILURE
    assert check.feedback_message == "(not (holding robot cup)) p=0.10 < 0.5"


def test_check_that_holds_writes_the_belief(session):
    world = DoubleWorld(session)
    world.atoms.add(Atom("on", ("cup", "floor")))
    world.atoms.discard(Atom("on", ("cup", "table")))
    rt = runtime_for(session, world)
    check = Check("post", StandaloneOwner("t"), 0, "post", (lit("(on cup floor)"), lit("(not (on cup table))")))
    check.setup(runtime=rt)
    check.tick_once()
    assert check.status is Status.SUCCESS
    assert check.feedback_message == "2 hold, loss 0.00"
    assert Atom("on", ("cup", "floor")) in rt.belief
    assert Atom("on", ("cup", "table")) not in rt.belief


def test_check_fails_on_an_internal_atom_the_belief_lacks(session):
    world = DoubleWorld(session)
    rt = runtime_for(session, world)
    rt.belief.discard(Atom("armstowed", ("robot",)))
    check = Check("pre", StandaloneOwner("t"), 0, "pre", (lit("(closeto robot door)"),), (lit("(armstowed robot)"),))
    check.setup(runtime=rt)
    check.tick_once()
    assert check.status is Status.FAILURE
    assert check.feedback_message == "(armstowed robot) p=0.00 < 0.5"


# ---------------------------------------------------------------- plan node: search, repair, splice, retry


def open_toolbox_plan(session):
    """Go to the toolbox (egocentric steps, done within one tick each), then open it (supply, durable)."""
    (plan,) = session.plan([lit("(clear toolbox)")])
    assert plan.steps[0].name == "approach(robot, door, toolbox)"
    assert plan.steps[-1].name == "open(robot, robothand, toolbox)"
    assert [s.kind for s in plan.steps[:-1]] == [ActionKind.EGOCENTRIC] * (len(plan.steps) - 1)
    return plan


def test_failed_post_check_searches_replans_splices_and_retries(session):
    plan = open_toolbox_plan(session)
    opening = "open(robot, robothand, toolbox)"
    world = DoubleWorld(session, noop=lambda name, attempt: name == opening and attempt == 1)
    rt = runtime_for(session, world)
    node = PlanNode(plan)
    setup_tree(node, rt)
    first_children = list(node.children)

    k = len(plan.steps) - 1  # the index of open
    statuses = tick_until_done(node)
    # t1: the egocentric steps finish, open starts; t2: open ends (did nothing), K fails, search, repair;
    # t3: the spliced open starts again; t4: it ends, K holds, the goal holds
    assert statuses == [Status.RUNNING, Status.RUNNING, Status.RUNNING, Status.SUCCESS]
    assert world.started.count(opening) == 2
    assert world.started == [s.name for s in plan.steps] + [opening]
    assert Atom("clear", ("toolbox",)) in world.atoms
    assert rt.stats["failures_detected"] == 1
    assert rt.stats["searches"] == 1
    assert rt.stats["replans"] == 1
    assert node.children[:k] == first_children[:k]  # what succeeded is kept
    assert node.children[k] is not first_children[k]  # the failed action was replaced
    assert len(node.children) == k + 2  # the new open, then the goal check
    assert [s.name for s in node.plan.steps] == [opening]
    (replan,) = events(rt, "replan")
    assert replan["steps"] == [opening] and replan["reason"] == f"post of {opening} failed"
    assert node.repairs == 0  # reset by the success


def test_retry_budget_stops_an_endless_failure(session):
    plan = open_toolbox_plan(session)
    world = DoubleWorld(session, noop=lambda name, attempt: True)  # nothing ever happens
    rt = runtime_for(session, world, retries=3)
    node = PlanNode(plan)
    setup_tree(node, rt)

    statuses = tick_until_done(node)
    assert statuses[-1] is Status.FAILURE
    assert set(statuses[:-1]) == {Status.RUNNING}
    assert rt.stats["replans"] == 3
    assert world.started == ["approach(robot, door, toolbox)"] * 4  # the first try and three retries
    repairs = [e for e in rt.log.recent if e["event"] == "repair"]
    assert [e["ok"] for e in repairs][-1] is False
    assert repairs[-1]["reason"] == "retry budget of 3 spent"


def test_step_that_fails_after_every_successful_recovery_stops_at_the_budget(session):
    """A repair whose first step works resets the in-a-row counter; the same step failing again each
    time must still end (a sim hand-over looped lower-arm, raise-arm, fail, for ever)."""
    plan = open_toolbox_plan(session)
    rt = runtime_for(session, DoubleWorld(session), retries=3)
    node = PlanNode(plan)
    setup_tree(node, rt)
    k = len(plan.steps) - 1
    repair = Replan("post open", node, k, (), None)
    repair.setup(runtime=rt)
    for attempt in range(3):
        node.repairs = 0  # the repaired plan's first step succeeded
        repair.tick_once()
        assert repair.status is Status.FAILURE and node.pending is not None, attempt  # replanned: the retry goes on
        node.pending = None
    node.repairs = 0
    repair.tick_once()
    assert node.pending is None and rt.stats["replans"] == 3
    last = events(rt, "repair")[-1]
    assert last["ok"] is False
    assert last["reason"] == f"retry budget of 3 spent on {node.step_name(k)} (it failed again after each repair)"


@pytest.mark.parametrize("perceives_all", [True, False])
def test_repair_keeps_what_a_camera_left_out_and_drops_what_ground_truth_left_out(session, perceives_all):
    """A camera reports what is in view: an atom it says nothing of is unknown, and the belief keeps it (a vision
    repair used to forget the hand was free whenever the hand was out of view, and found no plan). Ground truth
    reports every atom that holds: one it leaves out is false."""
    world = DoubleWorld(session)
    world.perceives_all = perceives_all
    world.perceive_about = lambda names: {}  # nothing about them in view
    rt = runtime_for(session, world)
    plan = open_toolbox_plan(session)
    node = PlanNode(plan)
    setup_tree(node, rt)
    free = Atom("free", ("robot", "robothand"))
    assert free in rt.belief
    repair = Replan("post open", node, len(plan.steps) - 1, (lit("(closeto robot toolbox)"),), None)
    repair.setup(runtime=rt)
    repair.tick_once()
    assert (free in rt.belief) is not perceives_all


@pytest.mark.parametrize("told", [True, False])
def test_repair_keeps_a_failed_literal_the_world_could_not_tell(session, told):
    """A check's literal read false is written into the belief, unless the world says its look could not tell it (the
    person's hand out of view: its Free read 0 by eq. 3's p(hand) factor, which says nothing of what it holds)."""
    free = Atom("free", ("robot", "robothand"))
    world = DoubleWorld(session, sensed={free: 0.0})
    world.perceives_all = False
    world.perceive_about = lambda names: {}
    world.untold = lambda atoms: set() if told else {a for a in atoms if a == free}
    rt = runtime_for(session, world)
    plan = open_toolbox_plan(session)
    node = PlanNode(plan)
    setup_tree(node, rt)
    assert free in rt.belief
    repair = Replan("pre open", node, len(plan.steps) - 1, (lit("(free robot robothand)"),), None)
    repair.setup(runtime=rt)
    repair.tick_once()
    assert (free in rt.belief) is not told


def test_repair_counter_resets_when_an_action_succeeds(session):
    plan = open_toolbox_plan(session)
    world = DoubleWorld(session, noop=lambda name, attempt: attempt == 1)  # every action fails once
    rt = runtime_for(session, world, retries=1)
    node = PlanNode(plan)
    setup_tree(node, rt)
    assert tick_until_done(node)[-1] is Status.SUCCESS
    assert rt.stats["replans"] == len(plan.steps)  # one repair per action, never two in a row
    assert Counter(world.started) == {s.name: 2 for s in plan.steps}


def test_plan_whose_goal_went_out_of_reach_fails_instead_of_raising(session):
    (plan,) = session.plan([lit("(holding robot cup)")])
    world = DoubleWorld(session)
    rt = runtime_for(session, world)
    # before the plan starts, the robot comes to believe the person has the cup: no action takes it back
    rt.belief.discard(Atom("on", ("cup", "table")))
    rt.belief.add(Atom("holding", ("person", "cup")))
    node = PlanNode(plan)
    root = py_trees.composites.Sequence("task", memory=True, children=[node])
    setup_tree(root, rt)

    root.tick_once()
    assert node.status is Status.FAILURE and root.status is Status.FAILURE
    assert "no plan reaches the goal" in node.feedback_message
    assert world.started == []
    (repair,) = events(rt, "repair")
    assert repair["ok"] is False and "no plan reaches" in repair["reason"]


# ---------------------------------------------------------------- no world needed to build or print


def test_a_tree_builds_and_prints_with_no_world():
    loaded = load_tree(ROOT / "trees" / "bring_object.yaml", {"object": "cup", "source": "shelf"})
    text = py_trees.display.unicode_tree(loaded.root)
    assert "bring cup from the shelf" in text
    assert "supply grasp(robot, robothand, cup, shelf)" in text
    assert "execute hand-over(robot, robothand, cup, person, hand)" in text
    assert "H holds" in text and "K holds" in text and "goal holds" in text
    assert "pre (free robot robothand) (closeto robot shelf) (infront robot shelf)" in text


def test_setup_without_runtime_fails_early(session):
    check = Check("pre", StandaloneOwner("t"), 0, "pre", (lit("(closeto robot door)"),))
    with pytest.raises(RuntimeError, match="needs runtime"):
        check.setup()


class LookingWorld(DoubleWorld):
    """A world whose repair looks take device time (a robot's camera): ``look_about`` is a goal of three polls, then
    its answer."""

    perceives_all = False

    def __init__(self, session):
        super().__init__(session)
        self.looks: list[DurableGoal] = []
        self.asked_at_once = 0

    def look_about(self, names, atoms):
        goal = DurableGoal("look about", 3, lambda: None)
        goal.result = ({Atom("closeto", ("robot", "toolbox")): 1.0}, [1.0] * len(atoms))
        self.looks.append(goal)
        return goal

    def perceive_about(self, names):
        self.asked_at_once += 1
        return super().perceive_about(names)


def test_a_repair_that_must_look_is_running_till_its_look_ends_then_writes_what_it_saw(session):
    world = LookingWorld(session)
    rt = runtime_for(session, world)
    plan = open_toolbox_plan(session)
    node = PlanNode(plan)
    setup_tree(node, rt)
    close = Atom("closeto", ("robot", "toolbox"))
    rt.belief.discard(close)
    repair = Replan("post open", node, len(plan.steps) - 1, (lit("(closeto robot toolbox)"),), None)
    repair.setup(runtime=rt)
    statuses = []
    for _ in range(3):
        repair.tick_once()
        statuses.append(repair.status)
    assert statuses == [Status.RUNNING, Status.RUNNING, Status.FAILURE]  # looking, looking, written and replanned
    assert close in rt.belief and world.asked_at_once == 0  # what the look saw, not a second look at once
    assert events(rt, "repair")[0]["ok"] is True


def test_preempting_a_repair_while_it_looks_cancels_the_look(session):
    world = LookingWorld(session)
    rt = runtime_for(session, world)
    node = PlanNode(open_toolbox_plan(session))
    setup_tree(node, rt)
    repair = Replan("post open", node, 0, (lit("(closeto robot toolbox)"),), None)
    repair.setup(runtime=rt)
    repair.tick_once()
    assert repair.status is Status.RUNNING
    repair.stop(Status.INVALID)
    assert world.looks[0].cancel_calls == 1 and not events(rt, "repair")


def test_a_repair_looks_at_what_the_belief_puts_on_the_objects_involved(session):
    """An approach to the floor went for the spray bottle believed lying there; seen on the shelf instead, the
    repair must say so (it looked only at the robot and the floor, kept the bottle on the floor, and planned the
    same approach again until the retries ran out)."""
    on_floor, on_shelf = Atom("on", ("spraybottle", "floor")), Atom("on", ("spraybottle", "shelf"))
    world = DoubleWorld(session)
    world.perceives_all = False  # a camera: what it leaves out is unknown
    asked = []

    def perceive_about(names):
        asked.append(set(names))
        return {on_floor: 0.0, on_shelf: 1.0} if "spraybottle" in names else {}

    world.perceive_about = perceive_about
    rt = runtime_for(session, world)
    node = PlanNode(open_toolbox_plan(session))
    setup_tree(node, rt)
    rt.belief.discard(Atom("on", ("spraybottle", "table")))
    rt.belief.add(on_floor)
    repair = Replan("post approach", node, 0, (lit("(closeto robot floor)"),), "floor")
    repair.setup(runtime=rt)
    repair.tick_once()
    assert "spraybottle" in asked[0]
    assert on_shelf in rt.belief and on_floor not in rt.belief


def test_a_search_to_look_again_for_a_pre_check_keeps_the_robot_where_the_step_needs_it(session):
    """A refocus (World.search) only where none of the pre-check's failed literals is where the robot stands: a base
    that drove off to see the hammer better left the table, the approach back saw it as weakly, and so on."""
    from types import SimpleNamespace

    class Recording(DoubleWorld):
        def search(self, target, budget, refocus=False):
            self.refocus = refocus
            return super().search(target, budget)

    world = Recording(session)
    rt = runtime_for(session, world)
    owner = StandaloneOwner("grasp")
    for failing, refocus in ((["(found robot spraybottle)", "(on spraybottle table)"], True),
                             (["(found robot spraybottle)", "(closeto robot table)"], False),
                             (["(infront robot table)"], False)):
        search = Search("search spraybottle", owner, "spraybottle", pre=SimpleNamespace(failing=tuple(map(parse_literal, failing))))
        search.setup(runtime=rt)
        search.initialise()
        assert world.refocus is refocus, failing
    search = Search("search spraybottle", owner, "spraybottle")  # after an action or a post-check: free to move
    search.setup(runtime=rt)
    search.initialise()
    assert world.refocus is False
