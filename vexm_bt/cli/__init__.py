"""The ``vexm`` command line. Exit codes: 0 success, 1 the task failed, 2 bad input."""

from __future__ import annotations

import argparse
import json
import sys
from pathlib import Path

from vexm_bt.cli import experiment as cli_experiment
from vexm_bt.cli import vision as cli_vision
from vexm_bt.cli.numbers import PLAN_TIMEOUT, SEED_MAX, integer, real, seed
from vexm_bt.errors import VexmError
from vexm_bt.run.config import DEFAULTS as RUN
from vexm_bt.run.config import RunConfig
from vexm_bt.search.options import add_arguments as add_train_arguments

EXIT_OK, EXIT_FAILED, EXIT_BAD_INPUT = 0, 1, 2


class _Parser(argparse.ArgumentParser):
    """argparse, but a usage error is one line and exit code 2."""

    def error(self, message: str):
        raise VexmError(f"{self.prog}: {message}", fix=f"see '{self.prog} --help'")

    def _get_values(self, action, arg_strings):
        # Python < 3.12 drops the value of `--opt=--` and hands the option an empty list, unchecked
        if action.option_strings and action.nargs is None and arg_strings == ["--"]:
            self.error(f"argument {'/'.join(action.option_strings)}: expected one argument")
        return super()._get_values(action, arg_strings)


def build_parser() -> argparse.ArgumentParser:
    parser = _Parser(prog="vexm", description="Behaviour-tree executive with visual execution monitoring.")
    sub = parser.add_subparsers(dest="command", required=True, parser_class=_Parser)

    p = sub.add_parser("plan", help="plan a PDDL problem and print its steps, H, K, kind and T")
    p.add_argument("domain")
    p.add_argument("problem")
    p.add_argument("--planner", default="fast-downward", choices=["fast-downward", "pyperplan"])
    p.add_argument("--plan-timeout", "--timeout", dest="timeout", type=PLAN_TIMEOUT, default=30.0, metavar="S",
                   help="seconds for reading the PDDL, and for planning (default 30)")
    p.add_argument("--json", action="store_true")

    p = sub.add_parser("goals", help="map a task sentence to its ordered goals")
    p.add_argument("sentence")
    p.add_argument("--json", action="store_true")

    p = sub.add_parser("tree", help="compile a YAML tree and print it")
    p.add_argument("tree")
    p.add_argument("--param", action="append", default=[], metavar="K=V")
    p.add_argument("--allow-include", action="append", default=[], metavar="DIR", help="a folder the tree's includes may also read from (besides the tree's folder and trees/)")
    p.add_argument("--planner", choices=["fast-downward", "pyperplan"])
    p.add_argument("--plan-timeout", type=PLAN_TIMEOUT, default=None, metavar="S", help="seconds for reading the PDDL, and for each plan (default 30)")

    p = sub.add_parser("run", help="run a YAML tree (or a PDDL pair) in a world")
    p.add_argument("tree", nargs="?")
    p.add_argument("--domain")
    p.add_argument("--problem")
    p.add_argument("--param", action="append", default=[], metavar="K=V")
    p.add_argument("--allow-include", action="append", default=[], metavar="DIR", help="a folder the tree's includes may also read from (besides the tree's folder and trees/)")
    p.add_argument("--world", default=RUN.world, choices=["symbolic", "sim", "sim-robot"],
                   help="sim-robot: the robot world (skills over drivers) on the simulated lab in-process, as on a served robot")
    p.add_argument("--robot", default=None, metavar="FILE",
                   help="run on the robot this robot YAML describes, through its drivers (e.g. robots/lab_hw.yaml)")
    p.add_argument("--checks", default=None, choices=["vision", "oracle"],
                   help="who answers the checks: the visual stream (the sim's default) or the ground truth (the robot's default)")
    p.add_argument("--buffer", type=integer("--buffer", 1, 100, 3), default=None, metavar="L",
                   help="frames per channel of the visual stream (default 3)")
    p.add_argument("--models", default=None, metavar="DIR", help="folder of the visual stream's models (default models/)")
    p.add_argument("--faults", default=RUN.faults, help="e.g. noop:0.3,flip:0.3 (symbolic)")
    p.add_argument("--seed", type=seed(), default=RUN.seed)
    p.add_argument("--log", default=None, help="run folder (default runs/<tree>-<time>)")
    p.add_argument("--rate", type=real("--rate", 0.01, 1000, "20", zero="as fast as possible"), default=RUN.rate,
                   help="ticks per second (0: as fast as possible)")
    p.add_argument("--max-ticks", type=integer("--max-ticks", 1, 10**9, RUN.max_ticks), default=RUN.max_ticks)
    p.add_argument("--retries", type=integer("--retries", 0, 1000, RUN.retries), default=RUN.retries, help="repairs of one plan in a row before it gives up")
    p.add_argument("--search-steps", type=integer("--search-steps", 1, 10_000, RUN.search_steps), default=RUN.search_steps, help="steps one visual search may take")
    p.add_argument("--search", choices=["policy", "scan"], default=None,
                   help="visual search: the scripted scan (the default without --policy) or the learned policy (on a robot: with --checks vision)")
    p.add_argument("--policy", default=None, metavar="PATH", help="weights of the learned search (default models/search_policy.pt)")
    p.add_argument("--planner", choices=["fast-downward", "pyperplan"])
    p.add_argument("--plan-timeout", type=PLAN_TIMEOUT, default=None, metavar="S", help="seconds for reading the PDDL, and for each plan (default 30)")
    p.add_argument("--json", action="store_true", help="print the summary as JSON on the last line")
    p.add_argument("--quiet", action="store_true", help="no live view or event lines")

    p = sub.add_parser("sim", help="the simulated lab: datasets, camera views, serving it as a robot")
    sim = p.add_subparsers(dest="sim_command", required=True, parser_class=_Parser)
    q = sim.add_parser("dataset", help="write RGB, depth and annotations of random scenes")
    q.add_argument("--n", type=integer("--n", 1, 10**6, 100), required=True, help="number of images")
    q.add_argument("--seed", type=seed(), default=0)
    q.add_argument("--out", required=True)
    q.add_argument("--width", type=int, default=320, choices=[320, 640])
    q.add_argument("--views", choices=["random", "tasks"], default="random",
                   help="random: viewpoints of random scenes; tasks: what lab task runs see at their checks (320x240)")
    q = sim.add_parser("view", help="write what the camera sees from a few poses as PNG")
    q.add_argument("--seed", type=seed(), default=0)
    q.add_argument("--out", required=True)
    q = sim.add_parser("serve", help="run the lab in real time behind the real robot's protocols (P2OS, PTU-46, rosbridge)")
    q.add_argument("--seed", type=seed(), default=0, help="the lab of this seed, as `vexm run --world sim --seed N` builds it")
    q.add_argument("--write-robot", required=True, metavar="FILE", help="robot file to write (its map goes beside it)")
    q.add_argument("--faults", default="", help="e.g. grasp_slip:0.3,base_turned:0.2 (the sim's kinds, at device events)")
    q.add_argument("--rate", type=real("--rate", 1, 1000, "50"), default=50.0, metavar="HZ", help="simulation steps a second (default 50)")
    q.add_argument("--port", type=integer("--port", 0, 65535, 9090), default=0, help="rosbridge port (default 0: any free port)")
    q.add_argument("--tree", default=None, help="arrange the lab as this tree's problem says (as `vexm run TREE --world sim`)")
    q.add_argument("--param", action="append", default=[], metavar="K=V", help="parameters of --tree")

    p = sub.add_parser("train", help="train a learned model")
    train = p.add_subparsers(dest="train_command", required=True, parser_class=_Parser)
    q = train.add_parser("search", help="train the visual-search policy (A3C-LSTM), as python -m vexm_bt.search.train")
    add_train_arguments(q)  # the same options as python -m vexm_bt.search.train
    cli_vision.add_train_parsers(train)

    p = sub.add_parser("eval", help="evaluate a learned model")
    ev = p.add_subparsers(dest="eval_command", required=True, parser_class=_Parser)
    q = ev.add_parser("search", help="the search policy against random and scan: held-out layouts, or fault-started searches in the lab")
    q.add_argument("--seeds", required=True, metavar="A:B", help="layout (or lab) seeds A..B-1, one episode of each start kind on each")
    q.add_argument("--policy", default=None, metavar="PATH", help="weights (default models/search_policy.pt)")
    q.add_argument("--world", default="layout", choices=["layout", "sim"],
                   help="layout: the box-model environment the policy trains in; sim: the rendered pybullet lab")
    q.add_argument("--checks", default=None, choices=["vision", "oracle"],
                   help="in the lab, who answers each look: the visual stream (default) or the ground truth")
    q.add_argument("--models", default=None, metavar="DIR", help="folder of the visual stream's models (default models/)")
    q.add_argument("--search-steps", type=integer("--search-steps", 1, 10_000, 30), default=None, help="steps one lab search may take (default 30)")
    q.add_argument("--methods", default=None, metavar="LIST", help="in the lab, which searches to run: policy,scan,random (default all)")
    q.add_argument("--json", action="store_true", help="print one JSON object on one line")
    cli_vision.add_eval_parsers(ev)
    cli_vision.add_bench_parser(sub)
    cli_vision.add_export_parser(sub)
    cli_experiment.add_parsers(sub)

    return parser


def main(argv: list[str] | None = None) -> int:
    try:
        args = build_parser().parse_args(argv)
        args.argv = list(sys.argv[1:] if argv is None else argv)  # for the training manifest's command
        return _COMMANDS[args.command](args)
    except VexmError as exc:
        print(f"vexm: error: {exc.render()}", file=sys.stderr)
        return EXIT_BAD_INPUT
    except BrokenPipeError:  # `vexm plan ... | head`: the reader left, nothing more to say
        sys.stderr.close()
        return EXIT_OK


# ---------------------------------------------------------------- commands


def cmd_plan(args) -> int:
    from vexm_bt.planning.session import PlanningSession

    session = PlanningSession(args.domain, args.problem, planner=args.planner, timeout=args.timeout)
    plans = session.plan(session.goal)
    steps = [s for p in plans for s in p.steps]
    merged = session.plan_one(session.goal, session.initial_state) if len(plans) > 1 else plans[0]
    if args.json:
        out = merged.to_json()
        out["plans"] = [p.to_json() for p in plans]
        out["plan_s"] = round(sum(p.plan_s for p in plans), 4)
        print(json.dumps(out))
        return EXIT_OK
    print(f"{len(steps)} steps by {args.planner} in {sum(p.plan_s for p in plans):.3f} s; {len(plans)} plan(s)")
    for i, plan in enumerate(plans):
        print(f"plan {i}: goal {' '.join(map(str, plan.goal))}")
        for t, step in enumerate(plan.steps):
            print(f"  {t:2d} [{step.kind.value:10s}] {step.name}   primal={step.primal}")
            print(f"       H: {' '.join(map(str, step.pre)) or '-'}")
            print(f"       K: {' '.join(map(str, step.post)) or '-'}")
    print("T (rows s_0..s_n, failure last):")
    for row in merged.transition:
        print("  " + " ".join(f"{x:.0f}" for x in row))
    return EXIT_OK


def cmd_goals(args) -> int:
    from vexm_bt.tasks import parse_task

    task = parse_task(args.sentence)
    if args.json:
        print(json.dumps(task.to_json()))
    else:
        print(f"class {task.task_class}, object {task.object}" + (f", from {task.source}" if task.source else ""))
        for i, goal in enumerate(task.goals, 1):
            print(f"  G{i} {goal}")
    return EXIT_OK


def cmd_tree(args) -> int:
    import py_trees

    from vexm_bt.trees import load_tree, parse_params

    loaded = load_tree(args.tree, parse_params(args.param), planner=args.planner, timeout=args.plan_timeout,
                       allow_include=args.allow_include)
    print(py_trees.display.unicode_tree(loaded.root))
    return EXIT_OK


def cmd_run(args) -> int:
    from vexm_bt.run.task import run_task

    if args.json or args.quiet:
        view = "none"
    else:
        view = "live" if sys.stdout.isatty() else "plain"
    summary = run_task(RunConfig.from_args(args), view=view)
    if args.json:
        print(json.dumps(summary))
    else:
        # a robot whose faults nobody injects (a real one) has null fault counts: say so instead of "None"
        faults = (f"faults {summary['faults_detected']}/{summary['faults_injected']} detected, {summary['faults_recovered']} recovered"
                  if summary.get("faults_scored", True) else "faults not scored (none injected by us)")
        print(
            f"{summary['status']}: {summary['actions_executed']} actions, {summary['checks']} checks, "
            f"{summary['failures_detected']} failures detected, {summary['searches']} searches, "
            f"{summary['replans']} replans, {faults}; {summary['ticks']} ticks in {summary['wall_s']:.2f} s; log {summary['log']}"
        )
    return EXIT_OK if summary["success"] else EXIT_FAILED


def cmd_sim(args) -> int:
    if args.sim_command == "serve":
        return cmd_sim_serve(args)
    out = Path(args.out)
    if out.exists() and not out.is_dir():
        raise VexmError("--out exists and is not a folder", source=str(out), fix="give a folder path")
    if args.sim_command == "dataset":
        if args.n < 1:
            raise VexmError(f"--n must be at least 1, got {args.n}", fix="e.g. --n 100")
        from vexm_bt.dataset.views import write_dataset

        if args.views == "tasks" and args.width != 320:
            raise VexmError("task views are taken by the lab's own camera (320x240)", fix="drop --width")
        write_dataset(args.n, args.seed, out, width=args.width, height=args.width * 3 // 4, progress=sys.stderr.isatty(),
                      views=args.views)
        print(f"wrote {args.n} images to {out}")
    else:
        from vexm_bt.sim.view import write_views

        written = write_views(args.seed, out)
        print(f"wrote {len(written) if written else 'the'} views to {out}")
    return EXIT_OK


def cmd_sim_serve(args) -> int:
    from vexm_bt.sim.faults import parse_faults

    robot = Path(args.write_robot)
    if robot.is_dir():
        raise VexmError("--write-robot is a folder", source=str(robot), fix="give a file path, e.g. served.yaml")
    if not robot.parent.is_dir():
        raise VexmError("--write-robot's folder does not exist", source=str(robot), fix="create the folder first")
    if not 1.0 <= args.rate <= 1000.0:
        raise VexmError(f"--rate must be between 1 and 1000 steps a second, got {args.rate:g}", fix="e.g. --rate 50")
    if not 0 <= args.port <= 65535:
        raise VexmError(f"--port must be 0..65535, got {args.port}", fix="e.g. --port 9090, or 0 for any free port")
    if args.param and not args.tree:
        raise VexmError("--param applies to --tree only", fix="drop --param or give --tree")
    parse_faults(args.faults)  # a bad spec is a one-line error before the lab is built
    init = None
    if args.tree:
        from vexm_bt.trees import load_tree, parse_params

        init = set(load_tree(args.tree, parse_params(args.param)).session.initial_state)
    from vexm_bt.serve import serve
    from vexm_bt.serve.loop import ServeOptions

    return serve(ServeOptions(seed=args.seed, robot_file=robot, faults=args.faults, rate=args.rate, port=args.port,
                              init_atoms=init))


def _search_config(args):
    """The SearchConfig of ``vexm train search``: the defaults or ``--config``, then the flags, then ``--set``."""
    import dataclasses

    from vexm_bt.search.config import SearchConfig

    try:
        config = SearchConfig.load(args.config) if args.config else SearchConfig()
    except (OSError, ValueError) as exc:
        raise VexmError(f"unreadable search config: {exc}", source=args.config, fix="give a SearchConfig JSON") from None
    overrides = {k: v for k, v in (("total_steps", args.total_steps), ("workers", args.workers), ("seed", args.seed)) if v is not None}
    values = dataclasses.replace(config, **overrides).to_json()
    for item in args.set:
        key, sep, raw = item.partition("=")
        if not sep or key not in values:
            raise VexmError(f"--set {item!r}: expected KEY=VALUE", fix=f"KEY one of {', '.join(values)}")
        try:
            values[key] = json.loads(raw)
        except json.JSONDecodeError:
            values[key] = raw  # a bare word: a string field
    try:
        return SearchConfig.from_json(values)
    except ValueError as exc:
        raise VexmError(f"--set: {exc}", fix="e.g. --set total_steps=200000") from None


def cmd_train(args) -> int:
    import shlex

    if args.train_command in cli_vision.TRAIN_COMMANDS:
        return cli_vision.cmd_train(args)
    from vexm_bt.search.config import TEST_LAYOUTS_START
    from vexm_bt.search.evaluate import evaluate
    from vexm_bt.search.train import WEIGHTS, init_record, train, write_manifest

    config = _search_config(args)
    if args.test_episodes < 1:
        raise VexmError(f"--test-episodes must be at least 1, got {args.test_episodes}", fix="e.g. --test-episodes 100")
    out = Path(args.out)
    if out.exists() and not out.is_dir():
        raise VexmError("--out exists and is not a folder", source=str(out), fix="give a folder path")
    progress = not args.no_progress and sys.stderr.isatty()
    start = init_record(args.init)
    try:
        summary = train(config, out, progress=progress, resume=not args.no_resume,
                        log=lambda line: print(line, file=sys.stderr, flush=True), init=args.init)
    except ValueError as exc:  # a resume file from other settings
        raise VexmError(str(exc), fix="delete the resume file, or pass --no-resume") from None
    print(f"trained {summary['steps']} steps in {summary['wall_s']:.0f} s; weights in {out / WEIGHTS}", file=sys.stderr)
    if args.no_test:
        return EXIT_OK
    metrics = evaluate(out / WEIGHTS, args.test_episodes, TEST_LAYOUTS_START, config.starts)
    greedy = evaluate(out / WEIGHTS, args.test_episodes, TEST_LAYOUTS_START, config.starts, baselines=False, greedy=True)
    write_manifest(out, "vexm " + shlex.join(args.argv), config, summary, metrics, {"metrics_greedy": greedy["policy"], **start})
    print(json.dumps({k: metrics[k] for k in ("policy", "random", "scan")}), flush=True)
    return EXIT_OK


def parse_seed_range(text: str) -> tuple[int, int]:
    """``A:B`` -> (A, B), integers with 0 <= A < B <= 2**32; anything else is a VexmError."""
    a, sep, b = text.partition(":")
    try:
        lo, hi = int(a), int(b)
    except ValueError:
        lo = hi = None
    if not sep or lo is None or not 0 <= lo < hi <= SEED_MAX + 1:
        raise VexmError(f"--seeds {text!r}: expected A:B, integers with 0 <= A < B <= {SEED_MAX + 1}",
                        fix="e.g. --seeds 1000000:1000100")
    return lo, hi


def _eval_part(part: dict) -> dict:
    keep = ("success", "mean_steps", "mean_steps_all")
    out = {k: part[k] for k in keep}
    if "by_start" in part:
        out["by_start"] = {kind: {k: v[k] for k in keep} for kind, v in part["by_start"].items()}
    return out


def cmd_eval(args) -> int:
    lo, hi = parse_seed_range(args.seeds)
    if args.eval_command in cli_vision.EVAL_COMMANDS:
        return cli_vision.cmd_eval(args, lo, hi)
    from vexm_bt.search.agent import DEFAULT_PATH, SearchAgent
    from vexm_bt.search.evaluate import evaluate, format_table

    agent = SearchAgent.load(args.policy or DEFAULT_PATH)  # a bad file is a one-line ModelFileError before any episode
    if args.world == "sim":
        return _eval_search_lab(args, agent, lo, hi)
    lab_only = [flag for flag, value in (("--checks", args.checks), ("--models", args.models), ("--search-steps", args.search_steps),
                                         ("--methods", args.methods)) if value is not None]
    if lab_only:
        raise VexmError(f"{lab_only[0]} applies to searches in the lab only", fix="add --world sim, or drop it")
    result = evaluate(agent, hi - lo, lo)
    if args.json:
        out = {name: _eval_part(result[name]) for name in ("policy", "random", "scan")}
        out["episodes"] = result["episodes"]
        print(json.dumps(out))
    else:
        print(f"{result['episodes']} episodes on layout seeds {lo}:{hi} ({result['episodes_per_start']} per start kind)")
        print(format_table(result))
        if result.get("steps_ratio_vs_scan") is not None:
            print(f"mean steps policy / scan: {result['steps_ratio_vs_scan']:.2f}")
    return EXIT_OK


def _eval_search_lab(args, agent, lo: int, hi: int) -> int:
    from vexm_bt.experiment import lab_search

    methods = lab_search.METHODS if args.methods is None else tuple(m.strip() for m in args.methods.split(","))
    unknown = [m for m in methods if m not in lab_search.METHODS] or ([] if methods else [""])
    if unknown:
        raise VexmError(f"--methods: unknown search {unknown[0]!r}", fix=f"a comma-separated list of {', '.join(lab_search.METHODS)}")

    def progress(row: dict) -> None:
        if not args.json:
            cells = " ".join(f"{m} {'found' if row[m]['found'] else 'missed'} in {row[m]['steps']}" for m in methods)
            print(f"seed {row['seed']} {row['start']:13s} {row['target']:12s} shortest {row['shortest']}: {cells}", flush=True)

    result = lab_search.evaluate(range(lo, hi), agent, args.checks or "vision", args.search_steps or 30, args.models,
                                      progress=progress, methods=methods)
    if args.json:
        out = {m: result[m] for m in methods}
        out.update({k: result[k] for k in ("episodes", "methods", "world", "checks", "seeds", "max_steps", "mean_shortest",
                                           "model_agreement", "steps_ratio_vs_scan")})
        print(json.dumps(out))
    else:
        print(lab_search.format_table(result))
    return EXIT_OK


_COMMANDS = {"plan": cmd_plan, "goals": cmd_goals, "tree": cmd_tree, "run": cmd_run, "sim": cmd_sim,
             "train": cmd_train, "eval": cmd_eval, "bench": lambda args: cli_vision.cmd_bench(args),
             "export": lambda args: cli_vision.cmd_export(args),
             **dict.fromkeys(cli_experiment.COMMANDS, cli_experiment.cmd)}

