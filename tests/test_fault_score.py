"""The faults' fate scored from a run's events alone (vexm_bt.fault_tally): detection by the first failing check
after a fault, false alarms, faults without effect, recovery when the plan the fault hit then succeeds."""

from __future__ import annotations

import json

from vexm_bt.fault_tally import log_faults, score_faults
from vexm_bt.records import FaultRecord
from vexm_bt.runlog import RunLog

GRASP = "grasp(robot, robothand, cup, table)"
APPROACH = "approach(robot, door, table)"


def fault(id_, plan=0, step=GRASP, effective=True, kind="grasp_slip"):
    return {"t": 0.0, "event": "fault", "id": id_, "kind": kind, "step": step, "changed": ["-(holding robot cup)"],
            "effective": effective, "plan": plan, "detected": False, "recovered": False, "tick": 3}


def check(holds, phase="post", plan=0, step=GRASP):
    return {"t": 0.0, "event": "check", "plan": plan, "step": step if phase != "goal" else "goal", "phase": phase,
            "atoms": {}, "loss": 0.0 if holds else 1.0, "holds": holds}


def fate(score):
    return {f["id"]: (f["detected"], f["recovered"]) for f in score.faults}


def test_a_fault_is_detected_by_the_first_failing_check_after_it():
    before, held, caught, again = check(False, "pre"), check(True, "pre"), check(False), check(False, "pre")
    score = score_faults([before, fault(0), held, caught, again])
    assert fate(score) == {0: (True, False)}
    # the failing check before the fault explains nothing; the one after it catches it; the next one is a false alarm
    assert [(c, ids) for c, ids in score.detections] == [(before, []), (caught, [0]), (again, [])]
    assert score.false_alarms == 2


def test_a_failing_check_with_no_fault_is_a_false_alarm():
    score = score_faults([check(True, "pre"), check(False), check(True, "goal")])
    assert score.faults == [] and score.false_alarms == 1
    assert score.summary()["faults_injected"] == score.summary()["faults_detected"] == 0


def test_a_fault_without_effect_is_counted_apart_and_keeps_its_id():
    score = score_faults([fault(0, effective=False), check(False), fault(1), check(False), check(True, "goal")])
    assert score.without_effect == 1 and [f["id"] for f in score.faults] == [1]
    assert fate(score) == {1: (True, True)}
    assert score.false_alarms == 1  # the check after the fault without effect: nothing explains it


def test_recovery_is_the_plan_the_fault_hit_succeeding_after_its_detection():
    events = [fault(0, plan=1), check(True, "goal", plan=1),  # its plan's goal held before any check caught it
              check(True, "goal", plan=2), check(False, "goal", plan=1),  # another plan's goal; then it is caught
              check(True, "goal", plan=2)]  # still another plan's
    assert fate(score_faults(events)) == {0: (True, False)}
    assert fate(score_faults(events + [check(True, "goal", plan=1)])) == {0: (True, True)}
    # a plan's post-check that holds is no success of the plan
    assert fate(score_faults(events + [check(True, "post", plan=1)])) == {0: (True, False)}


def test_two_faults_in_one_plan_are_detected_and_recovered_together():
    approach = check(False, step=APPROACH)
    events = [fault(0, step=APPROACH, kind="base_short"), fault(1), approach, check(True, "goal")]
    score = score_faults(events)
    assert score.detections == [(approach, [0, 1])] and score.false_alarms == 0
    assert fate(score) == {0: (True, True), 1: (True, True)}
    # a fault of another plan caught by the same check is detected, not recovered by this plan's success
    score = score_faults([fault(0), fault(1, plan=3), approach, check(True, "goal")])
    assert fate(score) == {0: (True, True), 1: (True, False)}


def test_the_summary_fields_and_each_faults_entry_are_as_the_run_summary_writes_them():
    score = score_faults([fault(0, effective=False), fault(1), check(False), check(True, "goal"), fault(2, plan=1)])
    summary = score.summary()
    assert list(summary) == ["faults_injected", "faults_detected", "faults_recovered", "faults_without_effect", "false_alarms",
                             "faults"]
    assert [summary[k] for k in list(summary)[:5]] == [2, 1, 1, 1, 0]
    assert summary["faults"][0] == {"id": 1, "kind": "grasp_slip", "step": GRASP, "changed": ["-(holding robot cup)"],
                                    "effective": True, "plan": 0, "detected": True, "recovered": True}
    assert list(summary["faults"][0]) == ["id", "kind", "step", "changed", "effective", "plan", "detected", "recovered"]


def test_an_older_logs_scoring_fields_are_not_read():
    # a log from before: each failing check named the faults it detected, and a recovered event followed a success
    old = [fault(0), {**check(False), "faults": []}, {"t": 0.0, "event": "recovered", "fault": 0, "step": GRASP}]
    assert fate(score_faults(old)) == {0: (True, False)} and score_faults(old).false_alarms == 0


def test_log_faults_numbers_every_fault_logged(tmp_path):
    log = RunLog(tmp_path / "run")
    slip = FaultRecord("grasp_slip", GRASP, ["-(holding robot cup)"], True)
    log_faults(log, [FaultRecord("noop", APPROACH, [], False), slip], plan_id=2)
    log_faults(log, [slip], plan_id=3)
    log.close()
    events = [json.loads(line) for line in (tmp_path / "run" / "events.jsonl").read_text().splitlines()]
    assert [(e["id"], e["plan"], e["effective"]) for e in events] == [(0, 2, False), (1, 2, True), (2, 3, True)]
    assert list(events[1]) == ["t", "event", "id", "kind", "step", "changed", "effective", "plan", "detected", "recovered"]
    assert log.written == events and [f["id"] for f in score_faults(events).faults] == [1, 2]
