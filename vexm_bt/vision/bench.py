"""``vexm bench vision``: the visual stream's per-frame latency at 320 x 240, whole and by part.

Frames are rendered first (rendering is the simulator's cost, not the stream's). Then for each
frame, timed one after the other: the backbone (active features), the objects heads, the hands
heads, the perception (stable boxes over a one-frame buffer, DPM segmentation of every object,
back-projection) and the relations of a check (the sensed atoms about one perceived item or
landmark and the robot's hand, as a lab check asks). "whole" is their sum for the frame.

The baseline, timed on the same frames in the same run: the two detectors as two separate
networks (the paper's two models), i.e. a backbone pass for each model's heads; the ratio
whole / baseline shows what the shared backbone and the rest of the stream cost or save.
"""

from __future__ import annotations

import itertools
import time

import numpy as np

from vexm_bt.atoms import Atom

PARTS = ("backbone", "objects_heads", "hands_heads", "perception", "relations")


def _check_atoms(perception, rng: np.random.Generator) -> list[Atom]:
    names = [n for n in perception.objects if n not in ("robothand", "hand")]
    target = names[int(rng.integers(len(names)))] if names else "cup"
    atoms = [Atom("found", ("robot", target)), Atom("closeto", ("robot", target)), Atom("infront", ("robot", target)),
             Atom("free", ("robot", "robothand")), Atom("holding", ("robot", target))]
    atoms += [Atom("on", (target, s)) for s in ("table", "shelf", "floor") if s in perception.objects]
    return atoms


def bench_vision(frames: int, seed: int, models_dir=None) -> dict:
    import torch

    from vexm_bt.sim.dataset import sample_views
    from vexm_bt.sim.render import CameraModel
    from vexm_bt.vision.detect import FrameDetections
    from vexm_bt.vision.detector import image_list
    from vexm_bt.vision.perception import perceive
    from vexm_bt.vision.relation_training import camera_pose_of
    from vexm_bt.vision.stream import VisualStream

    stream = VisualStream(models_dir, buffer=1)
    rng = np.random.default_rng(seed)
    views = [(v.rgb.copy(), v.depth.copy(), camera_pose_of(v))
             for v in itertools.islice(sample_views(itertools.count(seed), rng, CameraModel()), frames)]
    d = stream.detectors
    times = {p: [] for p in PARTS}
    n_atoms = []
    for k, (rgb, depth, pose) in enumerate([views[0], *views]):  # the first frame warms up, untimed
        t0 = time.perf_counter()
        x, feats = d.features(rgb)
        t1 = time.perf_counter()
        images = image_list(x)
        found = []
        for heads in (d.objects, d.hands):
            det = heads.detect(images, feats)[0]
            found.append(det)
            if heads is d.objects:
                t2 = time.perf_counter()
        t3 = time.perf_counter()
        boxes = np.concatenate([f["boxes"].numpy() for f in found]).reshape(-1, 4)
        classes = [d.objects.classes[int(i) - 1] for i in found[0]["labels"]] + [d.hands.classes[int(i) - 1] for i in found[1]["labels"]]
        scores = np.concatenate([f["scores"].numpy() for f in found])
        frame = FrameDetections(boxes, classes, scores, feats[0].numpy())
        perception = perceive([frame], [rgb], [depth], pose, stream.segmenter)
        t4 = time.perf_counter()
        atoms = _check_atoms(perception, rng)
        stream.relations.probabilities(atoms, perception)
        t5 = time.perf_counter()
        if k == 0:
            continue
        for part, dt in zip(PARTS, (t1 - t0, t2 - t1, t3 - t2, t4 - t3, t5 - t4)):
            times[part].append(dt * 1000)
        n_atoms.append(len(atoms))
    baseline = []
    for rgb, _, _ in [views[0], *views]:
        t0 = time.perf_counter()
        for heads in (d.objects, d.hands):
            x, feats = d.features(rgb)
            heads.detect(image_list(x), feats)
        baseline.append((time.perf_counter() - t0) * 1000)
    baseline = baseline[1:]
    whole = np.sum([times[p] for p in PARTS], axis=0)
    stat = lambda v: {"median_ms": round(float(np.median(v)), 2), "p95_ms": round(float(np.percentile(v, 95)), 2)}  # noqa: E731
    return {"median_ms": stat(whole)["median_ms"], "p95_ms": stat(whole)["p95_ms"], "frames": frames, "size": [320, 240],
            "threads": torch.get_num_threads(), "atoms_per_check": round(float(np.mean(n_atoms)), 1),
            "parts": {p: stat(times[p]) for p in PARTS}, "baseline_two_detector_passes": stat(baseline),
            "ratio_vs_baseline": round(float(np.median(whole) / np.median(baseline)), 2),
            "camera_period_ms": 33.3}


def format_bench(result: dict) -> str:
    rows = [f"visual stream at {result['size'][0]}x{result['size'][1]}, {result['frames']} frames, {result['threads']} threads",
            f"{'part':<16} {'median ms':>10} {'p95 ms':>8}"]
    for part, s in result["parts"].items():
        rows.append(f"{part:<16} {s['median_ms']:10.2f} {s['p95_ms']:8.2f}")
    rows.append(f"{'whole':<16} {result['median_ms']:10.2f} {result['p95_ms']:8.2f}")
    b = result["baseline_two_detector_passes"]
    rows.append(f"{'baseline':<16} {b['median_ms']:10.2f} {b['p95_ms']:8.2f}   (the two detectors as separate networks)")
    rows.append(f"ratio whole / baseline: {result['ratio_vs_baseline']:.2f}; whole / camera period (33.3 ms): "
                f"{result['median_ms'] / result['camera_period_ms']:.2f}")
    return "\n".join(rows)
