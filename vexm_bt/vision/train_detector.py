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
from vexm_bt.vision.detection_data import batch, load_detection_set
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
    threads: int = 2


def _lr(cfg: DetectorTrainConfig, it: int) -> float:
    if it < cfg.warmup:
        return cfg.lr * (it + 1) / cfg.warmup
    return 0.5 * cfg.lr * (1 + math.cos(math.pi * (it - cfg.warmup) / max(cfg.iterations - cfg.warmup, 1)))


def train_detector(cfg: DetectorTrainConfig, out_dir: Path, command: str = "", progress: bool = True) -> dict:
    """Train one model into ``out_dir`` (weights, config, manifest); returns the manifest."""
    from rich.progress import BarColumn, MofNCompleteColumn, Progress, TextColumn, TimeElapsedColumn, TimeRemainingColumn

    from vexm_bt.vision.detection_eval import evaluate_heads

    torch.set_num_threads(cfg.threads)
    out_dir = Path(out_dir)
    out_dir.mkdir(parents=True, exist_ok=True)
    classes = OBJECT_CLASSES if cfg.kind == "objects" else HAND_CLASSES
    data = load_detection_set([Path(d) for d in cfg.data], classes)
    backbone = Backbone()
    if cfg.kind == "hands":  # the objects model's backbone, frozen
        backbone = model_files.load_objects(out_dir)[0]
        backbone.requires_grad_(False)
    heads = DetectorHeads(classes, channels=backbone.out_channels, proposals_test=TEST_PROPOSALS[cfg.kind])
    if cfg.kind == "hands":
        trained = list(heads.parameters())
    else:
        trained = list(backbone.parameters()) + list(heads.parameters())
    opt = torch.optim.AdamW(trained, lr=cfg.lr, weight_decay=cfg.weight_decay)
    resume_path = out_dir / model_files.resume_name(cfg.kind)
    start, losses_log = 0, []
    if resume_path.exists():
        state = torch.load(resume_path, weights_only=True)
        saved = state["config"]
        if saved.get("data") != cfg.data or saved.get("seed") != cfg.seed or saved.get("batch_size") != cfg.batch_size:
            raise VexmError("the resume file was written by a run with other data, seed or batch size", source=str(resume_path),
                            fix="start it with the same options, or delete the resume file to start afresh")
        backbone.load_state_dict(state["backbone"])
        heads.load_state_dict(state["heads"])
        opt.load_state_dict(state["optimizer"])
        start, losses_log = int(state["iteration"]), list(state["losses"])
    print(f"training the {cfg.kind} detector: {len(data)} images, {parameter_count(backbone)} backbone + "
          f"{parameter_count(heads)} head parameters, iterations {start}..{cfg.iterations}", flush=True)

    def save_resume(it: int) -> None:
        tmp = resume_path.with_suffix(".tmp")
        torch.save({"backbone": backbone.state_dict(), "heads": heads.state_dict(), "optimizer": opt.state_dict(),
                    "iteration": it, "losses": losses_log, "config": dataclasses.asdict(cfg)}, tmp)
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
            idx = rng.choice(len(data), cfg.batch_size, replace=False)
            images, targets = batch(data, idx, rng)
            if cfg.kind == "hands":
                backbone.eval()
                with torch.no_grad():
                    feats = backbone(images)
            else:
                backbone.train()
                feats = backbone(images)
            heads.train()
            losses = heads.losses(image_list(images), feats, targets)
            loss = sum(losses.values())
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
    heads.eval()
    metrics = {"train_minutes_this_run": round(minutes, 1), "final_loss": losses_log[-1][1] if losses_log else None}
    if cfg.val_data:
        val = load_detection_set([Path(cfg.val_data)], classes)
        metrics["val"] = evaluate_heads(backbone, heads, val)
    return model_files.save_model(out_dir, cfg.kind, backbone, heads, dataclasses.asdict(cfg), metrics, command)
