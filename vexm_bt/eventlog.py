"""Reading a run folder's events.jsonl strictly: a bad line is one error naming the file and the line.

The writer is :class:`vexm_bt.runlog.RunLog`; the readers are ``vexm replay`` and ``vexm report``.
"""

from __future__ import annotations

import json
from pathlib import Path
from typing import Any

from vexm_bt.errors import VexmError

# the fields a reader relies on, per event kind (the rest are read with defaults)
REQUIRED = {"check": ("plan", "step", "phase", "atoms", "holds", "loss"), "action_start": ("plan", "step"),
            "action_end": ("plan", "step", "status"), "plan": ("plan", "goal", "steps"), "replan": ("plan", "goal", "steps")}


def load_events(folder: str | Path) -> list[dict[str, Any]]:
    """Every event of ``folder/events.jsonl``, each an object with a numeric ``t`` and an ``event`` name."""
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
        if not isinstance(event, dict) or not isinstance(event.get("event"), str) or not isinstance(event.get("t"), (int, float)):
            raise VexmError("not an event: expected an object with a numeric 't' and an 'event' name", source=str(path), line=n,
                            fix="delete or repair that line")
        missing = [k for k in REQUIRED.get(event["event"], ()) if k not in event]
        if missing:
            raise VexmError(f"a {event['event']} event without {', '.join(missing)}", source=str(path), line=n,
                            fix="delete or repair that line")
        if event["event"] == "check" and not _numbers(event["atoms"], event["loss"]):
            raise VexmError("a check event whose atoms or loss are not numbers", source=str(path), line=n,
                            fix="delete or repair that line")
        events.append(event)
    return events


def _numbers(atoms, loss) -> bool:
    number = (int, float)
    return isinstance(atoms, dict) and all(isinstance(p, number) for p in atoms.values()) and isinstance(loss, number)
