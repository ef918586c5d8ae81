"""The visual stream's per-frame latency at 320 x 240, whole and by part, against two separate detector passes
and (``--baseline-models DIR``) the previous detector design; ``--check-runs N`` times whole checks in lab tasks.

Same as ``vexm bench vision``: ``python bench/bench_vision.py [--frames N] [--baseline-models DIR] [--check-runs N] [--json]``.
"""

from __future__ import annotations

import argparse
import json

from vexm_bt.cli.vision_bench import bench_vision, format_bench

if __name__ == "__main__":
    parser = argparse.ArgumentParser(description=__doc__)
    parser.add_argument("--frames", type=int, default=40)
    parser.add_argument("--seed", type=int, default=20_000_000)
    parser.add_argument("--baseline-models", default=None, metavar="DIR")
    parser.add_argument("--check-runs", type=int, default=0)
    parser.add_argument("--json", action="store_true")
    args = parser.parse_args()
    result = bench_vision(args.frames, args.seed, baseline_models=args.baseline_models, check_runs=args.check_runs)
    print(json.dumps(result) if args.json else format_bench(result))
