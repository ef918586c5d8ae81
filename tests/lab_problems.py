"""The lab problems' initial atoms, read straight from the PDDL text (no planner needed): shared by the sim tests."""

from __future__ import annotations

import re
from pathlib import Path

from vexm_bt.atoms import Atom, parse_literal

PROBLEMS = Path(__file__).resolve().parents[1] / "domains" / "pddl" / "lab" / "problems"


def init_of(problem: str) -> list[Atom]:
    text = (PROBLEMS / f"{problem}.pddl").read_text()
    block = text[text.index("(:init") + len("(:init"): text.index("(:goal")]
    return [parse_literal(m).atom for m in re.findall(r"\([a-z-]+(?: [a-z-]+)+\)", block)]
