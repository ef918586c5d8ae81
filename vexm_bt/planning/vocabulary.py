"""The lab's objects, named once: read from the lab domain's language file (``objects`` by domain type,
``openable``), which the planning session also checks against the domain's types.

Every part of the code that lists the lab's things takes them from here: the task classifier (names
and phrases), the detector's classes, the relations' roles, the simulator's truth and datasets, the
search scene. A new object is a line in ``domains/pddl/lab/language.yaml`` (and a body in the
simulator's props, and a retrained detector).
"""

from __future__ import annotations

import dataclasses
import functools
from pathlib import Path

from vexm_bt.errors import VexmError
from vexm_bt.planning.language import read_objects

LAB_LANGUAGE = Path(__file__).resolve().parents[2] / "domains" / "pddl" / "lab" / "language.yaml"
LANDMARK_TYPES = ("surface", "container", "fixture")  # the domain's landmark types that are things in the room
PLACE_PREDICATES = ("closeto", "infront")  # the lab language's relations of where the robot stands to a thing


@dataclasses.dataclass(frozen=True)
class Vocabulary:
    phrases: dict[str, dict[str, tuple[str, ...]]]  # type -> name -> the phrases that name it
    openable: tuple[str, ...]

    def of_type(self, kind: str) -> tuple[str, ...]:
        return tuple(self.phrases.get(kind, ()))

    @property
    def items(self) -> tuple[str, ...]:
        return self.of_type("item")

    @property
    def surfaces(self) -> tuple[str, ...]:
        return self.of_type("surface")

    @property
    def containers(self) -> tuple[str, ...]:
        return self.of_type("container")

    @property
    def landmarks(self) -> tuple[str, ...]:
        """The room's things that are not items: surfaces, containers, fixtures (the floor last: it is everywhere)."""
        names = [n for kind in LANDMARK_TYPES for n in self.of_type(kind)]
        return tuple(sorted(names, key=lambda n: n == "floor"))


@functools.cache
def lab() -> Vocabulary:
    """The lab's vocabulary (read once)."""
    if not LAB_LANGUAGE.is_file():
        raise VexmError("the lab's language file is missing", source=str(LAB_LANGUAGE),
                        fix="run from a checkout of the project (pip install -e .), which has domains/")
    phrases, openable = read_objects(LAB_LANGUAGE)
    if not phrases.get("item"):
        raise VexmError("the lab's language file names no items", source=str(LAB_LANGUAGE), fix="add objects: item: ...")
    return Vocabulary(phrases, openable)
