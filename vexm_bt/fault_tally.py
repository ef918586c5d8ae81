"""The run's injected faults and their fate: logged as the world reports them, marked detected when a check fails
and recovered when the plan they hit succeeds; failed checks no fault explains are false alarms.

This is the live tally that a run's summary counts (``faults_injected``/``detected``/``recovered``,
``false_alarms``). The report scores the monitor apart, from the run log alone
(:mod:`vexm_bt.report.monitor`: confusion, localisation, latency).
"""

from __future__ import annotations

from typing import Any

from vexm_bt.runlog import RunLog


class FaultTally:
    def __init__(self, log: RunLog):
        self.log = log
        self.faults: list[dict[str, Any]] = []  # every effective injected fault, with its fate
        self.without_effect = 0  # faults injected that changed nothing
        self.false_alarms = 0  # failed checks while every fault was already detected

    def collect(self, records, plan_id: int) -> None:
        """Log the fault records the world drained after an action (of plan ``plan_id``)."""
        for record in records:
            # every fault logged gets its own id, with effect or without
            fault_id = len(self.faults) + self.without_effect
            entry = {"id": fault_id, **record.to_json(), "plan": plan_id, "detected": False, "recovered": False}
            self.log.event("fault", **entry)
            if record.effective:
                self.faults.append(entry)
            else:
                self.without_effect += 1

    def note_detection(self) -> list[int]:
        """A check failed: every fault not yet detected counts as detected by it (their ids; none: a false alarm)."""
        hit = [f["id"] for f in self.faults if not f["detected"]]
        for f in self.faults:
            f["detected"] = True
        if not hit:
            self.false_alarms += 1
        return hit

    def note_plan_success(self, plan_id: int) -> None:
        """The plan ``plan_id`` succeeded: the faults it detected are recovered."""
        for f in self.faults:
            if f["plan"] == plan_id and f["detected"] and not f["recovered"]:
                f["recovered"] = True
                self.log.event("recovered", fault=f["id"], step=f["step"])
