"""Rendering and ground truth: frame shapes, the depth sensor, and relations that match the 3-D layout."""

from __future__ import annotations

import math

import numpy as np
import pytest

pytest.importorskip("pybullet")

from vexm_bt.atoms import Atom  # noqa: E402
from vexm_bt.sim.drivers import SimCamera  # noqa: E402
from vexm_bt.sim.render import CameraModel  # noqa: E402
from vexm_bt.sim.scene import build_scene  # noqa: E402
from vexm_bt.sim.truth import Truth  # noqa: E402


@pytest.fixture
def scene():
    s = build_scene(11, [Atom("on", ("cup", "table")), Atom("on", ("hammer", "shelf")), Atom("closeto", ("robot", "table")),
                         Atom("infront", ("robot", "table"))])
    yield s
    s.close()


def look_at(scene, name: str) -> None:
    scene.robot.set_head(*scene.robot.head_angles_to(scene.centre(name)))
    scene.sync()


def test_frame_shape_depth_range_and_holes(scene):
    look_at(scene, "cup")
    frame = SimCamera(scene, seed=1).read()
    assert frame.rgb.shape == (240, 320, 3) and frame.rgb.dtype == np.uint8
    assert frame.depth.shape == (240, 320) and frame.depth.dtype == np.float32
    valid = frame.depth[frame.depth > 0]
    assert valid.size > 0.3 * frame.depth.size
    assert valid.min() >= 0.8 and valid.max() <= 3.5  # the Xtion reads nothing outside its range
    assert (frame.depth == 0).any()  # holes: out of range, dropouts, edges
    k = frame.intrinsics
    assert (k.width, k.height) == (320, 240)
    assert 2 * math.degrees(math.atan(k.width / 2 / k.fx)) == pytest.approx(58, abs=0.1)
    big = SimCamera(scene, CameraModel(width=640, height=480)).read()
    assert big.rgb.shape == (480, 640, 3) and big.depth.shape == (480, 640)


def test_depth_is_z_depth_of_the_true_geometry(scene):
    truth = Truth(scene)
    look_at(scene, "table")
    shot = truth.frame()
    mask = truth.mask("table")
    eye, fwd, _ = scene.robot.camera_pose()
    # the table top's nearest edge can be no nearer than the footprint distance from the eye
    assert shot.depth[mask].min() > scene.footprint("table").distance(eye[0], eye[1]) * 0.9
    assert np.all(np.isfinite(shot.depth))


def test_boxes_and_masks_of_what_is_in_view(scene):
    truth = Truth(scene)
    look_at(scene, "cup")
    assert "cup" in truth.visible() and truth.holds(Atom("found", ("robot", "cup")))
    x0, y0, x1, y1 = truth.boxes()["cup"]
    mask = truth.mask("cup")
    assert mask[y0:y1 + 1, x0:x1 + 1].sum() == mask.sum() == truth.pixel_counts()["cup"]
    # the shelf is behind the robot: the hammer on it is not in view
    assert not truth.holds(Atom("found", ("robot", "hammer")))


def test_relations_follow_the_layout(scene):
    truth = Truth(scene)
    holds = truth.holds
    assert holds(Atom("on", ("cup", "table"))) and not holds(Atom("on", ("cup", "floor")))
    assert holds(Atom("on", ("hammer", "shelf")))
    assert holds(Atom("closeto", ("robot", "table"))) and not holds(Atom("closeto", ("robot", "door")))
    assert holds(Atom("infront", ("robot", "table"))) and not holds(Atom("infront", ("robot", "shelf")))
    assert holds(Atom("under", ("chair", "table"))) and not holds(Atom("under", ("table", "chair")))
    assert holds(Atom("left", ("table", "shelf"))) and holds(Atom("right", ("shelf", "table")))
    assert holds(Atom("behind", ("tvmonitor", "table")))
    assert holds(Atom("empty", ("toolbox",))) and not holds(Atom("clear", ("toolbox",)))
    assert holds(Atom("free", ("robot", "robothand"))) and holds(Atom("free", ("person", "hand")))
    assert not holds(Atom("on", ("nosuchthing", "table"))) and not holds(Atom("nosuchpredicate", ("cup",)))


def test_relations_change_when_things_move(scene):
    truth = Truth(scene)
    body = scene.robot
    scene.drop("cup", body.x - 0.7, body.y, rng=np.random.default_rng(0))
    scene.settle(2400)
    assert truth.holds(Atom("on", ("cup", "floor"))) and not truth.holds(Atom("on", ("cup", "table")))
    box = scene.layout.props["toolbox"]
    scene.set_opening("toolbox", 1.0)
    rect, z0, _ = box.inner()
    scene.put("hammer", rect.cx, rect.cy, z0, rect.yaw)
    scene.settle(2400)
    assert truth.holds(Atom("clear", ("toolbox",))) and truth.holds(Atom("inside", ("hammer", "toolbox")))
    assert not truth.holds(Atom("empty", ("toolbox",))) and not truth.holds(Atom("on", ("hammer", "floor")))
    scene.attach("hammer", "robot")
    assert truth.holds(Atom("holding", ("robot", "hammer"))) and not truth.holds(Atom("inside", ("hammer", "toolbox")))
    assert truth.hand_states() == {"robothand": "holding", "hand": "empty"}


def test_hands_close_when_the_arm_reaches_the_person():
    scene = build_scene(4, [Atom("closeto", ("robot", "person"))])
    try:
        truth = Truth(scene)
        assert not truth.holds(Atom("closeto", ("robothand", "hand")))
        assert scene.reach_person_hand() < 0.25
        assert truth.holds(Atom("closeto", ("robothand", "hand")))
    finally:
        scene.close()


def test_an_item_lying_tilted_in_the_toolbox_is_inside_though_its_box_dips_below_the_insides_floor(scene, monkeypatch):
    """A hammer let fall into the toolbox rested tilted against its front wall, its bounding box from 1-2 cm below the
    inside's floor to 13 cm up, plainly inside in the camera's view (put-away 9843 in the robot world)."""
    from vexm_bt.sim.truth import REST_GAP

    box = scene.layout.props["toolbox"]
    scene.set_opening("toolbox", 1.0)
    rect, z0, z1 = box.inner()
    scene.put("hammer", rect.cx, rect.cy, z0, rect.yaw)
    scene.settle(2400)
    aabb = scene.aabb

    def tilted(lo_z: float, hi_z: float):
        def fake(name):
            if name != "hammer":
                return aabb(name)
            return np.array([rect.cx - 0.17, rect.cy - 0.08, lo_z]), np.array([rect.cx + 0.17, rect.cy + 0.08, hi_z])
        return fake

    monkeypatch.setattr(scene, "aabb", tilted(z0 - REST_GAP - 0.02, 0.134))
    truth = Truth(scene)
    assert truth.holds(Atom("inside", ("hammer", "toolbox"))) and not truth.holds(Atom("on", ("hammer", "floor")))
    monkeypatch.setattr(scene, "aabb", tilted(z1 + 0.05, z1 + 0.15))  # above the box (as if carried over it)
    assert not Truth(scene).holds(Atom("inside", ("hammer", "toolbox")))
