"""The paper side by side: its three findings of Sec. VII (the failure and recovery histograms) against a run's.

The paper gives no numbers for its histograms, only what they show: grasping and localizing fail most, a
hand-over seldom, and a failed grasp is the hardest to recover. Each row says the paper's finding, what the
run's failure and recovery tables show for it (per action type, over every object) and whether they agree:
"yes", "no", or "-" where the run has nothing to compare (no hand-over executed, no failure recovered or not).
"""

from __future__ import annotations

from collections import defaultdict

from vexm_bt.report.table import Table

MOST_FAILING = ("grasp", "localize")  # the paper: "grasping and localizing show a higher probability of failure"
SELDOM_FAILING = "hand-over"  # "handing over an item shows a low failure probability"
HARDEST_TO_RECOVER = "grasp"  # "recovering from a failed grasping seems to be the most problematic"


def _per_action(failures: Table) -> dict[str, tuple[int, int]]:
    counts: dict[str, list[int]] = defaultdict(lambda: [0, 0])
    for row in failures.rows:
        counts[row["action"]][0] += row["failed"]
        counts[row["action"]][1] += row["executions"]
    return {a: (failed, runs) for a, (failed, runs) in counts.items() if runs}


def _listed(counts: dict[str, tuple[int, int]], names) -> str:
    # the counts beside the ratio: one hand-over of one failed is no histogram
    return ", ".join(f"{n} {counts[n][0]}/{counts[n][1]} ({counts[n][0] / counts[n][1]:.2f})" for n in names)


def side_by_side(failures: Table, recovery: Table) -> Table:
    """The paper's findings beside the run's, from its ``failures`` and ``recovery`` tables."""
    counts = _per_action(failures)
    p = {a: failed / runs for a, (failed, runs) in counts.items()}
    rows = []
    failing = sorted((a for a in p if p[a] > 0), key=lambda a: -p[a])
    top = [a for a in failing if p[a] >= p[failing[min(1, len(failing) - 1)]]] if failing else []
    rows.append({"finding": "the actions that fail most", "paper": " and ".join(MOST_FAILING),
                 "run": _listed(counts, top) if top else "no action failed",
                 "agrees": ("yes" if set(MOST_FAILING) & set(top) else "no") if top else "-"})
    if SELDOM_FAILING in p:
        below = sum(1 for a in p if p[a] < p[SELDOM_FAILING])
        seldom = p[SELDOM_FAILING] <= sorted(p.values())[(len(p) - 1) // 2]  # at or below the median action type
        rows.append({"finding": f"{SELDOM_FAILING} fails seldom", "paper": "low",
                     "run": f"{_listed(counts, [SELDOM_FAILING])}; {below} of {len(p)} action types fail less",
                     "agrees": "yes" if seldom else "no"})
    else:
        rows.append({"finding": f"{SELDOM_FAILING} fails seldom", "paper": "low", "run": f"no {SELDOM_FAILING} executed",
                     "agrees": "-"})
    recovered = {r["action"]: (r["recovered"], r["failures"]) for r in recovery.rows if r["failures"]}
    ratios = {a: done / failed for a, (done, failed) in recovered.items()}
    if ratios:
        lowest = min(ratios.values())
        worst = sorted(a for a, v in ratios.items() if v == lowest)
        if len(worst) == len(ratios):
            text, agrees = f"every failed action type recovered alike ({lowest:.2f})", "-"
        else:
            text, agrees = _listed(recovered, worst), "yes" if HARDEST_TO_RECOVER in worst else "no"
        if HARDEST_TO_RECOVER in ratios and HARDEST_TO_RECOVER not in worst:
            text += f"; {_listed(recovered, [HARDEST_TO_RECOVER])}"
    else:
        text, agrees = "no action failed", "-"
    rows.append({"finding": "the failures hardest to recover", "paper": HARDEST_TO_RECOVER, "run": text, "agrees": agrees})
    return Table("paper", "The paper side by side (Sec. VII: its failure and recovery histograms)",
                 ["finding", "paper", "run", "agrees"], rows)
