"""Detection training data: the simulator's COCO-style datasets (vexm_bt/dataset/FORMAT.md) as tensors in memory."""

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


def item_bank(folders: list[Path], classes: tuple[str, ...], min_pixels: int = 30, limit: int = 4000) -> list[tuple]:
    """Cut-outs of the items for copy-paste: (RGB patch (h, w, 3) uint8, mask (h, w) bool, 1-based label),
    read from the datasets' exact masks. Only the language's items (supercategory ``item``)."""
    import cv2

    from vexm_bt.vision.rle import decode_rle

    index = {c: i + 1 for i, c in enumerate(classes)}
    bank: list[tuple] = []
    for folder in map(Path, folders):
        doc = _read_annotations(folder)
        items = {c["id"]: c["name"] for c in doc["categories"] if c.get("supercategory") == "item" and c["name"] in index}
        files = {img["id"]: img["file_name"] for img in doc["images"]}
        cache: dict[int, np.ndarray] = {}
        for ann in doc["annotations"]:
            if ann["category_id"] not in items or ann["area"] < min_pixels or len(bank) >= limit:
                continue
            x, y, w, h = ann["bbox"]
            mask = decode_rle(ann["segmentation"])[y:y + h, x:x + w]
            if ann["image_id"] not in cache:
                cache = {ann["image_id"]: cv2.imread(str(folder / files[ann["image_id"]]), cv2.IMREAD_COLOR)[:, :, ::-1]}
            patch = cache[ann["image_id"]][y:y + h, x:x + w].copy()
            bank.append((patch, mask, index[items[ann["category_id"]]]))
    return bank


def _scale_jitter(image: np.ndarray, boxes: np.ndarray, labels: np.ndarray, scale: float, rng: np.random.Generator):
    """Resize by ``scale`` and crop or pad (grey) back to the original size; boxes cut to under half are dropped."""
    import cv2

    h, w = image.shape[:2]
    sh, sw = max(1, round(h * scale)), max(1, round(w * scale))
    resized = cv2.resize(image, (sw, sh), interpolation=cv2.INTER_LINEAR)
    out = np.full_like(image, 0.45)
    ox = int(rng.integers(0, abs(sw - w) + 1)) * (1 if sw > w else -1)
    oy = int(rng.integers(0, abs(sh - h) + 1)) * (1 if sh > h else -1)
    # source window [ox, ox + w) of the resized image goes to the output (negative offsets pad)
    sx0, sy0 = max(ox, 0), max(oy, 0)
    dx0, dy0 = max(-ox, 0), max(-oy, 0)
    cw, ch = min(sw - sx0, w - dx0), min(sh - sy0, h - dy0)
    out[dy0:dy0 + ch, dx0:dx0 + cw] = resized[sy0:sy0 + ch, sx0:sx0 + cw]
    b = boxes * scale - np.array([ox, oy, ox, oy], dtype=np.float32)
    area = np.maximum(b[:, 2] - b[:, 0], 0) * np.maximum(b[:, 3] - b[:, 1], 0)
    b = np.clip(b, 0, [w, h, w, h]).astype(np.float32)
    kept = np.maximum(b[:, 2] - b[:, 0], 0) * np.maximum(b[:, 3] - b[:, 1], 0)
    keep = (kept >= 0.5 * np.maximum(area, 1e-6)) & (b[:, 2] - b[:, 0] >= 2) & (b[:, 3] - b[:, 1] >= 2)
    return out, b[keep], labels[keep]


def _paste(image: np.ndarray, boxes: np.ndarray, labels: np.ndarray, bank: list[tuple], rng: np.random.Generator,
           protect: np.ndarray):
    """Paste one item cut-out (scaled 0.8-1.25) where it covers none of the ``protect`` boxes (items, hands)."""
    import cv2

    from vexm_bt.vision.detection_eval import iou_matrix

    patch, mask, label = bank[int(rng.integers(len(bank)))]
    s = rng.uniform(0.8, 1.25)
    ph, pw = max(2, round(patch.shape[0] * s)), max(2, round(patch.shape[1] * s))
    h, w = image.shape[:2]
    if ph >= h - h // 4 or pw >= w:  # pasted in the lower three quarters: a close-up cut-out may not fit
        return image, boxes, labels
    patch = cv2.resize(patch, (pw, ph), interpolation=cv2.INTER_LINEAR).astype(np.float32) / 255.0
    mask = cv2.resize(mask.astype(np.uint8), (pw, ph), interpolation=cv2.INTER_NEAREST).astype(bool)
    if rng.random() < 0.5:
        patch, mask = patch[:, ::-1], mask[:, ::-1]
    for _ in range(5):
        x, y = int(rng.integers(0, w - pw)), int(rng.integers(h // 4, h - ph))
        box = np.array([[x, y, x + pw, y + ph]], dtype=np.float32)
        if len(protect) and iou_matrix(box, protect).max() > 0:
            continue
        region = image[y:y + ph, x:x + pw]
        region[mask] = patch[mask]
        ys, xs = np.nonzero(mask)
        tight = np.array([[x + xs.min(), y + ys.min(), x + xs.max() + 1, y + ys.max() + 1]], dtype=np.float32)
        return image, np.concatenate([boxes, tight]), np.concatenate([labels, [label]]).astype(np.int64)
    return image, boxes, labels


@dataclass
class Augment:
    """Training augmentation: flips and colour jitter always; scale jitter and copy-paste of items when set."""

    scale: tuple[float, float] | None = None  # e.g. (0.8, 1.25)
    paste_bank: list[tuple] | None = None
    paste_max: int = 0  # up to this many items pasted per image
    protect_labels: tuple[int, ...] = ()  # labels whose boxes a paste must not cover


def sampling_weights(data: DetectionSet, labels: tuple[int, ...], boost: float) -> np.ndarray:
    """Per-image sampling probability: images showing any of ``labels`` ``boost`` times as likely."""
    has = np.array([bool(np.isin(lab, labels).any()) for lab in data.labels], dtype=np.float64)
    w = 1.0 + (boost - 1.0) * has
    return w / w.sum()


def batch(data: DetectionSet, indices: np.ndarray, rng: np.random.Generator | None = None, augment: Augment | None = None):
    """Tensors for some images: RGB (B, 3, H, W) in [0, 1] and torchvision targets; with ``rng``,
    augmented (horizontal flips, brightness and contrast jitter, then ``augment``'s scale jitter and copy-paste)."""
    import torch

    images = data.rgb[indices].astype(np.float32) / 255.0
    targets = []
    width = images.shape[2]
    for k, i in enumerate(indices):
        boxes, labels = data.boxes[i].copy(), data.labels[i].copy()
        if rng is not None:
            if rng.random() < 0.5:
                images[k] = images[k, :, ::-1]
                boxes[:, [0, 2]] = width - boxes[:, [2, 0]]
            if augment is not None and augment.scale is not None:
                images[k], boxes, labels = _scale_jitter(images[k], boxes, labels, rng.uniform(*augment.scale), rng)
            if augment is not None and augment.paste_bank:
                for _ in range(int(rng.integers(0, augment.paste_max + 1))):
                    protect = boxes[np.isin(labels, augment.protect_labels)]
                    images[k], boxes, labels = _paste(images[k], boxes, labels, augment.paste_bank, rng, protect)
            images[k] = np.clip((images[k] - 0.5) * rng.uniform(0.8, 1.2) + 0.5 + rng.uniform(-0.08, 0.08), 0, 1)
        targets.append({"boxes": torch.from_numpy(np.ascontiguousarray(boxes, dtype=np.float32)),
                        "labels": torch.from_numpy(np.ascontiguousarray(labels, dtype=np.int64))})
    return torch.from_numpy(np.ascontiguousarray(images.transpose(0, 3, 1, 2))), targets
