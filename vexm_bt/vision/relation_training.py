"""``vexm train relations`` and ``vexm eval relations``: the relation model from simulator scenes, and its accuracy.

Views (random scenes' and lab tasks', handed in by :mod:`vexm_bt.dataset`) go through the trained detectors and
segmenter; every type-correct sensed atom whose objects are in view (for Found: every one) is
labelled by the simulator's ground truth. Training fits one network per relation on the
perceived geometry (classes balanced) and the co-occurrence priors by ARD NMF; the evaluation
counts, per relation, the atoms whose thresholded probability (>= 0.5) matches the truth.

Training scenes are seeds TRAIN_SCENES_START and up; evaluate on any other range.
"""

from __future__ import annotations

import dataclasses
import datetime
import json
from collections.abc import Iterator
from pathlib import Path

import numpy as np

from vexm_bt.atoms import Atom
from vexm_bt.vision import model_files
from vexm_bt.vision.nmf import ard_nmf
from vexm_bt.vision.perception import Perception
from vexm_bt.vision.relations import ENTITIES, FILE, LAMBDA_RANGE, RELATIONS, TABLE_NAMES, RelationModel, features, net_key

TRAIN_SCENES_START = 10_000_000
PRIOR_WEIGHT = 5.0  # pseudo-observations the ARD-NMF reconstruction counts for in lambda


@dataclasses.dataclass
class LabelledView:
    perception: Perception
    atoms: list[tuple[Atom, bool]]  # the atoms one can hope to read off this view, with their truth


def camera_pose_of(view):
    from vexm_bt.vision.geometry import CameraPose

    return CameraPose.of(view.camera.intrinsics, view.camera_in_base())


def labelled_views(views, stream, progress: bool = False, total: int | None = None, with_view: bool = False) -> Iterator:
    """Perceive each view (one frame each: :mod:`vexm_bt.dataset` hands in random scenes' views and the
    views lab tasks take at their checks) and label its atoms from the ground truth it carries (``with_view``:
    (view, labelled view) pairs, while the stream holds that view's frame)."""
    from rich.progress import track

    for view in track(views, total=total, description="perceiving scenes", disable=not progress):
        stream.reset()
        stream.push(view.rgb, view.depth, camera_pose_of(view))
        labelled = LabelledView(stream.perceive(), view.labelled_atoms())
        yield (view, labelled) if with_view else labelled


def _fit_net(X: np.ndarray, y: np.ndarray, seed: int) -> dict[str, np.ndarray]:
    """A balanced two-hidden-layer network; its arrays (mean, scale, W0.., b0..) for RelationModel.nu."""
    from sklearn.neural_network import MLPClassifier

    rng = np.random.default_rng(seed)
    X = np.nan_to_num(X)
    mean, scale = X.mean(0), X.std(0) + 1e-6
    pos, neg = np.flatnonzero(y), np.flatnonzero(~y)
    n = max(len(pos), len(neg))
    idx = np.concatenate([rng.choice(pos, n, replace=len(pos) < n), rng.choice(neg, n, replace=len(neg) < n)])
    # early stopping holds out 10%: only with enough samples of each class for that
    clf = MLPClassifier(hidden_layer_sizes=(64, 32), alpha=1e-3, max_iter=300, early_stopping=min(len(pos), len(neg)) >= 20,
                        n_iter_no_change=15, random_state=seed).fit((X[idx] - mean) / scale, y[idx])
    net = {"mean": mean, "scale": scale}
    for i, (W, b) in enumerate(zip(clf.coefs_, clf.intercepts_)):
        net[f"W{i}"], net[f"b{i}"] = W, b
    return net


def train_relations(views, out_dir: Path, stream, scenes: tuple[int, int], seed: int = 0, command: str = "",
                    progress: bool = True, total: int | None = None) -> dict:
    """Fit the relation networks and priors on the perceived ``views`` (of the scene seeds ``scenes``, A..B-1,
    and any task views after them)."""
    out_dir = Path(out_dir)
    views = list(labelled_views(views, stream, progress, total))
    n = len(ENTITIES)
    holds = {r: np.zeros((n, n)) for r in RELATIONS}
    seen = {r: np.zeros((n, n)) for r in RELATIONS}
    samples: dict[str, tuple[list, list]] = {r: ([], []) for r in (*RELATIONS, "closeto_pair")}
    for v in views:
        for atom, truth in v.atoms:
            a, b = atom.args[0], atom.args[-1]
            if a in ENTITIES and b in ENTITIES:
                holds[atom.predicate][ENTITIES.index(a), ENTITIES.index(b)] += truth
                seen[atom.predicate][ENTITIES.index(a), ENTITIES.index(b)] += 1
            if atom.predicate != "empty":
                x = features(atom, v.perception)
                if x is not None:
                    samples[net_key(atom)][0].append(x)
                    samples[net_key(atom)][1].append(truth)
    lambdas, ranks = {}, {}
    for rel in RELATIONS:
        freq = np.divide(holds[rel], seen[rel], out=np.zeros((n, n)), where=seen[rel] > 0)
        fit = ard_nmf(freq, seed=seed) if freq.any() else None
        recon = fit.reconstruction() if fit is not None else np.full((n, n), 0.5)
        # the factorisation is the prior mean, the counts update it (PRIOR_WEIGHT pseudo-observations);
        # where the two objects were never seen together, no prior
        posterior = (holds[rel] + PRIOR_WEIGHT * np.clip(recon, 0, 1)) / (seen[rel] + PRIOR_WEIGHT)
        lambdas[rel] = np.clip(np.where(seen[rel] > 0, posterior, 0.5), *LAMBDA_RANGE)
        ranks[rel] = fit.rank if fit is not None else 0
    nets = {}
    model = RelationModel(nets, lambdas, {"entities": list(ENTITIES)})
    counts = {}
    for rel in samples:
        X, y = samples[rel]
        y = np.array(y, bool)
        if len(y) and y.any() and (~y).any():
            nets[rel] = _fit_net(np.array(X), y, seed)
        counts[rel] = {"samples": int(len(y)), "positive": int(y.sum())}
    # Empty reads the inside probabilities, so its network comes last
    X, y = [], []
    for v in views:
        for atom, truth in v.atoms:
            if atom.predicate == "empty":
                inside = model.probabilities([Atom("inside", (o, atom.args[0])) for o in v.perception.objects], v.perception)
                x = features(atom, v.perception, {k.args[0]: p for k, p in inside.items()})
                if x is not None:
                    X.append(x)
                    y.append(truth)
    y = np.array(y, bool)
    if len(y) and y.any() and (~y).any():
        nets["empty"] = _fit_net(np.array(X), y, seed)
    counts["empty"] = {"samples": int(len(y)), "positive": int(y.sum())}
    model.info.update({"views": len(views), "nmf_rank": ranks, "samples": counts})
    path = out_dir / FILE
    model.save(path)
    manifest = {"file": FILE, "sha256": model_files.sha256(path), "bytes": path.stat().st_size, "command": command, "seed": seed,
                "scenes": list(scenes), "views": len(views), "nmf_rank": ranks, "samples": counts,
                "written": datetime.datetime.now(datetime.timezone.utc).isoformat(timespec="seconds")}
    (out_dir / FILE.replace(".npz", ".manifest.json")).write_text(json.dumps(manifest, indent=2) + "\n", encoding="utf-8")
    return manifest


def _tally() -> dict:
    return {"right": dict.fromkeys(RELATIONS, 0), "total": dict.fromkeys(RELATIONS, 0),
            "pos": {r: [0, 0] for r in RELATIONS}, "neg": {r: [0, 0] for r in RELATIONS}}


def _count(tally: dict, labelled: list[tuple[Atom, bool]], probs: dict[Atom, float]) -> None:
    for atom, truth in labelled:
        said = probs.get(atom, 0.0) >= 0.5
        r = atom.predicate
        tally["total"][r] += 1
        tally["right"][r] += said == truth
        book = tally["pos"] if truth else tally["neg"]
        book[r][0] += said == truth
        book[r][1] += 1


def _scores(tally: dict) -> dict:
    right, total, pos, neg = tally["right"], tally["total"], tally["pos"], tally["neg"]
    acc = {TABLE_NAMES[r]: round(right[r] / total[r], 4) for r in RELATIONS if total[r]}
    detail = {TABLE_NAMES[r]: {"n": total[r], "tpr": round(pos[r][0] / pos[r][1], 4) if pos[r][1] else None,
                               "tnr": round(neg[r][0] / neg[r][1], 4) if neg[r][1] else None} for r in RELATIONS if total[r]}
    return {"relations": acc, "average": round(float(np.mean(list(acc.values()))), 4) if acc else 0.0,
            "n": int(sum(total.values())), "detail": detail}


def evaluate_relations(views, stream, progress: bool = False, n_views: int | None = None, reader=None) -> dict:
    """Per relation: accuracy, atoms counted, and the true-positive and true-negative rates (``n_views``: how many
    views there are, for the progress bar). ``reader(view, perception, atoms, values)``, where given, reads each
    view further from the networks' values as the checks do (the robot's map and the depth); its scores are under
    ``"checks"``."""
    networks, checks = _tally(), _tally()
    for view, v in labelled_views(views, stream, progress, n_views, with_view=True):
        atoms = [a for a, _ in v.atoms]
        probs = stream.relations.probabilities(atoms, v.perception)
        _count(networks, v.atoms, probs)
        if reader is not None:
            _count(checks, v.atoms, reader(view, v.perception, atoms, probs))
    out = _scores(networks)
    if reader is not None:
        out["checks"] = _scores(checks)
    return out


def evaluate_detectors(views, stream, progress: bool = False, total: int | None = None) -> dict:
    """mAP@0.5 of both detectors on the views (random scenes', or a task run's at its checks), against the
    renderer's exact boxes."""
    from rich.progress import track

    from vexm_bt.vision.detection_eval import evaluate_heads_on
    from vexm_bt.vision.detector import HAND_CLASSES, OBJECT_CLASSES

    images, truths = [], {"objects": [], "hands": []}
    for view in track(views, total=total, description="rendering scenes", disable=not progress):
        images.append(view.rgb.copy())
        for kind, classes in (("objects", OBJECT_CLASSES), ("hands", HAND_CLASSES)):
            rows = [(*box, classes.index(cat) + 1) for _, cat, _, _, box in view.annotated() if cat in classes]
            arr = np.array(rows, dtype=np.float32).reshape(-1, 5)
            truths[kind].append((arr[:, :4], arr[:, 4].astype(np.int64)))
    d = stream.detectors
    return {"objects": evaluate_heads_on(d.backbone, d.objects, images, truths["objects"]),
            "hands": evaluate_heads_on(d.backbone, d.hands, images, truths["hands"], ignore=())}
