"""The visual stream's recall of the things a search looks for, by how many of their pixels are in view.

The search environment's old rule counted a thing seen from ``min_pixels`` (30) of a 320x240 frame, missing at
random one time in ten; the lab's objects detector sees no item below 50 pixels and half of them at about 120.
This fits the curve the environment's ``recall_pixels`` and ``recall_slope`` describe, from the detector's hits on
a dataset of ``vexm sim dataset`` (an item or the person counts as recalled where a box of its class with p >= 0.5
covers it at IoU >= 0.5), and the environment's ``min_pixels``: the fewest visible pixels of any item recalled, below
which none counts. A logistic curve alone gives a spanner of 40 px one chance in six per view, and a policy trained
on it finds from afar what the lab's detector never sees there (the curve is fitted on the items above the floor):

    python -m vexm_bt.search.recall --data DIR [--models DIR] [--json]
"""

from __future__ import annotations

import argparse
import json
import math
import sys
from collections.abc import Sequence
from pathlib import Path

import numpy as np

from vexm_bt.search.env import MOVABLE_CLASSES  # the things the lab's search reads from pixels (the furniture is the map's)

SURE = 0.5  # p of a detection that counts, as a search's "target seen"
MATCH_IOU = 0.5
BINS = (0, 50, 100, 200, 400, 800, 1600, 10**9)  # visible pixels, for the printed table


def measure(data: Path, models: Path | None = None) -> list[tuple[str, int, bool]]:
    """(class, visible pixels, recalled) of every item and person annotated in ``data``."""
    import cv2

    from vexm_bt.vision.detect import Detectors, box_iou

    notes = json.loads((data / "annotations.json").read_text(encoding="utf-8"))
    detectors = Detectors(models)
    wanted: dict[int, list[dict]] = {}
    for note in notes["annotations"]:
        if note["name"] in MOVABLE_CLASSES:
            wanted.setdefault(note["image_id"], []).append(note)
    rows = []
    for image in notes["images"]:
        if image["id"] not in wanted:
            continue
        found = detectors.detect(cv2.imread(str(data / image["file_name"]))[:, :, ::-1].copy())
        for note in wanted[image["id"]]:
            x, y, w, h = note["bbox"]
            truth = (x, y, x + w, y + h)
            hit = any(c == note["name"] and s >= SURE and box_iou(truth, b) >= MATCH_IOU
                      for c, s, b in zip(found.classes, found.scores, found.boxes))
            rows.append((note["name"], int(note["area"]), hit))
    return rows


def fit(rows: Sequence[tuple[str, int, bool]]) -> tuple[float, float]:
    """(pixels at recall 0.5, slope in ln pixels) of a logistic curve in ln pixels, by maximum likelihood."""
    from sklearn.linear_model import LogisticRegression

    x = np.log(np.array([max(r[1], 1) for r in rows], dtype=float))[:, None]
    y = np.array([r[2] for r in rows], dtype=int)
    if len(set(y)) < 2:
        raise ValueError("the data has only hits or only misses: no curve to fit")
    model = LogisticRegression(C=1e6).fit(x, y)
    b, a = float(model.coef_[0, 0]), float(model.intercept_[0])
    if b <= 0:
        raise ValueError("recall does not grow with size in this data")
    return math.exp(-a / b), 1.0 / b


def floor(rows: Sequence[tuple[str, int, bool]]) -> int:
    """The fewest visible pixels of any recalled thing in ``rows``: below it the stream recalled none."""
    hits = [r[1] for r in rows if r[2]]
    if not hits:
        raise ValueError("the data has no recalled item: no floor to measure")
    return min(hits)


def table(rows: Sequence[tuple[str, int, bool]]) -> list[dict]:
    out = []
    for lo, hi in zip(BINS[:-1], BINS[1:]):
        part = [r[2] for r in rows if lo <= r[1] < hi]
        if part:
            out.append({"pixels": [lo, hi], "n": len(part), "recall": float(np.mean(part))})
    return out


def main(argv: Sequence[str] | None = None) -> int:
    parser = argparse.ArgumentParser(prog="python -m vexm_bt.search.recall", description=__doc__.splitlines()[0])
    parser.add_argument("--data", required=True, type=Path, help="a folder written by vexm sim dataset")
    parser.add_argument("--models", type=Path, help="the visual stream's models (default models/)")
    parser.add_argument("--json", action="store_true")
    args = parser.parse_args(argv)
    if not (args.data / "annotations.json").is_file():
        print(f"{args.data}: no annotations.json; write one with vexm sim dataset --n N --out {args.data}", file=sys.stderr)
        return 2
    rows = measure(args.data, args.models)
    items = [r for r in rows if r[0] != "person"]
    least = floor(items)
    half, slope = fit([r for r in items if r[1] >= least])
    result = {"min_pixels": least, "recall_pixels": round(half, 1), "recall_slope": round(slope, 3), "items": table(items),
              "person": table([r for r in rows if r[0] == "person"]), "data": str(args.data), "annotations": len(rows)}
    if args.json:
        print(json.dumps(result))
    else:
        print(f"items: none recalled below {least} px; above it recall 0.5 at {half:.0f} px, slope {slope:.2f} (ln px); "
              f"{len(items)} annotations of {args.data}")
        for part in ("items", "person"):
            for row in result[part]:
                print(f"  {part:6s} {row['pixels'][0]:>5d}-{row['pixels'][1]:<10d} n {row['n']:4d} recall {row['recall']:.2f}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
