"""The faults a robot's backend injects (``vexm sim serve --faults``), read so that a robot run is scored as a sim run.

A backend that injects faults says so in each truth message (``faults``: its topic, how many
records it has published, whether one may still come of what just happened; see
:mod:`vexm_bt.robot.truth`) and publishes one JSON record per fault on that topic
(``{"fault", "step", "changed", "effective", "seq", ...}``, docs/robot-map.md). :class:`FaultFeed`
keeps the records as :class:`~vexm_bt.worlds.base.FaultRecord`; the run takes them at the end of
each action, as it takes the sim world's, and scores them with the same code
(:meth:`vexm_bt.runtime.Runtime.collect_faults`).

A served fault comes out a little after the device event that caused it (a base motion counts as
ended 1 s after the wheels stop; a dropped item must come to rest first), so :class:`Settled`
holds an action open until the backend has nothing pending and every record it published is
here: its post-check then sees the fault's effect, and the fault belongs to that action.
"""

from __future__ import annotations

import json
import threading
import time

from vexm_bt.drivers.goals import GoalHandle, GoalStatus
from vexm_bt.records import FaultRecord
from vexm_bt.robot.truth import TruthFeed, TruthSnapshot

SETTLE_TIMEOUT = 30.0  # s an action waits for its faults (a dropped item settles within 6 s of sim time; the sim may lag)
LATE = 1.0  # s after which a truth message counts as made after the action ended, whatever the backend's clock says


def parse_fault(data: str) -> tuple[int | None, FaultRecord]:
    """One record's ``data`` -> (its sequence number, or None, and the record); ValueError naming what is wrong."""
    try:
        doc = json.loads(data)
    except (TypeError, ValueError) as exc:
        raise ValueError(f"not JSON ({exc})") from None
    if not isinstance(doc, dict):
        raise ValueError("not a JSON object")
    kind, step, changed, effective = (doc.get(k) for k in ("fault", "step", "changed", "effective"))
    if not isinstance(kind, str) or not kind or not isinstance(step, str) or not isinstance(effective, bool):
        raise ValueError("a fault record needs 'fault', 'step' and a boolean 'effective'")
    if not isinstance(changed, list) or not all(isinstance(c, str) for c in changed):
        raise ValueError("'changed' must be a list of atoms")
    seq = doc.get("seq")
    return (seq if isinstance(seq, int) and not isinstance(seq, bool) else None), \
        FaultRecord(kind=kind, step=step, changed=list(changed), effective=effective)


class FaultFeed:
    """The records of a backend's fault topic, kept until taken (thread-safe: they arrive on the topic's thread)."""

    def __init__(self, topic: str, spec: str = "", published: int = 0):
        self.topic, self.spec = topic, spec
        self.seen = published  # the newest sequence number here: those before the run are not its faults
        self.bad_messages = 0
        self.last_error = ""
        self._records: list[FaultRecord] = []
        self._lock = threading.Lock()

    @classmethod
    def attach(cls, truth: TruthFeed | None) -> FaultFeed | None:
        """The feed of the faults ``truth``'s backend injects; None where it tells of none (a real robot)."""
        snap = truth.latest() if truth is not None else None
        status = snap.faults if snap is not None else None
        if status is None:
            return None
        feed = cls(status.topic, status.spec, status.published)
        return feed if truth.subscribe(status.topic, feed.on_message) else None

    def on_message(self, data: str) -> None:
        try:
            seq, record = parse_fault(data)
        except ValueError as exc:
            self.bad_messages += 1
            self.last_error = str(exc)
            return
        with self._lock:
            self._records.append(record)
            self.seen = seq if seq is not None else self.seen + 1

    def take(self) -> list[FaultRecord]:
        """The records that came since the last call."""
        with self._lock:
            out, self._records = self._records, []
        return out

    def caught_up(self, snap: TruthSnapshot | None) -> bool:
        """Whether ``snap``'s backend has nothing pending and every record it published is here."""
        status = snap.faults if snap is not None else None
        return status is None or (not status.pending and self.seen >= status.published)


class Settled(GoalHandle):
    """``inner`` (a skill), then RUNNING until a truth message made after it ended shows its faults are all here."""

    def __init__(self, inner: GoalHandle, feed: FaultFeed, truth: TruthFeed, timeout: float = SETTLE_TIMEOUT):
        super().__init__(inner.name)
        self.inner, self.feed, self.truth, self.timeout = inner, feed, truth, timeout
        self.ended: tuple[float, float] | None = None  # (time.time(), time.monotonic()) when inner ended

    @property
    def feedback(self) -> str:
        if self.ended is None:
            return getattr(self.inner, "feedback", self.inner.name)
        return f"{self.inner.name}: waiting for the backend's faults"

    def _poll(self) -> None:
        if self.ended is None:
            if not self.inner.poll().done:
                return
            self.ended = (time.time(), time.monotonic())
        wall, mono = self.ended
        snap = self.truth.latest()
        # the served backend stamps with this machine's clock; LATE covers one whose clock differs
        fresh = snap is not None and (snap.stamp >= wall or snap.received >= mono + LATE)
        if (fresh and self.feed.caught_up(snap)) or time.monotonic() - mono > self.timeout:
            self._finish_as_inner()

    def _finish_as_inner(self) -> None:
        status = self.inner.status
        if status is GoalStatus.SUCCEEDED:
            self.succeed()
        else:
            self._finish(status, self.inner.reason)

    def _cancel(self) -> None:
        self.inner.cancel()
