"""``vexm run TREE --robot FILE``: tick a tree on the robot a robot YAML file describes, through its drivers.

Safety: however the run ends (success, failure, Ctrl-C, SIGTERM, SIGHUP, an exception, a lost
device) every device is stopped (the base at zero velocity, the arm and the head halted)
before this returns or raises, and the run folder's log and summary are written. A lost
device stops the run at the next tick with one line naming it.

Faults: where the backend tells of the faults it injects (``vexm sim serve``), they are logged
and scored as the sim world's (``faults_scored: true``); elsewhere (a real robot) nothing is
known of them, and the summary's fault counts are null (``faults_scored: false``).
"""

from __future__ import annotations

import signal
import sys
import time
from pathlib import Path
from typing import Any

from vexm_bt.atoms import Literal
from vexm_bt.errors import VexmError

# a summary's fault fields, null where the robot's faults are unknown
FAULT_FIELDS = ("faults_injected", "faults_detected", "faults_recovered", "faults_without_effect", "false_alarms", "faults")


LOOPBACK = "sim-robot"  # the world: this robot world on the simulated lab in-process (vexm_bt.serve.loopback)


class Terminated(KeyboardInterrupt):
    """SIGTERM or SIGHUP: unwinds like Ctrl-C, so every running goal is cancelled and every device stopped."""


def _raise_terminated(signum, _frame):
    raise Terminated(signal.Signals(signum).name)


def _install(handlers: dict) -> dict:
    """Set signal handlers; the ones they replace. Off the main thread (signals cannot be handled there) nothing changes."""
    old = {}
    for sig, handler in handlers.items():
        try:
            old[sig] = signal.signal(sig, handler)
        except ValueError:
            pass
    return old


def _known(session):
    def known(atom) -> bool:
        try:
            session.check_literal(Literal(atom, True))
        except VexmError:
            return False
        return True
    return known


def _refuse_options(config) -> str:
    if config.robot and config.world in ("sim", LOOPBACK):
        raise VexmError(f"--robot and --world {config.world} exclude each other", fix=f"drop --world {config.world} to run on the robot")
    if config.faults and config.robot:
        raise VexmError("--faults applies to the simulated worlds", fix="a robot's faults are its own (vexm sim serve --faults)")
    checks = config.checks or "oracle"
    if (config.policy or config.search == "policy") and checks != "vision":
        # its observation is the visual stream's mental map of each view (RobotWorld says so too; here before connecting)
        raise VexmError("the learned search on the robot reads the visual stream", fix="add --checks vision, or drop "
                        "--policy / --search policy (the scan runs)")
    if checks == "oracle" and (config.buffer is not None or config.models):
        raise VexmError("--buffer and --models apply to --checks vision only", fix="drop them, or check with vision")
    return checks


def _loopback_lab(config):
    """The simulated lab in-process, arranged as the tree's problem says (as --world sim arranges it), and the tree
    loaded so (what a run with vision checks starts from)."""
    from vexm_bt.run.task import load_for_run
    from vexm_bt.serve.loopback import LoopbackLab

    loaded = load_for_run(config)
    return LoopbackLab(config.seed, config.faults or "", set(loaded.session.initial_state)), loaded


def run_on_robot(config, *, view: str = "none", start_fields: dict[str, Any] | None = None, world_hook=None) -> dict[str, Any]:
    """Run ``config.tree`` on ``config.robot``, or on the simulated lab's robot in-process (``--world sim-robot``);
    the summary, also written to the run folder."""
    from vexm_bt.executive import Executive
    from vexm_bt.robot.faults import FaultFeed
    from vexm_bt.robot.rig import RobotRig
    from vexm_bt.run.task import load_for_run, log_plans, run_in_view, summarise
    from vexm_bt.runlog import RunLog
    from vexm_bt.runtime import Budgets, Runtime
    from vexm_bt.worlds.robot import RobotWorld

    config.check_budgets()
    checks = _refuse_options(config)
    stem = Path(config.tree).stem if config.tree else Path(config.problem or "run").stem
    tail = "robot" if config.robot else f"{LOOPBACK}-s{config.seed}"
    folder = Path(config.log) if config.log else Path("runs") / f"{stem}-{time.strftime('%Y%m%d-%H%M%S')}-{tail}"
    log = RunLog(folder)  # first: a run that cannot even connect still leaves its log and summary
    rig = world = loaded = runtime = result = lab = arranged = None
    where = str(config.robot) if config.robot else LOOPBACK
    error: BaseException | None = None
    handlers = _install({signal.SIGTERM: _raise_terminated, signal.SIGHUP: _raise_terminated})
    try:
        if config.robot:
            rig = RobotRig.from_file(config.robot)
        else:
            lab, arranged = _loopback_lab(config)
            rig = lab.rig()
        log.event("robot", file=where, devices=rig.backends_json(), map=rig.map.source, checks=checks)
        rig.connect(skip=("camera",) if checks == "oracle" else ())
        log.event("connected", devices=sorted(rig.backends))
        world = RobotWorld(rig, checks=checks, search=config.search, models_dir=config.models, buffer=config.frames,
                           fault_feed=FaultFeed.attach(rig.truth), policy_path=config.policy, seed=config.seed)
        if lab is not None:
            world.name = LOOPBACK
            if world_hook is not None:
                world_hook(lab.core.faults)  # an experiment arms its kinds on the injector of the lab's device-level faults
        # oracle: the initial state is what the backend says holds; vision: the problem file's (the stream sees one view)
        if checks == "oracle":
            loaded = load_for_run(config, initial_state=lambda session: world.initial_atoms(_known(session)))
        else:  # the lab's tree, loaded once where it was arranged
            loaded = arranged if lab is not None else load_for_run(config)
        world.record_to(folder)
        runtime = Runtime(loaded.session, world, log, Budgets(search_steps=config.search_steps, retries=config.retries))
        feed = world.fault_feed
        log.event("run_start", tree=str(loaded.source), params=loaded.params, world=world.name,
                  faults=feed.spec if feed is not None else "", faults_scored=feed is not None, seed=config.seed,
                  robot=str(config.robot), checks=checks, devices=rig.backends_json(),
                  initial=sorted(map(str, loaded.session.initial_state)), **(start_fields or {}))
        log_plans(log, loaded.root)
        executive = Executive(loaded.root, runtime, rate_hz=config.rate, max_ticks=config.max_ticks, guard=world.health)
        executive.setup()
        result = run_in_view(executive, view, log, f"vexm run {loaded.name} (robot)")
    except BaseException as exc:  # noqa: BLE001  every way out stops the devices and writes the summary
        error = exc
    finally:
        previous = _install(dict.fromkeys((signal.SIGINT, signal.SIGTERM), signal.SIG_IGN))  # a second Ctrl-C must not cut the stop short
        try:
            if rig is not None:
                rig.close()
            if lab is not None:
                lab.close()
        finally:
            _install(previous)
            _install(handlers)
    stopped = {"devices_stopped": rig is not None, "stop_problems": list(rig.stop_problems) if rig is not None else []}
    if result is not None:
        summary = summarise(result, runtime, loaded, config, folder)
        summary.update(robot=where, checks_from=checks, devices=rig.backends_json(), **stopped)
        if result.reason:
            summary["reason"] = result.reason
        if not world.faults_scored:
            summary.update(dict.fromkeys(FAULT_FIELDS))
        summary["faults_scored"] = world.faults_scored
    else:
        interrupted = isinstance(error, KeyboardInterrupt)
        reason = (f"stopped by {error}" if isinstance(error, Terminated) else "interrupted") if interrupted else _one_line(error)
        log.event("task_end", status="interrupted" if interrupted else "error", ticks=0, wall_s=0.0, reason=reason)
        summary = {"success": False, "status": "interrupted" if interrupted else "error", "reason": reason,
                   "actions_executed": 0, "checks": 0, "failures_detected": 0, "searches": 0, "replans": 0, "ticks": 0,
                   "wall_s": 0.0, **dict.fromkeys(FAULT_FIELDS), "faults_scored": False, "tree": str(config.tree or config.problem),
                   "params": {}, "world": "robot" if config.robot else LOOPBACK, "seed": config.seed, "log": str(folder), "robot": where,
                   "checks_from": checks, "devices": rig.backends_json() if rig is not None else {}, **stopped}
    log.write_summary(summary)
    log.close()
    if error is not None and not isinstance(error, KeyboardInterrupt):
        raise error
    if result is not None and result.reason:
        print(f"vexm: error: {result.reason}; the run stopped and every device was stopped (log {folder})", file=sys.stderr)
    return summary


def _one_line(exc: BaseException | None) -> str:
    if exc is None:
        return ""
    if isinstance(exc, VexmError):
        return exc.render()
    return f"{type(exc).__name__}: {' '.join(str(exc).split())}"
