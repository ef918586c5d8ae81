"""The report's figures and page: a zero bar is drawn, few timings are drawn as points, the header wraps."""

from __future__ import annotations

import re

import pytest
from matplotlib.colors import to_rgba

from vexm_bt.report import figures as report_figures
from vexm_bt.report import render_html
from vexm_bt.report.stats import Table


@pytest.fixture
def drawn(monkeypatch):
    """The figures drawn, kept open instead of saved."""
    figures = []
    monkeypatch.setattr(report_figures, "_save", lambda fig, path: figures.append(fig) or path)
    yield figures
    import matplotlib.pyplot as plt

    for fig in figures:
        plt.close(fig)


def zero_marks_are_visible(ax) -> None:
    """Every bar of height 0 has a thick line of its colour across its width, inside the axes' y range."""
    bottom, top = ax.get_ylim()
    zeros = [bar for bar in ax.patches if bar.get_height() == 0]
    assert zeros
    for bar in zeros:
        left, right = bar.get_x(), bar.get_x() + bar.get_width()
        marks = [line for line in ax.lines if min(line.get_xdata()) <= left + 1e-9 <= right <= max(line.get_xdata()) + 1e-9
                 and all(bottom < y < top for y in line.get_ydata()) and line.get_linewidth() >= 2
                 and to_rgba(line.get_color()) == bar.get_facecolor()]
        assert marks, (left, right)


def test_zero_bars_are_drawn_in_every_bar_chart(drawn, tmp_path):
    failures = Table("failures", "", [], [{"action": "grasp", "object": "cup", "p_failure": 0.0},
                                          {"action": "grasp", "object": "hammer", "p_failure": 0.5},
                                          {"action": "place", "object": "cup", "p_failure": 0.0}])
    recovery = Table("recovery", "", [], [{"action": "grasp", "failures": 2, "recovered": 0, "ratio": 0.0},
                                          {"action": "place", "failures": 1, "recovered": 1, "ratio": 1.0}])
    success = Table("success", "", [], [{"object": "cup", "episodes": 2, "successes": 0, "success_rate": 0.0},
                                        {"object": "all", "episodes": 2, "successes": 0, "success_rate": 0.0}])
    report_figures.failure_histogram(failures, tmp_path / "f.png")
    report_figures.recovery_histogram(recovery, tmp_path / "r.png")
    report_figures.task_success(success, tmp_path / "s.png")
    assert len(drawn) == 3
    for fig in drawn:
        zero_marks_are_visible(fig.axes[0])


def test_a_bar_above_zero_gets_no_zero_mark(drawn, tmp_path):
    report_figures.task_success(Table("success", "", [], [{"object": "cup", "episodes": 1, "successes": 1,
                                                           "success_rate": 1.0}]), tmp_path / "s.png")
    assert len(drawn[0].axes[0].lines) == 0


def test_few_timings_are_drawn_as_points_beside_the_box(drawn, tmp_path):
    many = [1.0 + 0.1 * i for i in range(3 * report_figures.FEW)]
    report_figures._boxes({"cup": [3.25], "spanner": [2.0, 2.5, 4.0], "hammer": many, "none": []}, tmp_path / "t.png", "t", "s")
    ax = drawn[0].axes[0]
    points = sorted((round(float(x), 3), round(float(y), 3)) for c in ax.collections for x, y in c.get_offsets())
    assert points == [(1.0, 3.25), (2.0, 2.0), (2.0, 2.5), (2.0, 4.0)]  # cup at 1, spanner at 2; hammer has enough for a box
    assert [t.get_text() for t in ax.get_xticklabels()] == ["cup", "spanner", "hammer"]


def test_the_page_header_wraps_instead_of_running_off_the_edge():
    totals = "experiment: task putaway, " + ", ".join(f"field{i} {i}" for i in range(60))
    page = render_html("vexm experiment " + "x" * 300, totals, [], {}, (None, []))
    css = re.search(r"<style>(.*?)</style>", page, re.S).group(1)
    rules = dict(re.findall(r"([^{}]+)\{([^}]*)\}", css))
    assert re.search(r"white-space:\s*pre-wrap", rules.get("pre", "")), css  # the totals are a <pre>
    assert f"<pre>{totals}</pre>" in page
    assert "overflow-wrap:anywhere" in rules.get("h1", "").replace(" ", "")
