"""What a check is about, to look at: the robot's own hand, an item, a landmark or the person.

Shared by the vision checks (which turn the head there) and the task-view dataset (which renders
the same views for training); nothing here needs the simulator or the models.
"""

from __future__ import annotations

from collections.abc import Collection, Sequence

from vexm_bt.atoms import Atom

LANDMARKS = ("table", "shelf", "chair", "toolbox", "door", "tvmonitor", "floor", "person")


def about_own_hand(atoms: Sequence[Atom]) -> bool:
    return any("robothand" in a.args or (a.predicate in ("holding", "free") and a.args[0] == "robot") for a in atoms)


def focus_of(atoms: Sequence[Atom], seen: Collection[str] = ()) -> str | None:
    """What a check is about, to look at: the robot's own hand; else an item it names that the stream has seen
    (names in ``seen``); else the first landmark it names (the person for the person's hand); else an item
    it names (the caller then looks for where the item was last seen or what it stands on)."""
    if about_own_hand(atoms):
        return "robothand"
    items = [n for a in atoms for n in a.args if n not in LANDMARKS and n not in ("robot", "hand", "robothand")]
    for name in items:
        if name in seen:
            return name
    for atom in atoms:
        for name in reversed(atom.args):
            name = "person" if name == "hand" else name
            if name in LANDMARKS:
                return name
    return items[0] if items else None


def support_of(item: str, atoms: Sequence[Atom]) -> str | None:
    """The landmark a check's own atoms put ``item`` on or in (where to look for it when it was not seen yet)."""
    for atom in atoms:
        if atom.predicate in ("on", "inside") and atom.args[0] == item and atom.args[1] in LANDMARKS:
            return atom.args[1]
    return None
