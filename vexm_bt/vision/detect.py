"""Both detectors on one backbone pass, and the stable boxes of eq. 1 over the frame buffer.

``Detectors.detect(rgb)`` gives a frame's detections of both models (every box with the full
softmax of its model) and the active features (the fused stride-4 map) the segmentation reads.
``stable_boxes`` reads eq. 1 as it can be computed: the paper's formula, an argmax over the
buffer of a summed softmax, is garbled as printed (the sum runs over the index the argmax takes).
Our reading: detections of one class in different frames of the buffer that overlap (IoU >= 0.5)
are one object; its probability p(ob | phi) is its class's softmax summed over the L frames
(0 for a frame that missed it) divided by L, so an object seen in only some frames is less
certain; its stable box is the box of the frame where its softmax was highest (the argmax).
One stable box per class: the language names each object once in a scene (every track of the classes
asked for: the person's two hands, of which perception keeps the one that takes things).
"""

from __future__ import annotations

import dataclasses
from collections.abc import Collection, Sequence
from pathlib import Path

import numpy as np

SCORE_THRESH = 0.3  # a box below this class probability is not kept in a frame


@dataclasses.dataclass
class FrameDetections:
    """One frame through both detectors: boxes (K, 4) x0 y0 x1 y1, class names, class probability,
    and the active features (C, H/4, W/4) of the frame."""

    boxes: np.ndarray
    classes: list[str]
    scores: np.ndarray
    features: np.ndarray


@dataclasses.dataclass(frozen=True)
class StableBox:
    """An object of the stream: its class, stable box, p(ob | phi) over the buffer and the frame it came from."""

    cls: str
    box: tuple[float, float, float, float]
    prob: float
    frame: int


ENGINES = ("auto", "onnx", "torch")


class Detectors:
    """The objects and the hands detectors, loaded from ``models_dir`` (``models/`` by default).

    ``engine`` runs the shared backbone: "onnx" in ONNX Runtime (vexm_bt/vision/onnx_backbone.py),
    "torch" in torch, "auto" in ONNX Runtime where its file and package are there, else torch."""

    def __init__(self, models_dir: Path | None = None, threads: int | None = None, engine: str = "auto"):
        import torch

        from vexm_bt.vision import model_files, onnx_backbone

        if engine not in ENGINES:
            raise ValueError(f"engine must be one of {ENGINES}, got {engine!r}")
        if threads:
            torch.set_num_threads(threads)
        self.backbone, self.objects, self.objects_manifest = model_files.load_objects(models_dir)
        self.hands, self.hands_manifest = model_files.load_hands(models_dir, self.objects_manifest, self.backbone.out_channels)
        fast = None
        if engine != "torch":
            fast = onnx_backbone.load(Path(models_dir or model_files.MODELS_DIR), self.objects_manifest["sha256"], threads,
                                      required=engine == "onnx")
        self.run_backbone = fast or self.backbone
        self.engine = "onnx" if fast is not None else "torch"
        self._torch = torch

    def features(self, rgb: np.ndarray):
        """The image as a (1, 3, H, W) tensor and its feature pyramid (see ``detector.Backbone``)."""
        torch = self._torch
        x = torch.from_numpy(np.ascontiguousarray(rgb)).permute(2, 0, 1)[None].float().div_(255.0)
        with torch.no_grad():
            return x, self.run_backbone(x)

    def detect(self, rgb: np.ndarray, score_thresh: float = SCORE_THRESH) -> FrameDetections:
        from vexm_bt.vision.detector import active_features, image_list

        x, feats = self.features(rgb)
        images = image_list(x)
        boxes, classes, scores = [], [], []
        for heads in (self.objects, self.hands):
            det = heads.detect(images, feats, score_thresh=score_thresh)[0]
            boxes.append(det["boxes"].numpy())
            classes += [heads.classes[int(k) - 1] for k in det["labels"]]
            scores.append(det["scores"].numpy())
        return FrameDetections(np.concatenate(boxes).reshape(-1, 4), classes, np.concatenate(scores), active_features(feats)[0].numpy())


def box_iou(a: Sequence[float], b: Sequence[float]) -> float:
    ix = max(0.0, min(a[2], b[2]) - max(a[0], b[0]))
    iy = max(0.0, min(a[3], b[3]) - max(a[1], b[1]))
    inter = ix * iy
    union = (a[2] - a[0]) * (a[3] - a[1]) + (b[2] - b[0]) * (b[3] - b[1]) - inter
    return inter / union if union > 0 else 0.0


def stable_boxes(frames: Sequence[FrameDetections], iou: float = 0.5, every_track: Collection[str] = ()) -> list[StableBox]:
    """Eq. 1 over a buffer of frames (see the module docstring for the reading): one box per class, its best
    track's; every track of the classes in ``every_track`` (the person has two hands)."""
    if not frames:
        return []
    tracks: dict[str, list[dict]] = {}
    for f, det in enumerate(frames):
        for box, cls, score in zip(det.boxes, det.classes, det.scores):
            box = tuple(float(v) for v in box)
            group = tracks.setdefault(cls, [])
            match = max(group, key=lambda t: box_iou(t["box"], box), default=None)
            if match is not None and box_iou(match["box"], box) >= iou:
                # one box per object and frame: keep the frame's most probable one
                match["per_frame"][f] = max(match["per_frame"].get(f, 0.0), float(score))
                if score > match["best"]:
                    match.update(best=float(score), box=box, frame=f)
            else:
                group.append({"box": box, "best": float(score), "frame": f, "per_frame": {f: float(score)}})
    out = []
    for cls, group in tracks.items():
        kept = group if cls in every_track else [max(group, key=lambda t: sum(t["per_frame"].values()))]
        out += [StableBox(cls, t["box"], sum(t["per_frame"].values()) / len(frames), t["frame"]) for t in kept]
    return sorted(out, key=lambda s: -s.prob)
