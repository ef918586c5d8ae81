"""Train the detectors from scratch on simulator images: ``vexm train detector`` then ``vexm train hands``.

The objects model trains the backbone and its heads; the hands model trains only its heads on
the objects model's frozen backbone (one backbone pass serves both at run time). Training is
budgeted in iterations (a wall-clock budget is noisy on a shared machine); every batch and
augmentation is drawn from (seed, iteration), and a resume file is written every
``checkpoint_every`` iterations, so an interrupted run started again carries on where it was and
ends with the same weights.
"""

from __future__ import annotations

import dataclasses
import math
import time
from pathlib import Path

import numpy as np
import torch

from vexm_bt.errors import VexmError
from vexm_bt.vision import model_files
from vexm_bt.vision.detection_data import Augment, batch, item_bank, load_detection_set, sampling_weights
from vexm_bt.vision.detector import (
    HAND_CLASSES,
    OBJECT_CLASSES,
    TEST_PROPOSALS,
    Backbone,
    DetectorHeads,
    image_list,
    parameter_count,
)


@dataclasses.dataclass
class DetectorTrainConfig:
    kind: str  # "objects" or "hands"
    data: list[str]
    val_data: str | None = None
    iterations: int = 6000
    batch_size: int = 4
    lr: float = 2e-3
    weight_decay: float = 1e-4
    warmup: int = 200
    seed: int = 0
    checkpoint_every: int = 200
    threads: int = 1  # the cores actually free: a second job on the same cores slows both several times
    scale_jitter: tuple[float, float] | None = (0.8, 1.25)
    paste_items: int = 2  # up to this many item cut-outs pasted into each image (objects model only)
    boost: float = 3.0  # images that show an item (objects) or a hand (hands) are drawn this many times as often
    class_weight_power: float = 0.5  # RoI loss weight of a class: (median boxes / its boxes) ** power
    joint_hands: bool = True  # objects: train the hands heads beside the objects heads (the backbone learns hands too)
    init: str | None = None  # objects: a models folder whose detectors' weights this run starts from (fine-tuning)
    init_sha256: dict | None = None  # the checksums of those weights, filled in when read


def _lr(cfg: DetectorTrainConfig, it: int) -> float:
    if it < cfg.warmup:
        return cfg.lr * (it + 1) / cfg.warmup
    return 0.5 * cfg.lr * (1 + math.cos(math.pi * (it - cfg.warmup) / max(cfg.iterations - cfg.warmup, 1)))


def _split(targets: list[dict], n_objects: int) -> tuple[list[dict], list[dict]]:
    """Targets over objects + hands classes -> (objects targets, hands targets with their own 1-based labels)."""
    objects, hands = [], []
    for t in targets:
        is_obj = t["labels"] <= n_objects
        objects.append({"boxes": t["boxes"][is_obj], "labels": t["labels"][is_obj]})
        hands.append({"boxes": t["boxes"][~is_obj], "labels": t["labels"][~is_obj] - n_objects})
    return objects, hands


def _start_from(folder: Path, backbone, models: dict) -> dict:
    """Load a models folder's detectors into this run's backbone and heads (same design and classes); their checksums."""
    init_backbone, init_objects, manifest = model_files.load_objects(folder)
    if tuple(init_objects.classes) != tuple(models["objects"].classes):
        raise VexmError(f"its objects detector has other classes ({', '.join(init_objects.classes)})", source=str(folder),
                        fix="fine-tune from a models folder of this design, or train from scratch without --init")
    backbone.load_state_dict(init_backbone.state_dict())
    models["objects"].load_state_dict(init_objects.state_dict())
    shas = {"objects": manifest["sha256"]}
    if "hands" in models:
        hands, hands_manifest = model_files.load_hands(folder, manifest, channels=backbone.out_channels)
        models["hands"].load_state_dict(hands.state_dict())
        shas["hands"] = hands_manifest["sha256"]
    return shas


def train_detector(cfg: DetectorTrainConfig, out_dir: Path, command: str = "", progress: bool = True) -> dict:
    """Train into ``out_dir`` (weights, config, manifest); returns the manifest of ``cfg.kind``'s model.

    ``objects`` trains the backbone with the objects heads and, with ``joint_hands``, the hands heads
    beside them (one backbone that learned from both tasks; both files are written). ``hands``
    trains only the hands heads on the objects file's frozen backbone."""
    from rich.progress import BarColumn, MofNCompleteColumn, Progress, TextColumn, TimeElapsedColumn, TimeRemainingColumn

    from vexm_bt.vision.detection_eval import evaluate_heads

    torch.set_num_threads(cfg.threads)
    out_dir = Path(out_dir)
    out_dir.mkdir(parents=True, exist_ok=True)
    joint = cfg.kind == "objects" and cfg.joint_hands
    classes = {"objects": OBJECT_CLASSES + (HAND_CLASSES if joint else ()), "hands": HAND_CLASSES}[cfg.kind]
    folders = [Path(d) for d in cfg.data]
    data = load_detection_set(folders, classes)
    n_obj = len(OBJECT_CLASSES)
    hand_labels = tuple(range(n_obj + 1, n_obj + len(HAND_CLASSES) + 1)) if joint else ()
    # images showing an item (objects) or a hand (hands) are drawn more often; pastes never cover an item or a hand
    wanted = tuple(range(1, 7)) if cfg.kind == "objects" else tuple(range(1, len(classes) + 1))
    weights = sampling_weights(data, wanted + hand_labels, cfg.boost)
    augment = Augment(scale=tuple(cfg.scale_jitter) if cfg.scale_jitter else None)
    if cfg.kind == "objects" and cfg.paste_items:
        augment.paste_bank, augment.paste_max = item_bank(folders, OBJECT_CLASSES), cfg.paste_items
        augment.protect_labels = wanted + hand_labels
    backbone = Backbone()
    if cfg.kind == "hands":  # the objects model's backbone, frozen
        backbone = model_files.load_objects(out_dir)[0]
        backbone.requires_grad_(False)
    models = {cfg.kind: DetectorHeads(classes[:n_obj] if joint else classes, channels=backbone.out_channels,
                                      proposals_test=TEST_PROPOSALS[cfg.kind])}
    if joint:
        models["hands"] = DetectorHeads(HAND_CLASSES, channels=backbone.out_channels, proposals_test=TEST_PROPOSALS["hands"])
    counts = np.bincount(np.concatenate(data.labels), minlength=len(classes) + 1)[1:]
    models[cfg.kind].set_class_weights(list(counts[:n_obj] if joint else counts), power=cfg.class_weight_power)
    if joint:
        models["hands"].set_class_weights(list(counts[n_obj:]), power=cfg.class_weight_power)
    if cfg.init and cfg.kind == "objects":
        cfg.init_sha256 = _start_from(Path(cfg.init), backbone, models)
    trained = [p for m in models.values() for p in m.parameters()]
    if cfg.kind == "objects":
        trained += list(backbone.parameters())
    opt = torch.optim.AdamW(trained, lr=cfg.lr, weight_decay=cfg.weight_decay)
    resume_path = out_dir / model_files.resume_name(cfg.kind)
    start, losses_log = 0, []
    if resume_path.exists():
        state = torch.load(resume_path, weights_only=True)
        saved = state["config"]
        if any(saved.get(k) != getattr(cfg, k) for k in ("data", "seed", "batch_size", "joint_hands", "init_sha256")):
            raise VexmError("the resume file was written by a run with other data, seed, batch size, joint_hands or --init",
                            source=str(resume_path),
                            fix="start it with the same options, or delete the resume file to start afresh")
        backbone.load_state_dict(state["backbone"])
        for name, m in models.items():
            m.load_state_dict(state["heads"][name])
        opt.load_state_dict(state["optimizer"])
        start, losses_log = int(state["iteration"]), list(state["losses"])
    print(f"training the {' and '.join(models)} detector{'s' if joint else ''}: {len(data)} images, {parameter_count(backbone)} backbone + "
          f"{sum(parameter_count(m) for m in models.values())} head parameters, iterations {start}..{cfg.iterations}", flush=True)

    def save_resume(it: int) -> None:
        tmp = resume_path.with_suffix(".tmp")
        torch.save({"backbone": backbone.state_dict(), "heads": {n: m.state_dict() for n, m in models.items()},
                    "optimizer": opt.state_dict(), "iteration": it, "losses": losses_log, "config": dataclasses.asdict(cfg)}, tmp)
        tmp.replace(resume_path)

    t0 = time.time()
    columns = [TextColumn("{task.description}"), BarColumn(), MofNCompleteColumn(), TimeElapsedColumn(), TimeRemainingColumn(),
               TextColumn("{task.fields[info]}")]
    with Progress(*columns, disable=not progress) as bar:
        task = bar.add_task(f"train {cfg.kind}", total=cfg.iterations, completed=start, info="")
        running = None
        for it in range(start, cfg.iterations):
            rng = np.random.default_rng([cfg.seed, it])
            torch.manual_seed(cfg.seed * 1_000_003 + it)  # RPN/RoI sampling: the same on a resumed run
            idx = rng.choice(len(data), cfg.batch_size, replace=False, p=weights)
            images, targets = batch(data, idx, rng, augment)
            per_model = dict(zip(("objects", "hands"), _split(targets, n_obj))) if joint else {cfg.kind: targets}
            if cfg.kind == "hands":
                backbone.eval()
                with torch.no_grad():
                    feats = backbone(images)
            else:
                backbone.train()
                feats = backbone(images)
            loss = 0.0
            for name, m in models.items():
                m.train()
                loss = loss + sum(m.losses(image_list(images), feats, per_model[name]).values())
            if not torch.isfinite(loss):
                raise RuntimeError(f"the loss is not finite at iteration {it}: lower --lr")
            for g in opt.param_groups:
                g["lr"] = _lr(cfg, it)
            opt.zero_grad(set_to_none=True)
            loss.backward()
            torch.nn.utils.clip_grad_norm_(trained, 10.0)
            opt.step()
            value = loss.item()
            running = value if running is None else 0.98 * running + 0.02 * value
            if (it + 1) % 50 == 0:
                losses_log.append([it + 1, round(running, 4)])
            bar.update(task, advance=1, info=f"loss {running:.3f}")
            if (it + 1) % cfg.checkpoint_every == 0 or it + 1 == cfg.iterations:
                save_resume(it + 1)
                if not progress:  # no bar (not a terminal): a line per checkpoint instead
                    print(f"iteration {it + 1}/{cfg.iterations} loss {running:.3f} ({(time.time() - t0) / 60:.1f} min)", flush=True)
    minutes = (time.time() - t0) / 60
    backbone.eval()
    manifests = {}
    for name in (["objects", "hands"] if joint else [cfg.kind]):  # the objects file first: the hands file names its checksum
        m = models[name].eval()
        metrics = {"train_minutes_this_run": round(minutes, 1), "final_loss": losses_log[-1][1] if losses_log else None,
                   "trained": "jointly with the objects detector" if joint else cfg.kind}
        if cfg.val_data:
            metrics["val"] = evaluate_heads(backbone, m, load_detection_set([Path(cfg.val_data)], m.classes))
        manifests[name] = model_files.save_model(out_dir, name, backbone, m, dataclasses.asdict(cfg), metrics, command)
    return manifests[cfg.kind]
