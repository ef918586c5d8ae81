"""The fit of the stream's recall by visible pixels (python -m vexm_bt.search.recall)."""

import math

import numpy as np
import pytest

from vexm_bt.search.env import recall_at
from vexm_bt.search.recall import fit, floor, main, table


def test_the_fit_finds_the_curve_the_hits_were_drawn_from():
    rng = np.random.default_rng(4)
    pixels = np.exp(rng.uniform(math.log(20), math.log(4000), 4000))
    rows = [("cup", int(p), bool(rng.random() < recall_at(p, 200.0, 0.6))) for p in pixels]
    half, slope = fit(rows)
    assert half == pytest.approx(200.0, rel=0.1) and slope == pytest.approx(0.6, rel=0.15)
    bins = table(rows)
    assert bins[0]["recall"] < 0.2 and bins[-1]["recall"] > 0.9 and sum(b["n"] for b in bins) == len(rows)


def test_data_with_no_misses_has_no_curve():
    with pytest.raises(ValueError, match="only hits"):
        fit([("cup", 100, True), ("cup", 400, True)])


def test_a_folder_without_annotations_is_one_line_and_exit_2(tmp_path, capsys):
    assert main(["--data", str(tmp_path)]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and "annotations.json" in err[0] and "vexm sim dataset" in err[0]


def test_the_floor_is_the_smallest_thing_recalled():
    rows = [("cup", 20, False), ("spanner", 48, False), ("cup", 61, True), ("cup", 55, False), ("hammer", 300, True)]
    assert floor(rows) == 61
    with pytest.raises(ValueError, match="no recalled item"):
        floor([("cup", 100, False)])
