"""Two rules of the simulator's physics: what a closing hand takes (vexm_bt/sim/lab.py Lab.graspable: an item whose
grasp point is near the hand's, or one whose surface the hand's grasp point is in or next to, a long thing held off
its middle), and that items do not rest in or under the floor (vexm_bt/sim/scene.py Scene.settle: one let go partly
through it is lifted out, one through it whole is put back on it)."""

from __future__ import annotations

import math

import numpy as np
import pytest

pytest.importorskip("pybullet")

from vexm_bt.sim.lab import GRASP_REACH, GRIP_SURFACE  # noqa: E402
from vexm_bt.sim.scene import FLOOR_SINK  # noqa: E402
from vexm_bt.worlds.sim import SimConfig, SimWorld  # noqa: E402


@pytest.fixture(scope="module")
def lab():
    world = SimWorld(SimConfig(seed=3, checks="oracle", search="scan"))
    yield world.lab
    world.close()


def _hand_at(lab, monkeypatch, point) -> str | None:
    monkeypatch.setattr(lab.scene.robot, "tcp", lambda: np.asarray(point, dtype=float))
    return lab.graspable()


def test_a_hand_closed_on_a_hammers_end_takes_it_and_one_beside_its_end_does_not(lab, monkeypatch):
    scene = lab.scene
    # the hammer lying on the floor in the open, along x, away from everything else
    others = [scene.item_pose(n)[0] for n in scene.items if n != "hammer"]
    scene.put("hammer", 0.0, -0.4, 0.0, 0.0)
    lo, hi = scene.aabb("hammer")
    assert all(np.linalg.norm(p[:2] - (lo[:2] + hi[:2]) / 2) > 0.5 for p in others)
    middle = lab.grasp_point("hammer", False)
    assert _hand_at(lab, monkeypatch, middle) == "hammer"  # at its grasp point
    long_axis = int(np.argmax(hi[:2] - lo[:2]))
    assert hi[long_axis] - lo[long_axis] > 2.5 * GRASP_REACH  # long enough to hold off its middle
    # along the long axis at mid height, the points inside the hammer yet far from its grasp point: its ends
    z = (lo[2] + hi[2]) / 2
    ends = []
    for t in np.linspace(lo[long_axis], hi[long_axis], 41):
        point = np.array([middle[0], middle[1], z])
        point[long_axis] = t
        if np.linalg.norm(point - middle) > GRASP_REACH + 0.01 and scene.surface_distance("hammer", point) < 0:
            ends.append(point)
    assert ends, "no part of the hammer lies away from its middle"
    assert all(_hand_at(lab, monkeypatch, p) == "hammer" for p in ends)
    # beyond its end, with nothing between the fingers
    beyond = np.array([middle[0], middle[1], z])
    beyond[long_axis] = hi[long_axis] + 2 * GRIP_SURFACE + 0.01
    assert scene.surface_distance("hammer", beyond) > GRIP_SURFACE
    assert _hand_at(lab, monkeypatch, beyond) is None
    # in the air well above it
    assert _hand_at(lab, monkeypatch, middle + np.array([0.0, 0.0, 0.1])) is None


def test_surface_distance_is_negative_inside_and_grows_outside(lab):
    scene = lab.scene
    lo, hi = scene.aabb("cup")
    centre = (lo + hi) / 2
    assert scene.surface_distance("cup", centre + np.array([0.0, 0.0, (hi[2] - lo[2]) / 4])) <= 0.005
    near = scene.surface_distance("cup", centre + np.array([(hi[0] - lo[0]) / 2 + 0.02, 0.0, 0.0]))
    far = scene.surface_distance("cup", centre + np.array([(hi[0] - lo[0]) / 2 + 0.1, 0.0, 0.0]))
    assert 0.0 < near < far
    assert scene.surface_distance("cup", centre + np.array([5.0, 0.0, 0.0])) == float("inf")  # beyond the query


# ---------------------------------------------------------------- the floor


def _let_go_at(scene, item: str, xyz, tilt: float) -> None:
    pb, body = scene.pb, scene.items[item]
    scene.detach(item)
    pb.resetBasePositionAndOrientation(body, xyz, pb.getQuaternionFromEuler((0.0, tilt, 0.0)))
    pb.resetBaseVelocity(body, (0, 0, 0), (0, 0, 0))
    scene.unsettled.add(item)
    scene.rest.pop(item, None)
    scene.settle(400)


@pytest.mark.parametrize("depth", [0.06, 0.6])
def test_an_item_let_go_in_or_under_the_floor_comes_to_rest_on_it(lab, depth):
    scene = lab.scene
    # in the open, away from the furniture: the hammer tilted with its lower end through the floor, or wholly under it
    _let_go_at(scene, "hammer", (0.0, -0.4, -depth), math.radians(50))
    lo, hi = scene.aabb("hammer")
    assert lo[2] >= -FLOOR_SINK and hi[2] > 0.0
    assert np.hypot(*((lo[:2] + hi[:2]) / 2 - np.array([0.0, -0.4]))) < 0.3  # where it went in


def test_an_item_resting_on_the_floor_is_left_where_it_lies(lab):
    scene = lab.scene
    _let_go_at(scene, "cup", (0.5, -0.4, 0.1), 0.0)
    before = scene.item_pose("cup")[0]
    scene.unsettled.add("cup")
    scene.settle(100)
    after = scene.item_pose("cup")[0]
    assert np.allclose(before, after, atol=0.01)
    assert scene.aabb("cup")[0][2] >= -FLOOR_SINK
