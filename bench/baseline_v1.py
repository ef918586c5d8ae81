"""The previous detector design (stride 8, dilated last block, one feature map), frozen here as the latency
baseline of ``bench_vision.py --baseline-models DIR``. Its weights are the ones committed before the
small-object detector: ``git show a7a021d:models/detector_objects.pt > DIR/detector_objects.pt`` (and
``detector_hands.pt``). Only inference: nothing in the product imports this file."""

from __future__ import annotations

from pathlib import Path

import torch
from torch import nn
from torchvision.models.detection.anchor_utils import AnchorGenerator
from torchvision.models.detection.faster_rcnn import FastRCNNPredictor, TwoMLPHead
from torchvision.models.detection.roi_heads import RoIHeads
from torchvision.models.detection.rpn import RegionProposalNetwork
from torchvision.ops import MultiScaleRoIAlign

from vexm_bt.vision.detector import HAND_CLASSES, OBJECT_CLASSES


def _conv(cin, cout, stride=1, dilation=1):
    return [nn.Conv2d(cin, cout, 3, stride, padding=dilation, dilation=dilation, bias=False), nn.BatchNorm2d(cout), nn.ReLU(inplace=True)]


class BackboneV1(nn.Module):
    def __init__(self, c: int = 128):
        super().__init__()
        self.stage1 = nn.Sequential(*_conv(3, 16, stride=2), *_conv(16, 32))
        self.stage2 = nn.Sequential(nn.MaxPool2d(2), *_conv(32, 64), *_conv(64, 64))
        self.conv5 = nn.Sequential(nn.MaxPool2d(2), *_conv(64, c), *_conv(c, c, dilation=2), *_conv(c, c, dilation=4))
        self.register_buffer("mean", torch.full((1, 3, 1, 1), 0.45), persistent=False)
        self.register_buffer("std", torch.full((1, 3, 1, 1), 0.25), persistent=False)

    def forward(self, rgb):
        return {"0": self.conv5(self.stage2(self.stage1((rgb - self.mean) / self.std)))}


class _RPNHeadV1(nn.Module):
    def __init__(self, cin, anchors, mid=64):
        super().__init__()
        self.conv = nn.Sequential(nn.Conv2d(cin, mid, 3, padding=1), nn.ReLU(inplace=True))
        self.cls_logits = nn.Conv2d(mid, anchors, 1)
        self.bbox_pred = nn.Conv2d(mid, anchors * 4, 1)

    def forward(self, features):
        hidden = [self.conv(f) for f in features]
        return [self.cls_logits(h) for h in hidden], [self.bbox_pred(h) for h in hidden]


class HeadsV1(nn.Module):
    def __init__(self, classes, proposals, channels=128):
        super().__init__()
        anchors = AnchorGenerator(sizes=((8, 16, 32, 64, 128),), aspect_ratios=((0.25, 0.5, 1.0, 2.0, 4.0),))
        self.rpn = RegionProposalNetwork(anchors, _RPNHeadV1(channels, 25), 0.7, 0.3, 256, 0.5,
                                         {"training": 1000, "testing": 4 * proposals}, {"training": 400, "testing": proposals}, 0.7)
        self.roi_heads = RoIHeads(MultiScaleRoIAlign(["0"], 7, 2), TwoMLPHead(channels * 49, 256), FastRCNNPredictor(256, len(classes) + 1),
                                  0.5, 0.5, 128, 0.25, None, 0.3, 0.5, 40)


def load_v1(folder: Path):
    """(backbone, objects heads, hands heads) of the previous design, in eval mode."""
    backbone, objects, hands = BackboneV1(), HeadsV1(OBJECT_CLASSES, 150), HeadsV1(HAND_CLASSES, 40)
    state = torch.load(Path(folder) / "detector_objects.pt", map_location="cpu", weights_only=True)
    backbone.load_state_dict({k[9:]: v for k, v in state.items() if k.startswith("backbone.")})
    objects.load_state_dict({k[6:]: v for k, v in state.items() if k.startswith("heads.")})
    state = torch.load(Path(folder) / "detector_hands.pt", map_location="cpu", weights_only=True)
    hands.load_state_dict({k[6:]: v for k, v in state.items() if k.startswith("heads.")})
    return backbone.eval(), objects.eval(), hands.eval()
