"""The injected faults: logged as the world reports them, and their fate read back from a run's events.

The tree only records: :func:`log_faults` writes each fault record the world drained after an action
as a ``fault`` event, and a check logs its verdict. :func:`score_faults` reads the fate from the
events alone, for the run's summary (``faults_injected``/``detected``/``recovered``,
``faults_without_effect``, ``false_alarms``, ``faults``) and the report's false alarms:

- a failing check (any phase) detects every effective fault logged before it and not yet detected;
  a failing check with none is a false alarm;
- a fault is recovered when the plan it hit succeeds after its detection. A plan node succeeds
  exactly when its goal check holds (the check is its last child, and its recovery branch always
  fails), so the marker is a ``check`` event of phase ``goal`` that holds, with the plan's id. A
  check written in a tree outside any plan also logs phase ``goal``, but under a plan id of its own
  that no action, hence no fault, carries.

The report scores the monitor apart, from the same log (:mod:`vexm_bt.report.quality`: confusion,
localisation, latency).
"""

from __future__ import annotations

import dataclasses
from collections.abc import Iterable
from typing import Any

from vexm_bt.records import FaultRecord
from vexm_bt.runlog import RunLog

_NOT_RECORDED = ("t", "event", "tick")  # what the log adds to a fault's entry


def log_faults(log: RunLog, records: Iterable[FaultRecord], plan_id: int) -> None:
    """Log the fault records the world drained after an action of plan ``plan_id``, each with its own id
    (the faults logged before it, with effect or without)."""
    for record in records:
        # detected/recovered: always false here, kept so the event's fields stay as they were
        log.event("fault", id=log.counts.get("fault", 0), **record.to_json(), plan=plan_id, detected=False, recovered=False)


@dataclasses.dataclass
class FaultScore:
    """The fate of a run's faults, from its events."""

    faults: list[dict[str, Any]] = dataclasses.field(default_factory=list)  # effective ones, with detected/recovered
    without_effect: int = 0  # fault events with effective: false
    false_alarms: int = 0  # failing checks while every fault was already detected
    detections: list[tuple[dict[str, Any], list[int]]] = dataclasses.field(default_factory=list)  # each failing check, the ids it detected

    def summary(self) -> dict[str, Any]:
        """The run summary's fault fields."""
        return {
            "faults_injected": len(self.faults),
            "faults_detected": sum(f["detected"] for f in self.faults),
            "faults_recovered": sum(f["recovered"] for f in self.faults),
            "faults_without_effect": self.without_effect,
            "false_alarms": self.false_alarms,
            "faults": self.faults,
        }


def score_faults(events: Iterable[dict[str, Any]]) -> FaultScore:
    """Score a run's events (in log order); ``fault`` and ``check`` events are read, the rest skipped."""
    score = FaultScore()
    for e in events:
        kind = e.get("event")
        if kind == "fault":
            if not e.get("effective", True):
                score.without_effect += 1
                continue
            entry = {k: v for k, v in e.items() if k not in _NOT_RECORDED}
            entry.setdefault("id", len(score.faults) + score.without_effect)  # as log_faults numbers them
            entry["detected"] = entry["recovered"] = False
            score.faults.append(entry)
        elif kind == "check" and not e.get("holds", True):
            hit = [f["id"] for f in score.faults if not f["detected"]]
            for f in score.faults:
                f["detected"] = True
            score.false_alarms += not hit
            score.detections.append((e, hit))
        elif kind == "check" and e.get("phase") == "goal":  # it holds: its plan succeeded
            for f in score.faults:
                if f.get("plan") == e.get("plan") and f["detected"]:
                    f["recovered"] = True
    return score
