"""What the tree's behaviours share at run time: world, belief, planner, log, budgets, counters."""

from __future__ import annotations

import dataclasses
from collections import Counter
from collections.abc import Iterable
from typing import Any

from vexm_bt.atoms import Atom, Literal
from vexm_bt.planning.session import PlanningSession
from vexm_bt.runlog import RunLog
from vexm_bt.worlds.base import World


@dataclasses.dataclass
class Budgets:
    """Bounds on recovery; the retry counter resets when an action succeeds."""

    search_steps: int = 30  # egocentric steps one visual search may take
    retries: int = 10  # repairs of one plan in a row before it gives up
    threshold: float = 0.5  # an atom holds when its probability is at least this


class Runtime:
    """Passed to every behaviour's ``setup(runtime=...)``; a tree never needs it to be built."""

    def __init__(self, session: PlanningSession, world: World, log: RunLog, budgets: Budgets | None = None):
        self.session, self.world, self.log = session, world, log
        self.budgets = budgets or Budgets()
        self.belief: set[Atom] = set(session.initial_state)
        self.stats: Counter[str] = Counter()
        self.faults: list[dict[str, Any]] = []  # every effective injected fault, with its fate
        self.perceived: dict[str, dict[Atom, float]] = {}  # last search result per target
        self.current: dict[str, Any] = {}  # what the terminal view shows: step, last check

    # ------------------------------------------------------------ belief

    def apply_literals(self, effects: Iterable[Literal]) -> None:
        """Make each literal true in the belief (bookkeeping effects, or atoms a check saw)."""
        belief = self.belief
        for e in effects:
            if e.positive:
                belief.add(e.atom)
            else:
                belief.discard(e.atom)

    # ------------------------------------------------------------ faults

    def collect_faults(self, plan_id: int) -> None:
        """Log what the world injected during the last action."""
        for record in self.world.drain_faults():
            # every fault logged gets its own id, with effect or without
            fault_id = len(self.faults) + self.stats["faults_without_effect"]
            entry = {"id": fault_id, **record.to_json(), "plan": plan_id, "detected": False, "recovered": False}
            self.log.event("fault", **entry)
            if record.effective:
                self.faults.append(entry)
            else:
                self.stats["faults_without_effect"] += 1

    def note_detection(self) -> list[int]:
        """A check failed: every fault not yet detected counts as detected by it."""
        hit = [f["id"] for f in self.faults if not f["detected"]]
        for f in self.faults:
            f["detected"] = True
        if not hit:
            self.stats["false_alarms"] += 1
        return hit

    def note_plan_success(self, plan_id: int) -> None:
        for f in self.faults:
            if f["plan"] == plan_id and f["detected"] and not f["recovered"]:
                f["recovered"] = True
                self.log.event("recovered", fault=f["id"], step=f["step"])
