"""Dataset and views: files are written, the JSON parses, masks decode to the annotated areas."""

from __future__ import annotations

import json

import numpy as np
import pytest

pytest.importorskip("pybullet")
cv2 = pytest.importorskip("cv2")

from vexm_bt.dataset.views import CATEGORIES, write_dataset  # noqa: E402
from vexm_bt.sim.view import write_views  # noqa: E402
from vexm_bt.vision.rle import decode_rle, encode_rle  # noqa: E402


def test_a_dataset_of_three_images(tmp_path):
    path = write_dataset(3, 5, tmp_path / "ds", progress=False)
    doc = json.loads(path.read_text())
    assert len(doc["images"]) == 3 and len(doc["relations"]) == 3
    assert {c["name"] for c in doc["categories"]} >= {"hammer", "table", "person", "robothand_holding", "hand_empty", "floor"}
    for image in doc["images"]:
        rgb = cv2.imread(str(tmp_path / "ds" / image["file_name"]), cv2.IMREAD_UNCHANGED)
        depth = cv2.imread(str(tmp_path / "ds" / image["depth_file"]), cv2.IMREAD_UNCHANGED)
        assert rgb.shape == (240, 320, 3) and depth.shape == (240, 320) and depth.dtype == np.uint16
        valid = depth[depth > 0]
        assert valid.size and valid.min() >= 800 and valid.max() <= 3500  # millimetres, the sensor's range
    ids = {c["id"] for c in doc["categories"]}
    assert doc["annotations"]
    for ann in doc["annotations"]:
        assert ann["category_id"] in ids
        mask = decode_rle(ann["segmentation"])
        assert mask.shape == (240, 320) and int(mask.sum()) == ann["area"]
        x, y, w, h = ann["bbox"]
        assert mask[y:y + h, x:x + w].sum() == ann["area"]
        if ann["name"] in ("robothand", "hand", "lefthand"):
            assert ann["hand_state"] in ("holding", "empty")
    atoms = doc["relations"][0]["atoms"]
    assert atoms and all(set(a) == {"atom", "predicate", "args", "visible"} for a in atoms)
    # the same seed writes the same annotations
    again = json.loads(write_dataset(3, 5, tmp_path / "again", progress=False).read_text())
    assert again["annotations"] == doc["annotations"]


def test_rle_round_trip():
    mask = np.zeros((5, 7), bool)
    mask[0, 0] = mask[2:4, 3:6] = True
    seg = encode_rle(mask)
    assert seg["size"] == [5, 7] and sum(seg["counts"]) == 35
    assert (decode_rle(seg) == mask).all()
    assert encode_rle(np.zeros((2, 2), bool))["counts"] == [4]


def test_views_are_written(tmp_path):
    paths = write_views(2, tmp_path / "views")
    assert len(paths) == 11 and all(p.exists() for p in paths)
    depth = cv2.imread(str(next(p for p in paths if p.name.endswith("_depth.png"))))
    assert depth.shape == (480, 640, 3)
    assert len(CATEGORIES) == 19
