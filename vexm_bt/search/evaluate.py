"""Success and steps to find, per start kind, for the policy, a random policy and the systematic scan.

Every policy meets the same starts: episode ``i`` of a start kind uses layout seed
``seed_start + i`` and resets the environment with a seed made from both, so the three
see identical first states on layouts training never drew.
"""

from __future__ import annotations

import argparse
import json
import sys
from collections.abc import Sequence
from pathlib import Path

import numpy as np

from vexm_bt.search.agent import DEFAULT_PATH, SearchAgent
from vexm_bt.search.baselines import RandomPolicy, ScanPolicy
from vexm_bt.search.config import TEST_LAYOUTS_START, SearchConfig
from vexm_bt.search.env import SearchEnv
from vexm_bt.search.scene import SceneCache
from vexm_bt.search.starts import START_KINDS


def _episode_seed(kind: str, seed: int) -> int:
    return seed * 8 + START_KINDS.index(kind) if kind in START_KINDS else seed * 8 + 7


def run_episodes(policy, env: SearchEnv, episodes: int, seed_start: int, starts: Sequence[str]) -> dict:
    """Play ``episodes`` per start kind; success, mean steps to find and per-kind figures."""
    by_start = {}
    for kind in starts:
        found, steps = [], []
        for i in range(episodes):
            layout = seed_start + i
            obs, info = env.reset(seed=_episode_seed(kind, layout), options={"start": kind, "layout_seed": layout})
            state = policy.initial_state()
            done = False
            while not done:
                action, state = policy.act(obs, state, info)
                obs, _, terminated, truncated, info = env.step(action)
                done = terminated or truncated
            found.append(bool(terminated))
            steps.append(info["steps"])
        by_start[kind] = _summary(found, steps, env.max_steps)
    everything = [v for k in starts for v in by_start[k]["_found"]], [v for k in starts for v in by_start[k]["_steps"]]
    out = _summary(*everything, env.max_steps)
    out["by_start"] = by_start
    for part in [out, *by_start.values()]:
        part.pop("_found")
        part.pop("_steps")
    return out


def _summary(found: list[bool], steps: list[int], limit: int) -> dict:
    hit = [s for f, s in zip(found, steps) if f]
    return {
        "success": float(np.mean(found)) if found else 0.0,
        "mean_steps": float(np.mean(hit)) if hit else float(limit),  # over the searches that found it
        "mean_steps_all": float(np.mean([s if f else limit for f, s in zip(found, steps)])) if found else float(limit),
        "episodes": len(found),
        "_found": found,
        "_steps": steps,
    }


def evaluate(
    policy: SearchAgent | str | Path | None = DEFAULT_PATH,
    episodes: int = 100,
    seed_start: int = TEST_LAYOUTS_START,
    starts: Sequence[str] = START_KINDS,
    baselines: bool = True,
    greedy: bool = False,
    config: SearchConfig | None = None,
    temperature: float | None = None,
    cache: SceneCache | None = None,
) -> dict:
    """Evaluate on layouts ``seed_start .. seed_start + episodes - 1``, ``episodes`` per start kind.

    Args:
        policy: a loaded agent, or the path of its weights; None evaluates the baselines only.
        greedy: take the most probable action instead of sampling from the policy.
        temperature: sample from softmax(logits / temperature) (the agent's own if None).
        cache: built scenes to reuse between calls (periodic validation).
        config: the environment's settings when ``policy`` is None (else the policy's own).

    Returns:
        ``{"policy": {"success", "mean_steps", "mean_steps_all", "episodes", "by_start": {kind: {...}}},
        "random": {...}, "scan": {...}, "episodes": N, ...}``; ``mean_steps`` counts the searches
        that found the target, ``mean_steps_all`` counts a failure as the step limit.
    """
    agent = SearchAgent.load(policy, greedy=greedy) if isinstance(policy, (str, Path)) else policy
    if agent is not None:
        agent.greedy = greedy
        if temperature is not None:
            agent.temperature = temperature
    cfg = agent.config if agent is not None else (config or SearchConfig())
    env = SearchEnv(layout_seeds=range(seed_start, seed_start + episodes), starts=starts, cache=cache, **cfg.env_kwargs())
    result: dict = {}
    if agent is not None:
        result["policy"] = run_episodes(agent, env, episodes, seed_start, starts)
    if baselines:
        result["random"] = run_episodes(RandomPolicy(seed=seed_start), env, episodes, seed_start, starts)
        result["scan"] = run_episodes(ScanPolicy(), env, episodes, seed_start, starts)
    total = episodes * len(starts)
    result.update(
        {
            "episodes": total,
            "episodes_per_start": episodes,
            "layout_seeds": [seed_start, seed_start + episodes],
            "max_steps": cfg.max_steps,
            "greedy": greedy,
            "temperature": agent.temperature if agent is not None else None,
        }
    )
    if "policy" in result and "scan" in result:
        scan = result["scan"]["mean_steps"]
        result["steps_ratio_vs_scan"] = result["policy"]["mean_steps"] / scan if scan else None
        scan_all = result["scan"]["mean_steps_all"]
        result["steps_all_ratio_vs_scan"] = result["policy"]["mean_steps_all"] / scan_all if scan_all else None
    return result


def main(argv: Sequence[str] | None = None) -> int:
    parser = argparse.ArgumentParser(prog="python -m vexm_bt.search.evaluate", description=__doc__.splitlines()[0])
    parser.add_argument("--model", default=str(DEFAULT_PATH), help="weights (.pt) with their config (.json) beside")
    parser.add_argument("--episodes", type=int, default=100, help="episodes per start kind")
    parser.add_argument("--seed-start", type=int, default=TEST_LAYOUTS_START, help="first held-out layout seed")
    parser.add_argument("--starts", default=",".join(START_KINDS), help="comma-separated start kinds")
    parser.add_argument("--greedy", action="store_true", help="argmax actions instead of sampling")
    parser.add_argument("--temperature", type=float, help="sample from softmax(logits / T)")
    parser.add_argument("--no-baselines", action="store_true")
    parser.add_argument("--json", action="store_true", help="print the result as one JSON object")
    args = parser.parse_args(argv)
    result = evaluate(
        args.model,
        args.episodes,
        args.seed_start,
        tuple(args.starts.split(",")),
        not args.no_baselines,
        args.greedy,
        temperature=args.temperature,
    )
    if args.json:
        print(json.dumps(result))
    else:
        print(format_table(result))
    return 0


def format_table(result: dict) -> str:
    """A plain-text table of an :func:`evaluate` result."""
    rows = []
    for name in ("policy", "random", "scan"):
        if name not in result:
            continue
        r = result[name]
        parts = [
            f"{name:7s} all: {r['success']:.1%} in {r['mean_steps']:.2f} steps ({r['mean_steps_all']:.2f} counting failures as the limit)"
        ]
        parts += [
            f"    {k:13s} {v['success']:.1%} in {v['mean_steps']:.2f} ({v['mean_steps_all']:.2f})"
            for k, v in r["by_start"].items()
        ]
        rows.append("\n".join(parts))
    return "\n".join(rows)


if __name__ == "__main__":
    sys.exit(main())
