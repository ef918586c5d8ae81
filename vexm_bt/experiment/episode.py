"""One experiment episode: the ``vexm run`` of a lab task tree in the sim world, in this process.

Top-level functions only, so that a spawned worker process or a Ray worker can call them: each
builds its own world (pybullet DIRECT is per process). An episode is exactly
``vexm run TREE --world sim --rate 0 ...``, its options given as a typed run config.
"""

from __future__ import annotations

import base64
import tempfile
from pathlib import Path
from typing import Any

from vexm_bt.run.config import RunConfig

ROOT = Path(__file__).resolve().parents[2]
TREES = {"bring": ROOT / "trees" / "bring_object.yaml", "putaway": ROOT / "trees" / "put_away.yaml"}


def run_config(config: dict[str, Any], episode: dict[str, Any], folder: str | Path) -> RunConfig:
    """The run of an episode: ``vexm run TREE --world sim --rate 0`` (or ``sim-robot``) with its armed kinds at 1 (the
    world checks the spec)."""
    return RunConfig(tree=str(TREES[config["task"]]), param=(f"object={episode['object']}", f"source={episode['source']}"),
                     world=config.get("world", "sim"), seed=episode["seed"], rate=0.0, log=str(folder), faults=",".join(f"{k}:1" for k in episode["faults"]),
                     checks=config.get("checks") or None, search=config.get("search") or None)


def run_episode(job: dict[str, Any]) -> dict[str, Any]:
    """Run one episode into ``job["folder"]``; its summary (``log`` relative to the experiment folder)."""
    from vexm_bt.experiment.faults import arm
    from vexm_bt.run.task import run_task

    config, episode = job["config"], job["episode"]
    summary = run_task(run_config(config, episode, job["folder"]), world_hook=lambda world: arm(world, episode["faults"]),
                       start_fields={"episode": episode["id"], "armed": episode["faults"], "fault_mode": "once"})
    summary["log"] = f"episodes/{episode['id']}"
    return summary


def run_episode_packed(job: dict[str, Any]) -> dict[str, Any]:
    """``run_episode`` in a temporary folder, returning the folder's files: a Ray worker may not share our disk."""
    with tempfile.TemporaryDirectory(prefix="vexm-episode-") as tmp:
        summary = run_episode({**job, "folder": tmp})
        files = {str(p.relative_to(tmp)): base64.b64encode(p.read_bytes()).decode("ascii")
                 for p in sorted(Path(tmp).rglob("*")) if p.is_file()}
    return {"summary": summary, "files": files}


def unpack(files: dict[str, str], folder: Path) -> None:
    """Write the files of ``run_episode_packed`` into the episode's folder."""
    for name, data in files.items():
        path = folder / name
        path.parent.mkdir(parents=True, exist_ok=True)
        path.write_bytes(base64.b64decode(data))
