"""What the robot's hand holds, read from the pixels of the hand: a small classifier on a crop of its box.

Why a model of its own: Holding(robot, x) by eq. 3 multiplies p(x), and an item closed in the
gripper is small and half hidden by the fingers: the detector finds it at about 0.3 where it
finds it on a table at 0.9, so the grasp's post-check failed with the item in the hand (measured:
docs/vision.md). The hand itself is found reliably (0.8-1.0), and its crop shows what is between
the fingers. The classifier reads that crop (the hand's stable box, widened by ``PAD`` on each
side and squared, at ``SIZE`` x ``SIZE``) and says "empty" or which of the six items it holds; the
stream then reads Free(robot, robothand) = p(robothand) P(empty | crop) and Holding(robot, x) =
p(robothand) (1 - P(empty | crop)) P(the item held is x) (:func:`holding_probability`).

The same crop shows whether the person's hand is at the gripper: a second output, P(close), read
for CloseTo(robothand, hand) = p(robothand) P(close | crop) at a hand-over, and a third, P(holds), whether
that hand holds an item: Free(person, hand) = P(close) (1 - P(holds)) and Holding(person, x) = P(close)
P(holds) p(x) for an item x the detector finds at the hand. The hands detector finds
the person's hand there poorly (the hand is half hidden by the gripper and seen from very near:
val AP of an empty person's hand 0.33; at a hand-over it found the hand at 0.46 on a chair behind),
and the robot's own hand is the anchor: where the person's hand is, relative to it, is what counts.

Trained on the simulator's own views (``vexm train grasp``): every view of a dataset folder where
the robot's hand is in view, cropped at its true box and at the box the detectors find for it
(``--boxes-from``), with a little jitter, labelled from the view's ground-truth atoms
(``holding(robot, x)``, else empty; ``closeto(robothand, hand)`` for the second output; ``holding(person, x)``
for the third, trained on the views where the person's hand is close).
"""

from __future__ import annotations

import datetime
import json
from collections.abc import Iterable, Sequence
from pathlib import Path

import numpy as np

from vexm_bt.errors import ModelFileError, VexmError
from vexm_bt.planning.vocabulary import lab

CLASSES = ("empty", *lab().items)
CLOSE = "hand_close"  # the second output: the person's hand is at the gripper (closeto(robothand, hand))
HOLDS = "hand_holds"  # the third: that hand holds an item (holding(person, x)); learned on views where it is close
CLOSE_ATOM = "(closeto robothand hand)"
OUTPUTS = (*CLASSES, CLOSE, HOLDS)
AUX_WEIGHT = 0.5  # of the person's-hand losses against the contents' (a full weight cost the contents 3 points on validation)
SIZE = 48  # px, the crop's side
PAD = 0.3  # of the box's larger side, added on every side before the crop is squared
FILE = "grasp_classifier.pt"
REBUILD = "vexm train grasp --data DIR --out models"


def crop(rgb: np.ndarray, box: Sequence[float], jitter: np.ndarray | None = None) -> np.ndarray:
    """The (3, SIZE, SIZE) float crop of a box (x0, y0, x1, y1), squared and widened; ``jitter`` = (dx, dy, ds)
    moves its centre by dx, dy of its side and scales the side by 1 + ds (training only)."""
    import cv2

    cx, cy, side = _square(box)
    if jitter is not None:
        cx, cy, side = cx + jitter[0] * side, cy + jitter[1] * side, side * (1 + jitter[2])
    side = max(side, 8.0)
    # an affine warp pads what falls outside the image with black, like a hand at the frame's edge
    scale = SIZE / side
    m = np.array([[scale, 0, SIZE / 2 - cx * scale], [0, scale, SIZE / 2 - cy * scale]], dtype=np.float64)
    out = cv2.warpAffine(np.ascontiguousarray(rgb), m, (SIZE, SIZE), flags=cv2.INTER_LINEAR, borderValue=(0, 0, 0))
    return out.transpose(2, 0, 1).astype(np.float32) / 255.0


def _square(box: Sequence[float]) -> tuple[float, float, float]:
    x0, y0, x1, y1 = (float(v) for v in box)
    return (x0 + x1) / 2, (y0 + y1) / 2, max(x1 - x0, y1 - y0) * (1 + 2 * PAD)


def crop_region(box: Sequence[float]) -> tuple[float, float, float, float]:
    """The image region a hand's crop covers (x0, y0, x1, y1)."""
    cx, cy, side = _square(box)
    return cx - side / 2, cy - side / 2, cx + side / 2, cy + side / 2


def at_hand(item_box: Sequence[float], hand_box: Sequence[float], share: float = 0.25) -> bool:
    """Whether at least ``share`` of an item's box lies in the hand's crop region."""
    r = crop_region(hand_box)
    ix = max(0.0, min(item_box[2], r[2]) - max(item_box[0], r[0]))
    iy = max(0.0, min(item_box[3], r[3]) - max(item_box[1], r[1]))
    area = max((item_box[2] - item_box[0]) * (item_box[3] - item_box[1]), 1e-9)
    return ix * iy >= share * area


def holding_probability(contents: dict[str, float], item: str, item_box: Sequence[float] | None, item_prob: float,
                        hand_box: Sequence[float]) -> float:
    """P(the hand holds ``item``) given the hand is there: whether it holds anything is the crop's to say
    (1 - P(empty)); which item, the crop's or the detector's where it finds the item at the hand, the more
    certain of the two (the crop misnames an item it sees from an odd side, the detector misses one the
    fingers hide)."""
    held = 1.0 - contents["empty"]
    if held <= 0.0:
        return 0.0
    which = contents.get(item, 0.0) / held
    if item_box is not None and at_hand(item_box, hand_box):
        which = max(which, item_prob)
    return held * min(which, 1.0)


def build_net():
    from torch import nn

    def block(cin, cout):
        return [nn.Conv2d(cin, cout, 3, padding=1, bias=False), nn.BatchNorm2d(cout), nn.ReLU(inplace=True)]

    return nn.Sequential(*block(3, 24), nn.MaxPool2d(2), *block(24, 48), nn.MaxPool2d(2), *block(48, 64), nn.MaxPool2d(2),
                         *block(64, 96), nn.AdaptiveAvgPool2d(1), nn.Flatten(), nn.Dropout(0.2), nn.Linear(96, len(OUTPUTS)))


class GraspClassifier:
    """The trained network; ``probabilities(crops)`` gives (N, len(OUTPUTS)) rows: the contents' softmax, then
    P(close) and P(holds), sigmoids."""

    def __init__(self, net, manifest: dict):
        self.net, self.manifest = net.eval(), manifest
        import torch

        self._torch = torch

    def probabilities(self, crops: np.ndarray) -> np.ndarray:
        torch = self._torch
        with torch.no_grad():
            logits = self.net(torch.from_numpy(np.ascontiguousarray(crops, dtype=np.float32)))
            n = len(CLASSES)
            return torch.cat([torch.softmax(logits[:, :n], dim=1), torch.sigmoid(logits[:, n:])], dim=1).numpy()

    def of_box(self, rgbs: Sequence[np.ndarray], box: Sequence[float]) -> dict[str, float]:
        """The class probabilities of the hand in ``box``, P(close) and P(holds) (keys ``CLOSE``, ``HOLDS``), averaged
        over the buffer's frames."""
        p = self.probabilities(np.stack([crop(rgb, box) for rgb in rgbs])).mean(axis=0)
        return {c: float(v) for c, v in zip(OUTPUTS, p)}


def load(models_dir: Path) -> GraspClassifier | None:
    """The classifier in ``models_dir``, or None where there is none (the hands model's holding share is used)."""
    from vexm_bt.vision.model_files import read_weights

    path = Path(models_dir) / FILE
    if not path.is_file():
        return None
    fix = f"retrain it with: {REBUILD}"
    state, manifest = read_weights(path, fix)
    if tuple(manifest.get("classes", ())) != CLASSES or manifest.get("size") != SIZE or tuple(manifest.get("outputs", ())) != OUTPUTS:
        raise ModelFileError("was trained for other classes, another crop size or without the hand-over output",
                             source=str(path), fix=fix)
    net = build_net()
    try:
        net.load_state_dict(state)
    except (RuntimeError, TypeError, AttributeError) as exc:
        raise ModelFileError(f"its weights do not fit the network ({str(exc).splitlines()[0][:120]})", source=str(path), fix=fix) from None
    return GraspClassifier(net, manifest)


# ---------------------------------------------------------------- training data


def hand_views(folders: Iterable[Path], detectors=None) -> list[tuple[np.ndarray, tuple[float, float, float, float], int, int, int]]:
    """(rgb, the robot hand's box, class index, close, holds) for every view of the folders that shows the robot's
    hand: its true box, and with ``detectors`` also the box they find for it (IoU >= 0.3), the box the stream will
    crop. ``close`` is 1 where closeto(robothand, hand) holds, ``holds`` where the person holds an item."""
    import cv2

    from vexm_bt.vision.detection_data import _read_annotations
    from vexm_bt.vision.detection_eval import iou_matrix

    out = []
    for folder in map(Path, folders):
        doc = _read_annotations(folder)
        names = {c["id"]: c["name"] for c in doc["categories"]}
        boxes: dict[int, tuple] = {}
        for ann in doc["annotations"]:
            if names[ann["category_id"]].startswith("robothand"):
                x, y, w, h = ann["bbox"]
                boxes[ann["image_id"]] = (x, y, x + w, y + h, names[ann["category_id"]])
        held: dict[int, str] = {}
        close: set[int] = set()
        person_holds: set[int] = set()
        for rel in doc.get("relations", []):
            for atom in rel["atoms"]:
                if atom["predicate"] == "holding" and atom["args"][0] == "robot" and atom["args"][1] in CLASSES:
                    held[rel["image_id"]] = atom["args"][1]
                if atom.get("atom") == CLOSE_ATOM:
                    close.add(rel["image_id"])
                if atom["predicate"] == "holding" and atom["args"][0] == "person":
                    person_holds.add(rel["image_id"])
        for img in doc["images"]:
            if img["id"] not in boxes:
                continue
            *box, cls = boxes[img["id"]]
            label = held.get(img["id"], "empty")
            if (cls == "robothand_holding") != (label != "empty"):
                continue  # the box's state and the atoms disagree (a held distractor): no label to trust
            image = cv2.imread(str(folder / img["file_name"]), cv2.IMREAD_COLOR)
            if image is None:
                raise VexmError(f"missing or unreadable image {img['file_name']}", source=str(folder),
                                fix="write the dataset again with vexm sim dataset")
            rgb = image[:, :, ::-1].copy()
            near, holds = int(img["id"] in close), int(img["id"] in person_holds)
            out.append((rgb, tuple(box), CLASSES.index(label), near, holds))
            if detectors is not None:
                det = detectors.detect(rgb)
                mine = [k for k, c in enumerate(det.classes) if c.startswith("robothand")]
                if mine:
                    overlaps = iou_matrix(det.boxes[mine].reshape(-1, 4), np.array([box], dtype=np.float64))[:, 0]
                    if overlaps.max() >= 0.3:
                        out.append((rgb, tuple(float(v) for v in det.boxes[mine[int(overlaps.argmax())]]), CLASSES.index(label),
                                    near, holds))
    if not out:
        raise VexmError("no view in these datasets shows the robot's hand", source=", ".join(map(str, folders)),
                        fix="use datasets written by vexm sim dataset (task views show the hand most)")
    return out


def _batch(views, idx, rng: np.random.Generator | None):
    crops, labels, close, holds = [], [], [], []
    for k in idx:
        rgb, box, label, near, held = views[k]
        jitter = None
        if rng is not None:
            jitter = rng.uniform([-0.08, -0.08, -0.15], [0.08, 0.08, 0.2])
            if rng.random() < 0.5:  # mirrored, the box with it
                w = rgb.shape[1]
                rgb, box = rgb[:, ::-1], (w - box[2], box[1], w - box[0], box[3])
        c = crop(rgb, box, jitter)
        if rng is not None:
            c = np.clip(c * rng.uniform(0.8, 1.2) + rng.uniform(-0.06, 0.06, size=(3, 1, 1)), 0, 1).astype(np.float32)
        crops.append(c)
        labels.append(label)
        close.append(near)
        holds.append(held)
    return np.stack(crops), np.array(labels), np.array(close), np.array(holds)


def accuracy(classifier: GraspClassifier, views) -> dict:
    if not views:
        return {"n": 0}
    crops, labels, close, holds = _batch(views, range(len(views)), None)
    probs = classifier.probabilities(crops)
    pred = probs[:, :len(CLASSES)].argmax(axis=1)
    per = {CLASSES[c]: round(float(np.mean(pred[labels == c] == c)), 4) for c in range(len(CLASSES)) if np.any(labels == c)}
    empty = labels == 0
    said_close, said_holds = probs[:, len(CLASSES)] >= 0.5, probs[:, len(CLASSES) + 1] >= 0.5
    near, far = close == 1, close == 0
    # what the checks need: is it holding at all, the right item when it is, and is the person's hand there
    return {"n": len(views), "accuracy": round(float(np.mean(pred == labels)), 4), "per_class": per,
            "holding_vs_empty": round(float(np.mean((pred == 0) == empty)), 4),
            "hand_close": {"n_close": int(near.sum()), "n_apart": int(far.sum()),
                           "tpr": round(float(said_close[near].mean()), 4) if near.any() else None,
                           "tnr": round(float((~said_close[far]).mean()), 4) if far.any() else None},
            "hand_holds": {"n": int(near.sum()), "accuracy": round(float(np.mean(said_holds[near] == (holds[near] == 1))), 4)
                           if near.any() else None}}


def train_grasp(folders: list[Path], val_folders: list[Path], out_dir: Path, epochs: int, seed: int, command: str,
                threads: int = 1, progress: bool = False, boxes_from: Path | None = None) -> dict:
    """Train and write the classifier. ``boxes_from``: a models folder whose detectors also give each view the
    hand's box as the stream will see it (training and validation both)."""
    import sys

    import torch

    from vexm_bt.vision import model_files

    torch.manual_seed(seed)
    torch.set_num_threads(threads)
    rng = np.random.default_rng(seed)
    detectors = None
    if boxes_from is not None:
        from vexm_bt.vision.detect import Detectors

        detectors = Detectors(Path(boxes_from), threads=threads)
    views = hand_views(folders, detectors)
    val = hand_views(val_folders, detectors) if val_folders else []
    labels = np.array([v[2] for v in views])
    near = np.array([v[3] for v in views])
    counts = np.bincount(labels, minlength=len(CLASSES))
    # classes half-balanced by sampling (count^-1/2): "empty" is most views and must stay right (a missed slip
    # is a missed fault), the items are few and must each be learned; hand-over views (the person's hand at the
    # gripper, a few percent of the views) half-balanced against the rest the same way
    n_close = np.bincount(near, minlength=2)
    weights = 1.0 / np.sqrt(np.maximum(counts[labels], 1)) / np.sqrt(np.maximum(n_close[near], 1))
    weights /= weights.sum()
    net = build_net()
    opt = torch.optim.AdamW(net.parameters(), lr=2e-3, weight_decay=1e-4)
    steps_per_epoch = max(1, len(views) // 32)
    sched = torch.optim.lr_scheduler.OneCycleLR(opt, max_lr=2e-3, total_steps=epochs * steps_per_epoch)
    loss_fn, close_loss = torch.nn.CrossEntropyLoss(), torch.nn.BCEWithLogitsLoss()
    for epoch in range(epochs):
        net.train()
        total = 0.0
        for _ in range(steps_per_epoch):
            idx = rng.choice(len(views), size=32, p=weights)
            x, y, c, h = _batch(views, idx, rng)
            out = net(torch.from_numpy(x))
            n, near = len(CLASSES), torch.from_numpy(c == 1)
            loss = loss_fn(out[:, :n], torch.from_numpy(y)) + AUX_WEIGHT * close_loss(out[:, n], torch.from_numpy(c).float())
            if near.any():  # whether the person's hand holds something: only where it is in the crop
                loss = loss + AUX_WEIGHT * close_loss(out[near, n + 1], torch.from_numpy(h).float()[near])
            opt.zero_grad()
            loss.backward()
            opt.step()
            sched.step()
            total += float(loss.detach())
        if progress:
            print(f"grasp: epoch {epoch + 1}/{epochs} loss {total / steps_per_epoch:.3f}", file=sys.stderr, flush=True)
    out_dir = Path(out_dir)
    path = out_dir / FILE
    torch.save(net.state_dict(), path)
    manifest = {"file": FILE, "sha256": model_files.sha256(path), "bytes": path.stat().st_size, "command": command, "seed": seed,
                "classes": list(CLASSES), "outputs": list(OUTPUTS), "size": SIZE, "pad": PAD, "epochs": epochs, "data": [str(f) for f in folders],
                "val_data": [str(f) for f in val_folders], "boxes_from": str(boxes_from) if boxes_from else None,
                "detector_sha256": detectors.objects_manifest["sha256"] if detectors else None, "train_views": int(len(views)),
                "train_views_per_class": {c: int(n) for c, n in zip(CLASSES, counts)},
                "train_views_hand_close": int(n_close[1]),
                "written": datetime.datetime.now(datetime.timezone.utc).isoformat(timespec="seconds")}
    classifier = GraspClassifier(net, manifest)
    manifest["metrics"] = {"train": accuracy(classifier, views), "val": accuracy(classifier, val)}
    path.with_name(FILE.replace(".pt", ".manifest.json")).write_text(json.dumps(manifest, indent=2) + "\n", encoding="utf-8")
    return manifest
