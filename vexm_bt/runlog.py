"""The run folder: a JSONL event log flushed as written, and summary.json at the end."""

from __future__ import annotations

import json
import os
import time
from collections import Counter, deque
from pathlib import Path
from typing import Any

from vexm_bt.errors import VexmError
from vexm_bt.eventlog import count_event


class RunLog:
    """Appends one JSON event per line; keeps the recent ones for the terminal view."""

    def __init__(self, folder: str | Path | None, recent: int = 12):
        self.folder = Path(folder) if folder else None
        self.started = time.time()
        self.recent: deque[dict[str, Any]] = deque(maxlen=recent)
        self.written: list[dict[str, Any]] = []  # this run's events, for its summary (a reused folder's file holds others too)
        self.counts: dict[str, int] = {}
        self.listeners: list = []  # callables given each event as it is written (the plain view)
        self.tally: Counter[str] = Counter()  # the live view's footer, counted as the replay counts
        self.tick: int | None = None  # the executive's tick now: each event records it, so a replay counts ticks as the run did
        self._file = None
        if self.folder is not None:
            try:
                self.folder.mkdir(parents=True, exist_ok=True)
                self._file = open(self.folder / "events.jsonl", "a", encoding="utf-8")
            except OSError as exc:
                raise VexmError(
                    f"cannot write the run folder: {exc.strerror}", source=str(self.folder), fix="choose a writable --log folder"
                ) from None

    def event(self, name: str, /, **fields: Any) -> dict[str, Any]:
        record = {"t": round(time.time() - self.started, 4), "event": name, **fields}
        if self.tick is not None:
            record["tick"] = self.tick
        self.recent.append(record)
        self.written.append(record)
        counts = self.counts
        counts[name] = counts.get(name, 0) + 1
        count_event(self.tally, record)
        if self._file is not None:
            self._file.write(json.dumps(record, default=_plain) + "\n")
            self._file.flush()  # a crash or Ctrl-C must not lose what happened
        for listener in self.listeners:
            listener(record)
        return record

    def write_summary(self, summary: dict[str, Any]) -> None:
        if self.folder is None:
            return
        path = self.folder / "summary.json"
        tmp = path.with_suffix(".json.tmp")
        tmp.write_text(json.dumps(summary, indent=2, default=_plain))
        os.replace(tmp, path)  # never a half-written summary

    def close(self) -> None:
        if self._file is not None:
            self._file.close()
            self._file = None


def _plain(value: Any) -> Any:
    """numpy scalars and arrays as JSON numbers and lists; anything else as its string."""
    if hasattr(value, "tolist"):
        return value.tolist()
    return str(value)


def read_events(folder: str | Path) -> list[dict[str, Any]]:
    path = Path(folder) / "events.jsonl"
    if not path.is_file():
        raise VexmError("no events.jsonl here", source=str(folder), fix="give a run folder written by vexm run --log")
    return [json.loads(line) for line in path.read_text().splitlines() if line.strip()]
