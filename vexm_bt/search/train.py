"""Train the visual-search policy with A3C: spawn the workers, watch, evaluate, checkpoint, resume.

``train(config, out_dir)`` writes ``search_policy.pt`` (a ``state_dict``, the best on the
validation layouts so far) and ``search_policy.json`` (its config) into ``out_dir``, and
keeps ``search_policy.resume.pt`` (weights, RMSProp statistics, step count) while it runs,
so the same call after an interruption carries on. ``python -m vexm_bt.search.train --out
models/`` also evaluates the result on the held-out test layouts and writes the manifest.
"""

from __future__ import annotations

import argparse
import dataclasses
import datetime
import hashlib
import json
import math
import queue
import shlex
import sys
import time
from collections import deque
from collections.abc import Callable, Sequence
from pathlib import Path

import torch
import torch.multiprocessing as mp

from vexm_bt.errors import ModelFileError
from vexm_bt.search.agent import SearchAgent
from vexm_bt.search.config import TEST_LAYOUTS_START, VAL_LAYOUTS_START, SearchConfig
from vexm_bt.search.evaluate import evaluate
from vexm_bt.search.model import SearchNet
from vexm_bt.search.optim import SharedRMSprop
from vexm_bt.search.options import add_arguments
from vexm_bt.search.scene import SceneCache
from vexm_bt.search.worker import worker

WEIGHTS = "search_policy.pt"
RESUME = "search_policy.resume.pt"
MANIFEST = "search_policy.manifest.json"
# fields that may change between an interrupted run and its resumption
RESUMABLE_CHANGES = {"total_steps", "time_limit_s", "eval_every", "eval_episodes", "workers"}


def _validate(config: SearchConfig, model: SearchNet, episodes: int, cache: SceneCache | None = None) -> dict:
    agent = SearchAgent(model, config)
    per_start = max(episodes // len(config.starts), 1)
    return evaluate(agent, per_start, VAL_LAYOUTS_START, config.starts, baselines=False, cache=cache)["policy"]


def _score(metrics: dict) -> float:
    # failures count as the step limit, so one number ranks both finding and finding fast
    return metrics["mean_steps_all"]


def _load_resume(path: Path, config: SearchConfig, model: SearchNet, optimiser: SharedRMSprop) -> dict:
    saved = torch.load(path, map_location="cpu", weights_only=True)
    old = json.loads(saved["config"])
    new = json.loads(json.dumps(config.to_json()))  # tuples as JSON lists, like the saved side
    changed = sorted(k for k in set(old) | set(new) if old.get(k) != new.get(k) and k not in RESUMABLE_CHANGES)
    if changed:
        raise ValueError(f"{path} was trained with other settings ({', '.join(changed)}); delete it or pass resume=False")
    model.load_state_dict(saved["model"])
    for p, g in zip(model.parameters(), saved["square_avg"]):
        optimiser.state[p]["square_avg"].copy_(g)
    return saved


def _save_resume(path: Path, config: SearchConfig, model: SearchNet, optimiser: SharedRMSprop, info: dict) -> None:
    tmp = path.with_suffix(".tmp")
    torch.save(
        {
            "model": model.state_dict(),
            "square_avg": [optimiser.state[p]["square_avg"].clone() for p in model.parameters()],
            "config": json.dumps(config.to_json()),
            **info,
        },
        tmp,
    )
    tmp.replace(path)


def save_policy(model: SearchNet, config: SearchConfig, out_dir: Path) -> Path:
    """Write the weights and their config beside them."""
    path = out_dir / WEIGHTS
    tmp = path.with_suffix(".tmp")
    torch.save({k: v.clone() for k, v in model.state_dict().items()}, tmp)
    tmp.replace(path)
    config.save(path.with_suffix(".json"))
    return path


class _Display:
    """A rich progress bar when asked for one; otherwise nothing on screen."""

    def __init__(self, enabled: bool, total: int, done: int):
        self.progress = None
        if enabled:
            from rich.progress import BarColumn, MofNCompleteColumn, Progress, TextColumn, TimeElapsedColumn

            self.progress = Progress(
                TextColumn("A3C"), BarColumn(), MofNCompleteColumn(), TimeElapsedColumn(), TextColumn("{task.fields[info]}")
            )
            self.task = self.progress.add_task("train", total=total, completed=done, info="")

    def __enter__(self):
        if self.progress:
            self.progress.start()
        return self

    def __exit__(self, *exc):
        if self.progress:
            self.progress.stop()

    def update(self, steps: int, info: str) -> None:
        if self.progress:
            self.progress.update(self.task, completed=steps, info=info)


def train(
    config: SearchConfig,
    out_dir: Path | str,
    progress: bool = True,
    resume: bool = True,
    log: Callable[[str], None] | None = None,
    init: Path | str | None = None,
) -> dict:
    """Train until ``config.total_steps``; returns steps, wall time, losses and the validation history.

    Args:
        out_dir: where the weights, their config and the resume file go.
        progress: show a rich progress bar.
        resume: carry on from ``out_dir/search_policy.resume.pt`` if it is there.
        log: called with one line at each evaluation (e.g. ``print``).
        init: a policy's weights (``search_policy.pt``, the same network) to start from instead of fresh ones, when
            there is no resume file: a fine-tune on a changed environment.
    """
    out_dir = Path(out_dir)
    out_dir.mkdir(parents=True, exist_ok=True)
    torch.manual_seed(config.seed)
    model = SearchNet.from_config(config)
    optimiser = SharedRMSprop(model.parameters(), config.lr, config.rmsprop_alpha, config.rmsprop_eps)
    resume_path = out_dir / RESUME
    steps0, wall0, best, history = 0, 0.0, math.inf, []
    if resume and resume_path.exists():
        saved = _load_resume(resume_path, config, model, optimiser)
        steps0, wall0, best = int(saved["steps"]), float(saved["wall_s"]), float(saved["best"])
        history = json.loads(saved["history"])
    elif init is not None:
        start = SearchAgent.load(init).model  # a bad file is a one-line ModelFileError
        try:
            model.load_state_dict(start.state_dict())
        except RuntimeError:
            raise ModelFileError("its network is not the one this config describes", source=str(init),
                                 fix="fine-tune with the config the weights were trained with (--config)") from None
    model.share_memory()
    optimiser.share_memory()

    ctx = mp.get_context("spawn")  # fork after torch has started its thread pools can hang the children
    counter, lock, messages, stop = ctx.Value("l", steps0), ctx.Lock(), ctx.Queue(), ctx.Event()
    t0 = time.time()
    # a resumed run has already spent part of its time budget
    procs = [
        ctx.Process(
            target=worker,
            args=(rank, config, model, counter, lock, optimiser),
            kwargs={"log_queue": messages, "stop": stop, "seed_offset": steps0, "started": t0 - wall0},
            daemon=True,
        )
        for rank in range(config.workers)
    ]
    losses: deque[float] = deque(maxlen=200)
    episodes: deque[tuple[bool, int]] = deque(maxlen=200)
    n_updates = 0
    all_finite = True
    next_eval = (steps0 // config.eval_every + 1) * config.eval_every
    val_scenes = SceneCache()

    def checkpoint(steps: int) -> None:
        nonlocal best
        snapshot = SearchNet.from_config(config)
        snapshot.load_state_dict(model.state_dict())
        metrics = _validate(config, snapshot, config.eval_episodes, val_scenes)
        entry = {
            "steps": steps,
            "wall_s": round(wall0 + time.time() - t0, 1),
            "success": metrics["success"],
            "mean_steps": metrics["mean_steps"],
            "mean_steps_all": metrics["mean_steps_all"],
            "loss": sum(losses) / len(losses) if losses else None,
        }
        history.append(entry)
        if _score(metrics) <= best:
            best = _score(metrics)
            save_policy(snapshot, config, out_dir)
        _save_resume(
            resume_path,
            config,
            model,
            optimiser,
            {"steps": steps, "wall_s": wall0 + time.time() - t0, "best": best, "history": json.dumps(history)},
        )
        if log:
            log(
                f"steps {steps}: validation success {metrics['success']:.1%}, {metrics['mean_steps']:.2f} steps "
                f"({metrics['mean_steps_all']:.2f} with failures), loss {entry['loss'] if entry['loss'] is None else round(entry['loss'], 3)}, "
                f"{entry['wall_s']:.0f} s"
            )

    def drain() -> None:
        nonlocal n_updates, all_finite
        for _ in range(10_000):
            try:
                msg = messages.get_nowait()
            except queue.Empty:
                return
            if msg.get("episode"):
                episodes.append((msg["found"], msg["length"]))
            else:
                n_updates += 1
                all_finite = all_finite and math.isfinite(msg["loss"])
                losses.append(msg["loss"])

    for p in procs:
        p.start()
    try:
        with _Display(progress, config.total_steps, steps0) as display:
            while any(p.is_alive() for p in procs):
                drain()
                steps = counter.value
                if steps >= next_eval and steps < config.total_steps:
                    checkpoint(steps)
                    next_eval += config.eval_every
                if episodes:
                    rate = sum(f for f, _ in episodes) / len(episodes)
                    info = f"train found {rate:.0%} in {sum(n for _, n in episodes) / len(episodes):.1f} steps"
                    if history:
                        info += f" | val {history[-1]['success']:.0%} {history[-1]['mean_steps']:.1f}"
                    display.update(steps, info)
                time.sleep(0.5)
            display.update(counter.value, "done")
    finally:
        stop.set()
        for p in procs:
            p.join(timeout=30)
            if p.is_alive():
                p.terminate()
    drain()
    failed = [k for k, p in enumerate(procs) if p.exitcode not in (0, None)]
    if failed:
        raise RuntimeError(f"search training worker {failed[0]} exited with code {procs[failed[0]].exitcode}")
    steps = counter.value
    checkpoint(steps)
    wall = wall0 + time.time() - t0
    resume_path.unlink(missing_ok=True)  # finished: the weights and config are the result
    return {
        "steps": steps,
        "wall_s": wall,
        "updates": n_updates,
        "loss_finite": all_finite,
        "mean_loss": sum(losses) / len(losses) if losses else None,
        "best_validation": best,
        "history": history,
    }


def sha256(path: Path) -> str:
    return hashlib.sha256(Path(path).read_bytes()).hexdigest()


def init_record(init: Path | str | None) -> dict:
    """The manifest's note of the weights a fine-tune starts from, taken before training writes its own (the two
    may be one path)."""
    if not init:
        return {}
    path = Path(init)
    return {"init": {"file": str(path), "sha256": sha256(path) if path.is_file() else None}}


def write_manifest(
    out_dir: Path, command: str, config: SearchConfig, summary: dict, metrics: dict | None, extra: dict | None = None
) -> Path:
    """The manifest beside the weights: file, checksum, command, seed, data ranges, metrics, wall time."""
    weights = out_dir / WEIGHTS
    manifest = {
        "file": WEIGHTS,
        "config": WEIGHTS.replace(".pt", ".json"),
        "sha256": sha256(weights),
        "bytes": weights.stat().st_size,
        "command": command,
        "seed": config.seed,
        "train_layouts": [0, config.train_layouts],
        "validation_layouts": [VAL_LAYOUTS_START, VAL_LAYOUTS_START + max(config.eval_episodes // len(config.starts), 1)],
        "test_layouts": metrics.get("layout_seeds") if metrics else None,
        "steps": summary["steps"],
        "wall_time_s": round(summary["wall_s"], 1),
        "workers": config.workers,
        "torch": torch.__version__,
        "created": datetime.datetime.now(datetime.timezone.utc).isoformat(timespec="seconds"),
        "metrics": metrics,
        "validation_history": summary["history"],
        **(extra or {}),
    }
    path = out_dir / MANIFEST
    path.write_text(json.dumps(manifest, indent=2) + "\n", encoding="utf-8")
    return path


def _parse_set(items: Sequence[str], config: SearchConfig) -> SearchConfig:
    values = config.to_json()
    for item in items:
        key, sep, raw = item.partition("=")
        if not sep or key not in values:
            raise SystemExit(f"--set {item!r}: expected FIELD=VALUE with FIELD one of {', '.join(values)}")
        try:
            values[key] = json.loads(raw)
        except json.JSONDecodeError:
            values[key] = raw
    try:
        return SearchConfig.from_json(values)
    except ValueError as exc:
        raise SystemExit(f"--set: {exc}") from None


def main(argv: Sequence[str] | None = None) -> int:
    argv = list(sys.argv[1:] if argv is None else argv)
    parser = argparse.ArgumentParser(prog="python -m vexm_bt.search.train", description=__doc__.splitlines()[0])
    add_arguments(parser)
    args = parser.parse_args(argv)
    config = SearchConfig.load(args.config) if args.config else SearchConfig()
    overrides = {
        k: v for k, v in (("total_steps", args.total_steps), ("workers", args.workers), ("seed", args.seed)) if v is not None
    }
    config = _parse_set(args.set, dataclasses.replace(config, **overrides))
    out = Path(args.out)
    start = init_record(args.init)
    progress = not args.no_progress and sys.stderr.isatty()
    summary = train(config, out, progress=progress, resume=not args.no_resume,
                    log=lambda line: print(line, file=sys.stderr, flush=True), init=args.init)
    print(f"trained {summary['steps']} steps in {summary['wall_s']:.0f} s; weights in {out / WEIGHTS}", file=sys.stderr)
    if args.no_test:
        return 0
    metrics = evaluate(out / WEIGHTS, args.test_episodes, TEST_LAYOUTS_START, config.starts)
    greedy = evaluate(out / WEIGHTS, args.test_episodes, TEST_LAYOUTS_START, config.starts, baselines=False, greedy=True)
    command = "python -m vexm_bt.search.train " + shlex.join(argv)
    write_manifest(out, command, config, summary, metrics, {"metrics_greedy": greedy["policy"], **start})
    print(json.dumps({k: metrics[k] for k in ("policy", "random", "scan")}, indent=None), flush=True)
    return 0


if __name__ == "__main__":
    sys.exit(main())
