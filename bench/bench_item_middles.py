"""Where the vision checks put an item's middle, against the simulator's truth: the height a grasp aims at.

    python bench/bench_item_middles.py [--seeds 40:56] [--models DIR] [--json]

For each lab seed (``SimWorld`` with vision checks) and each item resting on the table or the shelf,
the base stands at that landmark's approach stance, the head looks at the landmark, then at where
the stream saw the item (as a grasp's post-check re-aims), and the stream reads the view. Then each
item of the table is laid on the floor 0.6-1.1 m ahead of the robot at a random heading (the robot
at the table's stance facing away) and read likewise, the head aimed at it. The item's
middle is taken three ways from the last reading: before ``_middle_height`` (from its segmented points,
``_centre_behind``, or from its box alone where the points are what lies behind it: the baseline), without the
box's bearing (the points' place at the height the box shows above the mapped support where the box's top is
seen from the side, ``_middle_height``), and as ``VisionChecks._place_of`` takes it now (that, turned about the
eye to the bearing of the box's centre, ``_at_box_bearing``). Reported: items, the mean horizontal error of the
middle and how many are off by more than 4.5 cm (a closing grasp takes what lies within 5 cm), and the error of
a grasp from above (the skills' ``grasp_point``: near the item's top, from the support's height and twice the
middle's height above it): mean, and how many are off by more than 3 and 5 cm, with the ratios.
"""

from __future__ import annotations

import argparse
import json
import sys
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))

SURFACES = ("table", "shelf")
XY_MISS = 0.045  # m: a middle further than this off misses (a closing grasp takes what lies within 5 cm of the hand)


def top_grasp_z(bottom: float, middle_z: float) -> float:
    """The skills' grasp height from above (vexm_bt/robot/skills.py, Robot.grasp_point)."""
    h = min(max(2 * (middle_z - bottom), 0.01), 0.4)
    return bottom + h - min(0.04, h / 2)


def support_below(checks, point) -> float:
    z0 = checks.map.support_height(point)
    return 0.0 if z0 is None else z0


def put_on_floor(scene, lab, item: str, rng) -> bool:
    """Stand the robot at the table's stance facing away from it and lay ``item`` on the floor 0.6-1.1 m ahead, at any
    heading (a long tool lengthwise in the view too); False where no free spot was drawn or it did not rest on the floor."""
    import math

    from vexm_bt.atoms import Atom

    x, y, yaw = scene.layout.props["table"].approach_pose()
    yaw += math.pi
    scene.robot.set_pose(x, y, yaw)
    rects = [p.rect for n, p in scene.layout.props.items() if n not in ("floor", "person")]
    room = scene.layout.room_rect
    for _ in range(30):
        r, b = rng.uniform(0.6, 1.1), yaw + rng.uniform(-0.5, 0.5)
        px, py = x + r * math.cos(b), y + r * math.sin(b)
        if room.contains(px, py, -0.3) and not any(rect.contains(px, py, 0.25) for rect in rects):
            scene.put(item, px, py, 0.0, rng.uniform(-math.pi, math.pi))
            scene.settle()
            return Atom("on", (item, "floor")) in lab.truth.state()
    return False


def run(seeds: range, models_dir: str | None = None) -> dict:
    import numpy as np

    from vexm_bt.planning.vocabulary import lab as vocabulary
    from vexm_bt.worlds.sim import SimConfig, SimWorld
    from vexm_bt.worlds.sim_vision import _at_box_bearing, _centre_behind

    items = set(vocabulary().items)
    rows = {"points": [], "no bearing": [], "checks": []}
    unseen = 0
    for seed in seeds:
        world = SimWorld(SimConfig(seed=seed, checks="vision", search="scan", models_dir=models_dir))  # no search runs
        lab, checks = world.lab, world.vision
        scene, body = lab.scene, lab.scene.robot
        rng = np.random.default_rng(seed)
        for where in (*SURFACES, "floor"):
            if where == "floor":  # the items of the table, each put down on the floor ahead of the robot in turn
                on = sorted(a.args[0] for a in lab.truth.state() if a.predicate == "on" and a.args[1] == "table" and a.args[0] in items)
            else:
                on = sorted(a.args[0] for a in lab.truth.state() if a.predicate == "on" and a.args[1] == where and a.args[0] in items)
            for item in on:
                if where == "floor":
                    if not put_on_floor(scene, lab, item, rng):
                        continue
                else:
                    body.set_pose(*scene.layout.props[where].approach_pose())
                scene.sync()
                checks.seen.pop(item, None)
                checks.centres.pop(item, None)
                checks._turn_to(np.asarray(lab.look_point(where)) if where != "floor" else scene.centre(item))
                checks.stream.reset()
                checks.target_probability(item)
                if item in checks.seen:
                    checks._turn_to(np.asarray(checks.seen[item]))
                    checks.stream.reset()
                    checks.target_probability(item)
                obj = checks.last.perception.objects.get(item) if checks.last is not None and checks.last.perception else None
                if obj is None or obj.prob < 0.5 or not obj.geometry.has_points:
                    unseen += 1
                    continue
                lo, hi = scene.aabb(item)
                truth = (lo + hi) / 2
                true_grasp = lo[2] + (hi[2] - lo[2]) - min(0.04, (hi[2] - lo[2]) / 2)
                camera = checks.last.perception.pose
                boxed = checks._resting_too_near(obj, camera)  # the rules that put it by its box alone, before and now
                if boxed is None:
                    boxed = checks._before_its_points(obj, camera)
                behind = _centre_behind(checks._off_the_support(obj.geometry.points), camera.eye)  # as _place_of reads them
                estimates = {"points": checks.rig.to_world(behind) if boxed is None else boxed,
                             "no bearing": checks._middle_height(obj.box, camera, behind) if boxed is None else boxed,
                             "checks": checks._middle_height(obj.box, camera, _at_box_bearing(camera, obj.box, behind))
                             if boxed is None else boxed}
                for name, middle in estimates.items():
                    grasp = top_grasp_z(support_below(checks, middle), float(middle[2]))
                    rows[name].append((float(np.hypot(*(middle - truth)[:2])), abs(grasp - true_grasp), where))
        world.close()

    def summary(r):
        n = len(r)
        return {"items": n, "xy_error_m": round(sum(a for a, _, _ in r) / max(n, 1), 4),
                "grasp_z_error_m": round(sum(b for _, b, _ in r) / max(n, 1), 4),
                "over_3cm": sum(b > 0.03 for _, b, _ in r), "over_5cm": sum(b > 0.05 for _, b, _ in r),
                "xy_over_4_5cm": sum(a > XY_MISS for a, _, _ in r)}
    out = {"seeds": [seeds.start, seeds.stop], "unseen": unseen,
           "baseline_points": summary(rows["points"]), "no_bearing": summary(rows["no bearing"]), "checks": summary(rows["checks"])}
    for where in (*SURFACES, "floor"):
        out[where] = {name: summary([row for row in r if row[2] == where]) for name, r in rows.items()}
    return out


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--seeds", default="40:56", help="lab seeds A:B")
    ap.add_argument("--models", default=None, help="folder of the models (default models/)")
    ap.add_argument("--json", action="store_true")
    args = ap.parse_args()
    a, _, b = args.seeds.partition(":")
    result = run(range(int(a), int(b)), args.models)
    if args.json:
        print(json.dumps(result))
        return
    base, new = result["baseline_points"], result["checks"]
    print(f"item middles, lab seeds {args.seeds} ({new['items']} items seen, {result['unseen']} not)")
    print(f"{'':24}{'xy err m':>10}{'xy > 4.5 cm':>13}{'grasp z err m':>15}{'z > 3 cm':>10}{'z > 5 cm':>10}")
    for name, r in (("before (baseline)", base), ("no box bearing", result["no_bearing"]), ("the checks' middle", new)):
        print(f"{name:24}{r['xy_error_m']:>10.3f}{r['xy_over_4_5cm']:>13}{r['grasp_z_error_m']:>15.3f}{r['over_3cm']:>10}{r['over_5cm']:>10}")
    for where in (*SURFACES, "floor"):
        b, c = result[where]["points"], result[where]["checks"]
        print(f"  on the {where:<6} {c['items']:>3} items: xy err {b['xy_error_m']:.3f} -> {c['xy_error_m']:.3f} m,"
              f" grasp z err {b['grasp_z_error_m']:.3f} -> {c['grasp_z_error_m']:.3f} m, > 5 cm {b['over_5cm']} -> {c['over_5cm']}")
    ratio = new["grasp_z_error_m"] / base["grasp_z_error_m"] if base["grasp_z_error_m"] else float("nan")
    print(f"ratio grasp z error (checks / baseline): {ratio:.2f}")
    old = result["no_bearing"]["xy_error_m"]
    print(f"ratio xy error (checks / no box bearing): {new['xy_error_m'] / old if old else float('nan'):.2f}")


if __name__ == "__main__":
    main()
