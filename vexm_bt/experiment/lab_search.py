"""Fault-started searches in the pybullet lab: the learned policy, the scan and a random policy from identical states.

For each lab seed and start kind (:mod:`vexm_bt.search.starts`: an item fell, the base stopped
short or faces away, the person walked off) the start is drawn in the box model of that seed's
layout, exactly as the search environment draws its starts, and replayed in the rendered lab: the
item set upright on the floor, the person moved, the robot and its head set. A start whose target
either model already shows is drawn again. Each method then searches from that same state through
the sim drivers, within ``budget`` steps, its looks answered by the visual stream (``checks="vision"``)
or by the ground truth's visibility (``"oracle"``).

- **success**: the search ends with the target found and the ground truth has it in view; a find
  the ground truth does not confirm is a failure, counted in ``false_finds``.
- **path**: the motion taken, in units of the policy's actions (:class:`vexm_bt.search.env.Motion`):
  a head move costs max(|pan change| / 30 deg, |tilt change| / 15 deg), a turn |yaw change| / 45 deg,
  a drive its length / 0.4 m. One scan step (a 45-135 degree sweep or a 120 degree turn) costs 1.5-4.5.
- **spl**: success weighted by l / max(p, l), l the box model's shortest path to a view of the target
  (:func:`vexm_bt.search.shortest.shortest_path`), p the path taken.
- **model_agreement**: the share of starts whose box-model shortest path, replayed in the lab, shows
  the target in the lab too: how far the layout environment the policy trained in predicts the lab.
"""

from __future__ import annotations

import math
from collections.abc import Callable, Sequence

import numpy as np

from vexm_bt.atoms import Atom
from vexm_bt.drivers.goals import GoalStatus
from vexm_bt.search.camera import BoxSet, CameraModel, sees
from vexm_bt.search.env import START_TRIES, Motion
from vexm_bt.search.scene import build_scene as build_box_scene
from vexm_bt.search.shortest import shortest_path
from vexm_bt.search.starts import MAKERS, START_KINDS, Start

METHODS = ("policy", "scan", "random")
MIN_PIXELS = 30.0  # the search environment's visibility rule, for drawing starts in the box model
REBUILDS = 5  # lab worlds built for one start before the start kind is given up on that seed


def path_cost(before: tuple[float, ...], after: tuple[float, ...], motion: Motion) -> float:
    """The motion between two (x, y, yaw, pan, tilt) states in units of the policy's actions."""
    x0, y0, a0, p0, t0 = before
    x1, y1, a1, p1, t1 = after
    turn = abs(math.remainder(a1 - a0, 2 * math.pi))
    head = max(abs(p1 - p0) / motion.pan, abs(t1 - t0) / motion.tilt)
    return head + turn / motion.turn + math.hypot(x1 - x0, y1 - y0) / motion.move


def _state(world) -> tuple[float, ...]:
    body = world.scene.robot
    return (body.x, body.y, body.yaw, *body.head())


def _in_view(world, target: str) -> bool:
    return world.truth.holds(Atom("found", ("robot", target)))


def _box_sees(start: Start, camera: CameraModel) -> bool:
    return sees(BoxSet.of(start.scene.things), camera, start.pose, start.head, start.target, MIN_PIXELS,
                start.scene.floor_extent)


def _apply(world, start: Start) -> None:
    """Put the lab in the start's state: what the failure moved, then the robot and its head."""
    scene = world.scene
    if start.moved is not None:
        name, x, y, angle = start.moved
        if name == "person":
            scene.set_person(x, y, angle)
        else:
            scene.put(name, x, y, 0.0, angle)
            scene.settle()
    _set_robot(world, start.pose, start.head)


def _set_robot(world, pose, head) -> None:
    body = world.scene.robot
    body.set_pose(*pose)
    body.set_head(*head)
    world.scene.sync()
    if world.vision is not None:
        world.vision.new_state()
        world.vision.seen.clear()


def draw_start(make_world: Callable[[], object], kind: str, rng: np.random.Generator, camera: CameraModel):
    """A world in a ``kind`` start that neither the box model nor the lab shows the target from; (world, start)
    or None when the layout has none."""
    world = make_world()
    box_scene = build_box_scene(world.scene.layout)
    for _ in range(REBUILDS):
        for _try in range(START_TRIES):
            start = MAKERS[kind](box_scene.copy(), rng)
            if start is not None and not _box_sees(start, camera):
                break
        else:
            world.close()
            return None
        _apply(world, start)
        if not _in_view(world, start.target):
            return world, start
        world.close()  # the lab shows it where the boxes do not: this draw is no search; start again from scratch
        world = make_world()
    world.close()
    return None


def run_search(world, handle, motion: Motion) -> dict:
    """Poll a search to its end; what it found, in how many steps and how much motion."""
    path, before = 0.0, _state(world)
    while True:
        status = handle.poll()
        after = _state(world)
        path += path_cost(before, after, motion)
        before = after
        if status.done:
            break
    claimed = status is GoalStatus.SUCCEEDED
    true = _in_view(world, handle.target)
    return {"found": claimed and true, "false_find": claimed and not true, "steps": handle.steps, "path": path}


def _make_search(method: str, world, target: str, budget: int, agent, seed: int, motion: Motion):
    from vexm_bt.worlds.sim_policy import PolicySearch, RandomSearch
    from vexm_bt.worlds.sim_scan import ScanSearch

    vision = world.vision
    seen = vision.target_probability if vision is not None else None
    perceive = world.perceive_about
    if method == "policy":
        maps = vision.policy_map if vision is not None else None
        return PolicySearch(world.lab, target, budget, perceive, agent, seen, motion=motion, map_source=maps)
    if method == "scan":
        return ScanSearch(world.lab, target, budget, perceive, seen)
    return RandomSearch(world.lab, target, budget, perceive, seed, seen, motion=motion)


def episode(seed: int, kind: str, agent, checks: str = "oracle", budget: int = 30,
            models_dir=None, methods: Sequence[str] = METHODS) -> dict | None:
    """One start of ``kind`` in the lab of ``seed`` and every method's search from it; None if the layout has none."""
    from vexm_bt.worlds.sim import SimConfig, SimWorld
    from vexm_bt.worlds.sim_policy import ReplaySearch

    motion, camera = Motion(), CameraModel()
    rng = np.random.default_rng(seed * 8 + START_KINDS.index(kind))
    drawn = draw_start(lambda: SimWorld(SimConfig(seed=seed, checks=checks, search="scan", models_dir=models_dir)), kind, rng, camera)
    if drawn is None:
        return None
    world, start = drawn
    try:
        shortest = shortest_path(start.scene, start.pose, start.head, start.target, camera=camera, motion=motion,
                                 min_pixels=MIN_PIXELS, limit=budget)
        out: dict = {"seed": seed, "start": kind, "target": start.target, "shortest": None, "agrees": False}
        for k, method in enumerate(methods):
            _set_robot(world, start.pose, start.head)
            handle = _make_search(method, world, start.target, budget, agent, seed * 8 + k, motion)
            out[method] = run_search(world, handle, motion)
        if shortest is not None:
            out["shortest"] = len(shortest)
            _set_robot(world, start.pose, start.head)
            replay = ReplaySearch(world.lab, start.target, shortest, world.perceive_about, None, motion)
            out["agrees"] = run_search(world, replay, motion)["found"]
        return out
    finally:
        world.close()


def summary(rows: list[dict], method: str, budget: int) -> dict:
    """success, mean_steps (of the finds), mean_path, spl, false_finds and episodes of one method over ``rows``."""
    runs = [r[method] for r in rows]
    if not runs:
        return {"success": 0.0, "mean_steps": float(budget), "mean_path": 0.0, "spl": 0.0, "false_finds": 0, "episodes": 0}
    found = [r for r in runs if r["found"]]
    spl = []
    for row, run in zip(rows, runs):
        if not run["found"]:
            spl.append(0.0)
            continue
        taken = run["path"]
        # a find is itself a path: where the box model knows none (or a longer one) the lab's was shortest
        best = taken if row["shortest"] is None else min(float(row["shortest"]), taken)
        spl.append(best / taken if taken > 0 else 1.0)
    return {
        "success": len(found) / len(runs),
        "mean_steps": float(np.mean([r["steps"] for r in found])) if found else float(budget),
        "mean_path": float(np.mean([r["path"] for r in found])) if found else 0.0,
        "spl": float(np.mean(spl)),
        "false_finds": sum(r["false_find"] for r in runs),
        "episodes": len(runs),
    }


def evaluate(seeds: range, agent, checks: str = "oracle", budget: int = 30, models_dir=None,
             starts: Sequence[str] = START_KINDS, progress: Callable[[dict], None] | None = None,
             methods: Sequence[str] = METHODS) -> dict:
    """Every start kind on every lab seed; per method (of ``methods``) the summary overall and by start kind."""
    rows = []
    for seed in seeds:
        for kind in starts:
            row = episode(seed, kind, agent, checks, budget, models_dir, methods)
            if row is not None:
                rows.append(row)
                if progress is not None:
                    progress(row)
    result: dict = {"methods": list(methods)}
    for method in methods:
        part = summary(rows, method, budget)
        part["by_start"] = {k: summary([r for r in rows if r["start"] == k], method, budget) for k in starts}
        result[method] = part
    known = [r for r in rows if r["shortest"] is not None]
    result.update({
        "episodes": len(rows),
        "world": "sim",
        "checks": checks,
        "seeds": [seeds.start, seeds.stop],
        "max_steps": budget,
        "mean_shortest": float(np.mean([r["shortest"] for r in known])) if known else None,
        "model_agreement": float(np.mean([r["agrees"] for r in known])) if known else None,
        "rows": rows,
    })
    both = "scan" in result and "policy" in result
    result["steps_ratio_vs_scan"] = result["policy"]["mean_steps"] / result["scan"]["mean_steps"] if both else None
    return result


def format_table(result: dict) -> str:
    """The result as a plain-text table, one row per method, then per start kind."""
    lines = [f"{result['episodes']} fault-started searches in the lab, seeds {result['seeds'][0]}:{result['seeds'][1]}, "
             f"{result['checks']} looks, at most {result['max_steps']} steps",
             f"{'method':8s} {'start':13s} {'success':>8s} {'steps':>6s} {'path':>6s} {'SPL':>5s} {'false finds':>11s}"]
    for method in result["methods"]:
        r = result[method]
        for kind, part in [("all", r), *r["by_start"].items()]:
            lines.append(f"{method if kind == 'all' else '':8s} {kind:13s} {part['success']:8.1%} {part['mean_steps']:6.2f} "
                         f"{part['mean_path']:6.2f} {part['spl']:5.2f} {part['false_finds']:11d}")
    if result["model_agreement"] is not None:
        lines.append(f"box-model shortest path: {result['mean_shortest']:.2f} actions on average; replayed in the lab it "
                     f"shows the target in {result['model_agreement']:.1%} of the starts")
    return "\n".join(lines)
