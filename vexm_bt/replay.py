"""``vexm replay RUN_DIR``: a run's events.jsonl played back in the terminal, at speed or step by step.

On a terminal it rebuilds the live view's screen (:func:`vexm_bt.view.render`) from the log
alone: the plans and their steps as a tree, the current step, the last check with each atom's
probability, the current search and the recent events. Otherwise it prints the plain event
lines of ``vexm run``. Events advance by their timestamps divided by ``speed`` (0: no waiting),
or one per key press with ``step``.
"""

from __future__ import annotations

import sys
import time
from collections import Counter, deque
from pathlib import Path
from typing import Any

from py_trees.common import Status

from vexm_bt.errors import VexmError
from vexm_bt.eventlog import count_event, load_numbered
from vexm_bt.view import Snapshot, format_event

_END = {"success": Status.SUCCESS, "failure": Status.FAILURE}


class ReplayState:
    """What the live view shows, rebuilt event by event from the log."""

    def __init__(self, title: str):
        self.title = title
        self.plans: dict[Any, dict[str, Any]] = {}  # plan id -> goal, steps, step statuses, status
        self.step: str | None = None
        self.search: dict[str, Any] | None = None  # as the live view's: target, policy, step, budget, action, p
        self.check: dict[str, Any] | None = None
        self.recent: deque[dict[str, Any]] = deque(maxlen=12)
        self.stats: Counter[str] = Counter()
        self.done: Status = Status.RUNNING
        self.count = 0  # events applied
        self.tick = 0  # the run's tick: each event records it (a log from before ticks were logged shows 0)

    def apply(self, e: dict[str, Any]) -> None:
        kind = e["event"]
        self.count += 1
        self.tick = e.get("tick", self.tick)
        self.recent.append(e)
        count_event(self.stats, e)
        plan = self.plans.get(e.get("plan"))
        if kind in ("plan", "replan"):
            old = self.plans.get(e["plan"], {})
            self.plans[e["plan"]] = {"goal": " ".join(e["goal"]), "steps": list(e["steps"]), "marks": {},
                                     "status": old.get("status", Status.INVALID)}
        elif kind == "action_start":
            self.step, self.search = e["step"], None
            if plan is not None:
                plan["status"] = Status.RUNNING
                plan["marks"][e["step"]] = Status.RUNNING
        elif kind == "action_end" and plan is not None and e["status"] == "failed":
            plan["marks"][e["step"]] = Status.FAILURE
        elif kind == "check":
            self.check = e
            if plan is not None:
                plan["status"] = Status.SUCCESS if e["phase"] == "goal" and e["holds"] else Status.RUNNING
                if e["phase"] != "goal":
                    plan["marks"][e["step"]] = Status.FAILURE if not e["holds"] else (
                        Status.SUCCESS if e["phase"] == "post" else plan["marks"].get(e["step"], Status.RUNNING))
        elif kind == "search_start":
            self.search = {k: e.get(k) for k in ("target", "policy", "budget")}
        elif kind == "search_step" and self.search is not None:
            self.search.update({k: e.get(k) for k in ("target", "step", "action", "p")})
        elif kind == "search_end":
            self.search = None  # as in the live view: a search is shown while it runs
        elif kind == "task_end":
            self.tick = e.get("ticks", self.tick)
            self.done = _END.get(e.get("status"), Status.INVALID)
            for p in self.plans.values():
                if p["status"] is Status.RUNNING and self.done is not Status.SUCCESS:
                    p["status"] = Status.FAILURE

    def tree(self) -> dict[str, Any]:
        plans = []
        for pid, p in self.plans.items():
            steps = [{"name": s, "status": p["marks"].get(s, Status.INVALID), "feedback": "", "children": []} for s in p["steps"]]
            plans.append({"name": f"plan {pid}: {p['goal']}", "status": p["status"], "feedback": "", "children": steps})
        return {"name": self.title, "status": self.done, "feedback": "", "children": plans}

    def snapshot(self) -> Snapshot:
        return Snapshot(self.title, self.tick, self.tree(), self.step, self.check, None, self.search, list(self.recent),
                        dict(self.stats))


def _wait_key() -> bool | None:
    """Block until a key (Enter) on the terminal: True to go on, False for q."""
    try:
        import termios
        import tty
    except ImportError:  # not POSIX: a line instead of a key
        return _wait_line(sys.stdin)
    fd = sys.stdin.fileno()
    saved = termios.tcgetattr(fd)
    try:
        tty.setcbreak(fd)  # no echo: the live screen stays in place
        key = sys.stdin.read(1)
    finally:
        termios.tcsetattr(fd, termios.TCSADRAIN, saved)
    return None if key == "" else key.lower() != "q"


def _wait_line(stream) -> bool | None:
    """One line of input: True to go on, False for q, None at the end of input (the rest plays without waiting)."""
    line = stream.readline()
    return None if not line else line.strip().lower() != "q"


def _pace(events: list[dict[str, Any]], speed: float, step: bool, wait):
    """Yield the events at their pace: by timestamp / speed, or one per ``wait()``."""
    previous = None
    for e in events:
        if step:
            answer = wait()
            if answer is False:
                return
            step = answer is True
            if not step:
                speed = 0.0  # the end of input: the rest plays without waiting
        elif speed > 0 and previous is not None:
            gap = (e["t"] - previous) / speed
            if gap > 0:
                time.sleep(gap)
        previous = e["t"]
        yield e


MAX_WAIT_S = 24 * 3600.0  # a longer wait between two events is a broken timestamp, not a pause worth sitting through


def check_pace(path: Path, numbered: list[tuple[int, dict[str, Any]]], speed: float) -> None:
    """Refuse a log whose timestamps would make the replay wait longer than MAX_WAIT_S at ``speed``."""
    if not speed > 0:
        return
    previous = None
    for n, e in numbered:
        if previous is not None and (e["t"] - previous) / speed > MAX_WAIT_S:
            raise VexmError(f"t jumps from {previous:g} to {e['t']:g} s: at --speed {speed:g} the replay would wait "
                            f"{(e['t'] - previous) / speed:.3g} s here", source=str(path), line=n,
                            fix="repair that line's t, or replay with --speed 0 (no waiting) or --step")
        previous = e["t"]


def replay(run_dir: Path, speed: float = 1.0, step: bool = False, out=None) -> int:
    """Play ``run_dir/events.jsonl``; the number of events shown. The whole log is checked before any is shown."""
    path, numbered = load_numbered(run_dir)
    if not step:
        check_pace(path, numbered, speed)
    events = [e for _, e in numbered]
    out = out or sys.stdout
    if out.isatty():
        from rich.live import Live

        from vexm_bt.view import render

        state = ReplayState(f"vexm replay {run_dir}")
        wait = _wait_key if sys.stdin.isatty() else lambda: _wait_line(sys.stdin)
        with Live(render(state.snapshot()), auto_refresh=False) as live:
            for e in _pace(events, speed, step, wait):
                state.apply(e)
                live.update(render(state.snapshot()), refresh=True)
        return state.count
    shown = 0
    for e in _pace(events, speed, step, lambda: _wait_line(sys.stdin)):
        print(format_event(e), file=out, flush=True)
        shown += 1
    return shown
