"""The bounds on what one input file may make vexm read, nest or expand.

Each bound has a default that real files stay far below and an environment variable that raises
it; an error that hits a bound names that variable, so the user knows how to go past it.
"""

from __future__ import annotations

import dataclasses
import os

from vexm_bt.errors import VexmError


@dataclasses.dataclass(frozen=True)
class Limit:
    env: str  # the environment variable that sets it
    default: int
    ceiling: int  # past this Python's own stack or memory would fail before the limit does

    def value(self) -> int:
        raw = os.environ.get(self.env)
        if raw is None or not raw.strip():
            return self.default
        try:
            value = int(raw)
        except ValueError:
            value = 0
        if not 1 <= value <= self.ceiling:
            raise VexmError(f"{self.env}={raw!r} is not a whole number from 1 to {self.ceiling}",
                            fix=f"unset it for the default, {self.default}, or give e.g. {self.env}={self.default * 2}")
        return value

    def fix(self, value: int) -> str:
        """How to go past this limit, for the end of an error line."""
        if value >= self.ceiling:
            return f"{self.env} is at its ceiling, {self.ceiling}: the input itself must shrink"
        return f"raise the limit: {self.env}={min(value * 4, self.ceiling)}"


FILE_BYTES = Limit("VEXM_MAX_FILE_BYTES", 2_000_000, 1 << 30)
# Counted with every alias expanded and across includes: what the tree builder would walk.
YAML_NODES = Limit("VEXM_MAX_YAML_NODES", 20_000, 10_000_000)
# Behaviours nested in behaviours; YAML may nest YAML_LEVELS_PER_BEHAVIOUR times as deep. The
# ceiling keeps the recursive tree builder and py_trees inside Python's default stack.
DEPTH = Limit("VEXM_MAX_DEPTH", 64, 150)
YAML_LEVELS_PER_BEHAVIOUR = 4
