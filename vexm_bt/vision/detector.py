"""The two region-proposal detectors (paper Sec. IV-A) on one small backbone.

The items the checks ask about are small at 320 x 240 (median short side 13-25 px, four in ten
under 16 px), so the backbone keeps detail: five plain stages (stride 2 to 32, batch norm, no
dilation) fused top-down by a feature pyramid (FPN lateral fusion, batch norm in its layers) into
maps at strides 4, 8, 16 and 32. The stride-4 map (``p2``) is the paper's *active features*: the
fused map's last block, which the segmentation reads. Two Faster R-CNN heads (torchvision's region
proposal network and RoI heads over ``MultiScaleRoIAlign``) read the pyramid: one for the lab's
objects, one for hands (the robot's and the person's, each holding or empty). One backbone pass
serves both, so the hands model is trained on the frozen backbone of the objects model.

Choices made for learning small objects from scratch (ScratchDet: batch norm in every head too):
- anchors in sqrt(2) size steps from 6 px, three per level, ratios 1:4 to 4:1 (the thin tools);
- an RPN positive IoU of 0.5 (at 0.7 three in four item boxes have no positive anchor; 0.5 gives nine in ten one);
- RoIs pooled from the level that fits their size with a canonical scale of 112 px, so item boxes
  (under 56 px) pool from the stride-4 map;
- a class-weighted RoI classification loss (items are a small share of the positive RoIs).
"""

from __future__ import annotations

from collections import OrderedDict

import torch
import torch.nn.functional as F
from torch import nn
from torchvision.models.detection.anchor_utils import AnchorGenerator
from torchvision.models.detection.faster_rcnn import FastRCNNPredictor
from torchvision.models.detection.image_list import ImageList
from torchvision.models.detection.roi_heads import RoIHeads
from torchvision.models.detection.rpn import RegionProposalNetwork, concat_box_prediction_layers
from torchvision.ops import MultiScaleRoIAlign, batched_nms
from torchvision.ops import boxes as box_ops
from torchvision.ops.feature_pyramid_network import FeaturePyramidNetwork

from vexm_bt.planning.vocabulary import lab

# what each model detects (index 0 is the background); the dataset's category names
# (a trained model keeps the classes it was trained on in its manifest; they are checked against these at load)
OBJECT_CLASSES: tuple[str, ...] = (
    *lab().items, *lab().landmarks, "person",
    "distractor",  # things the language does not name: learned so they are not taken for a cup or a bottle
)
HAND_CLASSES: tuple[str, ...] = ("robothand_empty", "robothand_holding", "hand_empty", "hand_holding")
# run-time proposals per model: the lab's objects are many and some thin, hands at most three
TEST_PROPOSALS = {"objects": 200, "hands": 40}

FEATURE_CHANNELS = 48  # channels of every pyramid level
LEVELS = ("p2", "p3", "p4", "p5")  # strides 4, 8, 16, 32
ACTIVE_LEVEL = "p2"
STAGE_CHANNELS = (16, 32, 64, 96, 128)  # strides 2, 4, 8, 16, 32
_STEP = 2 ** 0.5
ANCHOR_SIZES = tuple(tuple(round(6 * _STEP ** (3 * lv + k), 1) for k in range(3)) for lv in range(len(LEVELS)))
ANCHOR_RATIOS = (0.25, 0.5, 1.0, 2.0, 4.0)
RPN_POSITIVE_IOU = 0.5
ROI_CANONICAL_SCALE = 112
MEAN = (0.45, 0.45, 0.45)
STD = (0.25, 0.25, 0.25)


def _conv(cin: int, cout: int, stride: int = 1) -> list[nn.Module]:
    return [nn.Conv2d(cin, cout, 3, stride, padding=1, bias=False), nn.BatchNorm2d(cout), nn.ReLU(inplace=True)]


class Backbone(nn.Module):
    """RGB (N, 3, H, W) in [0, 1] -> the feature pyramid {p2: (N, C, H/4, W/4), ..., p5: (N, C, H/32, W/32)}."""

    out_channels = FEATURE_CHANNELS

    def __init__(self):
        super().__init__()
        c = STAGE_CHANNELS
        self.stage1 = nn.Sequential(*_conv(3, c[0], 2), *_conv(c[0], c[0]))
        self.stages = nn.ModuleList(nn.Sequential(*_conv(c[i - 1], c[i], 2), *_conv(c[i], c[i])) for i in range(1, len(c)))
        self.fpn = FeaturePyramidNetwork(list(c[1:]), FEATURE_CHANNELS, norm_layer=nn.BatchNorm2d)
        self.register_buffer("mean", torch.tensor(MEAN).view(1, 3, 1, 1), persistent=False)
        self.register_buffer("std", torch.tensor(STD).view(1, 3, 1, 1), persistent=False)

    def forward(self, rgb: torch.Tensor) -> OrderedDict[str, torch.Tensor]:
        x = self.stage1((rgb - self.mean) / self.std)
        feats = OrderedDict()
        for name, stage in zip(LEVELS, self.stages):
            x = stage(x)
            feats[name] = x
        return self.fpn(feats)


def active_features(feats: dict[str, torch.Tensor]) -> torch.Tensor:
    """The paper's active features: the fused stride-4 map, (N, C, H/4, W/4)."""
    return feats[ACTIVE_LEVEL]


class RPNHead(nn.Module):
    """torchvision's RPN head with batch norm in its shared convolution, applied to every pyramid level."""

    def __init__(self, in_channels: int, num_anchors: int, mid: int = 48):
        super().__init__()
        self.conv = nn.Sequential(*_conv(in_channels, mid))
        self.cls_logits = nn.Conv2d(mid, num_anchors, 1)
        self.bbox_pred = nn.Conv2d(mid, num_anchors * 4, 1)
        for layer in (self.cls_logits, self.bbox_pred):
            nn.init.normal_(layer.weight, std=0.01)
            nn.init.constant_(layer.bias, 0)

    def forward(self, features: list[torch.Tensor]) -> tuple[list[torch.Tensor], list[torch.Tensor]]:
        hidden = [self.conv(f) for f in features]
        return [self.cls_logits(h) for h in hidden], [self.bbox_pred(h) for h in hidden]


class FastRPN(RegionProposalNetwork):
    """torchvision's RPN; at run time only the anchors each level keeps by objectness are decoded (the same
    proposals as decoding all ~100k anchors and then keeping them), and the anchors are computed once per
    image and feature size."""

    _anchor_key: tuple | None = None
    _anchors: torch.Tensor | None = None

    def forward(self, images: ImageList, features: dict[str, torch.Tensor], targets=None):
        if self.training:
            return super().forward(images, features, targets)
        feats = list(features.values())
        objectness, deltas = self.head(feats)
        key = (tuple(images.tensors.shape[-2:]), tuple(tuple(f.shape[-2:]) for f in feats))
        if key != self._anchor_key:  # every image of a batch has the same size: one image's anchors serve all
            one = ImageList(images.tensors[:1], images.image_sizes[:1])
            self._anchors, self._anchor_key = self.anchor_generator(one, [f[:1] for f in feats])[0], key
        n = images.tensors.shape[0]
        per_level = [o[0].numel() for o in objectness]
        objectness, deltas = concat_box_prediction_layers(objectness, deltas)
        objectness, deltas = objectness.view(n, -1), deltas.view(n, -1, 4)
        top = self._get_top_n_idx(objectness, per_level)
        rows = torch.arange(n)[:, None]
        proposals = self.box_coder.decode_single(deltas[rows, top].reshape(-1, 4), self._anchors[top].reshape(-1, 4))
        kept = [min(self.pre_nms_top_n(), c) for c in per_level]
        boxes, _ = self.filter_proposals(proposals.view(n, -1, 4), objectness[rows, top], images.image_sizes, kept)
        return boxes, {}


class BoxHead(nn.Module):
    """Two fully connected layers with batch norm over the pooled RoIs."""

    def __init__(self, in_features: int, representation: int):
        super().__init__()
        self.layers = nn.Sequential(nn.Linear(in_features, representation, bias=False), nn.BatchNorm1d(representation), nn.ReLU(inplace=True),
                                    nn.Linear(representation, representation, bias=False), nn.BatchNorm1d(representation),
                                    nn.ReLU(inplace=True))

    def forward(self, x: torch.Tensor) -> torch.Tensor:
        return self.layers(x.flatten(1))


class WeightedRoIHeads(RoIHeads):
    """torchvision's RoI heads with a class-weighted classification loss in training.

    ``class_weights`` (background first) is set from the training set's box counts, so the few
    item RoIs are not outvoted by the floor and the furniture."""

    def __init__(self, *args, num_classes: int, **kwargs):
        super().__init__(*args, **kwargs)
        self.register_buffer("class_weights", torch.ones(num_classes))

    def forward(self, features, proposals, image_shapes, targets=None):
        if not self.training or targets is None:
            return super().forward(features, proposals, image_shapes, targets)
        proposals, _, labels, regression_targets = self.select_training_samples(proposals, targets)
        pooled = self.box_head(self.box_roi_pool(features, proposals, image_shapes))
        logits, box_regression = self.box_predictor(pooled)
        labels = torch.cat(labels)
        regression_targets = torch.cat(regression_targets)
        loss_classifier = F.cross_entropy(logits, labels, weight=self.class_weights)
        positive = torch.where(labels > 0)[0]
        box_regression = box_regression.reshape(logits.shape[0], box_regression.size(-1) // 4, 4)
        loss_box = F.smooth_l1_loss(box_regression[positive, labels[positive]], regression_targets[positive], beta=1 / 9,
                                    reduction="sum") / max(labels.numel(), 1)
        return [], {"loss_classifier": loss_classifier, "loss_box_reg": loss_box}


class DetectorHeads(nn.Module):
    """One detector's region proposal network and RoI heads over the shared feature pyramid."""

    def __init__(self, classes: tuple[str, ...], channels: int = FEATURE_CHANNELS, representation: int = 256,
                 proposals_test: int = 200):
        super().__init__()
        self.classes = classes
        anchors = AnchorGenerator(sizes=ANCHOR_SIZES, aspect_ratios=(ANCHOR_RATIOS,) * len(ANCHOR_SIZES))
        self.rpn = FastRPN(
            anchors, RPNHead(channels, anchors.num_anchors_per_location()[0]),
            fg_iou_thresh=RPN_POSITIVE_IOU, bg_iou_thresh=0.3, batch_size_per_image=256, positive_fraction=0.5,
            pre_nms_top_n={"training": 600, "testing": 2 * proposals_test},  # per level
            post_nms_top_n={"training": 300, "testing": proposals_test},
            nms_thresh=0.7)
        pool = MultiScaleRoIAlign(featmap_names=list(LEVELS), output_size=7, sampling_ratio=1,
                                  canonical_scale=ROI_CANONICAL_SCALE, canonical_level=4)
        self.roi_heads = WeightedRoIHeads(
            pool, BoxHead(channels * 49, representation), FastRCNNPredictor(representation, len(classes) + 1),
            fg_iou_thresh=0.5, bg_iou_thresh=0.5, batch_size_per_image=96, positive_fraction=0.33,
            bbox_reg_weights=None, score_thresh=0.05, nms_thresh=0.5, detections_per_img=40, num_classes=len(classes) + 1)

    def set_test_proposals(self, n: int) -> None:
        """Proposals kept at run time (2 n per level before the RPN's NMS): fewer is faster, too few misses small objects."""
        self.rpn._pre_nms_top_n["testing"] = 2 * n
        self.rpn._post_nms_top_n["testing"] = n

    def set_class_weights(self, box_counts: list[int], power: float = 0.5, cap: float = 4.0) -> None:
        """Weights of the classification loss from each class's number of training boxes (background: 1):
        (median / count) ** power, within [1 / cap, cap]."""
        counts = torch.tensor([max(int(c), 1) for c in box_counts], dtype=torch.float32)
        w = (counts.median() / counts).pow(power).clamp(1 / cap, cap)
        self.roi_heads.class_weights.copy_(torch.cat([torch.ones(1), w]))

    def losses(self, images: ImageList, features: dict[str, torch.Tensor], targets: list[dict]) -> dict[str, torch.Tensor]:
        """Training losses (RPN objectness and box, RoI classification and box) for a batch."""
        proposals, rpn_losses = self.rpn(images, features, targets)
        _, roi_losses = self.roi_heads(features, proposals, images.image_sizes, targets)
        return {**rpn_losses, **roi_losses}

    @torch.no_grad()
    def detect(self, images: ImageList, features: dict[str, torch.Tensor], score_thresh: float = 0.3,
               nms_thresh: float = 0.5) -> list[dict[str, torch.Tensor]]:
        """Detections per image: ``boxes`` (x0, y0, x1, y1), ``labels`` (1-based), ``scores`` and
        ``probs``, the full softmax over background and classes of each kept box (eq. 1 sums it)."""
        proposals, _ = self.rpn(images, features)
        heads = self.roi_heads
        pooled = heads.box_head(heads.box_roi_pool(features, proposals, images.image_sizes))
        logits, regression = heads.box_predictor(pooled)
        probs_all = F.softmax(logits, -1)
        boxes_all = heads.box_coder.decode(regression, proposals)  # (R, K+1, 4)
        out, start = [], 0
        for props, size in zip(proposals, images.image_sizes):
            n = props.shape[0]
            probs, boxes = probs_all[start:start + n], boxes_all[start:start + n]
            start += n
            score, label = probs[:, 1:].max(1)
            label = label + 1
            box = box_ops.clip_boxes_to_image(boxes[torch.arange(n), label], size)
            keep = (score >= score_thresh) & (box_ops.box_area(box) > 1.0)
            box, score, label, probs = box[keep], score[keep], label[keep], probs[keep]
            keep = batched_nms(box, score, label, nms_thresh)
            out.append({"boxes": box[keep], "labels": label[keep], "scores": score[keep], "probs": probs[keep]})
        return out


def image_list(rgb: torch.Tensor) -> ImageList:
    """A batch of same-size images (N, 3, H, W) as torchvision's ImageList (no resizing: boxes stay in pixels)."""
    h, w = rgb.shape[-2:]
    return ImageList(rgb, [(int(h), int(w))] * rgb.shape[0])


def parameter_count(module: nn.Module) -> int:
    return sum(p.numel() for p in module.parameters())
