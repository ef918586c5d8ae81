"""The scripted scan's reach near the base: items dropped on the floor close to the robot, found or not.

    python bench/bench_scan_reach.py [--seeds 20] [--drops 3] [--json]

For each seed the lab is built (``SimWorld``, oracle visibility: an item counts as seen when it
covers the ground truth's minimum pixels), and an item of the scene is dropped on the floor at a
random bearing (within 100 degrees of the base's heading) and distance (0.25-1.1 m from the base's
centre); a drop that lands on furniture or out of the room is drawn again. The scan then searches
for it with the budget of a lab search (30 steps), once with the low row of its sweep at -40
degrees (the sweep before the blind-spot fix: the baseline) and once at ``LOW_TILT`` (-47), from
the same scene and head pose. Reported per distance band: searches, found, mean steps of the found
ones, and the ratio of found (new / baseline) measured in this run.
"""

from __future__ import annotations

import argparse
import json
import math
import statistics
import sys
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))

BANDS = ((0.25, 0.45), (0.45, 0.6), (0.6, 0.85), (0.85, 1.1))


def sweep_with_low_tilt(tilt: float):
    from vexm_bt.robot.search import LOW_TILT, SWEEP

    return tuple((a, pan, tilt if t == LOW_TILT else t) for a, pan, t in SWEEP)


def run(seeds: int, drops: int, budget: int) -> dict:
    import numpy as np

    from vexm_bt.atoms import Atom
    from vexm_bt.robot.search import LOW_TILT
    from vexm_bt.worlds import sim_scan as sim_search
    from vexm_bt.worlds.sim import SimConfig, SimWorld

    sweeps = {"baseline_-40": sweep_with_low_tilt(math.radians(-40)), "low_tilt_-47": sweep_with_low_tilt(LOW_TILT)}
    rows = []
    for seed in range(seeds):
        rng = np.random.default_rng(10_000 + seed)
        world = SimWorld(SimConfig(seed=seed, checks="oracle"))
        scene, body = world.scene, world.scene.robot
        start = (body.x, body.y, body.yaw, *body.head())
        item = sorted(scene.items)[0]
        for _ in range(drops):
            for _try in range(20):
                d, b = rng.uniform(0.25, 1.1), rng.uniform(-math.radians(100), math.radians(100))
                x, y = body.x + d * math.cos(body.yaw + b), body.y + d * math.sin(body.yaw + b)
                scene.drop(item, x, y, rng=rng)
                scene.settle()
                if world.truth.holds(Atom("on", (item, "floor"))):
                    break
            else:
                continue
            lo, hi = scene.aabb(item)
            dist = math.hypot((lo[0] + hi[0]) / 2 - body.x, (lo[1] + hi[1]) / 2 - body.y)
            row = {"seed": seed, "distance": round(dist, 3)}
            for name, sweep in sweeps.items():
                body.set_pose(*start[:3])
                body.set_head(*start[3:])
                scene.sync()
                sim_search.SWEEP = sweep  # the scan reads its script from the module: the two sweeps, same scene
                handle = sim_search.ScanSearch(world.lab, item, budget, lambda names: {})
                while not handle.poll().done:
                    pass
                row[name] = handle.steps if handle.status.name == "SUCCEEDED" else None
            rows.append(row)
        world.close()
    return {"rows": rows, "sweeps": list(sweeps)}


def table(result: dict) -> str:
    names = result["sweeps"]
    lines = [f"{'distance (m)':<14} {'searches':>8} " + " ".join(f"{n + ' found':>20} {'steps':>6}" for n in names) + f" {'found ratio':>12}"]
    for lo, hi in (*BANDS, (0.0, 9.0)):
        rows = [r for r in result["rows"] if lo <= r["distance"] < hi]
        if not rows:
            continue
        cells, found = [], []
        for n in names:
            hit = [r[n] for r in rows if r[n] is not None]
            found.append(len(hit))
            cells.append(f"{len(hit):>20d} {statistics.mean(hit) if hit else float('nan'):6.2f}")
        label = "all" if hi == 9.0 else f"{lo:.2f}-{hi:.2f}"
        ratio = f"{found[1] / found[0]:.2f}" if found[0] else "-"
        lines.append(f"{label:<14} {len(rows):8d} " + " ".join(cells) + f" {ratio:>12}")
    return "\n".join(lines)


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--seeds", type=int, default=20)
    parser.add_argument("--drops", type=int, default=3, help="drops per seed")
    parser.add_argument("--search-steps", type=int, default=30, help="budget of one search")
    parser.add_argument("--json", action="store_true")
    args = parser.parse_args(argv)
    result = run(args.seeds, args.drops, args.search_steps)
    print(table(result))
    if args.json:
        print(json.dumps(result))
    return 0


if __name__ == "__main__":
    sys.exit(main())
