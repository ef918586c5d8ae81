"""Monitoring measured as failure detection: a run's post-checks scored against the faults it injected.

Read from a run's events (``fault`` and ``check`` events, :mod:`vexm_bt.eventlog`), never inside
a check: the run only logs what happened, the scoring is the report's.

- An *execution* of a step opens at its ``action_start``; the ``fault`` events logged for that
  (plan, step) before its post-check *hit* it. The action *really failed* when an effective fault
  hit it (``effective: false`` left the world as the nominal action would have: no failure).
- Each post-check is one verdict on "the action failed": it fails on a hit execution = TP; fails
  on one not hit = FP; holds on a hit one = FN (missed there, perhaps caught later); holds on one
  not hit = TN. ``fp_after_missed_fault`` counts the FPs that were the first failing check after a
  fault still undetected: wrong about their own step, right that something had gone wrong.
- *Localised*: a TP whose failing literals (holding with a probability under 0.5) name an atom
  one of its faults changed.
- *Against the truth* (where the world knows it, the simulator's: a post-check event carries ``truth``,
  whether its literals really held): the same verdicts scored against whether the action's effects
  really hold, so that an action that failed on its own (a grasp that closed on nothing, no fault
  injected) counts as failed, and a fault whose effect the next check could not see yet does not.
- A fault is *detected* by the first failing check of any phase (pre, post, goal) logged after it,
  the summary's rule (:func:`vexm_bt.fault_tally.score_faults`); its latency is the checks that held
  in between (0: caught by the very next check) and the seconds from the fault event's ``t`` to
  that check's.
"""

from __future__ import annotations

import dataclasses
import statistics
from collections import defaultdict
from typing import Any

from vexm_bt import jsonshape
from vexm_bt.atoms import parse_literal
from vexm_bt.errors import VexmError
from vexm_bt.jsonshape import INT, STR, STRS

THRESHOLD = 0.5  # Budgets.threshold: the check event does not log it, and no option changes it
FAULT = {"kind": STR, "step": STR, "changed": STRS}  # what this reader needs of a fault event (eventlog checks t, effective)
FAULT_OPTIONAL = {"plan": INT}
COUNTS = ("tp", "fp", "fn", "tn")


@dataclasses.dataclass
class Fault:
    kind: str
    changed: frozenset[str]  # atoms, without their +/- sign
    t: float
    post: str | None = None  # "failed" / "held": the verdict of its execution's post-check; None: none came
    localised: bool = False
    detected_by: str | None = None  # the phase of the check that caught it
    latency_checks: int = 0  # checks that held after it (final once detected)
    latency_s: float | None = None


@dataclasses.dataclass
class RunScore:
    tp: int = 0
    fp: int = 0
    fn: int = 0
    tn: int = 0
    fp_after_missed_fault: int = 0
    localised: int = 0  # TP checks
    without_effect: int = 0  # fault events with effective: false
    faults: list[Fault] = dataclasses.field(default_factory=list)  # the effective ones, in log order
    against_truth: dict[str, int] = dataclasses.field(default_factory=lambda: dict.fromkeys(COUNTS, 0))  # post-checks that carry truth


def atom_text(text: str) -> str | None:
    """``+(on x floor)``, ``(not (on x floor))`` -> ``(on x floor)``; None for text that is no literal."""
    try:
        return str(parse_literal(text.lstrip("+-")).atom)
    except VexmError:
        return None  # such an atom matches nothing


def failing_atoms(atoms: dict[str, float]) -> set[str]:
    """The atoms of a check's literals that did not hold (a negated literal holds with 1 - P)."""
    out = set()
    for text, p in atoms.items():
        negated = text.replace(" ", "").startswith("(not(")
        if (1.0 - p if negated else p) < THRESHOLD:
            atom = atom_text(text)
            if atom is not None:
                out.add(atom)
    return out


def score_run(events: list[dict[str, Any]], source: str | None = None, lines: list[int] | None = None) -> RunScore:
    """Score one run's post-checks and faults; a fault event without kind, step or changed is a VexmError
    naming ``source`` and the event's line (``lines[i]`` for ``events[i]``)."""
    score = RunScore()
    hits: dict[tuple[int | None, str], list[Fault]] = {}  # (plan, step) -> faults on its open execution, oldest first
    pending: list[Fault] = []  # effective faults no check has caught yet
    for i, e in enumerate(events):
        kind = e["event"]
        if kind == "action_start":
            key = (e["plan"], e["step"])
            hits.pop(key, None)  # an execution that failed got no post-check: its faults keep post None
            hits[key] = []  # re-inserted: the newest execution is last
        elif kind == "fault":
            why = jsonshape.problem(e, FAULT, FAULT_OPTIONAL)
            if why:
                raise VexmError(f"a fault event {why}", source=source, line=lines[i] if lines else None, fix="repair or delete that line")
            if not e.get("effective", True):
                score.without_effect += 1
                continue
            fault = Fault(e["kind"], frozenset(a for a in map(atom_text, e["changed"]) if a), float(e["t"]))
            score.faults.append(fault)
            pending.append(fault)
            opened = _execution(hits, e.get("plan"), e["step"])
            if opened is not None:
                opened.append(fault)
        elif kind == "check":
            failed = not e["holds"]
            if e["phase"] == "post":
                _verdict(score, hits.pop((e["plan"], e["step"]), []), failed, e["atoms"], bool(pending))
                if isinstance(e.get("truth"), bool):
                    really_failed = not e["truth"]
                    score.against_truth[("t" if failed == really_failed else "f") + ("p" if failed else "n")] += 1
            for fault in pending:
                if failed:
                    fault.detected_by, fault.latency_s = e["phase"], round(float(e["t"]) - fault.t, 4)
                else:
                    fault.latency_checks += 1
            if failed:
                pending = []
    return score


def _execution(hits, plan: int | None, step: str) -> list[Fault] | None:
    """The open execution a fault hit: its (plan, step), or without a plan the newest one of that step."""
    if plan is not None:
        return hits.get((plan, step))
    for (_, s), faults in reversed(hits.items()):
        if s == step:
            return faults
    return None


def _verdict(score: RunScore, hit: list[Fault], failed: bool, atoms: dict[str, float], missed_before: bool) -> None:
    if not hit:
        if failed:
            score.fp += 1
            score.fp_after_missed_fault += missed_before
        else:
            score.tn += 1
        return
    if not failed:
        score.fn += 1
        for fault in hit:
            fault.post = "held"
        return
    score.tp += 1
    wrong = failing_atoms(atoms)
    for fault in hit:
        fault.post, fault.localised = "failed", bool(wrong & fault.changed)
    score.localised += any(f.localised for f in hit)


def _ratio(a: int, b: int) -> float | None:
    return round(a / b, 4) if b else None


def _spread(values: list[float]) -> dict[str, float | None]:
    if not values:
        return {"median": None, "max": None, "mean": None}
    return {"median": round(statistics.median(values), 4), "max": round(max(values), 4), "mean": round(statistics.fmean(values), 4)}


def _latency(faults: list[Fault]) -> dict[str, Any]:
    caught = [f for f in faults if f.detected_by]
    return {"detected": len(caught), "checks": _spread([f.latency_checks for f in caught]),
            "seconds": _spread([f.latency_s for f in caught])}


def _fault_counts(faults: list[Fault]) -> dict[str, int]:
    return {"effective": len(faults), "post_checked": sum(f.post is not None for f in faults),
            "caught_at_post": sum(f.post == "failed" for f in faults), "localised": sum(f.localised for f in faults),
            "detected": sum(f.detected_by is not None for f in faults)}


def _against_truth(runs: dict[str, RunScore]) -> dict[str, Any] | None:
    """The post-checks' confusion against whether the action's effects really held (None: no check told the truth)."""
    c = {k: sum(r.against_truth[k] for r in runs.values()) for k in COUNTS}
    n = sum(c.values())
    if not n:
        return None
    return {"post_checks": n, "confusion": c, "accuracy": _ratio(c["tp"] + c["tn"], n),
            "precision": _ratio(c["tp"], c["tp"] + c["fp"]), "recall": _ratio(c["tp"], c["tp"] + c["fn"])}


def summarise(runs: dict[str, RunScore]) -> dict[str, Any]:
    """The report's block over every run (by run id): confusion matrix, rates, localisation, latency."""
    c = {k: sum(getattr(r, k) for r in runs.values()) for k in COUNTS}
    tp, fp, fn, tn = (c[k] for k in COUNTS)
    recall, specificity = _ratio(tp, tp + fn), _ratio(tn, tn + fp)
    faults = [f for r in runs.values() for f in r.faults]
    by_kind: dict[str, list[Fault]] = defaultdict(list)
    for f in faults:
        by_kind[f.kind].append(f)
    localised = sum(r.localised for r in runs.values())
    return {
        "post_checks": tp + fp + fn + tn,
        "confusion": c,
        "accuracy": _ratio(tp + tn, tp + fp + fn + tn),
        # the post-checks are mostly negatives: accuracy alone rewards a monitor that never fires
        "balanced_accuracy": round((recall + specificity) / 2, 4) if recall is not None and specificity is not None else None,
        "precision": _ratio(tp, tp + fp),
        "recall": recall,
        "false_positive_rate": _ratio(fp, fp + tn),
        "fp_after_missed_fault": sum(r.fp_after_missed_fault for r in runs.values()),
        "localisation": {"localised": localised, "true_positives": tp, "share": _ratio(localised, tp)},
        "faults": {**_fault_counts(faults), "without_effect": sum(r.without_effect for r in runs.values())},
        "latency": _latency(faults),
        "per_kind": {k: {**_fault_counts(v), "latency": _latency(v)} for k, v in sorted(by_kind.items())},
        "against_truth": _against_truth(runs),
        "per_run": {name: {k: getattr(r, k) for k in COUNTS} for name, r in runs.items()},
    }
