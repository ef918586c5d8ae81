"""``vexm train dpm``: one Dirichlet process mixture per class over active-feature pixels in its boxes (eq. 2).

Reads a simulator dataset (boxes from its annotations, RGB and depth from its PNGs), runs the
trained backbone for the active features, takes the top-25 observations of up to
``boxes_per_class`` boxes per class and fits the mixtures (vexm_bt/vision/segment.py).
"""

from __future__ import annotations

import datetime
import json
from pathlib import Path

import numpy as np

from vexm_bt.errors import VexmError
from vexm_bt.vision import model_files
from vexm_bt.vision.detector import HAND_CLASSES, OBJECT_CLASSES, active_features
from vexm_bt.vision.segment import FILE, Segmenter, fit_mixture, observations, saliency

SEGMENTED = tuple(c for c in OBJECT_CLASSES if c != "distractor") + HAND_CLASSES


def train_dpm(data: Path, out_dir: Path, boxes_per_class: int = 100, seed: int = 0, command: str = "",
              progress: bool = True) -> dict:
    import cv2
    import torch
    from rich.progress import track

    from vexm_bt.vision.detection_data import _read_annotations

    torch.set_num_threads(2)
    data, out_dir = Path(data), Path(out_dir)
    doc = _read_annotations(data)
    names = {c["id"]: c["name"] for c in doc["categories"]}
    per_image: dict[int, list] = {}
    for ann in doc["annotations"]:
        per_image.setdefault(ann["image_id"], []).append(ann)
    backbone, _, objects_manifest = model_files.load_objects(out_dir)
    obs: dict[str, list[np.ndarray]] = {c: [] for c in SEGMENTED}
    rng = np.random.default_rng(seed)
    order = rng.permutation(len(doc["images"]))
    for i in track(order, description="active-feature observations", disable=not progress):
        img = doc["images"][int(i)]
        wanted = [a for a in per_image.get(img["id"], []) if names[a["category_id"]] in obs
                  and len(obs[names[a["category_id"]]]) < boxes_per_class]
        if not wanted:
            if all(len(v) >= boxes_per_class for v in obs.values()):
                break
            continue
        rgb = cv2.imread(str(data / img["file_name"]), cv2.IMREAD_COLOR)
        depth = cv2.imread(str(data / img["depth_file"]), cv2.IMREAD_UNCHANGED)
        if rgb is None or depth is None:
            raise VexmError(f"missing image {img['file_name']} or its depth", source=str(data), fix="write the dataset again")
        rgb = rgb[:, :, ::-1]
        depth = depth.astype(np.float64) * img.get("depth_scale", 0.001)
        x = torch.from_numpy(np.ascontiguousarray(rgb)).permute(2, 0, 1)[None].float() / 255.0
        with torch.no_grad():
            feats = active_features(backbone(x))[0].numpy()
        sal = saliency(feats, (rgb.shape[1], rgb.shape[0]))
        for ann in wanted:
            bx, by, bw, bh = ann["bbox"]
            o = observations((bx, by, bx + bw, by + bh), rgb, depth, sal)
            if o is not None and len(o[0]) >= 5:
                obs[names[ann["category_id"]]].append(o[0])
    mixtures, counts = {}, {}
    for cls, boxes in obs.items():
        if len(boxes) < 5:
            continue  # too rare in this dataset: the segmenter falls back to depth for it
        mixtures[cls] = fit_mixture(np.concatenate(boxes), seed)
        counts[cls] = {"boxes": len(boxes), "components": len(mixtures[cls].weights)}
    path = out_dir / FILE
    Segmenter(mixtures).save(path)
    manifest = {"file": FILE, "sha256": model_files.sha256(path), "bytes": path.stat().st_size, "command": command, "seed": seed,
                "data": str(data), "backbone_sha256": objects_manifest["sha256"], "classes": counts,
                "written": datetime.datetime.now(datetime.timezone.utc).isoformat(timespec="seconds")}
    (out_dir / FILE.replace(".npz", ".manifest.json")).write_text(json.dumps(manifest, indent=2) + "\n", encoding="utf-8")
    return manifest
