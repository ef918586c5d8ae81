"""The learned search against the scripted scan inside the simulated lab, on the lab tasks with faults.

    python bench/bench_search_in_sim.py [--seeds 20] [--json]

For each seed, ``vexm run`` runs ``trees/bring_object.yaml`` and ``trees/put_away.yaml`` (the
objects and sources spread over the seeds) with ``--world sim --checks oracle --faults FAULTS``,
once with ``--search policy`` and once with ``--search scan``, same seed. Reported per search
kind: task success, searches, searches that found their target, mean steps per search (over
the searches that found it, and counting a failed one as the budget), by the fault that led
to the search; and the ratio of mean search steps, policy / scan, measured in this run.
"""

from __future__ import annotations

import argparse
import contextlib
import io
import json
import statistics
import sys
import tempfile
import time
from collections import defaultdict
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
FAULTS = "grasp_slip:0.3,place_miss:0.3,base_short:0.2,base_turned:0.2,person_moved:0.3"
BRING = ("spraybottle", "screwdriver", "hammer", "cup")
PUT_AWAY = ("screwdriver", "hammer", "spanner")
SOURCES = ("table", "shelf")


def cases(seeds: int) -> list[tuple[str, dict, int]]:
    """(tree, params, seed): every object of each tree, each source, spread over the seeds."""
    out = []
    for seed in range(seeds):
        out.append(("bring_object", {"object": BRING[seed % len(BRING)], "source": SOURCES[(seed // len(BRING)) % 2]}, seed))
        out.append(("put_away", {"object": PUT_AWAY[seed % len(PUT_AWAY)], "source": SOURCES[(seed // len(PUT_AWAY)) % 2]}, seed))
    return out


def run_one(tree: str, params: dict, seed: int, search: str, faults: str, budget: int, folder: Path) -> dict:
    """One ``vexm run`` in this process; its summary and, per search, (found, steps, the fault before it)."""
    from vexm_bt import cli

    argv = ["run", str(ROOT / "trees" / f"{tree}.yaml"), *[x for k, v in params.items() for x in ("--param", f"{k}={v}")],
            "--world", "sim", "--checks", "oracle", "--faults", faults, "--search", search, "--search-steps", str(budget),
            "--seed", str(seed), "--json", "--rate", "0", "--log", str(folder)]
    out = io.StringIO()
    with contextlib.redirect_stdout(out):
        code = cli.main(argv)
    summary = json.loads(out.getvalue().strip().splitlines()[-1])
    events = [json.loads(line) for line in (folder / "events.jsonl").read_text().splitlines()]
    searches, cause, policy, failure = [], "none", None, ""
    for e in events:
        if e["event"] == "action_end" and e.get("status") == "failed":
            failure = f"{e['step'].split('(')[0]}: {e.get('reason', '')}"
        if e["event"] == "fault":
            cause = e["kind"]
        elif e["event"] == "search_start":
            policy = e["policy"]
        elif e["event"] == "search_end":
            searches.append({"found": bool(e["found"]), "steps": int(e["steps"]), "cause": cause, "policy": policy})
    return {"code": code, "success": bool(summary["success"]), "searches": searches, "wall_s": summary["wall_s"],
            "last_failure": "" if summary["success"] else failure}


def _steps(searches: list[dict], budget: int) -> tuple[float | None, float | None]:
    found = [s["steps"] for s in searches if s["found"]]
    every = [s["steps"] if s["found"] else budget for s in searches]
    return (statistics.mean(found) if found else None), (statistics.mean(every) if every else None)


def _moving(searches: list[dict]) -> list[dict]:
    # a search whose target is in view at once takes 0 steps whatever the policy: the comparison is over the others
    return [s for s in searches if s["steps"] > 0 or not s["found"]]


def summarise(runs: list[dict], budget: int) -> dict:
    searches = [s for r in runs for s in r["searches"]]
    mean_found, mean_all = _steps(searches, budget)
    moving = _moving(searches)
    moving_found, moving_all = _steps(moving, budget)
    by_cause = defaultdict(list)
    for s in moving:
        by_cause[s["cause"]].append(s)
    return {
        "runs": len(runs),
        "success": sum(r["success"] for r in runs) / len(runs),
        "searches": len(searches),
        "found": sum(s["found"] for s in searches),
        "mean_steps": mean_found,
        "mean_steps_all": mean_all,
        "moving_searches": len(moving),
        "moving_found": sum(s["found"] for s in moving),
        "moving_mean_steps": moving_found,
        "moving_mean_steps_all": moving_all,
        "policies": sorted({s["policy"] for s in searches if s["policy"]}),
        "wall_s": sum(r["wall_s"] for r in runs),
        "by_cause": {c: {"searches": len(v), "found": sum(s["found"] for s in v), "mean_steps": _steps(v, budget)[0]}
                     for c, v in sorted(by_cause.items())},
    }


def _f(x, fmt=".2f") -> str:
    return "-" if x is None else format(x, fmt)


def table(result: dict) -> str:
    rows = [f"{result['runs_per_search']} runs per search kind ({result['seeds']} seeds x 2 trees), faults {result['faults']}, "
            f"search budget {result['budget']} steps",
            f"{'search':8s} {'task ok':>8s} {'searches':>9s} {'found':>6s} {'steps/found':>12s} {'steps/all':>10s}"
            f" {'moved':>6s} {'found':>6s} {'steps/found':>12s} {'steps/all':>10s}  wall s"]
    for name in ("policy", "scan"):
        r = result[name]
        rows.append(f"{name:8s} {r['success']:8.0%} {r['searches']:9d} {r['found']:6d} {_f(r['mean_steps']):>12s} "
                    f"{_f(r['mean_steps_all']):>10s} {r['moving_searches']:6d} {r['moving_found']:6d} {_f(r['moving_mean_steps']):>12s} "
                    f"{_f(r['moving_mean_steps_all']):>10s}  {r['wall_s']:.1f}")
    rows.append("('moved': the searches whose target was not in view at their start, the only ones a policy can change)")
    rows.append("searches that moved, by the fault before them: searches, found, mean steps of those found (policy | scan)")
    causes = sorted(set(result["policy"]["by_cause"]) | set(result["scan"]["by_cause"]))
    for c in causes:
        p, s = result["policy"]["by_cause"].get(c), result["scan"]["by_cause"].get(c)
        cell = lambda v: "-" if v is None else f"{v['searches']:3d} {v['found']:3d} {_f(v['mean_steps']):>6s}"  # noqa: E731
        rows.append(f"  {c:13s} {cell(p)}  |  {cell(s)}")
    rows.append(f"mean search steps policy / scan, all searches: {_f(result['ratio_steps'])} (found), {_f(result['ratio_steps_all'])} "
                f"(failures counted as the budget)")
    for name in ("policy", "scan"):
        reasons = defaultdict(int)
        for run in result["runs"][name]:
            if not run["success"]:
                reasons[run["last_failure"] or "(no failed action)"] += 1
        rows.append(f"failed {name} runs by their last failed action: " + ("; ".join(f"{n}x {r}" for r, n in sorted(reasons.items())) or "none"))
    rows.append(f"mean search steps policy / scan, searches that moved: {_f(result['ratio_moving_steps'])} (found), "
                f"{_f(result['ratio_moving_steps_all'])} (failures counted as the budget)")
    return "\n".join(rows)


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--seeds", type=int, default=20)
    parser.add_argument("--faults", default=FAULTS)
    parser.add_argument("--search-steps", type=int, default=30, help="budget of one search")
    parser.add_argument("--json", action="store_true", help="print the result as one JSON object as well")
    args = parser.parse_args(argv)
    runs: dict[str, list[dict]] = {"policy": [], "scan": []}
    t0 = time.time()
    with tempfile.TemporaryDirectory() as tmp:
        for k, (tree, params, seed) in enumerate(cases(args.seeds)):
            for search in runs:
                r = run_one(tree, params, seed, search, args.faults, args.search_steps, Path(tmp) / f"{k}-{search}")
                r.update(tree=tree, params=params, seed=seed)
                runs[search].append(r)
            print(f"[{time.time() - t0:5.0f} s] {tree} {params} seed {seed}: "
                  + ", ".join(f"{s} {'ok' if runs[s][-1]['success'] else 'FAILED'} "
                              f"{[x['steps'] if x['found'] else 'x' for x in runs[s][-1]['searches']]}" for s in runs),
                  file=sys.stderr, flush=True)
    result = {name: summarise(v, args.search_steps) for name, v in runs.items()}
    p, s = result["policy"], result["scan"]

    def ratio(key: str) -> float | None:
        return p[key] / s[key] if p[key] and s[key] else None

    result.update(seeds=args.seeds, runs_per_search=len(runs["policy"]), faults=args.faults, budget=args.search_steps,
                  ratio_steps=ratio("mean_steps"), ratio_steps_all=ratio("mean_steps_all"),
                  ratio_moving_steps=ratio("moving_mean_steps"), ratio_moving_steps_all=ratio("moving_mean_steps_all"),
                  runs=runs, failed_runs={k: [(r["tree"], r["params"], r["seed"]) for r in v if not r["success"]] for k, v in runs.items()})
    print(table(result))
    if args.json:
        print(json.dumps(result))
    return 0


if __name__ == "__main__":
    sys.exit(main())
