"""One experiment episode: the ``vexm run`` of a lab task tree in the sim world, in this process.

Top-level functions only, so that a spawned worker process or a Ray worker can call them: each
builds its own world (pybullet DIRECT is per process). The options go through ``vexm run``'s
own parser, so an episode is exactly ``vexm run TREE --world sim --rate 0 ...``.
"""

from __future__ import annotations

import base64
import tempfile
from pathlib import Path
from typing import Any

ROOT = Path(__file__).resolve().parents[1]
TREES = {"bring": ROOT / "trees" / "bring_object.yaml", "putaway": ROOT / "trees" / "put_away.yaml"}


def run_argv(config: dict[str, Any], episode: dict[str, Any], folder: str | Path) -> list[str]:
    """The ``vexm run`` command line of an episode (its armed kinds at 1: the world checks the spec)."""
    argv = ["run", str(TREES[config["task"]]), "--param", f"object={episode['object']}", "--param", f"source={episode['source']}",
            "--world", "sim", "--seed", str(episode["seed"]), "--rate", "0", "--log", str(folder), "--quiet",
            "--faults", ",".join(f"{k}:1" for k in episode["faults"])]
    for option in ("checks", "search"):
        if config.get(option):
            argv += [f"--{option}", config[option]]
    return argv


def run_episode(job: dict[str, Any]) -> dict[str, Any]:
    """Run one episode into ``job["folder"]``; its summary (``log`` relative to the experiment folder)."""
    from vexm_bt.cli import build_parser
    from vexm_bt.experiment_faults import arm
    from vexm_bt.running import run_task

    config, episode = job["config"], job["episode"]
    args = build_parser().parse_args(run_argv(config, episode, job["folder"]))
    summary = run_task(args, world_hook=lambda world: arm(world, episode["faults"]),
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
