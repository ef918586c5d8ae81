"""The executive: tick the tree at a fixed rate until it succeeds or fails (Algorithm 1's loop)."""

from __future__ import annotations

import dataclasses
import time
from collections.abc import Callable

import py_trees
from py_trees.common import Status

from vexm_bt.runtime import Runtime


@dataclasses.dataclass
class RunResult:
    success: bool
    status: str
    ticks: int
    wall_s: float
    interrupted: bool = False
    reason: str = ""  # why a run stopped early (a device lost, a signal)


class Executive:
    """Owns the tick loop; the view (if any) is told after every tick."""

    def __init__(
        self,
        root: py_trees.behaviour.Behaviour,
        runtime: Runtime,
        rate_hz: float = 20.0,
        max_ticks: int = 100_000,
        on_tick: Callable[[Executive], None] | None = None,
        guard: Callable[[], str | None] | None = None,
    ):
        self.root, self.runtime = root, runtime
        self.guard = guard  # after each tick: a reason to stop now (a lost device), or None
        self.period = 1.0 / rate_hz if rate_hz > 0 else 0.0
        self.max_ticks, self.on_tick = max_ticks, on_tick
        self.ticks = 0

    def setup(self) -> None:
        for node in self.root.iterate():
            node.setup(runtime=self.runtime)

    def tick(self) -> Status:
        self.runtime.log.tick = self.ticks + 1  # the events this tick writes carry its number (vexm replay's tick)
        self.root.tick_once()
        self.ticks += 1
        return self.root.status

    def run(self) -> RunResult:
        """Tick until done; Ctrl-C stops every running action and still returns a result."""
        log = self.runtime.log
        start = time.perf_counter()
        next_tick = start
        interrupted = False
        lost = ""
        status = Status.INVALID
        try:
            while self.ticks < self.max_ticks:
                status = self.tick()
                if self.on_tick is not None:
                    self.on_tick(self)
                if status in (Status.SUCCESS, Status.FAILURE):
                    break
                if self.guard is not None and (lost := self.guard() or ""):
                    break
                if self.period:
                    next_tick += self.period
                    delay = next_tick - time.perf_counter()
                    if delay > 0:
                        time.sleep(delay)  # the rate is kept here, never inside a behaviour
                    else:
                        next_tick = time.perf_counter()
        except KeyboardInterrupt:
            interrupted = True
        finally:
            if interrupted or lost:
                # Ctrl-C can land in a behaviour's first update(), after initialise() started its
                # goal but before py_trees marked it RUNNING; Composite.stop() skips such a node.
                for node in self.root.iterate():
                    node.stop(Status.INVALID)  # terminate() cancels every running action's goal
            elif self.root.status is Status.RUNNING:
                self.root.stop(Status.INVALID)
        wall = time.perf_counter() - start
        if interrupted:
            state = "interrupted"
        elif lost:
            state = "device lost"
        elif status is Status.SUCCESS:
            state = "success"
        elif status is Status.FAILURE:
            state = "failure"
        else:
            state = "tick limit"
        log.event("task_end", status=state, ticks=self.ticks, wall_s=round(wall, 3), **({"reason": lost} if lost else {}))
        return RunResult(status is Status.SUCCESS and not interrupted and not lost, state, self.ticks, wall, interrupted, lost)
