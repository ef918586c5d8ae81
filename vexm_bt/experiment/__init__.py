"""``vexm experiment``: the paper's protocol, many episodes of one task class in the sim lab, resumable.

Episode i runs the task's tree with object i (cycled), the source alternating table/shelf so
that every (object, source) pair comes up within 2 x objects episodes, and seed A + i mod (B - A).
Faults follow :mod:`vexm_bt.experiment.faults` (each kind in a share of the episodes, once).

The folder: ``experiment.json`` (the configuration), ``results.jsonl`` (finished episodes, see
:mod:`vexm_bt.experiment.results`) and ``episodes/<id>/`` (each episode's run folder). On a
restart the episodes in results.jsonl are kept, every other episode folder is wiped and that
episode runs again, so an experiment killed mid-way ends with every episode exactly once.
"""

from __future__ import annotations

import dataclasses
import functools
import hashlib
import json
import os
import shutil
from collections.abc import Callable
from pathlib import Path
from typing import Any

from vexm_bt.errors import VexmError
from vexm_bt.experiment.episode import TREES
from vexm_bt.experiment.faults import armed_kinds, spec_text
from vexm_bt.experiment.results import aggregate, append_result, read_results

TASKS = tuple(TREES)  # each task's objects and sources are its tree's parameter choices (task_choices)
CHECKS = ("vision", "oracle")
WORLDS = ("sim", "sim-robot")  # the sim world, or the robot world on the lab in-process (vexm_bt.serve.loopback)


@functools.cache
def task_choices(task: str) -> dict[str, tuple[str, ...]]:
    """The objects and sources a task's tree allows (its ``object`` and ``source`` parameters' choices)."""
    from vexm_bt.trees import param_choices

    return param_choices(TREES[task])

SEARCHES = ("scan", "policy")
CONFIG = "experiment.json"
EPISODES = "episodes"
VERSION = 1  # of the episode plan: bump when the way episodes are drawn changes


@dataclasses.dataclass(frozen=True)
class ExperimentConfig:
    """Everything that decides which episodes run: a results file is only resumed under the same one."""

    task: str
    episodes: int
    seeds: tuple[int, int]
    faults: dict[str, float]  # kind -> share of the episodes it hits (once each)
    checks: str = "vision"
    search: str = "scan"
    world: str = "sim"

    def __post_init__(self):
        if self.task not in TASKS:
            raise VexmError(f"unknown task {self.task!r}", fix=f"use --task {' or '.join(TASKS)}")
        if self.episodes < 1:
            raise VexmError(f"--episodes must be at least 1, got {self.episodes}", fix="e.g. --episodes 50")
        lo, hi = self.seeds
        if not 0 <= lo < hi:
            raise VexmError(f"--seeds {lo}:{hi}: expected A:B, integers with 0 <= A < B", fix="e.g. --seeds 0:50")
        if self.checks not in CHECKS or self.search not in SEARCHES:
            raise VexmError(f"--checks {self.checks} / --search {self.search}", fix=f"use {'|'.join(CHECKS)} and {'|'.join(SEARCHES)}")
        if self.world not in WORLDS:
            raise VexmError(f"unknown world {self.world!r}", fix=f"use --world {' or '.join(WORLDS)}")
        if self.world == "sim-robot" and self.search == "policy" and self.checks != "vision":
            raise VexmError("the learned search in the robot world reads the visual stream", fix="check with vision, or search with the scan")

    def to_json(self) -> dict[str, Any]:
        out = {"version": VERSION, "task": self.task, "episodes": self.episodes, "seeds": f"{self.seeds[0]}:{self.seeds[1]}",
               "faults": spec_text(self.faults), "checks": self.checks, "search": self.search}
        if self.world != "sim":  # the sim world's folders keep the configuration (and fingerprint) they were written with
            out["world"] = self.world
        return out

    def fingerprint(self) -> str:
        return hashlib.sha256(json.dumps(self.to_json(), sort_keys=True).encode()).hexdigest()[:16]


def plan_episodes(config: ExperimentConfig) -> list[dict[str, Any]]:
    """Every episode of the experiment: index, id, object, source, seed, armed fault kinds."""
    choices = task_choices(config.task)
    objects, sources = choices["object"], choices["source"]
    lo, hi = config.seeds
    armed = armed_kinds(config.faults, config.episodes, lo)
    out = []
    for i in range(config.episodes):
        obj = objects[i % len(objects)]
        source = sources[(i % len(objects) + i // len(objects)) % len(sources)]  # flips each round of objects
        seed = lo + i % (hi - lo)
        out.append({"index": i, "id": f"{i:04d}-{obj}-{source}-s{seed}", "object": obj, "source": source, "seed": seed,
                    "faults": armed[i]})
    return out


def prepare_folder(out: Path, config: ExperimentConfig) -> list[dict[str, Any]]:
    """Create or reopen the experiment folder; the results already there (same configuration only)."""
    if out.exists() and not out.is_dir():
        raise VexmError("--out exists and is not a folder", source=str(out), fix="give a folder path")
    try:
        out.mkdir(parents=True, exist_ok=True)
    except OSError as exc:
        raise VexmError(f"cannot create the experiment folder: {exc.strerror}", source=str(out), fix="choose a writable --out") from None
    path = out / CONFIG
    mine = config.to_json()
    if path.exists():
        try:
            theirs = json.loads(path.read_text(encoding="utf-8"))
        except (OSError, json.JSONDecodeError):
            raise VexmError("unreadable experiment configuration", source=str(path), fix="delete it, or choose another --out") from None
        if theirs != mine:
            diff = ", ".join(f"{k} {theirs.get(k)!r} there, {mine.get(k)!r} now" for k in mine if theirs.get(k) != mine.get(k))
            raise VexmError(f"this folder holds a different experiment configuration ({diff})", source=str(path),
                            fix="run with the options it records, or choose another --out")
    else:
        tmp = path.with_name(CONFIG + ".tmp")
        tmp.write_text(json.dumps(mine, indent=2) + "\n", encoding="utf-8")
        os.replace(tmp, path)
    records = read_results(out, config.fingerprint())
    planned = {e["id"] for e in plan_episodes(config)}
    for r in records:
        if r["episode"] not in planned:
            raise VexmError(f"episode {r['episode']!r} is not one of this experiment's", source=str(out / "results.jsonl"),
                            fix="choose another --out")
    return records


def run_experiment(config: ExperimentConfig, out: str | Path, *, workers: int = 1, ray_address: str | None = None,
                   on_start: Callable[[int, int], None] | None = None,
                   on_result: Callable[[dict[str, Any], int, int], None] | None = None) -> dict[str, Any]:
    """Run the episodes not yet finished; the totals over all of them (see ``aggregate``).

    ``on_start(done, total)`` is called once before the first episode starts; ``on_result(record,
    done, total)`` after each episode is recorded (a hook that raises stops the experiment there).
    """
    if workers < 1:
        raise VexmError(f"--workers must be at least 1, got {workers}", fix="e.g. --workers 2")
    if ray_address:
        from vexm_bt.experiment.pool import require_ray

        require_ray()  # before anything is written
    from vexm_bt.experiment.pool import execute

    out = Path(out)
    records = prepare_folder(out, config)
    done = {r["episode"] for r in records}
    todo = [e for e in plan_episodes(config) if e["id"] not in done]
    jobs = []
    for episode in todo:
        folder = out / EPISODES / episode["id"]
        if folder.exists():
            shutil.rmtree(folder)  # an episode that did not finish: it starts again from nothing
        jobs.append({"config": config.to_json(), "episode": episode, "folder": str(folder)})
    total = config.episodes
    if on_start is not None:
        on_start(len(records), total)
    if jobs:
        results = execute(jobs, workers, ray_address)
        try:
            for job, summary in results:
                if summary.get("status") == "interrupted":
                    raise KeyboardInterrupt  # Ctrl-C inside an episode: it did not finish
                episode = job["episode"]
                record = {"episode": episode["id"], "index": episode["index"], "object": episode["object"],
                          "source": episode["source"], "seed": episode["seed"], "faults": episode["faults"],
                          "config": config.fingerprint(), "summary": summary}
                append_result(out, record)
                records.append(record)
                if on_result is not None:
                    on_result(record, len(records), total)
        finally:
            results.close()  # stop the workers of any episode still running
    return aggregate(sorted(records, key=lambda r: r["index"]))
