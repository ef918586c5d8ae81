"""The grasp classifier (vexm_bt/vision/grasp.py): its crop, its training data, its file, and how the
stream reads Holding and Free from it."""

from __future__ import annotations

import json

import cv2
import numpy as np
import pytest

from tests.test_vision_units import cup_on_table_perception, relation_model
from vexm_bt.atoms import Atom
from vexm_bt.errors import ModelFileError
from vexm_bt.vision import grasp, relations
from vexm_bt.vision.perception import PerceivedObject


def test_crop_is_square_widened_and_black_outside_the_image():
    rgb = np.full((240, 320, 3), 200, np.uint8)
    rgb[100:140, 150:170] = (255, 0, 0)  # the hand's box, red
    c = grasp.crop(rgb, (150, 100, 170, 140))
    assert c.shape == (3, grasp.SIZE, grasp.SIZE) and c.dtype == np.float32
    mid = grasp.SIZE // 2
    assert c[0, mid, mid] == pytest.approx(1.0) and c[1, mid, mid] == pytest.approx(0.0)
    # widened on every side: the grey around the box is in the crop too
    assert c[1, mid, 1] == pytest.approx(200 / 255, abs=0.01) and c[1, 1, mid] == pytest.approx(200 / 255, abs=0.01)
    edge = grasp.crop(rgb, (300, 220, 320, 240))  # a hand at the frame's corner
    assert edge[:, -1, -1].max() == 0.0  # beyond the image: black
    moved = grasp.crop(rgb, (150, 100, 170, 140), jitter=np.array([0.3, 0.0, 0.0]))
    assert not np.allclose(moved, c)


def _dataset(folder, views, close=()):
    """A dataset folder in the format vexm sim dataset writes: views = [(box or None, held item or None)]; the views
    numbered in ``close`` have the person's hand at the gripper."""
    (folder / "rgb").mkdir(parents=True)
    images, annotations, relations = [], [], []
    for k, (box, held) in enumerate(views):
        cv2.imwrite(str(folder / "rgb" / f"{k:06d}.png"), np.full((240, 320, 3), 40 * k % 255, np.uint8))
        images.append({"id": k, "file_name": f"rgb/{k:06d}.png", "width": 320, "height": 240})
        if box is not None:
            cls = 16 if held else 15
            annotations.append({"id": k, "image_id": k, "category_id": cls, "bbox": [box[0], box[1], box[2] - box[0], box[3] - box[1]]})
        atoms = [{"atom": f"(holding robot {held})", "predicate": "holding", "args": ["robot", held], "visible": True}] if held else []
        if k in close:
            atoms.append({"atom": "(closeto robothand hand)", "predicate": "closeto", "args": ["robothand", "hand"], "visible": True})
        relations.append({"image_id": k, "atoms": atoms})
    categories = [{"id": 15, "name": "robothand_empty"}, {"id": 16, "name": "robothand_holding"}, {"id": 3, "name": "hammer"}]
    (folder / "annotations.json").write_text(json.dumps({"images": images, "annotations": annotations, "categories": categories,
                                                         "relations": relations}))
    return folder


def test_hand_views_label_from_the_atoms_and_skip_views_without_the_hand(tmp_path):
    folder = _dataset(tmp_path / "ds", [((10, 10, 40, 50), None), ((100, 80, 140, 130), "hammer"), (None, None)], close={1})
    views = grasp.hand_views([folder])
    assert [(box, grasp.CLASSES[label], near, holds) for _, box, label, near, holds in views] == [
        ((10, 10, 40, 50), "empty", 0, 0), ((100, 80, 140, 130), "hammer", 1, 0)]
    assert views[0][0].shape == (240, 320, 3)


def test_train_save_load_and_classify(tmp_path):
    folder = _dataset(tmp_path / "ds", [((10, 10, 40, 50), None), ((100, 80, 140, 130), "hammer")] * 4, close={1, 3})
    out = tmp_path / "models"
    out.mkdir()
    manifest = grasp.train_grasp([folder], [folder], out, epochs=1, seed=0, command="vexm train grasp --data ds")
    assert manifest["sha256"] and manifest["train_views"] == 8 and manifest["metrics"]["train"]["n"] == 8
    assert manifest["train_views_hand_close"] == 2 and manifest["outputs"] == list(grasp.OUTPUTS)
    assert manifest["metrics"]["val"]["hand_close"] | {"tpr": None, "tnr": None} == {"n_close": 2, "n_apart": 6, "tpr": None, "tnr": None}
    classifier = grasp.load(out)
    p = classifier.of_box([np.zeros((240, 320, 3), np.uint8)] * 2, (10, 10, 40, 50))
    assert set(p) == {*grasp.CLASSES, grasp.CLOSE, grasp.HOLDS}
    assert sum(p[c] for c in grasp.CLASSES) == pytest.approx(1.0, abs=1e-5) and 0.0 < p[grasp.CLOSE] < 1.0 and 0.0 < p[grasp.HOLDS] < 1.0


def test_load_absent_is_none_and_bad_files_are_one_error(tmp_path):
    assert grasp.load(tmp_path) is None
    folder = _dataset(tmp_path / "ds", [((10, 10, 40, 50), None), ((100, 80, 140, 130), "hammer")])
    out = tmp_path / "models"
    out.mkdir()
    grasp.train_grasp([folder], [], out, epochs=1, seed=0, command="vexm train grasp")
    weights, manifest = out / grasp.FILE, out / grasp.FILE.replace(".pt", ".manifest.json")
    good = manifest.read_text()
    manifest.write_text(good.replace('"size": 48', '"size": 64'))
    with pytest.raises(ModelFileError, match="crop size"):
        grasp.load(out)
    manifest.write_text(json.dumps({k: v for k, v in json.loads(good).items() if k != "outputs"}))  # an older model
    with pytest.raises(ModelFileError, match="hand-over output"):
        grasp.load(out)
    manifest.write_text(good)
    data = weights.read_bytes()
    weights.write_bytes(data[:100])
    with pytest.raises(ModelFileError, match="checksum") as exc:
        grasp.load(out)
    assert exc.value.fix.startswith("retrain it with: vexm train grasp")
    weights.write_bytes(data[:100])  # truncated, and the manifest made to agree: still one clear error
    from vexm_bt.vision.model_files import sha256

    manifest.write_text(json.dumps(json.loads(good) | {"sha256": sha256(weights)}))
    with pytest.raises(ModelFileError, match="not a readable weights file"):
        grasp.load(out)


def test_holding_and_free_read_the_hands_crop_where_there_is_one():
    p = cup_on_table_perception()
    cup = p.objects["cup"]
    contents = {c: 0.0 for c in grasp.CLASSES} | {"cup": 0.8, "empty": 0.2}
    p.objects["robothand"] = PerceivedObject("robothand", 0.9, (140.0, 90.0, 180.0, 140.0), cup.segment, cup.geometry,
                                             holding=0.8, grasp=contents)
    model = relation_model(0.8)  # no network for holding: without the crop it would read 0
    holding, free = Atom("holding", ("robot", "cup")), Atom("free", ("robot", "robothand"))
    out = model.probabilities([holding, free, Atom("holding", ("robot", "hammer"))], p)
    assert out[holding] == pytest.approx(0.9 * 0.8)
    assert out[free] == pytest.approx(0.9 * 0.2)
    assert out[Atom("holding", ("robot", "hammer"))] == 0.0
    p.objects["robothand"].grasp = None
    assert model.probabilities([holding], p)[holding] == 0.0  # the relation network's answer (none here)


def test_the_hands_closeness_reads_the_crop_where_there_is_one():
    p = cup_on_table_perception()
    cup = p.objects["cup"]
    contents = {c: 0.0 for c in grasp.CLASSES} | {"cup": 0.9, "empty": 0.1, grasp.CLOSE: 0.7}
    p.objects["robothand"] = PerceivedObject("robothand", 0.8, (140.0, 90.0, 180.0, 140.0), cup.segment, cup.geometry,
                                             holding=0.9, grasp=contents)
    close = Atom("closeto", ("robothand", "hand"))
    model = relation_model(0.8)
    # no person's hand detected at all: the crop around the robot's own hand still shows it
    assert model.probabilities([close], p)[close] == pytest.approx(0.8 * 0.7)
    p.objects["robothand"].grasp = contents | {grasp.CLOSE: 0.05}
    assert model.probabilities([close], p)[close] == pytest.approx(0.8 * 0.05)  # the person withdrew their hand


def test_which_item_is_held_takes_the_detector_where_it_finds_the_item_at_the_hand():
    hand = (100.0, 100.0, 140.0, 140.0)
    misnamed = {c: 0.0 for c in grasp.CLASSES} | {"empty": 0.1, "spanner": 0.8, "spraybottle": 0.1}
    # the crop is sure the hand holds something, and calls it a spanner; the detector sees the bottle at the hand
    at_hand = grasp.holding_probability(misnamed, "spraybottle", (110.0, 130.0, 140.0, 190.0), 0.85, hand)
    assert at_hand == pytest.approx(0.9 * 0.85)
    far = grasp.holding_probability(misnamed, "spraybottle", (250.0, 10.0, 280.0, 60.0), 0.85, hand)
    assert far == pytest.approx(0.1)  # the crop alone: 0.9 * 0.1 / 0.9
    empty = {c: 0.0 for c in grasp.CLASSES} | {"empty": 1.0}
    assert grasp.holding_probability(empty, "spraybottle", (110.0, 130.0, 140.0, 190.0), 0.99, hand) == 0.0  # a slip: nothing held
    assert grasp.at_hand((0, 0, 10, 10), hand) is False and grasp.at_hand((110, 110, 120, 120), hand) is True


def _cup_with_robot_hand(crop: dict, holding: float):
    """The cup-on-table perception with the robot's hand beside the cup, its crop reading ``crop``."""
    p = cup_on_table_perception()
    cup = p.objects["cup"]
    p.objects["robothand"] = PerceivedObject("robothand", 1.0, (140.0, 90.0, 180.0, 140.0), cup.segment, cup.geometry,
                                             holding=holding, grasp=crop)
    return p, cup


def test_the_persons_hand_at_the_gripper_reads_the_crop():
    crop = {c: 0.0 for c in grasp.CLASSES} | {"empty": 0.9, grasp.CLOSE: 0.9, grasp.HOLDS: 0.8}
    p, cup = _cup_with_robot_hand(crop, holding=0.1)
    model = relation_model(0.8)
    free, holds_cup = Atom("free", ("person", "hand")), Atom("holding", ("person", "cup"))
    holds_hammer = Atom("holding", ("person", "hammer"))
    out = model.probabilities([free, holds_cup, holds_hammer], p)
    # the robot's hand is empty (0.9) and the person's holds something (0.8): the item passed over
    assert out[free] == pytest.approx(0.9 * (1 - 0.8 * 0.9))
    assert out[holds_cup] == pytest.approx(0.9 * 0.8 * 0.9 * 0.9)  # the cup's box lies at the hand; its p is 0.9
    assert out[holds_hammer] == 0.0  # not seen
    # before a hand-over the item is still in the robot's hand: the person's hand is free, whatever P(holds) says
    still = crop | {"empty": 0.05, "cup": 0.95}
    p.objects["robothand"].grasp = still
    out = model.probabilities([free, holds_cup], p)
    assert out[free] == pytest.approx(0.9 * (1 - 0.8 * 0.05)) and out[holds_cup] < 0.1
    p.objects["robothand"].grasp = crop | {grasp.CLOSE: 0.2}  # the person's hand is not at the gripper: the crop says nothing
    out = model.probabilities([free], p)
    assert out[free] == 0.0  # no person's hand detected, and the hands model has nothing to say


def test_the_persons_hand_holds_by_the_more_certain_of_the_crop_and_the_hands_detector():
    crop = {c: 0.0 for c in grasp.CLASSES} | {"empty": 1.0, grasp.CLOSE: 0.85, grasp.HOLDS: 0.29}
    p, cup = _cup_with_robot_hand(crop, holding=0.0)
    assert relations.given_at_gripper(p) == pytest.approx(0.85 * 0.29)  # no person's hand detected: the crop says
    hand = PerceivedObject("hand", 0.62, (170.0, 80.0, 200.0, 115.0), cup.segment, cup.geometry, holding=1.0)
    p.objects["hand"] = hand
    assert relations.given_at_gripper(p) == pytest.approx(0.85 * 0.62)  # the detector sees it holding, at the gripper
    hand.box = (10.0, 10.0, 30.0, 30.0)
    assert relations.given_at_gripper(p) == pytest.approx(0.85 * 0.29)  # a holding hand elsewhere says nothing here
    hand.box, hand.holding = (170.0, 80.0, 200.0, 115.0), 0.1
    assert relations.given_at_gripper(p) == pytest.approx(0.85 * 0.29)  # the detector's empty hand does not lower it


def test_an_item_between_fingers_the_arm_says_hold_nothing_is_in_the_persons_hand():
    """The crop read a screwdriver just given at 0.98 and P(holds) under 0.05: the arm's hand holds nothing, so the
    item between its fingers is in the person's hand there."""
    crop = {c: 0.0 for c in grasp.CLASSES} | {"empty": 0.02, "screwdriver": 0.98, grasp.CLOSE: 0.6, grasp.HOLDS: 0.03}
    p, _ = _cup_with_robot_hand(crop, holding=0.0)
    assert relations.given_at_gripper(p) == pytest.approx(0.6 * 0.03 * 0.02)  # the arm not asked: its fingers may hold it
    p.objects["robothand"].arm_empty = True
    assert relations.given_at_gripper(p) == pytest.approx(0.6 * 0.98)
    p.objects["robothand"].grasp = crop | {"empty": 0.97, "screwdriver": 0.03}  # nothing between the fingers: it fell
    assert relations.given_at_gripper(p) == pytest.approx(0.6 * 0.03)


def test_the_item_at_a_gripper_whose_fingers_stopped_on_something_is_the_robots_not_the_persons():
    """The crop read the robot's hand empty at a screwdriver held out to the person and the hands detector their
    hand holding it: with the arm saying its fingers stopped on something, no hand-over began, and their hand is
    free (bring 9813 in the robot world)."""
    crop = {c: 0.0 for c in grasp.CLASSES} | {"empty": 0.9, grasp.CLOSE: 0.9, grasp.HOLDS: 0.8}
    p, cup = _cup_with_robot_hand(crop, holding=0.1)
    model = relation_model(0.8)
    free = Atom("free", ("person", "hand"))
    assert relations.given_at_gripper(p) == pytest.approx(0.9 * 0.8 * 0.9)  # the arm not asked: given, from the crop
    p.own_hand_holds = True
    assert relations.given_at_gripper(p) == 0.0
    assert model.probabilities([free], p)[free] == pytest.approx(0.9)  # p(robothand) P(close): at the gripper, free


def test_the_persons_hand_seen_holding_at_a_gripper_that_holds_is_free():
    """The person's hand seen holding beside a cup the robot holds out, the crop not showing their hand at the
    gripper, the robot's own hand hidden: where the kinematics puts it, at their hand, its fingers stopped on the cup."""
    p = cup_on_table_perception()
    cup = p.objects["cup"]
    box = (140.0, 90.0, 180.0, 140.0)
    p.objects["hand"] = PerceivedObject("hand", 0.95, box, cup.segment, cup.geometry, holding=0.71)
    free = Atom("free", ("person", "hand"))
    model = relation_model(0.8)
    assert model.probabilities([free], p)[free] == pytest.approx(0.95 * 0.29)
    p.own_hand_holds = True
    assert model.probabilities([free], p)[free] == pytest.approx(0.95 * 0.29)  # the robot's hand not placed: no word
    ray = p.pose.back_project(np.array([160.0]), np.array([115.0]), np.array([1.0]))[0]
    p.own_hand = ray  # the grasp point 1 m out along the ray through the hand's box
    assert model.probabilities([free], p)[free] == pytest.approx(0.95)
    p.own_hand = p.pose.back_project(np.array([20.0]), np.array([20.0]), np.array([1.0]))[0]  # elsewhere in view
    assert model.probabilities([free], p)[free] == pytest.approx(0.95 * 0.29)
    p.own_hand, p.own_hand_holds = ray, False  # the fingers stopped on nothing: what the hand holds is theirs
    assert model.probabilities([free], p)[free] == pytest.approx(0.95 * 0.29)
