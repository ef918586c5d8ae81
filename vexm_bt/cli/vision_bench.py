"""``vexm bench vision``: the visual stream's per-frame latency at 320 x 240, whole and by part.

Frames are rendered first (rendering is the simulator's cost, not the stream's). Then for each
frame, timed one after the other: the backbone (active features), the objects heads, the hands
heads, the perception (stable boxes over a one-frame buffer, DPM segmentation of every object,
back-projection) and the relations of a check (the sensed atoms about one perceived item or
landmark and the robot's hand, as a lab check asks). "whole" is their sum for the frame.

Baselines, timed on the same frames in the same run: the two detectors as two separate
networks (the paper's two models), i.e. a backbone pass for each model's heads; and, with
``baseline_models`` (a folder with the previous design's weights, see bench/baseline_v1.py), the
previous detector design (stride 8, one map) running both of its detectors. ``check_runs`` adds the
latency of whole checks (the L frames, the re-aims, segmentation and relations) as a lab task sees
them: ``sense_s`` of every check of that many bring tasks run in the sim with vision checks.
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


def _time_detectors(views, run) -> list[float]:
    out = []
    for rgb, _, _ in [views[0], *views]:  # the first frame warms up, untimed
        t0 = time.perf_counter()
        run(rgb)
        out.append((time.perf_counter() - t0) * 1000)
    return out[1:]


def _previous_design(views, folder) -> list[float]:
    import sys
    from pathlib import Path

    import torch

    sys.path.insert(0, str(Path(__file__).resolve().parents[2] / "bench"))
    from baseline_v1 import load_v1

    from vexm_bt.vision.detector import image_list

    backbone, objects, hands = load_v1(folder)

    def run(rgb):
        x = torch.from_numpy(np.ascontiguousarray(rgb)).permute(2, 0, 1)[None].float().div_(255.0)
        with torch.no_grad():
            feats = backbone(x)
            for heads in (objects, hands):
                proposals, _ = heads.rpn(image_list(x), feats)
                heads.roi_heads(feats, proposals, [(x.shape[-2], x.shape[-1])])
    return _time_detectors(views, run)


def _check_latency(runs: int, seed: int, models_dir) -> dict:
    """``sense_s`` of every check of ``runs`` faultless bring tasks with vision checks (one whole check each)."""
    import json
    import tempfile
    from pathlib import Path

    from vexm_bt import cli
    from vexm_bt.includes import PROJECT_TREES
    from vexm_bt.trees import param_choices

    objects = param_choices(PROJECT_TREES / "bring_object.yaml")["object"]
    sense, ok = [], 0
    with tempfile.TemporaryDirectory() as tmp:
        for k in range(runs):
            folder = Path(tmp) / f"r{k}"
            argv = ["run", str(PROJECT_TREES / "bring_object.yaml"), "--param",
                    f"object={objects[k % len(objects)]}", "--world", "sim", "--checks", "vision", "--seed", str(seed + k), "--rate", "0",
                    "--quiet", "--log", str(folder)]
            if models_dir:
                argv += ["--models", str(models_dir)]
            ok += cli.main(argv) == 0
            for line in (folder / "events.jsonl").read_text().splitlines():
                e = json.loads(line)
                if e["event"] == "check" and "sense_s" in e:
                    sense.append(e["sense_s"] * 1000)
    return {"runs": runs, "succeeded": ok, "checks": len(sense), "median_ms": round(float(np.median(sense)), 1),
            "p95_ms": round(float(np.percentile(sense, 95)), 1)}


def bench_vision(frames: int, seed: int, models_dir=None, baseline_models=None, check_runs: int = 0) -> dict:
    import torch

    from vexm_bt.dataset.views import sample_views
    from vexm_bt.sim.render import CameraModel
    from vexm_bt.vision.detect import FrameDetections
    from vexm_bt.vision.detector import active_features, image_list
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
        frame = FrameDetections(boxes, classes, scores, active_features(feats)[0].numpy())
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
    def two_passes(rgb):
        for heads in (d.objects, d.hands):
            x, feats = d.features(rgb)
            heads.detect(image_list(x), feats)

    baseline = _time_detectors(views, two_passes)

    def torch_backbone(rgb):
        x = torch.from_numpy(np.ascontiguousarray(rgb)).permute(2, 0, 1)[None].float().div_(255.0)
        with torch.no_grad():
            d.backbone(x)

    torch_times = _time_detectors(views, torch_backbone) if d.engine == "onnx" else None
    whole = np.sum([times[p] for p in PARTS], axis=0)
    stat = lambda v: {"median_ms": round(float(np.median(v)), 2), "p95_ms": round(float(np.percentile(v, 95)), 2)}  # noqa: E731
    out = {"median_ms": stat(whole)["median_ms"], "p95_ms": stat(whole)["p95_ms"], "frames": frames, "size": [320, 240],
           "threads": torch.get_num_threads(), "atoms_per_check": round(float(np.mean(n_atoms)), 1),
           "parts": {p: stat(times[p]) for p in PARTS}, "baseline_two_detector_passes": stat(baseline),
           "ratio_vs_baseline": round(float(np.median(whole) / np.median(baseline)), 2),
           "camera_period_ms": 33.3, "engine": d.engine}
    if torch_times is not None:  # the same backbone in torch, on the same frames
        out["backbone_torch"] = stat(torch_times)
        out["ratio_backbone_engine_vs_torch"] = round(float(np.median(times["backbone"]) / np.median(torch_times)), 2)
    if baseline_models:
        detectors = np.sum([times[p] for p in PARTS[:3]], axis=0)
        previous = _previous_design(views, baseline_models)
        out["detectors"] = stat(detectors)
        out["previous_design_detectors"] = stat(previous)
        out["ratio_detectors_vs_previous"] = round(float(np.median(detectors) / np.median(previous)), 2)
    if check_runs:
        out["check"] = _check_latency(check_runs, seed, models_dir)
    return out


def format_bench(result: dict) -> str:
    rows = [f"visual stream at {result['size'][0]}x{result['size'][1]}, {result['frames']} frames, {result['threads']} threads, "
            f"backbone in {result.get('engine', 'torch')}",
            f"{'part':<16} {'median ms':>10} {'p95 ms':>8}"]
    for part, s in result["parts"].items():
        rows.append(f"{part:<16} {s['median_ms']:10.2f} {s['p95_ms']:8.2f}")
    rows.append(f"{'whole':<16} {result['median_ms']:10.2f} {result['p95_ms']:8.2f}")
    b = result["baseline_two_detector_passes"]
    rows.append(f"{'baseline':<16} {b['median_ms']:10.2f} {b['p95_ms']:8.2f}   (the two detectors as separate networks)")
    rows.append(f"ratio whole / baseline: {result['ratio_vs_baseline']:.2f}; whole / camera period (33.3 ms): "
                f"{result['median_ms'] / result['camera_period_ms']:.2f}")
    if "backbone_torch" in result:
        b = result["backbone_torch"]
        rows.append(f"{'backbone, torch':<16} {b['median_ms']:10.2f} {b['p95_ms']:8.2f}   "
                    f"(ratio {result['ratio_backbone_engine_vs_torch']:.2f} for the engine above)")
    if "previous_design_detectors" in result:
        a, b = result["detectors"], result["previous_design_detectors"]
        rows.append(f"{'detectors':<16} {a['median_ms']:10.2f} {a['p95_ms']:8.2f}   (backbone and both heads)")
        rows.append(f"{'previous design':<16} {b['median_ms']:10.2f} {b['p95_ms']:8.2f}   (stride 8, one map: its two detectors)")
        rows.append(f"ratio detectors / previous design: {result['ratio_detectors_vs_previous']:.2f}")
    if "check" in result:
        c = result["check"]
        rows.append(f"{'whole check':<16} {c['median_ms']:10.1f} {c['p95_ms']:8.1f}   ({c['checks']} checks of {c['runs']} bring tasks, "
                    f"{c['succeeded']} succeeded; target median <= 300 ms)")
    return "\n".join(rows)
