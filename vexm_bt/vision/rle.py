"""Object masks as COCO's uncompressed run-length encoding: the dataset's files store them so, and the
detector's training data (copy-paste of items) reads them back."""

from __future__ import annotations

import numpy as np


def encode_rle(mask: np.ndarray) -> dict:
    """COCO's uncompressed run-length encoding: column-major runs, starting with a run of zeros."""
    flat = np.asarray(mask, dtype=np.uint8).flatten(order="F")
    edges = np.flatnonzero(np.diff(flat)) + 1
    runs = np.diff(np.concatenate([[0], edges, [flat.size]]))
    if flat.size and flat[0]:
        runs = np.concatenate([[0], runs])
    return {"size": [int(mask.shape[0]), int(mask.shape[1])], "counts": [int(r) for r in runs]}


def decode_rle(seg: dict) -> np.ndarray:
    """The mask back from :func:`encode_rle` (for checking and for readers of the data)."""
    h, w = seg["size"]
    flat = np.zeros(h * w, dtype=bool)
    pos, value = 0, False
    for run in seg["counts"]:
        flat[pos:pos + run] = value
        pos += run
        value = not value
    return flat.reshape((w, h)).T
