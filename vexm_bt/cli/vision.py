"""The visual stream's commands: vexm train detector|hands|dpm|relations|grasp, vexm eval detector|relations, vexm bench vision."""

from __future__ import annotations

import argparse
import itertools
import json
import shlex
import sys
from pathlib import Path

from vexm_bt.errors import VexmError

TRAIN_COMMANDS = ("detector", "hands", "dpm", "relations", "grasp")
EVAL_COMMANDS = ("detector", "relations")
EXIT_OK = 0


def _add_job_options(q) -> None:
    """The options every torch training job takes: its seed, its threads, where it writes, and its progress."""
    q.add_argument("--seed", type=int, default=0)
    q.add_argument("--threads", type=int, default=1, help="torch threads: the cores free for this job (default 1)")
    q.add_argument("--out", default="models", help="folder of the weights and manifests")
    q.add_argument("--no-progress", action="store_true", help="no progress output (the default when not on a terminal)")


def add_train_parsers(train) -> None:
    for name, what in (("detector", "the objects detector (backbone and heads) from scratch"),
                       ("hands", "the hands detector's heads on the objects detector's frozen backbone")):
        q = train.add_parser(name, help=f"train {what} on simulator images")
        q.add_argument("--data", action="append", required=True, metavar="DIR",
                       help="a dataset written by vexm sim dataset (repeat for several)")
        q.add_argument("--val-data", metavar="DIR", help="a held-out dataset: its mAP@0.5 goes into the manifest")
        q.add_argument("--iterations", type=int, default=6000 if name == "detector" else 3000)
        q.add_argument("--batch-size", type=int, default=4)
        q.add_argument("--lr", type=float, default=2e-3)
        q.add_argument("--warmup", type=int, default=200, help="iterations of linear learning-rate warm-up")
        if name == "detector":
            q.add_argument("--init", default=None, metavar="DIR",
                           help="start from the detectors in this models folder (fine-tuning on new data); default: from scratch")
        _add_job_options(q)
    q = train.add_parser("dpm", help="fit the per-class Dirichlet process mixtures of the segmentation (eq. 2)")
    q.add_argument("--data", required=True, metavar="DIR", help="a dataset written by vexm sim dataset")
    q.add_argument("--boxes-per-class", type=int, default=100)
    q.add_argument("--seed", type=int, default=0)
    q.add_argument("--out", default="models")
    q = train.add_parser("grasp", help="train the classifier of what the robot's hand holds, on crops of its box")
    q.add_argument("--data", action="append", required=True, metavar="DIR",
                   help="a dataset written by vexm sim dataset (repeat for several; task views show the hand most)")
    q.add_argument("--val-data", action="append", default=[], metavar="DIR", help="held-out datasets: accuracy into the manifest")
    q.add_argument("--epochs", type=int, default=30)
    q.add_argument("--boxes-from", default=None, metavar="DIR",
                   help="a models folder: its detectors' boxes of the hand are cropped too (as the stream will crop them)")
    _add_job_options(q)
    q = train.add_parser("relations", help="train the relation model (networks and ARD-NMF priors) on perceived scenes")
    q.add_argument("--scenes", default=None, metavar="A:B", help="scene seeds (default: 400 from the reserved training range)")
    q.add_argument("--task-views", type=int, default=0, metavar="N",
                   help="also N views lab task runs take at their checks (as vexm sim dataset --views tasks)")
    q.add_argument("--task-seed", type=int, default=0, help="seed of the task runs of --task-views")
    q.add_argument("--seed", type=int, default=0)
    q.add_argument("--out", default="models")


def add_eval_parsers(ev) -> None:
    for name, what in (("detector", "mAP@0.5 of both detectors"), ("relations", "relation accuracy (the paper's Table III)")):
        q = ev.add_parser(name, help=f"{what} on scenes from seeds A..B-1, against the simulator's ground truth")
        q.add_argument("--seeds", required=True, metavar="A:B")
        q.add_argument("--views", choices=["random", "tasks"], default="random",
                       help="random: 4 random viewpoints of each scene; tasks: the check views of one random lab task run per seed")
        q.add_argument("--models", default=None, metavar="DIR", help="folder of the models (default models/)")
        q.add_argument("--json", action="store_true", help="print one JSON object on one line")


def add_bench_parser(sub) -> None:
    p = sub.add_parser("bench", help="time a part of the system")
    bench = p.add_subparsers(dest="bench_command", required=True, parser_class=type(p))
    q = bench.add_parser("vision", help="per-frame latency of the visual stream at 320 x 240 and of its parts")
    q.add_argument("--frames", type=int, default=40)
    q.add_argument("--seed", type=int, default=20_000_000, help="first scene seed of the frames")
    q.add_argument("--models", default=None, metavar="DIR")
    q.add_argument("--baseline-models", default=None, metavar="DIR",
                   help="the previous detector design's weights, timed on the same frames (bench/baseline_v1.py)")
    q.add_argument("--check-runs", type=int, default=0, metavar="N",
                   help="also time every whole check of N bring tasks in the sim with vision checks")
    q.add_argument("--json", action="store_true")


def add_export_parser(sub) -> None:
    p = sub.add_parser("export", help="write a model in another engine's format")
    export = p.add_subparsers(dest="export_command", required=True, parser_class=type(p))
    q = export.add_parser("onnx", help="the detectors' backbone for ONNX Runtime (the stream's fast engine)")
    q.add_argument("--models", default="models", metavar="DIR", help="folder of detector_objects.pt; the file goes beside it")


def cmd_export(args: argparse.Namespace) -> int:
    try:
        import onnx  # noqa: F401  (torch's exporter writes the graph with it)
    except ImportError:
        raise VexmError("exporting needs the onnx package", fix='pip install -e ".[fast]"') from None
    from vexm_bt.vision.onnx_backbone import export

    manifest = export(Path(args.models), command="vexm " + shlex.join(args.argv))
    print(json.dumps({"file": manifest["file"], "bytes": manifest["bytes"], "exported_from_sha256": manifest["exported_from_sha256"]}))
    return EXIT_OK


def _folder(path: str) -> Path:
    out = Path(path)
    if out.exists() and not out.is_dir():
        raise VexmError("--out exists and is not a folder", source=str(out), fix="give a folder path")
    return out


def _progress(args) -> bool:
    return not getattr(args, "no_progress", False) and sys.stderr.isatty()


def cmd_train(args: argparse.Namespace) -> int:
    command = "vexm " + shlex.join(args.argv)
    out = _folder(args.out)
    if args.train_command in ("detector", "hands"):
        if args.iterations < 1 or args.batch_size < 1 or not args.lr > 0 or args.threads < 1 or args.warmup < 0:
            raise VexmError("--iterations, --batch-size and --threads must be at least 1, --warmup at least 0 and --lr positive",
                            fix="e.g. --iterations 6000 --warmup 200")
        from vexm_bt.vision.train_detector import DetectorTrainConfig, train_detector

        kind = "objects" if args.train_command == "detector" else "hands"
        cfg = DetectorTrainConfig(kind=kind, data=[str(d) for d in args.data], val_data=args.val_data, iterations=args.iterations,
                                  batch_size=args.batch_size, lr=args.lr, seed=args.seed, threads=args.threads,
                                  warmup=args.warmup, init=getattr(args, "init", None))
        manifest = train_detector(cfg, out, command=command, progress=_progress(args))
        print(json.dumps({"file": manifest["file"], "metrics": manifest["metrics"]}), flush=True)
    elif args.train_command == "dpm":
        if args.boxes_per_class < 5:
            raise VexmError(f"--boxes-per-class must be at least 5, got {args.boxes_per_class}", fix="e.g. --boxes-per-class 100")
        from vexm_bt.vision.train_dpm import train_dpm

        manifest = train_dpm(Path(args.data), out, args.boxes_per_class, args.seed, command, progress=_progress(args))
        print(json.dumps({"file": manifest["file"], "classes": manifest["classes"]}), flush=True)
    elif args.train_command == "grasp":
        if args.epochs < 1 or args.threads < 1:
            raise VexmError("--epochs and --threads must be at least 1", fix="e.g. --epochs 30 --threads 1")
        from vexm_bt.vision.grasp import train_grasp

        manifest = train_grasp([Path(d) for d in args.data], [Path(d) for d in args.val_data], out, args.epochs, args.seed,
                               command, args.threads, progress=_progress(args),
                               boxes_from=Path(args.boxes_from) if args.boxes_from else None)
        print(json.dumps({"file": manifest["file"], "metrics": manifest["metrics"]}), flush=True)
    else:
        from vexm_bt.cli import parse_seed_range
        from vexm_bt.vision.relation_training import TRAIN_SCENES_START, train_relations
        from vexm_bt.vision.stream import VisualStream

        lo, hi = parse_seed_range(args.scenes) if args.scenes else (TRAIN_SCENES_START, TRAIN_SCENES_START + 400)
        if args.task_views < 0:
            raise VexmError(f"--task-views must be at least 0, got {args.task_views}", fix="e.g. --task-views 600")
        from vexm_bt.dataset.views import VIEWS_PER_SCENE, scene_views

        stream = VisualStream(out, buffer=1, with_relations=False)
        views = scene_views(range(lo, hi))
        if args.task_views:
            from vexm_bt.dataset.task_views import task_views

            views = itertools.chain(views, itertools.islice(task_views(args.task_seed), args.task_views))
        manifest = train_relations(views, out, stream, (lo, hi), args.seed, command, progress=_progress(args),
                                   total=(hi - lo) * VIEWS_PER_SCENE + args.task_views)
        print(json.dumps({"file": manifest["file"], "views": manifest["views"], "nmf_rank": manifest["nmf_rank"]}), flush=True)
    return EXIT_OK


def format_relation_table(result: dict) -> str:
    """The paper's Table III: one row per relation, then the average; where the result has them, the checks'
    readings (the networks' read further with the robot's map and the depth) in the last three columns."""
    checks = result.get("checks")
    head = f"{'Relation':<10} {'Accuracy':>8} {'atoms':>7} {'TPR':>6} {'TNR':>6}"
    rows = [head + (f" {'checks':>8} {'TPR':>6} {'TNR':>6}" if checks else "")]

    def rates(d: dict) -> str:
        return " ".join(f"{d[k]:.2f}".rjust(6) if d[k] is not None else "-".rjust(6) for k in ("tpr", "tnr"))

    for name, acc in result["relations"].items():
        d = result["detail"][name]
        row = f"{name:<10} {acc * 100:7.1f}% {d['n']:7d} {rates(d)}"
        if checks:
            row += f" {checks['relations'][name] * 100:7.1f}% {rates(checks['detail'][name])}"
        rows.append(row)
    last = f"{'Average':<10} {result['average'] * 100:7.1f}% {result['n']:7d}"
    rows.append(last + (f" {'':13} {checks['average'] * 100:7.1f}%" if checks else ""))
    return "\n".join(rows)


def eval_views(seeds: range, kind: str):
    """The views an evaluation reads, and how many: ``random`` scenes' (VIEWS_PER_SCENE each), or ``tasks``:
    one lab task run per seed, at its checks."""
    from vexm_bt.dataset.views import VIEWS_PER_SCENE, scene_views

    if kind == "random":
        return scene_views(seeds), len(seeds) * VIEWS_PER_SCENE
    from vexm_bt.dataset.task_views import views_of_runs

    return views_of_runs(seeds), None


def cmd_eval(args: argparse.Namespace, lo: int, hi: int) -> int:
    from vexm_bt.vision.relation_training import evaluate_detectors, evaluate_relations
    from vexm_bt.vision.stream import VisualStream

    stream = VisualStream(args.models, buffer=1, with_relations=args.eval_command == "relations")
    progress = sys.stderr.isatty()
    views, total = eval_views(range(lo, hi), args.views)
    if args.eval_command == "relations":
        from vexm_bt.worlds.sim_vision import view_reader

        result = evaluate_relations(views, stream, progress, total, reader=view_reader(stream))
        if args.json:
            print(json.dumps({**{k: result[k] for k in ("relations", "average", "n")},
                              "checks": {k: result["checks"][k] for k in ("relations", "average")}}))
        else:
            print(f"relation accuracy on {hi - lo} scenes (seeds {lo}:{hi}), {result['n']} atoms; 'checks': as the "
                  "checks read them, the networks' values read further with the robot's map and the depth")
            print(format_relation_table(result))
    else:
        result = evaluate_detectors(views, stream, progress, total)
        if args.json:
            print(json.dumps(result))
        else:
            for kind in ("objects", "hands"):
                print(f"{kind}: mAP@0.5 {result[kind]['mAP50']:.3f}")
                for cls, ap in result[kind]["per_class"].items():
                    print(f"  {cls:<18} {ap:.3f}  ({result[kind]['boxes'][cls]} true boxes)")
    return EXIT_OK


def cmd_bench(args: argparse.Namespace) -> int:
    if args.frames < 1:
        raise VexmError(f"--frames must be at least 1, got {args.frames}", fix="e.g. --frames 40")
    from vexm_bt.cli.vision_bench import bench_vision, format_bench

    if args.check_runs < 0:
        raise VexmError(f"--check-runs must be 0 or more, got {args.check_runs}", fix="e.g. --check-runs 2")
    if args.baseline_models and not (Path(args.baseline_models) / "detector_objects.pt").is_file():
        raise VexmError("no detector_objects.pt of the previous design there", source=args.baseline_models,
                        fix="git show a7a021d:models/detector_objects.pt > DIR/detector_objects.pt (and detector_hands.pt)")
    result = bench_vision(args.frames, args.seed, args.models, args.baseline_models, args.check_runs)
    print(json.dumps(result) if args.json else format_bench(result))
    return EXIT_OK
