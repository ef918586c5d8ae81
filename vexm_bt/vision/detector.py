"""The two region-proposal detectors (paper Sec. IV-A) on one small backbone.

A VGG-like backbone with batch norm (stride 8, dilated last block, sized for a 2-core CPU)
gives the *active features* (the paper's conv5 map). Two Faster R-CNN heads (torchvision's
region proposal network and RoI heads) read it: one for the lab's objects, one for hands
(the robot's and the person's, each holding or empty). One backbone pass serves both, so the
hands model is trained on the frozen backbone of the objects model.

Anchors include aspect ratios 1:4 and 4:1 and an 8 px size: the thin tools (screwdriver,
spanner) are 7-8 px on their short side at 320 x 240 and the usual 0.5/1/2 ratios give most of
them no anchor at IoU >= 0.5.
"""

from __future__ import annotations

import torch
import torch.nn.functional as F
from torch import nn
from torchvision.models.detection.anchor_utils import AnchorGenerator
from torchvision.models.detection.faster_rcnn import FastRCNNPredictor, TwoMLPHead
from torchvision.models.detection.image_list import ImageList
from torchvision.models.detection.roi_heads import RoIHeads
from torchvision.models.detection.rpn import RegionProposalNetwork
from torchvision.ops import MultiScaleRoIAlign, batched_nms
from torchvision.ops import boxes as box_ops

# what each model detects (index 0 is the background); the dataset's category names
OBJECT_CLASSES: tuple[str, ...] = (
    "spraybottle", "screwdriver", "hammer", "cup", "bottle", "spanner",
    "table", "shelf", "chair", "toolbox", "door", "tvmonitor", "floor", "person",
    "distractor",  # things the language does not name: learned so they are not taken for a cup or a bottle
)
HAND_CLASSES: tuple[str, ...] = ("robothand_empty", "robothand_holding", "hand_empty", "hand_holding")
# run-time proposals per model: the lab's objects are many and some thin, hands at most three
TEST_PROPOSALS = {"objects": 150, "hands": 40}

FEATURE_CHANNELS = 128
ANCHOR_SIZES = (8, 16, 32, 64, 128)
ANCHOR_RATIOS = (0.25, 0.5, 1.0, 2.0, 4.0)
MEAN = (0.45, 0.45, 0.45)
STD = (0.25, 0.25, 0.25)


def _conv(cin: int, cout: int, stride: int = 1, dilation: int = 1) -> list[nn.Module]:
    return [nn.Conv2d(cin, cout, 3, stride, padding=dilation, dilation=dilation, bias=False), nn.BatchNorm2d(cout),
            nn.ReLU(inplace=True)]


class Backbone(nn.Module):
    """RGB (N, 3, H, W) in [0, 1] -> active features (N, 128, H/8, W/8)."""

    out_channels = FEATURE_CHANNELS

    def __init__(self):
        super().__init__()
        c = FEATURE_CHANNELS
        self.stage1 = nn.Sequential(*_conv(3, 16, stride=2), *_conv(16, 32))  # stride 2
        self.stage2 = nn.Sequential(nn.MaxPool2d(2), *_conv(32, 64), *_conv(64, 64))  # stride 4
        # the last block: dilations widen the receptive field to whole tables at no cost in resolution
        self.conv5 = nn.Sequential(nn.MaxPool2d(2), *_conv(64, c), *_conv(c, c, dilation=2), *_conv(c, c, dilation=4))
        self.register_buffer("mean", torch.tensor(MEAN).view(1, 3, 1, 1), persistent=False)
        self.register_buffer("std", torch.tensor(STD).view(1, 3, 1, 1), persistent=False)

    def forward(self, rgb: torch.Tensor) -> torch.Tensor:
        x = (rgb - self.mean) / self.std
        return self.conv5(self.stage2(self.stage1(x)))


class SmallRPNHead(nn.Module):
    """torchvision's RPN head with a narrower shared convolution (half the channels)."""

    def __init__(self, in_channels: int, num_anchors: int, mid: int = 64):
        super().__init__()
        self.conv = nn.Sequential(nn.Conv2d(in_channels, mid, 3, padding=1), nn.ReLU(inplace=True))
        self.cls_logits = nn.Conv2d(mid, num_anchors, 1)
        self.bbox_pred = nn.Conv2d(mid, num_anchors * 4, 1)
        for layer in (self.cls_logits, self.bbox_pred):
            nn.init.normal_(layer.weight, std=0.01)
            nn.init.constant_(layer.bias, 0)

    def forward(self, features: list[torch.Tensor]) -> tuple[list[torch.Tensor], list[torch.Tensor]]:
        hidden = [self.conv(f) for f in features]
        return [self.cls_logits(h) for h in hidden], [self.bbox_pred(h) for h in hidden]


class DetectorHeads(nn.Module):
    """One detector's region proposal network and RoI heads over the shared active features."""

    def __init__(self, classes: tuple[str, ...], channels: int = FEATURE_CHANNELS, representation: int = 256,
                 proposals_test: int = 150):
        super().__init__()
        self.classes = classes
        anchors = AnchorGenerator(sizes=(ANCHOR_SIZES,), aspect_ratios=(ANCHOR_RATIOS,))
        self.rpn = RegionProposalNetwork(
            anchors, SmallRPNHead(channels, anchors.num_anchors_per_location()[0]),
            fg_iou_thresh=0.7, bg_iou_thresh=0.3, batch_size_per_image=256, positive_fraction=0.5,
            pre_nms_top_n={"training": 1000, "testing": 4 * proposals_test},
            post_nms_top_n={"training": 400, "testing": proposals_test},
            nms_thresh=0.7)
        pool = MultiScaleRoIAlign(featmap_names=["0"], output_size=7, sampling_ratio=2)
        self.roi_heads = RoIHeads(
            pool, TwoMLPHead(channels * 49, representation), FastRCNNPredictor(representation, len(classes) + 1),
            fg_iou_thresh=0.5, bg_iou_thresh=0.5, batch_size_per_image=128, positive_fraction=0.25,
            bbox_reg_weights=None, score_thresh=0.05, nms_thresh=0.5, detections_per_img=40)

    def set_test_proposals(self, n: int) -> None:
        """Proposals kept at run time (4 n before the RPN's NMS): fewer is faster, too few misses small objects."""
        self.rpn._pre_nms_top_n["testing"] = 4 * n
        self.rpn._post_nms_top_n["testing"] = n

    def losses(self, images: ImageList, features: torch.Tensor, targets: list[dict]) -> dict[str, torch.Tensor]:
        """Training losses (RPN objectness and box, RoI classification and box) for a batch."""
        feats = {"0": features}
        proposals, rpn_losses = self.rpn(images, feats, targets)
        _, roi_losses = self.roi_heads(feats, proposals, images.image_sizes, targets)
        return {**rpn_losses, **roi_losses}

    @torch.no_grad()
    def detect(self, images: ImageList, features: torch.Tensor, score_thresh: float = 0.3,
               nms_thresh: float = 0.5) -> list[dict[str, torch.Tensor]]:
        """Detections per image: ``boxes`` (x0, y0, x1, y1), ``labels`` (1-based), ``scores`` and
        ``probs``, the full softmax over background and classes of each kept box (eq. 1 sums it)."""
        feats = {"0": features}
        proposals, _ = self.rpn(images, feats)
        heads = self.roi_heads
        pooled = heads.box_head(heads.box_roi_pool(feats, proposals, images.image_sizes))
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
