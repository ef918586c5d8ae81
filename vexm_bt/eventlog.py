"""Reading a run folder's events.jsonl strictly: a bad line is one error naming the file and the line.

The writer is :class:`vexm_bt.runlog.RunLog`; the readers are ``vexm replay`` and ``vexm report``.
Every field a reader relies on is checked here (:data:`REQUIRED`, :data:`OPTIONAL`), so they can
index an event without guarding it.
"""

from __future__ import annotations

import json
from collections import Counter
from pathlib import Path
from typing import Any

from vexm_bt import jsonshape
from vexm_bt.errors import VexmError
from vexm_bt.jsonshape import BOOL, COUNT, INT, NUMBER, STR, STRS

_PRIMALS = jsonshape.list_of(jsonshape.optional(STR), "a list of strings or nulls")
_PLAN = {"plan": INT, "goal": STRS, "steps": STRS}
# the fields a reader relies on, per event kind, and those it reads when they are there
REQUIRED: dict[str, dict[str, jsonshape.Kind]] = {
    "check": {"plan": INT, "step": STR, "phase": STR, "atoms": jsonshape.object_of(NUMBER, "an object of numbers"), "holds": BOOL,
              "loss": NUMBER},
    "action_start": {"plan": INT, "step": STR},
    "action_end": {"plan": INT, "step": STR, "status": STR},
    "plan": _PLAN,
    "replan": _PLAN,
}
OPTIONAL: dict[str, dict[str, jsonshape.Kind]] = {
    "check": {"sense_s": NUMBER},  # an older log's "faults" (the ids a check detected) is not read: fault_tally scores them
    "plan": {"kinds": STRS, "primals": _PRIMALS},
    "replan": {"primals": _PRIMALS},
    "search_start": {"target": STR, "budget": INT, "policy": STR},
    "search_step": {"target": STR, "step": INT, "action": STR, "p": NUMBER},
    "search_end": {"target": STR, "found": BOOL, "steps": INT},
    "fault": {"effective": BOOL},
    "task_end": {"status": STR, "ticks": COUNT},
}
_EVERY = {"t": NUMBER, "event": STR}
_TICK = {"tick": COUNT}  # the executive's tick during which the event was written (absent before the first)
FIX = "delete or repair that line"
MAX_T = 1e9  # seconds, 31 years: a larger t is a broken line, whatever the speed of a replay


def load_numbered(folder: str | Path) -> tuple[Path, list[tuple[int, dict[str, Any]]]]:
    """(the log's path, every event of ``folder/events.jsonl`` with its line number)."""
    path = Path(folder) / "events.jsonl"
    if not path.is_file():
        raise VexmError("no events.jsonl here", source=str(folder),
                        fix="give a run folder written by vexm run --log (or an experiment's episodes/<id>/)")
    try:
        text = path.read_text(encoding="utf-8")
    except (OSError, UnicodeDecodeError) as exc:
        raise VexmError(f"unreadable: {exc}", source=str(path), fix="give a run folder written by vexm run") from None
    events = []
    for n, line in enumerate(text.splitlines(), 1):
        if not line.strip():
            continue
        try:
            event = json.loads(line)
        except json.JSONDecodeError as exc:
            raise VexmError(f"not a JSON line ({exc.msg})", source=str(path), line=n,
                            fix="delete or repair that line (a run killed while writing leaves a cut last line)") from None
        except (ValueError, RecursionError):  # a number of thousands of digits, or nesting past Python's stack
            raise VexmError("not a JSON line this reader can hold (a huge number or deep nesting)", source=str(path), line=n,
                            fix=FIX) from None
        why = _problem(event)
        if why:
            raise VexmError(why, source=str(path), line=n, fix=FIX)
        events.append((n, event))
    return path, events


def load_events(folder: str | Path) -> list[dict[str, Any]]:
    """Every event of ``folder/events.jsonl``, each an object with a finite numeric ``t`` and an ``event`` name."""
    return [e for _, e in load_numbered(folder)[1]]


# The footer's counts, in this order. The live view and the replay both count them from the
# events (count_event), so the two footers of one run always agree.
FOOTER = ("actions", "checks", "failures", "searches", "replans", "faults")


def count_event(stats: Counter[str], event: dict[str, Any]) -> None:
    """Add one event to the footer's counts (each as the run summary counts it)."""
    kind = event["event"]
    if kind == "action_end":
        stats["actions"] += 1  # actions_executed: a cancelled action never ends
    elif kind == "check":
        stats["checks"] += 1
        stats["failures"] += not event.get("holds", True)
    elif kind == "search_start":
        stats["searches"] += 1
    elif kind == "replan":
        stats["replans"] += 1
    elif kind == "fault" and event.get("effective", True):
        stats["faults"] += 1  # faults_injected: a fault without effect is not counted

def _problem(event: Any) -> str | None:
    if not isinstance(event, dict):
        return f"not an event: {jsonshape.shown(event)} is no JSON object (expected one with a numeric 't' and an 'event' name)"
    why = jsonshape.problem(event, _EVERY)
    if why:
        return f"not an event: an object {why}"
    if abs(event["t"]) > MAX_T:
        return f"an event whose t is {event['t']:.3g}: not the seconds since its run started"
    kind = event["event"]
    named = f"{'an' if kind[:1] in 'aeiou' else 'a'} {kind} event"
    if kind == "check" and "atoms" in event and "loss" in event and not _numbers(event["atoms"], event["loss"]):
        return f"{named} whose atoms or loss are not numbers"
    why = jsonshape.problem(event, REQUIRED.get(kind, {}), {**_TICK, **OPTIONAL.get(kind, {})})
    return f"{named} {why}" if why else None


def _numbers(atoms, loss) -> bool:
    return isinstance(atoms, dict) and all(NUMBER(p) for p in atoms.values()) and NUMBER(loss)
