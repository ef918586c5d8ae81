"""An experiment folder's record of finished episodes, and the totals over them.

``results.jsonl`` holds one line per finished episode: its id, what it was, the fingerprint of
the experiment's configuration and the run summary. The whole file is rewritten through a
temporary file and ``os.replace`` for every new line, so a kill leaves either the old file or
the new one, never half a line: an episode is in it exactly when it finished.
"""

from __future__ import annotations

import json
import os
import statistics
from collections import defaultdict
from pathlib import Path
from typing import Any

from vexm_bt import jsonshape
from vexm_bt.errors import VexmError
from vexm_bt.jsonshape import BOOL, COUNT, INT, NUMBER, OBJECT, STR, STRS

RESULTS = "results.jsonl"

# what the report and the totals read of a result line and of its run summary (vexm run --json)
RECORD = {"episode": STR, "object": STR, "summary": OBJECT}
RECORD_OPTIONAL = {"index": INT, "source": STR, "seed": INT, "faults": STRS, "config": STR}
SUMMARY = {"success": BOOL, "wall_s": NUMBER, "ticks": NUMBER, "actions_executed": NUMBER, "checks": NUMBER}
SUMMARY_OPTIONAL = {k: COUNT for k in ("faults_injected", "faults_detected", "faults_recovered", "false_alarms",
                                       "failures_detected", "searches", "replans")}
SUMMARY_OPTIONAL["faults"] = jsonshape.list_of(OBJECT, "a list of objects")
FAULT = {"kind": STR, "detected": BOOL, "recovered": BOOL}


def read_results(folder: Path, config_id: str | None = None) -> list[dict[str, Any]]:
    """The finished episodes, in file order; a malformed line or one of another configuration is a VexmError."""
    path = folder / RESULTS
    if not path.exists():
        return []
    if not path.is_file():
        raise VexmError(f"{RESULTS} is not a file", source=str(path), fix="remove it, or choose another --out")
    try:
        text = path.read_text(encoding="utf-8")
    except (OSError, UnicodeDecodeError) as exc:
        raise VexmError(f"unreadable: {exc}", source=str(path), fix="repair or remove it, or give another folder") from None
    out, seen = [], set()
    for n, line in enumerate(text.splitlines(), 1):
        if not line.strip():
            continue
        try:
            record = json.loads(line)
        except (ValueError, RecursionError):  # not JSON, a number of thousands of digits, deep nesting
            record = None
        why = record_problem(record)
        if why:
            raise VexmError(f"not a result line of vexm experiment: {why}", source=str(path), line=n,
                            fix="delete that line (its episode runs again), or choose another --out") from None
        episode = record["episode"]
        if config_id is not None and record.get("config") != config_id:
            raise VexmError("this result comes from a different experiment configuration", source=str(path), line=n,
                            fix="run with the options recorded in experiment.json, or choose another --out")
        if episode not in seen:
            seen.add(episode)
            out.append(record)
    return out


def record_problem(record: Any) -> str | None:
    """What is wrong with a parsed result line, or None."""
    if not isinstance(record, dict):
        return "expected a JSON object"
    why = jsonshape.problem(record, RECORD, RECORD_OPTIONAL)
    if why:
        return f"a line {why}"
    episode = record["episode"]
    if episode in ("", ".", "..") or "/" in episode or "\\" in episode:
        return f"its episode {jsonshape.shown(episode)} is not a folder name"  # it names episodes/<episode>/
    why = jsonshape.problem(record["summary"], SUMMARY, SUMMARY_OPTIONAL)
    if why:
        return f"a summary {why}"
    for fault in record["summary"].get("faults", []):
        why = jsonshape.problem(fault, FAULT)
        if why:
            return f"a fault of its summary {why}"
    return None


def append_result(folder: Path, record: dict[str, Any]) -> None:
    """Add one line, atomically (rewrite to a temporary file, then replace)."""
    path = folder / RESULTS
    old = path.read_text(encoding="utf-8") if path.exists() else ""
    if old and not old.endswith("\n"):
        old += "\n"
    tmp = path.with_name(RESULTS + ".tmp")
    with open(tmp, "w", encoding="utf-8") as f:
        f.write(old + json.dumps(record) + "\n")
        f.flush()
        os.fsync(f.fileno())
    os.replace(tmp, path)


def _mean(values: list[float]) -> float | None:
    return round(statistics.fmean(values), 4) if values else None


def aggregate(records: list[dict[str, Any]]) -> dict[str, Any]:
    """The experiment's totals: success, faults injected/detected/recovered, false alarms, times."""
    summaries = [r["summary"] for r in records]
    n = len(summaries)
    per_object: dict[str, list[bool]] = defaultdict(list)
    per_kind: dict[str, dict[str, int]] = defaultdict(lambda: {"injected": 0, "detected": 0, "recovered": 0})
    for r, s in zip(records, summaries):
        per_object[r["object"]].append(bool(s["success"]))
        for f in s.get("faults", []):
            row = per_kind[f["kind"]]
            row["injected"] += 1
            row["detected"] += bool(f["detected"])
            row["recovered"] += bool(f["recovered"])

    def total(key: str) -> int:
        return sum(int(s.get(key, 0)) for s in summaries)

    successes = sum(bool(s["success"]) for s in summaries)
    told = [s["true_success"] for s in summaries if s.get("true_success") is not None]  # episodes whose world told truth
    return {
        "episodes": n,
        "successes": successes,
        "success_rate": round(successes / n, 4) if n else None,
        # successes whose goals held in the ground truth too (the simulator's; None where no episode's world told it)
        "true_successes": sum(told) if told else None,
        "faults_armed": sum(len(r.get("faults", [])) for r in records),
        "faults_injected": total("faults_injected"),
        "faults_detected": total("faults_detected"),
        "recoveries": total("faults_recovered"),
        "false_alarms": total("false_alarms"),
        "failures_detected": total("failures_detected"),
        "searches": total("searches"),
        "replans": total("replans"),
        "mean_task_s": _mean([float(s["wall_s"]) for s in summaries]),
        "mean_actions": _mean([float(s["actions_executed"]) for s in summaries]),
        "mean_checks": _mean([float(s["checks"]) for s in summaries]),
        "per_object": {k: {"episodes": len(v), "success_rate": round(sum(v) / len(v), 4)} for k, v in sorted(per_object.items())},
        "per_fault": dict(sorted(per_kind.items())),
        "failed_episodes": [r["episode"] for r, s in zip(records, summaries) if not s["success"]],
    }
