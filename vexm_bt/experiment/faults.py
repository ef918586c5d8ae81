"""The experiment's reading of ``--faults kind:P``: kind hits a share P of the episodes, once each.

``vexm run --faults kind:P`` draws a fault at every action the kind can hit with probability P.
Over an experiment the protocol is "faults in 30% of the episodes", so here P is a share of
episodes: for each kind, exactly round(P * N) of the N episodes are chosen (a seeded
permutation, the same for the same seeds and N), and in a chosen episode the kind is armed:
it fires at the first action it can hit, then never again. A kind no action of the task can
hit (lid_stuck in the bring task) stays armed and is never injected; the summary counts only
faults that happened.
"""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np

from vexm_bt.sim.faults import KINDS, FaultInjector, parse_faults

DEFAULT_SHARE = 0.3
DEFAULT_SPEC = ",".join(f"{kind}:{DEFAULT_SHARE}" for kind in KINDS)


def parse_shares(spec: str | None) -> dict[str, float]:
    """``kind:P,...`` -> {kind: P}, validated against the simulator's kinds; None means the default mix."""
    return parse_faults(DEFAULT_SPEC if spec is None else spec)


def spec_text(shares: dict[str, float]) -> str:
    """The canonical spec string (kinds in the given order): what the configuration records."""
    return ",".join(f"{kind}:{p:g}" for kind, p in shares.items()) or "none"


def armed_kinds(shares: dict[str, float], episodes: int, seed: int) -> list[list[str]]:
    """For each episode, the kinds armed in it (in spec order)."""
    out: list[list[str]] = [[] for _ in range(episodes)]
    for j, (kind, p) in enumerate(shares.items()):
        count = int(round(p * episodes))
        chosen = np.random.default_rng([seed, j]).permutation(episodes)[:count]
        for i in sorted(chosen.tolist()):
            out[i].append(kind)  # kinds are visited in spec order, so each list is too
    return out


class OnceInjector(FaultInjector):
    """Each armed kind fires at the first action it can hit, then is disarmed."""

    def __init__(self, kinds: Sequence[str]):
        super().__init__(",".join(f"{k}:1" for k in kinds))

    def draw(self, action: str, args: Sequence[str]) -> str | None:
        kind = super().draw(action, args)
        if kind is not None:
            del self.probabilities[kind]
        return kind


def arm(world, kinds: Sequence[str]) -> None:
    """Replace the fault draws of ``world`` (the sim world's per action, or the in-process robot's device-level
    faults: vexm_bt.serve.faults.ServedFaults) with the episode's armed kinds."""
    if not hasattr(world, "injector"):
        raise TypeError(f"{type(world).__name__} has no fault injector to arm")  # the experiment runs simulated labs only
    world.injector = OnceInjector(kinds)
