"""What the tree's behaviours share at run time: world, belief, planner, log, budgets, counters and what the
terminal view shows. The run's faults are only logged here; their fate is read from the log
(:func:`vexm_bt.fault_tally.score_faults`)."""

from __future__ import annotations

import dataclasses
from collections import Counter
from collections.abc import Iterable
from typing import Any

from vexm_bt.atoms import Atom, Literal
from vexm_bt.fault_tally import log_faults
from vexm_bt.planning.session import PlanningSession
from vexm_bt.runlog import RunLog
from vexm_bt.worlds.base import World


@dataclasses.dataclass
class Budgets:
    """Bounds on recovery; the retry counter resets when an action succeeds."""

    search_steps: int = 30  # egocentric steps one visual search may take
    retries: int = 10  # repairs of one plan in a row before it gives up
    threshold: float = 0.5  # an atom holds when its probability is at least this


@dataclasses.dataclass
class ViewState:
    """What the terminal view shows of the run now: the step acting, the last check and its monitor row, a search."""

    step: str | None = None
    check: dict[str, Any] | None = None
    T_row: Any = None  # the monitor's transition row of the last check (numpy)
    search: dict[str, Any] | None = None  # while one runs


class Runtime:
    """Passed to every behaviour's ``setup(runtime=...)``; a tree never needs it to be built."""

    def __init__(self, session: PlanningSession, world: World, log: RunLog, budgets: Budgets | None = None):
        self.session, self.world, self.log = session, world, log
        self.budgets = budgets or Budgets()
        self.belief: set[Atom] = set(session.initial_state)
        self.stats: Counter[str] = Counter()  # what the run did: checks, actions, searches, replans
        self.perceived: dict[str, dict[Atom, float]] = {}  # last search result per target
        self.view = ViewState()

    # ------------------------------------------------------------ belief

    def apply_literals(self, effects: Iterable[Literal]) -> None:
        """Make each literal true in the belief (bookkeeping effects, or atoms a check saw)."""
        belief = self.belief
        for e in effects:
            if e.positive:
                belief.add(e.atom)
            else:
                belief.discard(e.atom)

    def collect_faults(self, plan_id: int) -> None:
        """Log what the world injected during the last action."""
        log_faults(self.log, self.world.drain_faults(), plan_id)
