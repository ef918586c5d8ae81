"""Where the vision checks place an item they see (vexm_bt/worlds/sim_vision.py, VisionChecks._remember): from its
points, or from its box where those are the surface behind it (nearer than the depth sensor reads, or the
segmentation settled on the background). Rendered in the simulator, models as committed; the truth is where the
simulator's closing fingers take the item (Lab.grasp_point)."""

from __future__ import annotations

import numpy as np
import pytest

pytest.importorskip("pybullet")

from vexm_bt.sim.lab import GRASP_REACH  # noqa: E402
from vexm_bt.worlds.sim import SimConfig, SimWorld  # noqa: E402


@pytest.mark.parametrize(("seed", "item", "where", "front"), [
    (4, "cup", "table", False),  # at the table's front edge, 0.75 m from the camera: no depth on it
    (3, "hammer", "shelf", True),  # at the shelf's edge
    (1, "cup", "table", False),  # read in depth: placed from its points, as before
    # lengthwise across the view: its points lean to the head the segmentation kept, its box spans it all
    (44, "hammer", "table", False),
])
def test_an_item_at_the_approach_is_placed_where_the_fingers_take_it(seed, item, where, front):
    world = SimWorld(SimConfig(seed=seed, checks="vision"))
    try:
        lab = world.lab
        lab.scene.robot.set_pose(*lab.scene.layout.props[where].approach_pose())
        lab.scene.sync()
        checks = world.vision
        checks._turn_to(np.asarray(lab.look_point(where)))
        assert checks.target_probability(item) >= 0.5
        grip = lab.grasp_point(item, front)
        # the simulator's closing fingers take what lies within GRASP_REACH of where they close
        assert float(np.linalg.norm(checks.centres[item] - grip)) < GRASP_REACH, (checks.centres[item], grip)
    finally:
        world.close()


@pytest.mark.parametrize(("seed", "stance", "reaim"), [
    # the sensor's least range bounds the depth along the optical axis, not the straight line: a cup at the left
    # edge of the picture, its front 0.865 m from the camera but 0.77 m deep, read no depth, and its points were
    # the table top behind it; placed by them, 13 cm beyond its middle, the grasp closed on nothing ten times
    (9807, (-0.45, 0.18, 1.49), False),
    # re-aimed at it, half its points were the table top round its foot: placed by them it lay 6 cm beyond
    (9807, (-0.45, 0.18, 1.49), True),
    (9817, (-0.19, 0.12, 1.6), True),
])
def test_a_cup_seen_from_beside_the_table_is_placed_where_the_fingers_take_it(seed, stance, reaim):
    """Stances a base fault left the robot at in bring episodes of the lab in-process (--world sim-robot)."""
    from vexm_bt.trees import load_tree

    loaded = load_tree("trees/bring_object.yaml", {"object": "cup", "source": "table"})
    world = SimWorld(SimConfig(seed=seed, checks="vision"), set(loaded.session.initial_state))
    try:
        lab = world.lab
        lab.scene.robot.set_pose(*stance)
        lab.scene.sync()
        checks = world.vision
        checks._turn_to(np.asarray(lab.look_point("table")))
        assert checks.target_probability("cup") >= 0.5
        if reaim:
            checks._turn_to(checks.seen["cup"])  # as a grasp's post-check re-aims at it
            assert checks.target_probability("cup") >= 0.5
        grip = lab.grasp_point("cup", False)
        assert float(np.linalg.norm(checks.centres["cup"] - grip)) < GRASP_REACH, (checks.centres["cup"], grip)
    finally:
        world.close()
