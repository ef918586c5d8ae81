"""Detection quality: average precision at IoU 0.5 per class (all-point interpolated, as PASCAL VOC 2010+) and its mean."""

from __future__ import annotations

import numpy as np


def iou_matrix(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """IoU of every box in ``a`` (N, 4) with every box in ``b`` (M, 4), boxes as (x0, y0, x1, y1)."""
    if len(a) == 0 or len(b) == 0:
        return np.zeros((len(a), len(b)))
    x0 = np.maximum(a[:, None, 0], b[None, :, 0])
    y0 = np.maximum(a[:, None, 1], b[None, :, 1])
    x1 = np.minimum(a[:, None, 2], b[None, :, 2])
    y1 = np.minimum(a[:, None, 3], b[None, :, 3])
    inter = np.clip(x1 - x0, 0, None) * np.clip(y1 - y0, 0, None)
    area_a = (a[:, 2] - a[:, 0]) * (a[:, 3] - a[:, 1])
    area_b = (b[:, 2] - b[:, 0]) * (b[:, 3] - b[:, 1])
    return inter / np.maximum(area_a[:, None] + area_b[None, :] - inter, 1e-9)


def average_precision(scores: np.ndarray, hits: np.ndarray, n_true: int) -> float:
    """AP from detections' scores and whether each matched a true box, with ``n_true`` true boxes."""
    if n_true == 0:
        return float("nan")
    order = np.argsort(-scores, kind="stable")
    tp = np.cumsum(hits[order])
    fp = np.cumsum(~hits[order])
    recall = tp / n_true
    precision = tp / np.maximum(tp + fp, 1e-9)
    r = np.concatenate([[0.0], recall, [1.0]])
    p = np.concatenate([[0.0], precision, [0.0]])
    p = np.maximum.accumulate(p[::-1])[::-1]
    steps = np.flatnonzero(r[1:] != r[:-1])
    return float(np.sum((r[steps + 1] - r[steps]) * p[steps + 1]))


def mean_ap(predictions: list[dict], truths: list[tuple[np.ndarray, np.ndarray]], classes: tuple[str, ...],
            iou: float = 0.5, ignore: tuple[str, ...] = ()) -> dict:
    """``{"mAP50", "per_class", "boxes"}`` over images (``boxes``: how many true boxes each class's AP rests on). ``predictions``: per image ``boxes``, ``labels``
    (1-based), ``scores`` arrays; ``truths``: per image (boxes, labels). Classes in ``ignore`` are
    reported but left out of the mean; classes with no true box are left out of both."""
    per_class, boxes = {}, {}
    for c, name in enumerate(classes, start=1):
        scores, hits, n_true = [], [], 0
        for pred, (tboxes, tlabels) in zip(predictions, truths):
            t = tboxes[tlabels == c]
            n_true += len(t)
            keep = pred["labels"] == c
            pb, ps = pred["boxes"][keep], pred["scores"][keep]
            order = np.argsort(-ps, kind="stable")
            pb, ps = pb[order], ps[order]
            used = np.zeros(len(t), bool)
            overlaps = iou_matrix(pb, t)
            for k in range(len(pb)):
                hit = False
                if len(t):
                    cand = np.where(used, -1.0, overlaps[k])
                    j = int(np.argmax(cand))
                    if cand[j] >= iou:
                        used[j], hit = True, True
                scores.append(ps[k])
                hits.append(hit)
        if n_true:
            per_class[name] = round(average_precision(np.array(scores), np.array(hits, bool), n_true), 4)
            boxes[name] = n_true
    counted = [v for k, v in per_class.items() if k not in ignore]
    return {"mAP50": round(float(np.mean(counted)), 4) if counted else float("nan"), "per_class": per_class, "boxes": boxes}


def evaluate_heads(backbone, heads, data, batch_size: int = 8, ignore: tuple[str, ...] = ("distractor",)) -> dict:
    """mAP@0.5 of one detector on a :class:`~vexm_bt.vision.detection_data.DetectionSet`."""
    return evaluate_heads_on(backbone, heads, data.rgb, list(zip(data.boxes, data.labels)), batch_size, ignore)


def evaluate_heads_on(backbone, heads, images, truths: list[tuple[np.ndarray, np.ndarray]], batch_size: int = 8,
                      ignore: tuple[str, ...] = ("distractor",)) -> dict:
    """mAP@0.5 of one detector on (H, W, 3) uint8 images with their true (boxes, 1-based labels).

    The objects model's ``distractor`` class (things the language does not name) is reported
    but not counted in the mean: the language's objects are what the checks need."""
    import torch

    from vexm_bt.vision.detector import image_list

    predictions = []
    with torch.no_grad():
        for start in range(0, len(images), batch_size):
            chunk = np.stack(images[start:start + batch_size]).astype(np.float32) / 255.0
            x = torch.from_numpy(np.ascontiguousarray(chunk.transpose(0, 3, 1, 2)))
            for det in heads.detect(image_list(x), backbone(x), score_thresh=0.05):
                predictions.append({k: v.numpy() for k, v in det.items()})
    return mean_ap(predictions, truths, heads.classes, ignore=ignore)
