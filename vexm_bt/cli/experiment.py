"""The experiment commands: vexm experiment, vexm report, vexm replay (arguments and handlers)."""

from __future__ import annotations

import argparse
import json
import sys
from pathlib import Path

from vexm_bt.cli.numbers import integer
from vexm_bt.errors import VexmError

COMMANDS = ("experiment", "report", "replay")
EXIT_OK, EXIT_FAILED = 0, 1


def add_parsers(sub) -> None:
    p = sub.add_parser("experiment", help="run a lab task over many episodes in the sim world, with faults; resumable")
    p.add_argument("--task", required=True, choices=["bring", "putaway"])
    p.add_argument("--episodes", type=integer("--episodes", 1, 100_000, 20), required=True, metavar="N")
    p.add_argument("--faults", default=None, metavar="SPEC",
                   help="kind:P,... with P the share of episodes each kind hits, once (default: every sim fault kind at 0.3)")
    p.add_argument("--seeds", required=True, metavar="A:B", help="scene seeds A..B-1, cycled when N > B-A")
    p.add_argument("--out", required=True, metavar="DIR", help="the experiment folder (reopened to resume)")
    p.add_argument("--workers", type=integer("--workers", 1, 256, 2), default=1, metavar="K", help="episodes in K worker processes")
    p.add_argument("--ray", default=None, metavar="ADDRESS", help="spread episodes over a Ray cluster (extra 'ray'; 'local' starts one)")
    p.add_argument("--checks", default="vision", choices=["vision", "oracle"], help="who answers the checks (as vexm run)")
    p.add_argument("--search", default="scan", choices=["scan", "policy"], help="the visual search (as vexm run)")
    p.add_argument("--world", default="sim", choices=["sim", "sim-robot"],
                   help="sim-robot: the robot world's skills over the lab's devices in-process (as vexm run)")
    p.add_argument("--json", action="store_true", help="print the totals as one JSON object on the last line")

    p = sub.add_parser("report", help="tables, PNG figures and an HTML page of an experiment folder")
    p.add_argument("folder", metavar="DIR")
    p.add_argument("--json", action="store_true", help="print the tables' numbers as one JSON object")

    p = sub.add_parser("replay", help="play a run folder's events.jsonl back in the terminal")
    p.add_argument("run_dir", metavar="RUN_DIR")
    p.add_argument("--speed", type=float, default=1.0, metavar="X", help="time scale of the log's timestamps (0: as fast as possible)")
    p.add_argument("--step", action="store_true", help="one event per Enter key")


def cmd(args: argparse.Namespace) -> int:
    return {"experiment": cmd_experiment, "report": cmd_report, "replay": cmd_replay}[args.command](args)


def cmd_experiment(args: argparse.Namespace) -> int:
    from vexm_bt.cli import parse_seed_range
    from vexm_bt.experiment import ExperimentConfig, run_experiment
    from vexm_bt.experiment.faults import parse_shares

    if args.workers < 1:
        raise VexmError(f"--workers must be at least 1, got {args.workers}", fix="e.g. --workers 2")
    if args.ray and args.workers != 1:
        raise VexmError("--workers and --ray do not go together", fix="drop --workers: Ray places the episodes")
    config = ExperimentConfig(task=args.task, episodes=args.episodes, seeds=parse_seed_range(args.seeds),
                              faults=parse_shares(args.faults), checks=args.checks, search=args.search, world=args.world)
    with _Progress(f"{args.task} x{args.episodes}", enabled=sys.stderr.isatty()) as progress:
        try:
            totals = run_experiment(config, args.out, workers=args.workers, ray_address=args.ray,
                                    on_start=progress.start, on_result=progress.advance)
        except KeyboardInterrupt:
            print(f"interrupted; finished episodes are in {Path(args.out) / 'results.jsonl'}: run the same command to resume",
                  file=sys.stderr)
            return 130
    if args.json:
        print(json.dumps(totals))
    else:
        print(f"{totals['episodes']} episodes: success {totals['success_rate']:.0%}, faults {totals['faults_detected']}/"
              f"{totals['faults_injected']} detected, {totals['recoveries']} recovered, {totals['false_alarms']} false alarms, "
              f"{totals['mean_task_s']:.1f} s per task; folder {args.out} (vexm report {args.out})")
    return EXIT_OK


class _Progress:
    """A rich progress bar on stderr (only on a terminal): episodes done, successes, time left."""

    def __init__(self, title: str, enabled: bool):
        self.title, self.enabled = title, enabled
        self.bar = self.task = None
        self.successes = 0

    def __enter__(self):
        if self.enabled:
            from rich.console import Console
            from rich.progress import BarColumn, MofNCompleteColumn, Progress, TextColumn, TimeElapsedColumn, TimeRemainingColumn

            self.bar = Progress(TextColumn("{task.description}"), BarColumn(), MofNCompleteColumn(), TextColumn("{task.fields[ok]}"),
                                TimeElapsedColumn(), TimeRemainingColumn(), console=Console(stderr=True))
            self.bar.__enter__()
        return self

    def __exit__(self, *exc):
        if self.bar is not None:
            self.bar.__exit__(*exc)

    def start(self, done: int, total: int) -> None:
        if self.bar is not None:
            self.task = self.bar.add_task(self.title, total=total, completed=done, ok=f"{done} resumed" if done else "")

    def advance(self, record: dict, done: int, total: int) -> None:
        self.successes += bool(record["summary"]["success"])
        if self.bar is not None:
            self.bar.update(self.task, completed=done, ok=f"{self.successes} ok")


def cmd_report(args: argparse.Namespace) -> int:
    from vexm_bt.report import write_report

    report = write_report(Path(args.folder))
    if args.json:
        print(json.dumps(report.numbers))
    else:
        print(report.text)
        print(f"\nfigures in {report.html.parent / 'figures'}, page {report.html}")
    return EXIT_OK


def cmd_replay(args: argparse.Namespace) -> int:
    from vexm_bt.replay import replay

    if not args.speed >= 0:  # also refuses nan
        raise VexmError(f"--speed must be 0 or more, got {args.speed}", fix="e.g. --speed 2 (0: as fast as possible)")
    replay(Path(args.run_dir), speed=args.speed, step=args.step)
    return EXIT_OK
