"""Planning-core benchmark: plan time per lab goal (Fast Downward, pyperplan), compile time,
and the executive's per-tick overhead against a hand-built py_trees tree of the same shape.

    python bench/bench_planning.py [--repeats 5] [--json]

Every number is measured in this run; ratios compare against a baseline measured here too.
Targets (issue 2): tick ratio <= 1.5; a lab goal planned and compiled in <= 0.3 s.
"""

from __future__ import annotations

import argparse
import json
import statistics
import time
from pathlib import Path

import py_trees
from py_trees.common import Status

from vexm_bt.atoms import parse_literal
from vexm_bt.bt import behaviours
from vexm_bt.bt.compiler import compile_goals
from vexm_bt.drivers.goals import GoalStatus
from vexm_bt.executive import Executive
from vexm_bt.planning.session import PlanningSession
from vexm_bt.runlog import RunLog
from vexm_bt.runtime import Runtime
from vexm_bt.tasks import parse_task
from vexm_bt.worlds.symbolic import SymbolicWorld

ROOT = Path(__file__).resolve().parents[1]
LAB = ROOT / "domains" / "pddl" / "lab"
TASKS = {
    "bring": ("bring-spraybottle-table.pddl", "take the spray bottle and hand it to the person"),
    "putaway": ("putaway-hammer-shelf.pddl", "put the hammer away in the toolbox"),
}


def lab_goals(sentence: str):
    return [[parse_literal(g)] for g in parse_task(sentence).goals]


def bench_plan(repeats: int) -> list[dict]:
    """Per goal: planner time and planner+parse+compile time, from the state the goals lead to."""
    rows = []
    for task, (problem, sentence) in TASKS.items():
        for planner in ("fast-downward", "pyperplan"):
            session = PlanningSession(LAB / "domain.pddl", LAB / "problems" / problem, planner=planner)
            session.cache_plans = False  # time the planner, not the cache
            state = session.initial_state
            for goal in lab_goals(sentence):
                plan_times, total_times = [], []
                for _ in range(repeats):
                    start = time.perf_counter()
                    root, after = compile_goals(session, [goal], state)
                    total_times.append(time.perf_counter() - start)
                    plan_times.append(sum(node.plan.plan_s for node in root.children))
                state = after
                steps = sum(len(node.plan.steps) for node in root.children)
                rows.append(
                    {
                        "task": task,
                        "planner": planner,
                        "goal": str(goal[0]),
                        "steps": steps,
                        "plan_s": statistics.median(plan_times),
                        "plan_compile_s": statistics.median(total_times),
                    }
                )
    return rows


def bench_compile(repeats: int) -> list[dict]:
    """Building the py_trees subtrees of already-parsed plans (no planner call)."""
    rows = []
    for task, (problem, sentence) in TASKS.items():
        session = PlanningSession(LAB / "domain.pddl", LAB / "problems" / problem)
        goals = lab_goals(sentence)
        compile_goals(session, goals)  # fills the plan cache: what remains is parse + build
        times = []
        for _ in range(repeats * 20):
            start = time.perf_counter()
            root, _ = compile_goals(session, goals)
            times.append(time.perf_counter() - start)
        nodes = sum(1 for _ in root.iterate())
        rows.append({"task": task, "behaviours": nodes, "compile_ms": 1000 * statistics.median(times)})
    return rows


# ---------------------------------------------------------------- the hand-built baseline


class _HandCheck(py_trees.behaviour.Behaviour):
    """What a hand-written check leaf does: ask the world, compare with 0.5."""

    def __init__(self, name, world, literals):
        super().__init__(name)
        self.world, self.literals = world, literals

    def update(self):
        ps = self.world.sense([lit.atom for lit in self.literals])
        ok = all((p >= 0.5) == lit.positive for lit, p in zip(self.literals, ps))
        return Status.SUCCESS if ok else Status.FAILURE


class _HandExecute(py_trees.behaviour.Behaviour):
    """What a hand-written action leaf does: start the goal, poll it."""

    def __init__(self, name, world, step):
        super().__init__(name)
        self.world, self.step, self.handle = world, step, None

    def initialise(self):
        self.handle = self.world.start(self.step)

    def update(self):
        status = self.handle.poll()
        if status is GoalStatus.RUNNING:
            return Status.RUNNING
        return Status.SUCCESS if status is GoalStatus.SUCCEEDED else Status.FAILURE


def mirror(node, world):
    """A plain py_trees tree of the same shape: same composites, minimal leaves."""
    if isinstance(node, py_trees.composites.Composite):
        cls = py_trees.composites.Sequence if isinstance(node, py_trees.composites.Sequence) else py_trees.composites.Selector
        return cls(node.name, memory=True, children=[mirror(c, world) for c in node.children])
    if isinstance(node, behaviours.Check):
        return _HandCheck(node.name, world, node.literals)
    if isinstance(node, behaviours.Execute):
        return _HandExecute(node.name, world, node.step)
    return py_trees.behaviours.Failure(node.name)  # search and replan: never reached without faults


def bench_ticks(repeats: int) -> list[dict]:
    rows = []
    for task, (problem, sentence) in TASKS.items():
        session = PlanningSession(LAB / "domain.pddl", LAB / "problems" / problem)
        goals = lab_goals(sentence)
        ours, theirs, standard = [], [], []
        for _ in range(repeats * 10):
            root, _ = compile_goals(session, goals)
            runtime = Runtime(session, SymbolicWorld(session, None), RunLog(None))
            executive = Executive(root, runtime, rate_hz=0)
            executive.setup()
            start = time.perf_counter()
            result = executive.run()
            ours.append((time.perf_counter() - start) / result.ticks)
            assert result.success

            world = SymbolicWorld(session, None)
            hand = mirror(compile_goals(session, goals)[0], world)
            ticks = 0
            start = time.perf_counter()
            while hand.status not in (Status.SUCCESS, Status.FAILURE):
                hand.tick_once()
                ticks += 1
            theirs.append((time.perf_counter() - start) / ticks)
            assert hand.status is Status.SUCCESS

            # the same hand-built tree ticked the way py_trees users do: py_trees' own BehaviourTree
            world = SymbolicWorld(session, None)
            tree = py_trees.trees.BehaviourTree(mirror(compile_goals(session, goals)[0], world))
            ticks = 0
            start = time.perf_counter()
            while tree.root.status not in (Status.SUCCESS, Status.FAILURE):
                tree.tick()
                ticks += 1
            standard.append((time.perf_counter() - start) / ticks)
        ours_ms, theirs_ms = 1000 * statistics.median(ours), 1000 * statistics.median(theirs)
        standard_ms = 1000 * statistics.median(standard)
        rows.append(
            {
                "task": task,
                "ticks": result.ticks,
                "executive_ms": ours_ms,
                "hand_built_ms": theirs_ms,
                "ratio": ours_ms / theirs_ms,
                "behaviour_tree_ms": standard_ms,
                "ratio_bt": ours_ms / standard_ms,
            }
        )
    return rows


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--repeats", type=int, default=5)
    parser.add_argument("--json", action="store_true")
    args = parser.parse_args()
    plan, compiled, ticks = bench_plan(args.repeats), bench_compile(args.repeats), bench_ticks(args.repeats)
    if args.json:
        print(json.dumps({"plan": plan, "compile": compiled, "ticks": ticks}))
        return
    print(f"plan time per lab goal (median of {args.repeats}; plan = planner call, total = plan + parse + compile)")
    print(f"{'task':8s} {'planner':14s} {'goal':30s} {'steps':>5s} {'plan s':>8s} {'total s':>8s} {'<=0.3 s':>8s}")
    for r in plan:
        ok = "yes" if r["plan_compile_s"] <= 0.3 else "NO"
        print(
            f"{r['task']:8s} {r['planner']:14s} {r['goal']:30s} {r['steps']:5d} {r['plan_s']:8.3f} {r['plan_compile_s']:8.3f} {ok:>8s}"
        )
    print("\ncompile time (plans already parsed; building the subtrees)")
    for r in compiled:
        print(f"{r['task']:8s} {r['behaviours']:5d} behaviours  {r['compile_ms']:7.2f} ms")
    print("\nper-tick time: vexm executive on the compiled tree vs a hand-built py_trees tree of the same shape,")
    print("ticked bare (root.tick_once) and by py_trees' BehaviourTree")
    print(
        f"{'task':8s} {'ticks':>5s} {'executive ms':>13s} {'bare ms':>8s} {'ratio':>6s} {'<=1.5':>6s} {'BehaviourTree ms':>17s} {'ratio':>6s} {'<=1.5':>6s}"
    )
    for r in ticks:
        ok = "yes" if r["ratio"] <= 1.5 else "NO"
        ok_bt = "yes" if r["ratio_bt"] <= 1.5 else "NO"
        print(
            f"{r['task']:8s} {r['ticks']:5d} {r['executive_ms']:13.3f} {r['hand_built_ms']:8.3f} {r['ratio']:6.2f} {ok:>6s} "
            f"{r['behaviour_tree_ms']:17.3f} {r['ratio_bt']:6.2f} {ok_bt:>6s}"
        )


if __name__ == "__main__":
    main()
