"""The small-object detector's design (vexm_bt/vision/detector.py) and its training data pipeline
(vexm_bt/vision/detection_data.py): what each choice promises, checked on synthetic inputs."""

from __future__ import annotations

import numpy as np
import pytest

torch = pytest.importorskip("torch")


def test_pyramid_levels_and_active_features_at_stride_4():
    from vexm_bt.vision.detector import FEATURE_CHANNELS, LEVELS, Backbone, active_features

    backbone = Backbone().eval()
    with torch.no_grad():
        feats = backbone(torch.rand(1, 3, 240, 320))
    assert list(feats) == list(LEVELS)
    assert [tuple(f.shape[-2:]) for f in feats.values()] == [(60, 80), (30, 40), (15, 20), (8, 10)]
    assert active_features(feats).shape == (1, FEATURE_CHANNELS, 60, 80)
    assert not any(getattr(m, "dilation", (1, 1)) != (1, 1) for m in backbone.modules())  # no dilation erasing detail


def test_anchors_give_small_thin_boxes_a_positive_anchor():
    """Every item-sized box (6-40 px, ratios 1:4 to 4:1) has an anchor at IoU >= the RPN's positive threshold."""
    from torchvision.ops import box_iou

    from vexm_bt.vision.detector import OBJECT_CLASSES, RPN_POSITIVE_IOU, DetectorHeads, image_list

    heads = DetectorHeads(OBJECT_CLASSES)
    images = image_list(torch.zeros(1, 3, 240, 320))
    feats = [torch.zeros(1, 48, 60, 80), torch.zeros(1, 48, 30, 40), torch.zeros(1, 48, 15, 20), torch.zeros(1, 48, 8, 10)]
    anchors = heads.rpn.anchor_generator(images, feats)[0]
    rng = np.random.default_rng(0)
    boxes = []
    for _ in range(300):
        short = rng.uniform(6, 40)
        ratio = rng.uniform(1, 4)
        w, h = (short, short * ratio) if rng.random() < 0.5 else (short * ratio, short)
        x, y = rng.uniform(10, 300 - w), rng.uniform(10, 230 - h)
        boxes.append([x, y, x + w, y + h])
    best = box_iou(torch.tensor(boxes, dtype=torch.float32), anchors).max(1).values
    assert float((best >= RPN_POSITIVE_IOU).float().mean()) >= 0.9


def test_class_weights_favour_rare_classes():
    from vexm_bt.vision.detector import HAND_CLASSES, DetectorHeads

    heads = DetectorHeads(HAND_CLASSES)
    heads.set_class_weights([1000, 100, 10, 100])
    w = heads.roi_heads.class_weights.tolist()
    assert w[0] == 1.0  # the background
    assert w[3] > w[2] == w[4] > w[1]
    assert max(w) <= 4.0 and min(w) >= 0.25


def test_training_losses_run_and_weights_reach_the_loss():
    """A weighted RoI loss differs from the unweighted one on the same batch (the weights are used)."""
    from vexm_bt.vision.detector import HAND_CLASSES, Backbone, DetectorHeads, image_list

    torch.manual_seed(0)
    backbone, heads = Backbone(), DetectorHeads(HAND_CLASSES)
    x = torch.rand(2, 3, 240, 320)
    targets = [{"boxes": torch.tensor([[100.0, 100.0, 130.0, 120.0]]), "labels": torch.tensor([2])}] * 2
    losses = []
    for weights in ([1, 1, 1, 1], [1, 1000, 1, 1]):
        heads.set_class_weights(weights, cap=100.0)
        torch.manual_seed(1)
        losses.append(heads.losses(image_list(x), backbone(x), targets))
    assert set(losses[0]) == {"loss_objectness", "loss_rpn_box_reg", "loss_classifier", "loss_box_reg"}
    assert all(torch.isfinite(v) for v in losses[0].values())
    assert not torch.isclose(losses[0]["loss_classifier"], losses[1]["loss_classifier"])


def _set(n=6):
    from vexm_bt.vision.detection_data import DetectionSet

    rgb = np.full((n, 240, 320, 3), 120, np.uint8)
    boxes = [np.array([[50, 60, 90, 100], [0, 180, 320, 240]], np.float32) for _ in range(n)]
    labels = [np.array([1, 13]) for _ in range(n)]
    labels[0] = np.array([13, 13])
    return DetectionSet(rgb, boxes, labels, ("a",) * 15)


def test_scale_jitter_moves_boxes_with_the_image():
    from vexm_bt.vision.detection_data import _scale_jitter

    image = np.zeros((240, 320, 3), np.float32)
    image[100:140, 140:180] = 1.0  # the box's pixels, far enough from the edges to stay whole
    boxes, labels = np.array([[140, 100, 180, 140]], np.float32), np.array([1])
    for scale in (0.8, 1.25):
        out, b, lab = _scale_jitter(image, boxes, labels, scale, np.random.default_rng(3))
        assert out.shape == image.shape and len(b) == 1 and lab.tolist() == [1]
        x0, y0, x1, y1 = b[0].round().astype(int)
        assert out[y0 + 2:y1 - 2, x0 + 2:x1 - 2].mean() > 0.95  # the box still frames the white patch
        assert abs((x1 - x0) - 40 * scale) <= 1.5


def test_paste_adds_the_item_box_where_its_pixels_went_and_avoids_protected_boxes():
    from vexm_bt.vision.detection_data import _paste

    patch = np.full((10, 20, 3), 255, np.uint8)
    mask = np.zeros((10, 20), bool)
    mask[2:8, 3:17] = True
    image = np.zeros((240, 320, 3), np.float32)
    protect = np.array([[0, 0, 320, 100]], np.float32)  # the top part may not be covered
    out, boxes, labels = _paste(image, np.zeros((0, 4), np.float32), np.zeros(0, np.int64), [(patch, mask, 4)],
                                np.random.default_rng(5), protect)
    assert labels.tolist() == [4]
    x0, y0, x1, y1 = boxes[0].astype(int)
    assert y0 >= 100
    assert out[y0:y1, x0:x1].min() == 1.0 and out.sum() == pytest.approx((x1 - x0) * (y1 - y0) * 3)


def test_sampling_weights_boost_images_with_the_wanted_labels():
    from vexm_bt.vision.detection_data import sampling_weights

    data = _set()
    w = sampling_weights(data, (1,), 3.0)
    assert w.sum() == pytest.approx(1.0)
    assert w[1] == pytest.approx(3 * w[0])


def test_split_targets_between_objects_and_hands():
    from vexm_bt.vision.train_detector import _split

    t = [{"boxes": torch.arange(12, dtype=torch.float32).view(3, 4), "labels": torch.tensor([2, 16, 19])}]
    objects, hands = _split(t, 15)
    assert objects[0]["labels"].tolist() == [2] and hands[0]["labels"].tolist() == [1, 4]
    assert hands[0]["boxes"].shape == (2, 4)


def test_paste_of_a_cut_out_too_tall_for_the_lower_part_changes_nothing():
    from vexm_bt.vision.detection_data import _paste

    patch, mask = np.full((232, 20, 3), 255, np.uint8), np.ones((232, 20), bool)  # 0.8x: 186 px, more than 3/4 of 240
    image = np.zeros((240, 320, 3), np.float32)
    boxes, labels = np.zeros((0, 4), np.float32), np.zeros(0, np.int64)
    for seed in range(5):
        out, b, lab = _paste(image, boxes, labels, [(patch, mask, 2)], np.random.default_rng(seed), np.zeros((0, 4), np.float32))
        assert len(b) == 0 and out.sum() == 0


def test_fast_rpn_gives_the_proposals_of_torchvisions_rpn():
    from torchvision.models.detection.rpn import RegionProposalNetwork

    from vexm_bt.vision.detector import OBJECT_CLASSES, Backbone, DetectorHeads, image_list

    torch.manual_seed(2)
    backbone, heads = Backbone().eval(), DetectorHeads(OBJECT_CLASSES).eval()
    x = torch.rand(2, 3, 240, 320)
    with torch.no_grad():
        feats = backbone(x)
        fast, _ = heads.rpn(image_list(x), feats)
        fast_again, _ = heads.rpn(image_list(x), feats)  # the cached anchors
        plain, _ = RegionProposalNetwork.forward(heads.rpn, image_list(x), feats)
    for a, b, c in zip(fast, fast_again, plain):
        assert a.shape == c.shape and a.shape[0] > 0
        assert torch.allclose(a, c, atol=1e-4) and torch.equal(a, b)


def test_stream_runs_the_detectors_once_for_an_identical_frame():
    from collections import deque

    from vexm_bt.vision.geometry import CameraPose
    from vexm_bt.vision.stream import VisualStream

    calls = []

    class Counting:
        def detect(self, rgb):
            calls.append(rgb.copy())
            return object()

    stream = VisualStream.__new__(VisualStream)
    stream.detectors, stream.buffer, stream.frames, stream.pose, stream._last = Counting(), 3, deque(maxlen=3), None, None
    pose = CameraPose(200.0, 200.0, 160.0, 120.0, np.zeros(3), np.array([1.0, 0, 0]), np.array([0, 0, 1.0]))
    rgb, depth = np.zeros((240, 320, 3), np.uint8), np.ones((240, 320))
    first = stream.push(rgb, depth, pose)
    assert stream.push(rgb.copy(), depth, pose) is first and len(calls) == 1
    other = rgb.copy()
    other[0, 0, 0] = 1
    assert stream.push(other, depth, pose) is not first and len(calls) == 2
    assert len(stream.frames) == 3
