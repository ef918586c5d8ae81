"""Detection training data: the simulator's COCO-style datasets (vexm_bt/sim/FORMAT.md) as tensors in memory."""

from __future__ import annotations

import json
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from vexm_bt.errors import VexmError


@dataclass
class DetectionSet:
    """Images (N, H, W, 3) uint8 and, per image, boxes (x0, y0, x1, y1) and 1-based labels of one model's classes."""

    rgb: np.ndarray
    boxes: list[np.ndarray]
    labels: list[np.ndarray]
    classes: tuple[str, ...]

    def __len__(self) -> int:
        return len(self.rgb)


def _read_annotations(folder: Path) -> dict:
    path = folder / "annotations.json"
    if not path.is_file():
        raise VexmError(f"no dataset at {folder} (annotations.json missing)", source=str(folder),
                        fix=f"write one with: vexm sim dataset --n 1200 --seed 101 --out {folder}")
    try:
        return json.loads(path.read_text(encoding="utf-8"))
    except (json.JSONDecodeError, UnicodeDecodeError) as exc:
        raise VexmError(f"unreadable annotations ({exc})", source=str(path), fix="write the dataset again with vexm sim dataset") from None


def load_detection_set(folders: list[Path], classes: tuple[str, ...]) -> DetectionSet:
    """Every image of ``folders`` with its boxes of ``classes`` (others, e.g. the other model's, are left out)."""
    import cv2

    index = {c: i + 1 for i, c in enumerate(classes)}
    rgb, boxes, labels = [], [], []
    for folder in map(Path, folders):
        doc = _read_annotations(folder)
        names = {c["id"]: c["name"] for c in doc["categories"]}
        per_image: dict[int, list] = {img["id"]: [] for img in doc["images"]}
        for ann in doc["annotations"]:
            name = names[ann["category_id"]]
            if name in index:
                x, y, w, h = ann["bbox"]
                per_image[ann["image_id"]].append((x, y, x + w, y + h, index[name]))
        for img in doc["images"]:
            image = cv2.imread(str(folder / img["file_name"]), cv2.IMREAD_COLOR)
            if image is None:
                raise VexmError(f"missing or unreadable image {img['file_name']}", source=str(folder),
                                fix="write the dataset again with vexm sim dataset")
            rgb.append(image[:, :, ::-1])
            rows = np.array(per_image[img["id"]], dtype=np.float32).reshape(-1, 5)
            boxes.append(rows[:, :4])
            labels.append(rows[:, 4].astype(np.int64))
    if not rgb:
        raise VexmError("the datasets hold no images", source=", ".join(map(str, folders)), fix="write one with vexm sim dataset")
    return DetectionSet(np.stack(rgb), boxes, labels, classes)


def batch(data: DetectionSet, indices: np.ndarray, rng: np.random.Generator | None = None):
    """Tensors for some images: RGB (B, 3, H, W) in [0, 1] and torchvision targets; with ``rng``,
    augmented (horizontal flips, brightness and contrast jitter)."""
    import torch

    images = data.rgb[indices].astype(np.float32) / 255.0
    targets = []
    width = images.shape[2]
    for k, i in enumerate(indices):
        boxes = data.boxes[i].copy()
        if rng is not None:
            if rng.random() < 0.5:
                images[k] = images[k, :, ::-1]
                boxes[:, [0, 2]] = width - boxes[:, [2, 0]]
            images[k] = np.clip((images[k] - 0.5) * rng.uniform(0.8, 1.2) + 0.5 + rng.uniform(-0.08, 0.08), 0, 1)
        targets.append({"boxes": torch.from_numpy(boxes), "labels": torch.from_numpy(data.labels[i])})
    return torch.from_numpy(np.ascontiguousarray(images.transpose(0, 3, 1, 2))), targets
