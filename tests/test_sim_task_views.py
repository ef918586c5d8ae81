"""Task views: what a lab task's checks look at is recorded, annotated as the scene was when it was taken."""

from __future__ import annotations

import numpy as np
import pytest

pytest.importorskip("pybullet")

from tests.lab_problems import init_of  # noqa: E402
from vexm_bt.atoms import Atom  # noqa: E402
from vexm_bt.dataset.task_views import CheckViewRecorder  # noqa: E402
from vexm_bt.worlds.sim import SimConfig, SimWorld  # noqa: E402


def _names(view) -> set[str]:
    return {name for name, *_ in view.annotated()}


def test_a_check_is_recorded_in_its_view_and_in_a_view_of_what_it_is_about():
    world = SimWorld(SimConfig(seed=3, checks="oracle"), init_of("bring-cup-table"))
    try:
        recorder = CheckViewRecorder(world, np.random.default_rng(0))
        world.look_observers.append(recorder)
        head = world.scene.robot.head()
        atoms = [Atom("free", ("robot", "robothand")), Atom("on", ("cup", "table"))]
        world.sense(atoms)
        # the view the check reads first, then one of the hand and one of the cup, the head turned back
        assert len(recorder.views) == 3
        assert world.scene.robot.head() == pytest.approx(head)
        assert any("robothand" in _names(v) for v in recorder.views[1:])
        assert any("cup" in _names(v) for v in recorder.views[1:])
        # each view carries its truth as it was: the free hand is labelled so in the hand's view
        hand_view = next(v for v in recorder.views if "robothand" in _names(v))
        assert (Atom("free", ("robot", "robothand")), True) in hand_view.labelled_atoms()
        states = {state for name, cat, state, *_ in hand_view.annotated() if name == "robothand"}
        assert states == {"empty"}
        # the same check again in the same state adds only the re-aimed views, not a copy of the first
        world.sense(atoms)
        assert len(recorder.views) == 5
        # the frozen views keep their pixels when the scene moves on
        before = recorder.views[0].rgb.copy()
        world.scene.robot.set_head(1.0, -0.3)
        world.scene.touch()
        assert np.array_equal(recorder.views[0].rgb, before)
    finally:
        world.close()
