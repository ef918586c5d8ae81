"""The paper side by side: its Sec. VII findings against a run's failure and recovery tables."""

from vexm_bt.report.paper import side_by_side
from vexm_bt.report.table import Table


def _tables(failed: dict[str, tuple[int, int]], recovered: dict[str, tuple[int, int]]):
    failures = Table("failures", "", [], [{"action": a, "object": "cup", "executions": n, "failed": f} for a, (f, n) in failed.items()])
    recovery = Table("recovery", "", [], [{"action": a, "failures": f, "recovered": r, "ratio": r / f} for a, (r, f) in recovered.items()])
    return failures, recovery


def _rows(table: Table) -> dict[str, dict]:
    return {r["finding"]: r for r in table.rows}


def test_a_run_like_the_paper_agrees_on_every_finding():
    rows = _rows(side_by_side(*_tables({"grasp": (6, 20), "localize": (4, 20), "approach": (1, 20), "hand-over": (0, 10)},
                                       {"grasp": (3, 6), "localize": (4, 4), "approach": (1, 1)})))
    assert [r["agrees"] for r in rows.values()] == ["yes", "yes", "yes"]
    assert rows["the actions that fail most"]["run"] == "grasp 6/20 (0.30), localize 4/20 (0.20)"
    assert rows["the failures hardest to recover"]["run"] == "grasp 3/6 (0.50)"


def test_a_run_unlike_the_paper_says_where():
    rows = _rows(side_by_side(*_tables({"approach": (9, 20), "open": (5, 20), "grasp": (1, 20), "hand-over": (8, 10)},
                                       {"approach": (9, 9), "open": (2, 5), "grasp": (1, 1)})))
    assert [r["agrees"] for r in rows.values()] == ["no", "no", "no"]
    assert rows["the failures hardest to recover"]["run"] == "open 2/5 (0.40); grasp 1/1 (1.00)"
    assert "3 of 4 action types fail less" in rows["hand-over fails seldom"]["run"]


def test_nothing_to_compare_is_a_dash_not_a_verdict():
    rows = _rows(side_by_side(*_tables({"grasp": (0, 5)}, {})))
    assert [r["agrees"] for r in rows.values()] == ["-", "-", "-"]
    rows = _rows(side_by_side(*_tables({"grasp": (2, 5), "approach": (1, 5)}, {"grasp": (2, 2), "approach": (1, 1)})))
    assert rows["the failures hardest to recover"]["agrees"] == "-"  # every type recovered alike
