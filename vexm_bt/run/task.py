"""One run of a tree in a world, as a function: what ``vexm run`` does, reusable by experiments.

``run_task(config)`` takes a :class:`~vexm_bt.run.config.RunConfig`, runs the tree until it
succeeds or fails, writes the run folder and returns the summary dict. ``vexm run`` only parses
its options into the config, chooses the view and prints; ``vexm experiment`` and the task-view
recorder build the config directly and call it once per episode.
"""

from __future__ import annotations

import sys
import time
from collections.abc import Callable
from pathlib import Path
from typing import Any

from vexm_bt.errors import VexmError

VIEWS = ("live", "plain", "none")


def run_in_view(executive, view: str, log, title: str):
    """Run the executive with the live view (``live``), plain event lines (``plain``) or nothing (``none``)."""
    if view == "live":
        from vexm_bt.view import LiveView

        with LiveView(title) as live:
            executive.on_tick = live.update
            return executive.run()
    if view == "plain":
        from vexm_bt.view import PlainView

        PlainView(log, sys.stdout)
    return executive.run()


def load_for_run(config, initial_state=None):
    """The tree (or PDDL pair) of a run; ``initial_state(session)`` replaces the problem's :init (a robot's perception)."""
    from vexm_bt.trees import load_tree, parse_params, tree_for_problem

    if config.tree and (config.domain or config.problem):
        raise VexmError("give either a tree file or --domain and --problem, not both", fix="drop one")
    if config.tree:
        return load_tree(config.tree, parse_params(config.param), planner=config.planner, timeout=config.plan_timeout,
                         initial_state=initial_state, allow_include=config.allow_include)
    if not (config.domain and config.problem):
        raise VexmError("nothing to run", fix="give a tree file, or --domain D --problem P")
    if config.param:
        raise VexmError("--param applies to tree files only", fix="drop --param or give a tree file")
    return tree_for_problem(config.domain, config.problem, planner=config.planner, timeout=config.plan_timeout, initial_state=initial_state)


def make_world(config, loaded):
    if config.world == "symbolic":
        from vexm_bt.worlds.symbolic import SymbolicWorld

        if config.checks or config.buffer is not None or config.models:
            raise VexmError("--checks, --buffer and --models apply to --world sim only", fix="drop them, or run with --world sim")
        if config.search or config.policy:
            raise VexmError("--search and --policy apply to --world sim only", fix="drop them, or run with --world sim")
        return SymbolicWorld(loaded.session, config.faults, seed=config.seed)
    from vexm_bt.worlds.sim import SimConfig, SimWorld  # pybullet loads only when the sim is chosen

    if config.policy and config.search == "scan":
        raise VexmError("--policy applies to --search policy only", fix="drop --policy, or use --search policy")
    if config.checks == "oracle" and (config.buffer is not None or config.models):
        raise VexmError("--buffer and --models apply to --checks vision only", fix="drop them, or check with vision")
    return SimWorld(SimConfig.from_run(config), set(loaded.session.initial_state))


def run_task(config, *, view: str = "none", world_hook: Callable[[Any], None] | None = None,
             start_fields: dict[str, Any] | None = None) -> dict[str, Any]:
    """Run ``config.tree`` (or the PDDL pair) once; the summary, also written to the run folder.

    ``view``: "live" (the rich view on stdout), "plain" (one line per event on stdout) or "none".
    ``world_hook(world)`` runs after the world is built, before anything acts (an experiment arms
    its faults there; in ``sim-robot`` it is handed the lab's device-level faults, which hold the
    injector); ``start_fields`` go into the ``run_start`` event.
    """
    from vexm_bt.executive import Executive
    from vexm_bt.runlog import RunLog
    from vexm_bt.runtime import Budgets, Runtime

    if view not in VIEWS:
        raise ValueError(f"view must be one of {VIEWS}, got {view!r}")
    if config.robot or config.world == "sim-robot":
        if world_hook is not None and config.robot:
            raise VexmError("a robot run takes no world hook (faults are armed in simulated worlds only)", fix="run it in --world sim")
        from vexm_bt.run.robot import run_on_robot

        return run_on_robot(config, view=view, start_fields=start_fields, world_hook=world_hook)
    config.check_budgets()
    loaded = load_for_run(config)
    world = make_world(config, loaded)
    if world_hook is not None:
        world_hook(world)
    folder = Path(config.log) if config.log else Path("runs") / f"{loaded.name}-{time.strftime('%Y%m%d-%H%M%S')}-s{config.seed}"
    log = RunLog(folder)
    runtime = Runtime(loaded.session, world, log, Budgets(search_steps=config.search_steps, retries=config.retries))
    executive = None
    try:
        try:
            world.record_to(folder)
            log.event("run_start", tree=str(loaded.source), params=loaded.params, world=world.name, faults=config.faults,
                      seed=config.seed, **(start_fields or {}))
            log_plans(log, loaded.root)
            executive = Executive(loaded.root, runtime, rate_hz=config.rate, max_ticks=config.max_ticks)
            executive.setup()
            result = run_in_view(executive, view, log, f"vexm run {loaded.name} ({world.name})")
        finally:
            world.close()
    except BaseException as exc:  # a replan past its time limit, a driver, Ctrl-C in setup: the folder still ends properly
        end_in_error(log, exc, runtime, loaded, config, folder, executive.ticks if executive is not None else 0)
        raise
    summary = summarise(result, runtime, loaded, config, folder)
    log.write_summary(summary)
    log.close()
    return summary


def end_in_error(log, exc: BaseException, runtime, loaded, config, folder, ticks: int) -> None:
    """Write the ``task_end`` (unless the executive did) and the summary of a run that raised ``exc``."""
    from vexm_bt.executive import RunResult

    interrupted = isinstance(exc, KeyboardInterrupt)
    status = "interrupted" if interrupted else "error"
    reason = "interrupted" if interrupted else one_line(exc)
    wall = time.time() - log.started
    if not log.counts.get("task_end"):
        log.event("task_end", status=status, ticks=ticks, wall_s=round(wall, 3), reason=reason)
    summary = summarise(RunResult(False, status, ticks, wall, interrupted, reason), runtime, loaded, config, folder)
    summary["reason"] = reason
    log.write_summary(summary)
    log.close()


def one_line(exc: BaseException) -> str:
    text = exc.render() if isinstance(exc, VexmError) else f"{type(exc).__name__}: {exc}"
    text = " ".join(text.split())
    return text if len(text) <= 300 else text[:297] + "..."


def log_plans(log, root) -> None:
    from vexm_bt.bt.plan_node import PlanNode

    for node in root.iterate():
        if isinstance(node, PlanNode):
            log.event(
                "plan",
                plan=node.plan_id,
                goal=[str(g) for g in node.goal],
                planner=node.plan.planner,
                plan_s=round(node.plan.plan_s, 4),
                steps=[s.name for s in node.plan.steps],
                kinds=[s.kind.value for s in node.plan.steps],
                primals=[s.primal for s in node.plan.steps],
            )


def true_success(success: bool, folder) -> bool | None:
    """Whether a run that ended in success reached its goals in the ground truth: the last goal check of every plan
    held there (False for a run that failed; None where a success's goal checks told no truth)."""
    from vexm_bt.runlog import read_events

    if not success:
        return False
    if not (Path(folder) / "events.jsonl").is_file():
        return None
    last: dict[int, bool] = {}
    for event in read_events(folder):
        if event.get("event") == "check" and event.get("phase") == "goal" and "truth" in event:
            last[event["plan"]] = bool(event["truth"])
    if not last:
        return None
    return all(last.values())


def summarise(result, runtime, loaded, config, folder) -> dict:
    from vexm_bt.fault_tally import score_faults

    stats, faults = runtime.stats, score_faults(runtime.log.written).summary()
    return {
        "success": result.success,
        "true_success": true_success(result.success, folder) if getattr(runtime.world, "ground_truth", None) else None,
        "status": result.status,
        "actions_executed": stats["actions_executed"],
        "checks": stats["checks"],
        "failures_detected": stats["failures_detected"],
        "searches": stats["searches"],
        "replans": stats["replans"],
        "ticks": result.ticks,
        "wall_s": round(result.wall_s, 3),
        **faults,  # faults_injected, _detected, _recovered, _without_effect, false_alarms, faults: scored from the log
        "tree": str(loaded.source),
        "params": loaded.params,
        "world": runtime.world.name,
        "seed": config.seed,
        "log": str(folder),
    }
