"""The numbers of ``vexm report``: tables computed from an experiment folder's results and event logs.

An *execution* of an action is one attempt of a monitored action: it opens with the step's
pre-check (a re-check after a search belongs to the same attempt) and closes with its post-check
or a re-plan. It *failed* when its pre-check, the action itself or its post-check failed; the
failure histogram is, per (action type, primal object), failed executions / executions. A failed
execution is *recovered* when its plan's goal check later holds: the recovery histogram is, per
action type, recovered / failed. A false alarm is a failed check that no injected fault explains
(:func:`vexm_bt.fault_tally.score_faults`, as the run's summary counts them).
"""

from __future__ import annotations

import json
import statistics
from collections import defaultdict
from pathlib import Path
from typing import Any

from vexm_bt.errors import VexmError
from vexm_bt.eventlog import load_numbered
from vexm_bt.experiment.results import RESULTS, aggregate, read_results
from vexm_bt.fault_tally import score_faults
from vexm_bt.report.paper import side_by_side
from vexm_bt.report.quality import score_run, summarise
from vexm_bt.report.table import Table

RELATIONS = "relations.json"


def action_type(step: str) -> str:
    return step.split("(", 1)[0]


def attempts(events: list[dict[str, Any]]) -> list[dict[str, Any]]:
    """The executions of one run's log, each with its action, object, failed phases and whether it was recovered."""
    primal: dict[str, str] = {}
    open_: dict[tuple[int, str], dict[str, Any]] = {}
    out: list[dict[str, Any]] = []
    goal_held: dict[int, list[int]] = defaultdict(list)

    def begin(n: int, plan: int, step: str) -> dict[str, Any]:
        a = {"plan": plan, "step": step, "started": False, "failed": set(), "at": None}
        open_[(plan, step)] = a
        out.append(a)
        return a

    def fail(a: dict[str, Any], phase: str, n: int) -> None:
        a["failed"].add(phase)
        a["at"] = n if a["at"] is None else a["at"]

    for n, e in enumerate(events):
        kind, plan, step = e["event"], e.get("plan"), e.get("step")
        if kind in ("plan", "replan"):
            primal.update({s: p for s, p in zip(e.get("steps", []), e.get("primals") or []) if p})
            if kind == "replan":
                for key in [k for k in open_ if k[0] == plan]:
                    del open_[key]
        elif kind == "check" and e.get("phase") == "goal":
            if e.get("holds"):
                goal_held[plan].append(n)
        elif kind == "check":
            a = open_.get((plan, step))
            if a is None or (e.get("phase") == "pre" and a["started"]):
                a = begin(n, plan, step)
            if not e.get("holds"):
                fail(a, e.get("phase", "post"), n)
            if e.get("phase") == "post":
                del open_[(plan, step)]
        elif kind == "action_start":
            a = open_.get((plan, step)) or begin(n, plan, step)
            a["started"] = True
        elif kind == "action_end" and e.get("status") == "failed":
            a = open_.get((plan, step)) or begin(n, plan, step)
            fail(a, "exec", n)
    for a in out:
        a["action"], a["object"] = action_type(a["step"]), primal.get(a["step"], "-")
        a["recovered"] = bool(a["failed"]) and any(n > a["at"] for n in goal_held.get(a["plan"], []))
    return out


def _stats(values: list[float], scale: float = 1.0) -> dict[str, float | None]:
    if not values:
        return {"mean": None, "median": None, "max": None}
    return {"mean": round(statistics.fmean(values) * scale, 3), "median": round(statistics.median(values) * scale, 3),
            "max": round(max(values) * scale, 3)}


def _ratio(a: int, b: int) -> float | None:
    return round(a / b, 4) if b else None


def load_folder(folder: Path) -> tuple[list[dict[str, Any]], dict[str, list[dict[str, Any]]], dict[str, list[int]]]:
    """The finished episodes (by index), each one's events and their line numbers (for errors found later)."""
    if not folder.is_dir():
        raise VexmError("not a folder", source=str(folder), fix="give the --out folder of vexm experiment")
    if not (folder / RESULTS).is_file():
        raise VexmError(f"no {RESULTS} here", source=str(folder), fix="give the --out folder of vexm experiment")
    records = sorted(read_results(folder), key=lambda r: r.get("index", 0))
    if not records:
        raise VexmError("no finished episode yet", source=str(folder / RESULTS), fix="run vexm experiment on this folder first")
    events, lines = {}, {}
    for r in records:
        run = folder / "episodes" / r["episode"]
        if not (run / "events.jsonl").is_file():
            raise VexmError(f"episode {r['episode']} is in {RESULTS} but its events.jsonl is missing", source=str(run),
                            fix=f"delete its line from {RESULTS} and run vexm experiment again (it runs again)")
        numbered = load_numbered(run)[1]
        events[r["episode"]], lines[r["episode"]] = [e for _, e in numbered], [n for n, _ in numbered]
    return records, events, lines


def _log(folder: Path, record: dict[str, Any]) -> Path:
    return folder / "episodes" / record["episode"] / "events.jsonl"


def compute(folder: Path) -> tuple[dict[str, Any], list[Table], dict[str, Any]]:
    """(totals, tables, raw values for the figures and the monitor-quality block) of an experiment folder."""
    records, events, lines = load_folder(folder)
    tables = [_success(records), _task_time(records)]
    checks = [e for evs in events.values() for e in evs if e["event"] == "check"]
    tables.append(_check_time(checks))
    executions = [a for r in records for a in attempts(events[r["episode"]])]
    detections = [d for r in records for d in score_faults(events[r["episode"]]).detections]
    failures, recovery = _failures(executions), _recovery(executions)
    tables += [failures, recovery, side_by_side(failures, recovery), _faults(records), _false_alarms(detections)]
    relations = _relations(folder)
    if relations is not None:
        tables.append(relations)
    raw = {
        "task_s": {r["object"]: [] for r in records},
        "check_ms": defaultdict(list),
        "monitor_quality": summarise({r["episode"]: score_run(events[r["episode"]], str(_log(folder, r)), lines[r["episode"]])
                                      for r in records}),
    }
    for r in records:
        raw["task_s"][r["object"]].append(float(r["summary"]["wall_s"]))
    for c in checks:
        if isinstance(c.get("sense_s"), (int, float)):
            raw["check_ms"][c.get("phase", "?")].append(c["sense_s"] * 1000)
    return aggregate(records), tables, raw


def _success(records) -> Table:
    by: dict[str, list[bool]] = defaultdict(list)
    for r in records:
        by[r["object"]].append(bool(r["summary"]["success"]))
    rows = [{"object": k, "episodes": len(v), "successes": sum(v), "success_rate": _ratio(sum(v), len(v))} for k, v in by.items()]
    allv = [bool(r["summary"]["success"]) for r in records]
    rows.append({"object": "all", "episodes": len(allv), "successes": sum(allv), "success_rate": _ratio(sum(allv), len(allv))})
    return Table("success", "Task success", ["object", "episodes", "successes", "success_rate"], rows)


def _task_time(records) -> Table:
    by: dict[str, list[dict]] = defaultdict(list)
    for r in records:
        by[r["object"]].append(r["summary"])
    by["all"] = [r["summary"] for r in records]
    rows = []
    for k, v in by.items():
        s = _stats([float(x["wall_s"]) for x in v])
        rows.append({"object": k, "episodes": len(v), "mean_s": s["mean"], "median_s": s["median"], "max_s": s["max"],
                     "mean_ticks": round(statistics.fmean(x["ticks"] for x in v), 1)})
    return Table("task_time", "Time per task (wall clock, --rate 0)", ["object", "episodes", "mean_s", "median_s", "max_s", "mean_ticks"], rows)


def _check_time(checks) -> Table:
    by: dict[str, list[float]] = defaultdict(list)
    for c in checks:
        if isinstance(c.get("sense_s"), (int, float)):
            by[c.get("phase", "?")].append(c["sense_s"])
            by["all"].append(c["sense_s"])
    rows = []
    for phase in [p for p in ("pre", "post", "goal") if p in by] + [p for p in by if p not in ("pre", "post", "goal", "all")] + ["all"]:
        s = _stats(by.get(phase, []), 1000.0)
        rows.append({"phase": phase, "checks": len(by.get(phase, [])), "mean_ms": s["mean"], "median_ms": s["median"], "max_ms": s["max"]})
    return Table("check_time", "Time per check (the world answering)", ["phase", "checks", "mean_ms", "median_ms", "max_ms"], rows)


def _failures(executions) -> Table:
    by: dict[tuple[str, str], list[dict]] = defaultdict(list)
    for a in executions:
        by[(a["action"], a["object"])].append(a)
    rows = []
    for (action, obj), v in sorted(by.items()):
        failed = [a for a in v if a["failed"]]
        rows.append({"action": action, "object": obj, "executions": len(v), "failed": len(failed),
                     "pre": sum("pre" in a["failed"] for a in v), "exec": sum("exec" in a["failed"] for a in v),
                     "post": sum("post" in a["failed"] for a in v), "p_failure": _ratio(len(failed), len(v))})
    return Table("failures", "Failures per action and object (an execution failed at its pre-check, itself or its post-check)",
                 ["action", "object", "executions", "failed", "pre", "exec", "post", "p_failure"], rows)


def _recovery(executions) -> Table:
    by: dict[str, list[dict]] = defaultdict(list)
    for a in executions:
        if a["failed"]:
            by[a["action"]].append(a)
    rows = [{"action": k, "failures": len(v), "recovered": sum(a["recovered"] for a in v),
             "ratio": _ratio(sum(a["recovered"] for a in v), len(v))} for k, v in sorted(by.items())]
    return Table("recovery", "Recovery success per action type (failed executions whose plan then reached its goal)",
                 ["action", "failures", "recovered", "ratio"], rows)


def _faults(records) -> Table:
    by: dict[str, dict[str, int]] = defaultdict(lambda: {"armed": 0, "injected": 0, "detected": 0, "recovered": 0})
    for r in records:
        for kind in r.get("faults", []):
            by[kind]["armed"] += 1
        for f in r["summary"].get("faults", []):
            row = by[f["kind"]]
            row["injected"] += 1
            row["detected"] += bool(f["detected"])
            row["recovered"] += bool(f["recovered"])
    rows = [{"kind": k, **v} for k, v in sorted(by.items())]
    rows.append({"kind": "all", **{c: sum(v[c] for v in by.values()) for c in ("armed", "injected", "detected", "recovered")}})
    return Table("faults", "Faults armed, injected, detected and recovered",
                 ["kind", "armed", "injected", "detected", "recovered"], rows)


def _false_alarms(detections) -> Table:
    by: dict[str, list[int]] = defaultdict(lambda: [0, 0])
    for c, detected in detections:
        row = by[action_type(c.get("step", "?"))]
        row[0] += 1
        row[1] += not detected
    rows = [{"action": k, "failed_checks": v[0], "false_alarms": v[1]} for k, v in sorted(by.items())]
    rows.append({"action": "all", "failed_checks": sum(v[0] for v in by.values()), "false_alarms": sum(v[1] for v in by.values())})
    return Table("false_alarms", "Failed checks and false alarms (a failed check no injected fault explains)",
                 ["action", "failed_checks", "false_alarms"], rows)


def _relations(folder: Path) -> Table | None:
    path = folder / RELATIONS
    if not path.exists():
        return None
    try:
        data = json.loads(path.read_text(encoding="utf-8"))
        rows = [{"relation": k, "accuracy": round(float(v), 4)} for k, v in data["relations"].items()]
        rows.append({"relation": "average", "accuracy": round(float(data["average"]), 4)})
    except (OSError, ValueError, KeyError, TypeError, AttributeError, RecursionError, OverflowError):
        raise VexmError("not the output of vexm eval relations --json", source=str(path),
                        fix="write it with: vexm eval relations --seeds A:B --json > " + str(path)) from None
    return Table("relations", "Relation accuracy (the paper's Table III)", ["relation", "accuracy"], rows)
