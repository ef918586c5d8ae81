"""The training command's options, kept free of torch so the vexm CLI starts fast."""

from __future__ import annotations

import argparse


def add_arguments(parser: argparse.ArgumentParser) -> None:
    """The training options, shared by ``python -m vexm_bt.search.train`` and ``vexm train search``."""
    parser.add_argument("--out", default="models", help="folder for search_policy.pt, .json and the manifest")
    parser.add_argument("--config", help="a SearchConfig JSON to start from")
    parser.add_argument("--total-steps", type=int)
    parser.add_argument("--workers", type=int)
    parser.add_argument("--seed", type=int)
    parser.add_argument("--set", action="append", default=[], metavar="FIELD=VALUE", help="any other SearchConfig field")
    parser.add_argument("--test-episodes", type=int, default=100, help="held-out episodes per start kind for the manifest")
    parser.add_argument("--no-test", action="store_true", help="skip the held-out evaluation and the manifest")
    parser.add_argument("--init", metavar="PATH", help="start from these policy weights (the same network), not fresh ones")
    parser.add_argument("--no-resume", action="store_true", help="start afresh even if a resume file is there")
    parser.add_argument("--no-progress", action="store_true", help="no progress bar (the default when not on a terminal)")
