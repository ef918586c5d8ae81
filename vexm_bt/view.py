"""The terminal view: a snapshot of the tree and the monitor, rendered with rich.

Three pieces, as in rich's own design: the executive publishes a snapshot after each tick;
``render(snapshot)`` is a pure function (testable as a string); ``LiveView`` refreshes it.
"""

from __future__ import annotations

import dataclasses
from typing import Any

import py_trees
from py_trees.common import Status
from rich.console import Group
from rich.live import Live
from rich.panel import Panel
from rich.table import Table
from rich.text import Text
from rich.tree import Tree

from vexm_bt.eventlog import FOOTER

_STYLE = {
    Status.SUCCESS: ("✓", "green"),
    Status.FAILURE: ("✗", "red"),
    Status.RUNNING: ("*", "yellow"),
    Status.INVALID: ("·", "dim"),
}


@dataclasses.dataclass
class Snapshot:
    """Everything the view shows, copied out of the running tree."""

    title: str
    tick: int
    tree: dict[str, Any]  # {"name", "status", "feedback", "children": [...]}
    step: str | None
    check: dict[str, Any] | None
    t_row: list[float] | None
    search: dict[str, Any] | None  # the search in flight: target, policy, step, budget, action, p
    events: list[dict[str, Any]]
    stats: dict[str, int]  # the footer's counts (vexm_bt.eventlog.count_event)


def footer(stats: dict[str, int]) -> str:
    """The events panel's footer: the counts of :func:`vexm_bt.eventlog.count_event`, in FOOTER order."""
    return " ".join(f"{k}={stats.get(k, 0)}" for k in FOOTER)


def literal_probability(literal: str, p: float) -> float:
    """The probability that a check's literal holds, from its atom's (what the log records)."""
    return 1.0 - p if literal.startswith("(not ") else p


def check_label(event: dict[str, Any]) -> str:
    """'pre grasp(...)', 'post grasp(...)', or 'goal of plan 2' (a goal check has no step)."""
    if event["phase"] == "goal":
        return f"goal of plan {event.get('plan', '?')}"
    return f"{event['phase']} {event['step']}"


def search_text(search: dict[str, Any]) -> str:
    """'scan search for cup: step 3/30, turn, p=0.41': the kind of search, its target and its progress."""
    text = f"{search.get('policy') or 'visual'} search for {search.get('target')}"
    budget = search.get("budget") or "?"  # an old log's search_start may not say
    if search.get("step") is None:
        return text + f": started, budget {budget}"
    text += f": step {search['step']}/{budget}"
    if search.get("action"):
        text += f", {search['action']}"
    return text + f", p={search.get('p') or 0.0:.2f}"


def snapshot_tree(node: py_trees.behaviour.Behaviour, depth: int = 0, max_depth: int = 3) -> dict[str, Any]:
    """The tree down to ``max_depth``; below that only the branch that is running."""
    children = []
    for child in getattr(node, "children", []):
        if depth < max_depth or child.status is Status.RUNNING:
            children.append(snapshot_tree(child, depth + 1, max_depth))
    return {"name": node.name, "status": node.status, "feedback": node.feedback_message, "children": children}


def take_snapshot(title: str, tick: int, root, runtime) -> Snapshot:
    view = runtime.view
    return Snapshot(
        title,
        tick,
        snapshot_tree(root),
        view.step,
        view.check,
        view.T_row,
        view.search,
        list(runtime.log.recent),
        dict(runtime.log.tally),
    )


def _tree(node: dict[str, Any], into: Tree | None = None) -> Tree:
    mark, style = _STYLE[node["status"]]
    label = Text(f"{mark} {node['name']}", style=style)
    if node["feedback"]:
        label.append(f"  {node['feedback']}", style="italic")
    branch = into.add(label) if into is not None else Tree(label)
    for child in node["children"]:
        _tree(child, branch)
    return branch


def format_event(event: dict[str, Any]) -> str:
    """One line per event: the plain-text form used when stdout is not a terminal."""
    kind = event["event"]
    skip = {"t", "event", "tick"}
    if kind == "check":
        atoms = " ".join(f"{a}={literal_probability(a, p):.2f}" for a, p in event["atoms"].items())
        return f"[{event['t']:8.3f}] check {check_label(event)}: {'holds' if event['holds'] else 'FAILS'} loss={event['loss']:.2f} {atoms}"
    fields = " ".join(f"{k}={v}" for k, v in event.items() if k not in skip)
    return f"[{event['t']:8.3f}] {kind} {fields}"


def render(snap: Snapshot):
    """The whole screen for a snapshot."""
    info = Table.grid(padding=(0, 2))
    info.add_row("tick", str(snap.tick), "step", snap.step or "-")
    if snap.check:
        c = snap.check
        verdict = Text("holds", style="green") if c["holds"] else Text("fails", style="red")
        info.add_row("check", check_label(c), "loss", f"{c['loss']:.2f}")
        atoms = Text()
        for literal, p in c["atoms"].items():
            p = literal_probability(literal, p)  # "(not (holding robot x)) 1.00": the negation holds
            atoms.append(f"{literal} {p:.2f}  ", style="green" if p >= 0.5 else "red")
        info.add_row("", verdict, "atoms", atoms)
    if snap.t_row is not None:
        info.add_row("T row", " ".join(f"{x:.2f}" for x in snap.t_row), "", "(last column: failure)")
    if snap.search:
        info.add_row("search", search_text(snap.search), "", "")
    stats = footer(snap.stats)
    events = Text("\n".join(format_event(e) for e in snap.events[-8:]))
    return Group(
        Panel(_tree(snap.tree), title=snap.title), Panel(info, title="monitor"), Panel(events, title="events", subtitle=stats)
    )


class LiveView:
    """Refreshes the rendering of the latest snapshot in the terminal."""

    def __init__(self, title: str, refresh_hz: float = 8.0):
        self.title = title
        self.live = Live(refresh_per_second=refresh_hz, transient=False)

    def __enter__(self):
        self.live.__enter__()
        return self

    def __exit__(self, *exc):
        self.live.__exit__(*exc)

    def update(self, executive) -> None:
        self.live.update(render(take_snapshot(self.title, executive.ticks, executive.root, executive.runtime)))


class PlainView:
    """Prints each event as one line as it is written (stdout is a pipe or a file)."""

    def __init__(self, log, stream):
        log.listeners.append(lambda event: print(format_event(event), file=stream, flush=True))
