"""The report's tables of monitoring as failure detection, laid out from :func:`vexm_bt.report.quality.summarise`."""

from __future__ import annotations

from typing import Any

from vexm_bt.report.table import Table


def _of(a: int, b: int) -> str:
    return f"{a}/{b}"


def monitor_tables(block: dict[str, Any]) -> list[Table]:
    c, loc, lat, faults = block["confusion"], block["localisation"], block["latency"], block["faults"]
    confusion = Table(
        "monitor_confusion", "Post-checks against the injected faults (failed: an effective fault hit the step)",
        ["post_check", "action_failed", "action_ok", "all"],
        [{"post_check": "fails", "action_failed": c["tp"], "action_ok": c["fp"], "all": c["tp"] + c["fp"]},
         {"post_check": "holds", "action_failed": c["fn"], "action_ok": c["tn"], "all": c["fn"] + c["tn"]},
         {"post_check": "all", "action_failed": c["tp"] + c["fn"], "action_ok": c["fp"] + c["tn"], "all": block["post_checks"]}])
    rows = [{"measure": k, "value": block[k]} for k in ("accuracy", "balanced_accuracy", "precision", "recall", "false_positive_rate")]
    rows += [
        {"measure": "fp_after_missed_fault", "value": block["fp_after_missed_fault"]},
        {"measure": "localised", "value": _of(loc["localised"], loc["true_positives"]), "share": loc["share"]},
        {"measure": "faults_detected", "value": _of(faults["detected"], faults["effective"])},
        {"measure": "latency_checks", "median": lat["checks"]["median"], "max": lat["checks"]["max"]},
        {"measure": "latency_s", "median": lat["seconds"]["median"], "max": lat["seconds"]["max"]},
    ]
    detection = Table("monitor_detection", "Failure detection by the post-checks (TP, FP, FN, TN as above)",
                      ["measure", "value", "share", "median", "max"], rows)
    per_kind = [{"kind": k, **{n: v[n] for n in ("effective", "post_checked", "caught_at_post", "localised", "detected")},
                 "median_checks": v["latency"]["checks"]["median"], "max_checks": v["latency"]["checks"]["max"],
                 "median_s": v["latency"]["seconds"]["median"], "max_s": v["latency"]["seconds"]["max"]}
                for k, v in block["per_kind"].items()]
    kinds = Table("monitor_faults", "Effective faults per kind: caught at their own post-check, localised, detected, latency",
                  ["kind", "effective", "post_checked", "caught_at_post", "localised", "detected", "median_checks", "max_checks",
                   "median_s", "max_s"], per_kind)
    tables = [confusion, detection, kinds]
    truth = block.get("against_truth")
    if truth is not None:  # the world knew the truth: the same verdicts against whether the effects really held
        t = truth["confusion"]
        tables.append(Table(
            "monitor_truth", "Post-checks against the simulator's truth (failed: the action's effects do not all hold)",
            ["post_check", "action_failed", "action_ok", "accuracy", "precision", "recall"],
            [{"post_check": "fails", "action_failed": t["tp"], "action_ok": t["fp"]},
             {"post_check": "holds", "action_failed": t["fn"], "action_ok": t["tn"]},
             {"post_check": "all", "action_failed": t["tp"] + t["fn"], "action_ok": t["fp"] + t["tn"],
              "accuracy": truth["accuracy"], "precision": truth["precision"], "recall": truth["recall"]}]))
    return tables
