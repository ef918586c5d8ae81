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
    search: str | None
    events: list[dict[str, Any]]
    stats: dict[str, int]


def snapshot_tree(node: py_trees.behaviour.Behaviour, depth: int = 0, max_depth: int = 3) -> dict[str, Any]:
    """The tree down to ``max_depth``; below that only the branch that is running."""
    children = []
    for child in getattr(node, "children", []):
        if depth < max_depth or child.status is Status.RUNNING:
            children.append(snapshot_tree(child, depth + 1, max_depth))
    return {"name": node.name, "status": node.status, "feedback": node.feedback_message, "children": children}


def take_snapshot(title: str, tick: int, root, runtime) -> Snapshot:
    current = runtime.current
    return Snapshot(
        title,
        tick,
        snapshot_tree(root),
        current.get("step"),
        current.get("check"),
        current.get("T_row"),
        current.get("search"),
        list(runtime.log.recent),
        dict(runtime.stats),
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
    skip = {"t", "event"}
    if kind == "check":
        atoms = " ".join(f"{a}={p:.2f}" for a, p in event["atoms"].items())
        return f"[{event['t']:8.3f}] check {event['phase']} {event['step']}: {'holds' if event['holds'] else 'FAILS'} loss={event['loss']:.2f} {atoms}"
    fields = " ".join(f"{k}={v}" for k, v in event.items() if k not in skip)
    return f"[{event['t']:8.3f}] {kind} {fields}"


def render(snap: Snapshot):
    """The whole screen for a snapshot."""
    info = Table.grid(padding=(0, 2))
    info.add_row("tick", str(snap.tick), "step", snap.step or "-")
    if snap.check:
        c = snap.check
        verdict = Text("holds", style="green") if c["holds"] else Text("fails", style="red")
        info.add_row("check", f"{c['phase']} {c['step']}", "loss", f"{c['loss']:.2f}")
        atoms = Text()
        for atom, p in c["atoms"].items():
            atoms.append(f"{atom} {p:.2f}  ", style="green" if (p >= 0.5) != atom.startswith("(not") else "red")
        info.add_row("", verdict, "atoms", atoms)
    if snap.t_row is not None:
        info.add_row("T row", " ".join(f"{x:.2f}" for x in snap.t_row), "", "(last column: failure)")
    if snap.search:
        info.add_row("search", snap.search, "", "")
    stats = " ".join(f"{k}={v}" for k, v in sorted(snap.stats.items()))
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
