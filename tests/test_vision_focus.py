"""Where a vision check looks (vexm_bt/worlds/sim_vision.py): the atom's own hand, item, support or landmark."""

from __future__ import annotations

import pytest

pytest.importorskip("pybullet")

from vexm_bt.atoms import Atom  # noqa: E402
from vexm_bt.worlds.sim_vision import focus_of, support_of  # noqa: E402


def test_own_hand_first():
    assert focus_of([Atom("holding", ("robot", "cup"))]) == "robothand"
    assert focus_of([Atom("free", ("robot", "robothand"))]) == "robothand"


def test_an_item_seen_before_is_looked_at_where_it_was_seen():
    assert focus_of([Atom("on", ("cup", "table"))], seen={"cup"}) == "cup"
    assert focus_of([Atom("found", ("robot", "spanner"))], seen={"spanner", "cup"}) == "spanner"


def test_an_unseen_item_falls_back_to_its_landmark_or_itself():
    assert focus_of([Atom("on", ("cup", "table"))]) == "table"
    assert focus_of([Atom("closeto", ("robothand", "hand"))]) == "robothand"
    # found(robot, item) has a focus even when the item was never seen: the item itself (its support is looked up)
    assert focus_of([Atom("found", ("robot", "hammer"))]) == "hammer"
    assert focus_of([Atom("found", ("robot", "table"))]) == "table"


def test_support_of_reads_the_checks_own_atoms():
    atoms = [Atom("found", ("robot", "cup")), Atom("on", ("cup", "shelf")), Atom("inside", ("hammer", "toolbox"))]
    assert support_of("cup", atoms) == "shelf"
    assert support_of("hammer", atoms) == "toolbox"
    assert support_of("spanner", atoms) is None
