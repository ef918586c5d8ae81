"""Policies to compare the learned one against: uniform random, and a systematic scan.

Both speak the agent's ``act(observation, state, info) -> action, state``. The scan is
the scripted search a robot does without learning: sweep the head over the front half at
two tilts, then turn round in place and sweep again. It reads the head's angles from
``info`` as a real scripted controller reads its PTU's encoders.
"""

from __future__ import annotations

import math

import numpy as np

from vexm_bt.search.env import ACTIONS

LOOK_LEFT, LOOK_RIGHT, LOOK_UP, LOOK_DOWN, FORWARD, BACKWARD, TURN_LEFT, TURN_RIGHT = range(len(ACTIONS))

ROWS = (
    math.radians(-45),
    math.radians(-10),
)  # two tilt rows: 45-degree views overlapping by 15 degrees, the lower near the PTU limit
SWEEP = math.radians(60)  # pan either side: with the 58-degree view, the whole front half


class RandomPolicy:
    """Uniformly random actions, seeded."""

    def __init__(self, seed: int = 0):
        self.rng = np.random.default_rng(seed)

    def initial_state(self) -> None:
        return None

    def act(self, observation, state=None, info: dict | None = None) -> tuple[int, None]:
        return int(self.rng.integers(len(ACTIONS))), None


class ScanPolicy:
    """Pan-tilt sweep of the front half at two tilts, then turn 180 degrees in place, and again."""

    def initial_state(self) -> dict:
        return {"plan": None, "k": 0, "turns": 0}

    def act(self, observation, state: dict | None = None, info: dict | None = None) -> tuple[int, dict]:
        state = dict(state or self.initial_state())
        pan, tilt = (info or {}).get("head", (0.0, ROWS[0]))
        if state["plan"] is None:
            # start on the row nearer the head's tilt, so the first views cost no tilting
            near = 0 if abs(tilt - ROWS[0]) <= abs(tilt - ROWS[1]) else 1
            state["plan"] = [
                ("row", ROWS[near]),
                ("pan", SWEEP),
                ("pan", -SWEEP),
                ("row", ROWS[1 - near]),
                ("pan", SWEEP),
                ("pan", 0.0),
                ("turn", 4),
            ]
        for _ in range(len(state["plan"]) + 1):
            kind, goal = state["plan"][state["k"]]
            if kind == "row" and abs(tilt - goal) > math.radians(7.5):
                return (LOOK_UP if goal > tilt else LOOK_DOWN), state
            if kind == "pan" and abs(pan - goal) > math.radians(15):
                return (LOOK_LEFT if goal > pan else LOOK_RIGHT), state
            if kind == "turn" and state["turns"] < goal:
                state["turns"] += 1
                return TURN_LEFT, state
            state["k"] = (state["k"] + 1) % len(state["plan"])
            if state["k"] == 0:
                state["turns"] = 0
        return TURN_LEFT, state
