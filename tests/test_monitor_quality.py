"""Monitoring as failure detection, by hand: each cell of the confusion matrix, localisation, latency, bad input."""

from __future__ import annotations

import pytest

from vexm_bt.errors import VexmError
from vexm_bt.report import format_table
from vexm_bt.report.monitor import monitor_tables
from vexm_bt.report.quality import failing_atoms, score_run, summarise

APPROACH = "approach(robot, door, table)"
GRASP = "grasp(robot, robothand, cup, table)"
OPEN = "open(robot, robothand, toolbox)"
DISPOSE = "dispose(robot, robothand, cup, toolbox)"


def ev(name, t=0.0, **fields):
    return {"t": t, "event": name, **fields}


def check(step, phase, atoms, holds, t=0.0, plan=0):
    return ev("check", t, plan=plan, step=step, phase=phase, atoms=atoms, loss=0.0 if holds else 1.0, holds=holds)


def fault(step, changed, t=0.0, kind="grasp_slip", effective=True, plan=0):
    return ev("fault", t, kind=kind, step=step, changed=changed, effective=effective, **({} if plan is None else {"plan": plan}))


def act(step, changed=None, status="succeeded", t=0.0, plan=0, **kw):
    """action_start, a fault when ``changed`` is given, action_end."""
    out = [ev("action_start", t, plan=plan, step=step)]
    if changed is not None:
        out.append(fault(step, changed, t, plan=plan, **kw))
    return out + [ev("action_end", t, plan=plan, step=step, status=status)]


HOLDING = {"(holding robot cup)": 1.0, "(not (free robot robothand))": 0.0}
DROPPED = {"(holding robot cup)": 0.0, "(not (free robot robothand))": 1.0}
SLIP = ["-(holding robot cup)", "+(free robot robothand)", "+(on cup floor)"]


def test_failing_atoms_reads_negated_literals_as_one_minus_p():
    assert failing_atoms(HOLDING) == set()
    assert failing_atoms(DROPPED) == {"(holding robot cup)", "(free robot robothand)"}
    assert failing_atoms({"(on cup table)": 0.49, "(not (on cup floor))": 0.5}) == {"(on cup table)"}  # 1 - 0.5 holds


def test_each_cell_of_the_confusion_matrix():
    events = [
        *act(APPROACH), check(APPROACH, "post", {"(closeto robot table)": 1.0}, True),  # TN
        *act(GRASP, SLIP, t=1.0), check(GRASP, "post", DROPPED, False, t=1.5),  # TP, localised
        *act(OPEN), check(OPEN, "post", {"(clear toolbox)": 0.0}, False, t=2.0),  # FP: nothing hit open
        *act(GRASP, ["-(on cup table)"], t=3.0), check(GRASP, "post", HOLDING, True, t=3.1),  # FN ...
        check(DISPOSE, "pre", {"(closeto robot toolbox)": 1.0}, True, t=3.2),
        check(DISPOSE, "pre", {"(holding robot cup)": 0.0}, False, t=4.0),  # ... caught two checks later
    ]
    score = score_run(events)
    assert (score.tp, score.fp, score.fn, score.tn) == (1, 1, 1, 1)
    assert score.localised == 1 and score.fp_after_missed_fault == 0
    slip, missed = score.faults
    assert (slip.post, slip.localised, slip.detected_by, slip.latency_checks, slip.latency_s) == ("failed", True, "post", 0, 0.5)
    assert (missed.post, missed.localised, missed.detected_by, missed.latency_checks, missed.latency_s) == ("held", False, "pre", 2, 1.0)

    block = summarise({"run": score})
    assert block["confusion"] == {"tp": 1, "fp": 1, "fn": 1, "tn": 1} and block["post_checks"] == 4
    assert block["accuracy"] == 0.5 and block["precision"] == 0.5 and block["recall"] == 0.5
    assert block["false_positive_rate"] == 0.5 and block["balanced_accuracy"] == 0.5
    assert block["localisation"] == {"localised": 1, "true_positives": 1, "share": 1.0}
    assert block["faults"] == {"effective": 2, "post_checked": 2, "caught_at_post": 1, "localised": 1, "detected": 2, "without_effect": 0}
    assert block["latency"]["checks"] == {"median": 1.0, "max": 2, "mean": 1.0}
    assert block["latency"]["seconds"]["median"] == 0.75 and block["latency"]["seconds"]["max"] == 1.0
    assert block["per_run"] == {"run": {"tp": 1, "fp": 1, "fn": 1, "tn": 1}}


def test_a_true_positive_on_an_atom_the_fault_did_not_change_is_not_localised():
    events = [*act(GRASP, ["+(on cup floor)"]), check(GRASP, "post", {"(holding robot cup)": 1.0, "(on cup table)": 0.0}, False)]
    score = score_run(events)
    assert (score.tp, score.localised) == (1, 0)
    assert summarise({"r": score})["localisation"]["share"] == 0.0


def test_a_fault_without_effect_is_no_failure_and_a_failed_check_then_is_a_false_alarm():
    events = [*act(GRASP, SLIP, effective=False), check(GRASP, "post", DROPPED, False)]
    score = score_run(events)
    assert (score.tp, score.fp, score.without_effect, score.faults) == (0, 1, 1, [])
    block = summarise({"r": score})
    assert block["recall"] is None and block["balanced_accuracy"] is None and block["faults"]["without_effect"] == 1


def test_a_false_positive_that_catches_an_earlier_missed_fault_is_told_apart():
    events = [*act(GRASP, SLIP, t=1.0), check(GRASP, "post", HOLDING, True, t=1.1),  # FN
              *act(DISPOSE), check(DISPOSE, "post", {"(inside cup toolbox)": 0.0}, False, t=2.0),  # FP, but the cup was dropped
              *act(OPEN), check(OPEN, "post", {"(clear toolbox)": 0.0}, False, t=3.0)]  # FP, nothing pending: a false alarm
    score = score_run(events)
    assert (score.fn, score.fp, score.fp_after_missed_fault) == (1, 2, 1)
    assert (score.faults[0].detected_by, score.faults[0].latency_checks, score.faults[0].latency_s) == ("post", 1, 1.0)


def test_a_fault_on_a_failed_action_has_no_post_check_and_the_retry_is_not_hit():
    events = [*act(GRASP, SLIP, status="failed", t=1.0), ev("replan", plan=0, goal=[], steps=[GRASP]),
              *act(GRASP, t=2.0), check(GRASP, "post", HOLDING, True, t=2.1),  # the retry: TN
              check("goal", "goal", {"(holding robot cup)": 0.0}, False, t=2.5)]
    score = score_run(events)
    assert (score.tp, score.fp, score.fn, score.tn) == (0, 0, 0, 1)
    (f,) = score.faults
    assert (f.post, f.detected_by, f.latency_checks, f.latency_s) == (None, "goal", 1, 1.5)
    assert summarise({"r": score})["faults"]["post_checked"] == 0


def test_an_undetected_fault_has_no_latency():
    score = score_run([*act(GRASP, SLIP), check(GRASP, "post", HOLDING, True), check("goal", "goal", HOLDING, True)])
    block = summarise({"r": score})
    assert block["faults"]["detected"] == 0 and block["latency"]["detected"] == 0
    assert block["latency"]["checks"]["median"] is None and block["per_kind"]["grasp_slip"]["effective"] == 1


def test_faults_hit_their_own_plan_and_step_or_without_a_plan_the_newest_execution_of_the_step():
    two = [ev("action_start", plan=0, step=GRASP), ev("action_start", plan=1, step=GRASP)]  # the same step open in two plans
    posts = [check(GRASP, "post", HOLDING, True, plan=0), check(GRASP, "post", HOLDING, True, plan=1)]
    for plan in (0, 1, None):
        score = score_run([*two, fault(GRASP, SLIP, plan=plan), *posts])
        assert (score.fn, score.tn) == (1, 1)
        hit = 1 if plan is None else plan  # no plan given (a robot's record): the newest execution of the step
        assert score_run([*two, fault(GRASP, SLIP, plan=plan), posts[hit]]).fn == 1
        assert score_run([*two, fault(GRASP, SLIP, plan=plan), posts[1 - hit]]).tn == 1


def test_per_kind_counts_and_latency():
    one = score_run([*act(GRASP, SLIP, t=0.0), check(GRASP, "post", DROPPED, False, t=0.2)])
    two = score_run([*act(OPEN, ["-(clear toolbox)"], kind="lid_stuck", t=0.0), check(OPEN, "post", {"(clear toolbox)": 1.0}, True),
                     check(OPEN, "pre", {"(clear toolbox)": 0.0}, False, t=0.9)])
    block = summarise({"a": one, "b": two})
    assert block["per_kind"]["grasp_slip"]["caught_at_post"] == 1 and block["per_kind"]["lid_stuck"]["caught_at_post"] == 0
    assert block["per_kind"]["lid_stuck"]["latency"]["seconds"]["max"] == 0.9
    assert block["per_run"]["b"] == {"tp": 0, "fp": 0, "fn": 1, "tn": 0}


def test_a_fault_event_without_its_fields_is_one_error():
    bad = fault(GRASP, SLIP)
    bad["changed"] = "(on cup floor)"
    with pytest.raises(VexmError, match="changed") as caught:
        score_run([ev("plan", plan=0, goal=[], steps=[]), bad], source="run/events.jsonl", lines=[1, 3])
    assert caught.value.render().startswith("run/events.jsonl:3: ")
    del bad["step"]
    with pytest.raises(VexmError, match="without step"):
        score_run([bad])


def test_the_tables_show_the_block():
    score = score_run([*act(GRASP, SLIP), check(GRASP, "post", DROPPED, False), *act(OPEN), check(OPEN, "post", {"(clear toolbox)": 1.0}, True)])
    confusion, detection, kinds = monitor_tables(summarise({"r": score}))
    text = format_table(confusion).splitlines()
    assert text[2].split() == ["fails", "1", "0", "1"] and text[3].split() == ["holds", "0", "1", "1"]
    assert text[4].split() == ["all", "1", "1", "2"]
    rows = {r["measure"]: r for r in detection.rows}
    assert rows["accuracy"]["value"] == 1.0 and rows["localised"]["value"] == "1/1" and rows["latency_checks"]["max"] == 0
    assert [r["kind"] for r in kinds.rows] == ["grasp_slip"]


def test_post_checks_are_also_scored_against_the_truth_where_they_tell_it():
    """A grasp that closed on nothing with no fault injected is a false positive against the faults and a true one
    against the truth; a check that missed a fault's effect the truth has is a false negative in both."""
    told = lambda step, atoms, holds, truth, t: {**check(step, "post", atoms, holds, t=t), "truth": truth}  # noqa: E731
    events = [
        *act(APPROACH), told(APPROACH, {"(closeto robot table)": 1.0}, True, True, 0.5),  # TN, TN
        *act(GRASP, t=1.0), told(GRASP, DROPPED, False, False, 1.5),  # FP against faults, TP against the truth
        *act(GRASP, SLIP, t=2.0), told(GRASP, HOLDING, True, False, 2.5),  # FN, FN
        *act(OPEN, t=3.0), told(OPEN, {"(clear toolbox)": 0.0}, False, True, 3.5),  # FP, FP: it really opened
        *act(GRASP, t=4.0), check(GRASP, "post", HOLDING, True, t=4.5),  # no truth told: left out of that count
    ]
    score = score_run(events)
    assert (score.tp, score.fp, score.fn, score.tn) == (0, 2, 1, 2)
    assert score.against_truth == {"tp": 1, "fp": 1, "fn": 1, "tn": 1}
    block = summarise({"r": score})["against_truth"]
    assert block["post_checks"] == 4 and block["accuracy"] == 0.5 and block["precision"] == 0.5 and block["recall"] == 0.5
    assert [t.key for t in monitor_tables(summarise({"r": score}))][-1] == "monitor_truth"
    assert summarise({"r": score_run(events[-3:])})["against_truth"] is None  # nothing told: no block, no table
    assert [t.key for t in monitor_tables(summarise({"r": score_run(events[-3:])}))][-1] != "monitor_truth"
