"""The report's PNG figures, drawn with matplotlib's Agg backend (no display needed).

The failure histogram and the recovery histogram are the paper's (probability of a failure per
action and object; recovery success ratio per action type); the others show task success, the
time per task and the time per check.
"""

from __future__ import annotations

from pathlib import Path
from typing import Any

import matplotlib

matplotlib.use("Agg")  # before pyplot: headless, deterministic
import matplotlib.pyplot as plt  # noqa: E402

from vexm_bt.report.table import Table  # noqa: E402

FIGURES = ("failure_histogram", "recovery_histogram", "task_success", "task_time", "check_time")


def _save(fig, path: Path) -> Path:
    fig.tight_layout()
    fig.savefig(path, dpi=100)
    plt.close(fig)
    return path


def _empty(ax, text: str) -> None:
    ax.text(0.5, 0.5, text, ha="center", va="center", transform=ax.transAxes, color="grey")
    ax.set_xticks([])
    ax.set_yticks([])


ZERO_Y = -0.015  # zero bars are drawn as a line just under 0: a bar of height 0 is otherwise invisible
FEW = 10  # with fewer samples a box plot also shows every sample (a box of one sample is a flat line)


def _bar(ax, x: float, height: float | None, width: float, color, label: str | None = None) -> None:
    """One bar; at 0 (or no value) a thick line of the bar's colour at the axis, so that a 0 reads as 0, not as missing."""
    height = height or 0.0
    ax.bar(x, height, width, color=color, label=label)
    if height == 0.0:
        ax.plot([x - width / 2, x + width / 2], [ZERO_Y, ZERO_Y], color=color, linewidth=3, solid_capstyle="butt",
                clip_on=False)


def _ratio_bars(ax, bars: list[tuple[str, float | None, str, str]]) -> None:
    """One bar per (name, ratio, count text, colour), the count written over it, on a 0..1 axis."""
    for i, (_, ratio, count, colour) in enumerate(bars):
        _bar(ax, i, ratio, 0.8, colour)
        ax.text(i, (ratio or 0.0) + 0.02, count, ha="center", fontsize=8)
    ax.set_xticks(range(len(bars)), [name for name, *_ in bars], rotation=30, ha="right")
    ax.set_ylim(2 * ZERO_Y, 1.12)


def failure_histogram(table: Table, path: Path) -> Path:
    """Grouped bars: one group per action type, one bar per object the action was about (a colour per object)."""
    actions = sorted({r["action"] for r in table.rows})
    objects = sorted({r["object"] for r in table.rows})
    colour = {obj: plt.get_cmap("tab20")(j % 20) for j, obj in enumerate(objects)}
    fig, ax = plt.subplots(figsize=(max(6.0, 1.1 * len(actions) + 2), 4))
    if not actions:
        _empty(ax, "no executions")
    groups = {a: [r for r in table.rows if r["action"] == a] for a in actions}
    width = 0.8 / max([len(g) for g in groups.values()] + [1])
    labelled: set[str] = set()
    for i, action in enumerate(actions):
        rows = groups[action]
        for j, r in enumerate(rows):
            x = i + (j - (len(rows) - 1) / 2) * width
            label = None if r["object"] in labelled else r["object"]
            labelled.add(r["object"])
            _bar(ax, x, r["p_failure"], width, colour[r["object"]], label)
    ax.set_xticks(range(len(actions)), actions, rotation=30, ha="right")
    ax.set_ylim(2 * ZERO_Y, 1.05)
    ax.set_ylabel("P(failure)")
    ax.set_title("Failures per action and object")
    if objects:
        ax.legend(fontsize=7, ncol=2, loc="upper left", bbox_to_anchor=(1.0, 1.0))
    return _save(fig, path)


def recovery_histogram(table: Table, path: Path) -> Path:
    fig, ax = plt.subplots(figsize=(6, 4))
    rows = table.rows
    if not rows:
        _empty(ax, "no failure detected")
    else:
        _ratio_bars(ax, [(r["action"], r["ratio"], f"{r['recovered']}/{r['failures']}", "tab:green") for r in rows])
    ax.set_ylabel("recovered / failed")
    ax.set_title("Recovery success per action type")
    return _save(fig, path)


def task_success(table: Table, path: Path) -> Path:
    rows = table.rows
    fig, ax = plt.subplots(figsize=(6, 4))
    _ratio_bars(ax, [(r["object"], r["success_rate"], f"{r['successes']}/{r['episodes']}",
                      "tab:grey" if r["object"] == "all" else "tab:blue") for r in rows])
    ax.set_ylabel("success rate")
    ax.set_title("Task success")
    return _save(fig, path)


def _boxes(data: dict[str, list[float]], path: Path, title: str, ylabel: str) -> Path:
    names = [k for k, v in data.items() if v]
    fig, ax = plt.subplots(figsize=(6, 4))
    if not names:
        _empty(ax, "no timings")
    else:
        ax.boxplot([data[k] for k in names])
        for i, k in enumerate(names, 1):
            if len(data[k]) < FEW:
                ax.scatter([i] * len(data[k]), data[k], s=14, color="tab:blue", alpha=0.7, zorder=3)
        ax.set_xticks(range(1, len(names) + 1), names, rotation=30, ha="right")
    ax.set_ylabel(ylabel)
    ax.set_title(title)
    return _save(fig, path)


def draw_all(tables: dict[str, Table], raw: dict[str, Any], out: Path) -> dict[str, Path]:
    """Every figure as out/<name>.png; name -> path."""
    return {
        "failure_histogram": failure_histogram(tables["failures"], out / "failure_histogram.png"),
        "recovery_histogram": recovery_histogram(tables["recovery"], out / "recovery_histogram.png"),
        "task_success": task_success(tables["success"], out / "task_success.png"),
        "task_time": _boxes(raw["task_s"], out / "task_time.png", "Time per task", "seconds"),
        "check_time": _boxes(dict(raw["check_ms"]), out / "check_time.png", "Time per check, by phase", "milliseconds"),
    }
