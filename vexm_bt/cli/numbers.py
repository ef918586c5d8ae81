"""The command line's numbers, checked where they are parsed: finite, in range, or one line that says which range.

Each ``type=`` below raises a VexmError itself (argparse lets it through), so the line names the
option, the range and an example, not argparse's "invalid int value".
"""

from __future__ import annotations

import math
from collections.abc import Callable

from vexm_bt.errors import VexmError

SEED_MAX = 2**32 - 1  # numpy's and pybullet's seeds are 32-bit


def integer(option: str, low: int, high: int, example: int) -> Callable[[str], int]:
    """An integer from ``low`` to ``high``."""

    def parse(text: str) -> int:
        try:
            value = int(text)
        except ValueError:
            value = None
        if value is None or not low <= value <= high:
            raise VexmError(f"{option} must be an integer from {low} to {high}, got {text!r}", fix=f"e.g. {option} {example}")
        return value

    return parse


def real(option: str, low: float, high: float, example: str, *, zero: str | None = None) -> Callable[[str], float]:
    """A finite number from ``low`` to ``high``, or 0 when ``zero`` says what 0 means."""

    def parse(text: str) -> float:
        try:
            value = float(text)
        except ValueError:
            value = math.nan
        if zero is not None and value == 0:
            return 0.0
        if not (math.isfinite(value) and low <= value <= high):
            also = f" (or 0: {zero})" if zero is not None else ""
            raise VexmError(f"{option} must be a number from {low:g} to {high:g}{also}, got {text!r}", fix=f"e.g. {option} {example}")
        return value

    return parse


def seed(option: str = "--seed") -> Callable[[str], int]:
    return integer(option, 0, SEED_MAX, 3)


PLAN_TIMEOUT = real("--plan-timeout", 0.01, 86_400, "60")  # seconds; a day at most
