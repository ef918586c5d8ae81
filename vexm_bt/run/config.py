"""The typed configuration of one run: what ``vexm run`` parses, and what an experiment or the
task-view recorder builds directly (no command line rebuilt and parsed again)."""

from __future__ import annotations

import dataclasses
from typing import Any

from vexm_bt.errors import VexmError

BUFFER = 3  # frames per channel of the visual stream where a run does not say (vision.stream.DEFAULT_BUFFER; that module is not imported here: it loads the models' code)


@dataclasses.dataclass(frozen=True)
class RunConfig:
    """One run of a tree (or of a PDDL pair) in a world or on a robot; the defaults are ``vexm run``'s."""

    tree: str | None = None
    domain: str | None = None
    problem: str | None = None
    param: tuple[str, ...] = ()  # "K=V" each
    allow_include: tuple[str, ...] = ()  # folders a tree's includes may also read from
    world: str = "symbolic"  # or "sim"
    robot: str | None = None  # a robot YAML file: run on its devices instead of in a world
    checks: str | None = None  # "vision" or "oracle"; None: the world's default
    buffer: int | None = None  # frames per channel of the visual stream; None: BUFFER
    models: str | None = None  # folder of the visual stream's models; None: models/
    faults: str = ""  # e.g. "noop:0.3,flip:0.3"
    seed: int = 0
    log: str | None = None  # the run folder; None: runs/<tree>-<time>-s<seed>
    rate: float = 20.0  # ticks a second, 0 as fast as possible
    max_ticks: int = 100_000
    retries: int = 10  # repairs of one plan in a row before it gives up
    search_steps: int = 30  # steps one visual search may take
    search: str | None = None  # "scan" or "policy"; None: the policy where ``policy`` is given, else the scan
    policy: str | None = None  # weights of the learned search; None: models/search_policy.pt
    planner: str | None = None  # "fast-downward" or "pyperplan"; None: the tree's, else Fast Downward
    plan_timeout: float | None = None  # seconds for reading the PDDL and for each plan; None: 30

    @property
    def frames(self) -> int:
        """Frames per channel of the visual stream."""
        return BUFFER if self.buffer is None else self.buffer

    def check_budgets(self) -> None:
        """One line for a budget out of range (the command line checks its own; a config built in code may not)."""
        if self.retries < 0 or self.search_steps < 1 or self.max_ticks < 1 or self.rate < 0:
            raise VexmError("--retries, --search-steps, --max-ticks and --rate must be positive", fix="e.g. --retries 10")

    @classmethod
    def from_args(cls, args: Any) -> RunConfig:
        """The config of parsed ``vexm run`` options (lists become tuples)."""
        values = {f.name: getattr(args, f.name) for f in dataclasses.fields(cls)}
        return cls(**{k: tuple(v) if isinstance(v, list) else v for k, v in values.items()})


DEFAULTS = RunConfig()
