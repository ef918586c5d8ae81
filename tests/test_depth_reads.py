"""The checks' depth reads against the map, on frames rendered in the lab: a lid open or closed
(vexm_bt/robot/opening_read.py), something lying in a container's inside (map_reads.lying_inside), the item let go
seen in the inside by its box's centre where its segmentation kept no pixel, and an item seen lying on the floor put
on it by a repair whether the floor was detected or not (vexm_bt/worlds/sim_vision.py)."""

from __future__ import annotations

import contextlib
import math
from types import SimpleNamespace

import numpy as np
import pytest

pytest.importorskip("pybullet")

from vexm_bt.atoms import Atom  # noqa: E402
from vexm_bt.robot.map_reads import base_points, empty_probability, lying_inside  # noqa: E402
from vexm_bt.robot.opening_read import open_probability  # noqa: E402
from vexm_bt.vision.geometry import ObjectGeometry  # noqa: E402
from vexm_bt.vision.perception import PerceivedObject, Perception  # noqa: E402
from vexm_bt.vision.segment import Segment  # noqa: E402
from vexm_bt.worlds.check_rig import SimCheckRig  # noqa: E402
from vexm_bt.worlds.sim import SimConfig, SimWorld  # noqa: E402
from vexm_bt.worlds.sim_vision import DEPTH_RANGE, ITEMS, LYING_P, VisionChecks, _seen_in  # noqa: E402


@pytest.fixture(scope="module")
def world():
    world = SimWorld(SimConfig(seed=3, checks="oracle", search="scan"))
    yield world
    world.close()


def _stand_and_look(lab, prop_name: str, back: float = 0.0) -> None:
    """The robot at the prop's approach pose (``back`` metres behind it), the head on the prop's look point."""
    x, y, yaw = lab.scene.layout.props[prop_name].approach_pose()
    robot = lab.scene.robot
    robot.set_pose(x - back * math.cos(yaw), y - back * math.sin(yaw), yaw)
    lim = lab.rig.head.limits
    pan, tilt = robot.head_angles_to(lab.scene.layout.props[prop_name].look_point())
    robot.set_head(float(np.clip(pan, lim.pan_min, lim.pan_max)), float(np.clip(tilt, lim.tilt_min, lim.tilt_max)))


def _frame(lab):
    shot = lab.rig.camera.read()
    odo = lab.rig.base.odometry()
    return shot.depth, VisionChecks(SimCheckRig(lab), stream=None)._pose(), (odo.x, odo.y, odo.theta)


@pytest.mark.parametrize("prop_name, back", [("toolbox", 0.0), ("toolbox", 0.3), ("door", 0.0)])
def test_the_depth_tells_an_open_lid_or_door_from_a_closed_one(world, prop_name, back):
    lab = world.lab
    prop = lab.scene.layout.props[prop_name]
    closed, half = prop.lid_samples(0.0)
    opened, _ = prop.lid_samples(1.0)
    _stand_and_look(lab, prop_name, back)
    was = lab.scene.opening(prop_name)
    try:
        readings = {}
        for fraction in (0.0, 1.0):
            lab.scene.set_opening(prop_name, fraction)
            readings[fraction] = open_probability(opened, closed, half, *_frame(lab), DEPTH_RANGE)
    finally:
        lab.scene.set_opening(prop_name, was)
    assert readings[0.0] is not None and readings[0.0] < 0.2, readings
    assert readings[1.0] is not None and readings[1.0] > 0.8, readings


def test_a_panel_out_of_view_says_nothing(world):
    lab = world.lab
    prop = lab.scene.layout.props["toolbox"]
    closed, half = prop.lid_samples(0.0)
    opened, _ = prop.lid_samples(1.0)
    _stand_and_look(lab, "toolbox")
    lab.scene.robot.set_head(lab.rig.head.limits.pan_max, 0.0)  # turned away
    assert open_probability(opened, closed, half, *_frame(lab), DEPTH_RANGE) is None


def test_the_lid_samples_follow_the_hinge():
    from vexm_bt.sim.scene import build_scene

    scene = build_scene(5)
    prop = scene.layout.props["toolbox"]
    for fraction in (0.0, 0.5, 1.0):
        scene.set_opening("toolbox", fraction)
        state = scene.pb.getLinkState(prop.body, prop.spec.joint)
        rot = np.array(scene.pb.getMatrixFromQuaternion(state[5])).reshape(3, 3)
        link = prop.spec.links[prop.spec.joint]
        centre = np.array(state[4]) + rot @ np.array(link.parts[0].pos)  # the lid's panel, where pybullet has it
        samples, half = prop.lid_samples(fraction)
        assert np.allclose(samples.mean(axis=0), centre, atol=1e-3) and half == pytest.approx(0.01)
    assert prop.lid_samples(0.0)[0][:, 2].max() < prop.spec.height + 0.02 < prop.lid_samples(1.0)[0][:, 2].max()
    assert len(scene.layout.props["table"].lid_samples(0.0)[0]) == 0


@contextlib.contextmanager
def _at_the_open_toolbox(lab):
    """The robot looking into the toolbox, its lid open; ``drop_in()`` lays an item on the inside's floor and
    ``take_out()`` puts it back; the lid and the item are as they were afterwards."""
    scene = lab.scene
    rect, z0, z1 = scene.layout.props["toolbox"].inner()
    _stand_and_look(lab, "toolbox")
    was = scene.opening("toolbox")
    item = next(iter(scene.items))
    body = scene.items[item]
    start = scene.pb.getBasePositionAndOrientation(body)

    def drop_in():
        scene.pb.resetBasePositionAndOrientation(body, (rect.cx, rect.cy, z0 + 0.05), (0, 0, 0, 1))
        for _ in range(120):
            scene.pb.stepSimulation()

    try:
        scene.set_opening("toolbox", 1.0)
        yield SimpleNamespace(rect=rect, z0=z0, z1=z1, item=item, drop_in=drop_in,
                              take_out=lambda: scene.pb.resetBasePositionAndOrientation(body, *start))
    finally:
        scene.pb.resetBasePositionAndOrientation(body, *start)
        scene.set_opening("toolbox", was)


def _inside_points(lab):
    depth, camera, pose = _frame(lab)
    vs, us = np.nonzero(depth > 0)
    return camera.back_project(us.astype(float), vs.astype(float), depth[vs, us]), pose


def test_something_lying_in_the_toolbox_shows_in_the_depth_and_its_empty_floor_does_not(world):
    lab = world.lab
    with _at_the_open_toolbox(lab) as box:
        rect, z0, z1 = box.rect, box.z0, box.z1
        points, pose = _inside_points(lab)
        assert lying_inside(points, pose, rect, z0, z1, (rect.cx, rect.cy), 0.3) == 0
        box.drop_in()
        points, pose = _inside_points(lab)
        assert lying_inside(points, pose, rect, z0, z1, (rect.cx, rect.cy), 0.3) >= 40
        far = (rect.cx + 2.0, rect.cy)
        assert lying_inside(points, pose, rect, z0, z1, far, 0.3) == 0  # not where the fingers opened


def test_the_depth_reads_the_toolbox_empty_full_or_not_at_all(world):
    lab = world.lab
    scene = lab.scene
    with _at_the_open_toolbox(lab) as box:
        rect, z0, z1 = box.rect, box.z0, box.z1
        points, pose = _inside_points(lab)
        assert empty_probability(points, pose, rect, z0, z1, 40, 0.8) == pytest.approx(0.8)  # its floor seen bare
        scene.set_opening("toolbox", 0.0)
        points, pose = _inside_points(lab)
        assert empty_probability(points, pose, rect, z0, z1, 40, 0.8) is None  # the lid hides the inside
        assert empty_probability(points[:0], pose, rect, z0, z1, 40, 0.8) is None
        scene.set_opening("toolbox", 1.0)
        box.drop_in()
        points, pose = _inside_points(lab)
        assert empty_probability(points, pose, rect, z0, z1, 40, 0.8) == pytest.approx(0.2)  # something lies in it


def _object(name: str, box, points: np.ndarray, centre_depth):
    seg = Segment(np.zeros((1, 1)), np.zeros((1, 1)), np.zeros(0, int), np.zeros(0, int), np.zeros(0))
    return PerceivedObject(name, 0.84, box, seg, ObjectGeometry(box, points, 0.0, 0.0), centre_depth=centre_depth)


def test_an_item_without_segmented_pixels_is_placed_by_its_boxs_centre(world):
    lab = world.lab
    rect, z0, z1 = lab.scene.layout.props["toolbox"].inner()
    _stand_and_look(lab, "toolbox")
    _, camera, pose = _frame(lab)
    checks = VisionChecks(SimCheckRig(lab), stream=None)
    inner = (rect, z0, z1)
    # the pixel where the centre of the inside's floor is seen, and the depth along the optical axis there
    centre = base_points(np.array([[rect.cx, rect.cy, z0 + 0.01]]), pose)[0]
    u, v, depth = camera.project(centre)
    box = (u - 10.0, v - 4.0, u + 10.0, v + 4.0)
    none = np.zeros((0, 3))
    assert _seen_in(camera, _object("spanner", box, none, (depth, 0.0)), pose, inner)
    assert not _seen_in(camera, _object("spanner", box, none, (depth + 0.6, 0.0)), pose, inner)  # beyond it: the floor
    assert not _seen_in(camera, _object("spanner", box, none, (0.0, 1.0)), pose, inner)  # no depth read: nowhere
    assert checks.insides  # the map has the inside the rule reads


def test_an_item_without_segmented_pixels_lying_on_the_floor_is_on_it_and_makes_the_floor_close(world):
    """A hammer dropped on the floor, seen at 0.7 with no pixel of it kept: its box's centre at the depth read there
    places it (the repair had read no place of it and found no plan; the floor's closeness, read from the items
    lying within reach, failed every approach to the floor)."""
    lab = world.lab
    checks = VisionChecks(SimCheckRig(lab), stream=None)
    odo = lab.rig.base.odometry()
    camera = checks._pose()
    item = sorted(ITEMS)[0]
    on_floor = Atom("on", (item, "floor"))
    for ahead, reach in ((0.8, True), (1.6, False)):
        spot = np.array([[odo.x + ahead * math.cos(odo.theta), odo.y + ahead * math.sin(odo.theta), 0.02]])
        u, v, depth = camera.project(base_points(spot, (odo.x, odo.y, odo.theta))[0])
        obj = _object(item, (u - 12.0, v - 5.0, u + 12.0, v + 5.0), np.zeros((0, 3)), (depth, 0.0))
        perception = Perception({item: obj}, camera, (320, 240))
        read = {on_floor: 0.4}  # what the network read
        checks._map_values([on_floor], perception, read)
        assert read[on_floor] == pytest.approx(0.84), ahead
        pose = (odo.x, odo.y, odo.theta)
        assert checks._item_on_floor_within_reach(perception, pose) == (pytest.approx(0.84) if reach else 0.0), ahead
    nothing = _object(item, (150.0, 160.0, 180.0, 190.0), np.zeros((0, 3)), (0.0, 1.0))  # no depth read at its centre
    read = {on_floor: 0.4}
    checks._map_values([on_floor], Perception({item: nothing}, camera, (320, 240)), read)
    assert read[on_floor] == 0.4


def test_a_repair_puts_an_item_seen_lying_on_the_floor_there_though_the_floor_was_not_detected(world):
    lab = world.lab
    checks = VisionChecks(SimCheckRig(lab), stream=None)
    odo = lab.rig.base.odometry()
    x, y = odo.x + 0.8 * math.cos(odo.theta), odo.y + 0.8 * math.sin(odo.theta)
    rng = np.random.default_rng(0)
    world_pts = np.column_stack([x + rng.normal(0, 0.02, 40), y + rng.normal(0, 0.02, 40), rng.uniform(0.0, 0.05, 40)])
    base = base_points(world_pts, (odo.x, odo.y, odo.theta))
    item = sorted(ITEMS)[0]
    perception = Perception({item: _object(item, (150.0, 160.0, 180.0, 190.0), base, (1.0, 0.0))},
                            checks._pose(), (320, 240))
    on_floor = Atom("on", (item, "floor"))
    read: dict[Atom, float] = {}
    checks._map_values([on_floor], perception, read)
    assert read == {on_floor: pytest.approx(0.84)}
    from vexm_bt.worlds.sim_vision import what_a_repair_may_believe

    assert what_a_repair_may_believe(dict(read), perception.prob) == {}  # the floor unseen: not by the seen-objects rule
    assert what_a_repair_may_believe(dict(read), perception.prob, mapped=read) == read


def test_the_item_let_go_in_the_toolbox_is_there_by_the_depth_though_the_detector_read_it_weakly(world):
    """A hammer just dropped in read as a spanner at 0.34: the depth of something lying where the fingers opened
    says LYING_P, whatever weaker name the detector gave it (the dispose's post-check failed on 0.34)."""
    lab = world.lab
    arm = lab.rig.arm
    saved = arm.opened_at

    def let_go_inside(perception_of) -> float:
        depth, camera, pose = _frame(lab)
        checks = VisionChecks(SimCheckRig(lab), stream=SimpleNamespace(frames=[(None, None, depth)], pose=camera))
        checks.let_go = box.item
        return checks._let_go_inside("toolbox", Perception(perception_of(camera, pose), camera, (320, 240)), pose)

    def weak_spanner(camera, pose):
        centre = base_points(np.array([[box.rect.cx, box.rect.cy, box.z0 + 0.01]]), pose)[0]
        u, v, d = camera.project(centre)
        weak = _object("spanner", (u - 10.0, v - 4.0, u + 10.0, v + 4.0), np.zeros((0, 3)), (d, 0.0))
        weak.prob = 0.34
        assert _seen_in(camera, weak, pose, (box.rect, box.z0, box.z1))  # the detector did see something in it, weakly
        return {"spanner": weak}

    try:
        with _at_the_open_toolbox(lab) as box:
            over = np.array([box.rect.cx, box.rect.cy, 0.4])  # the fingers opened over the toolbox
            box.drop_in()
            arm.opened_at = over
            assert let_go_inside(weak_spanner) == LYING_P
            arm.opened_at = over + np.array([2.0, 0.0, 0.0])  # opened elsewhere: not it
            assert let_go_inside(weak_spanner) == 0.0
            box.take_out()
            arm.opened_at = over
            assert let_go_inside(lambda camera, pose: {}) == 0.0  # nothing lies there
    finally:
        arm.opened_at = saved


class _OneFrameStream:
    """A stream of one frame (the rig's own) whose networks read ``values`` for every atom asked about."""

    buffer = 1

    def __init__(self, perception, values):
        self.frames, self.pose, self._perception, self._values = [], None, perception, values
        self.relations = SimpleNamespace(probabilities=lambda atoms, _: {a: self._values.get(a, 0.5) for a in atoms})

    def reset(self):
        self.frames, self.pose = [], None

    def push(self, rgb, depth, pose):
        self.frames, self.pose = [(rgb, None, depth)], pose

    def perceive(self):
        return self._perception


@pytest.mark.parametrize("facing", [True, False])
def test_a_repair_keeps_the_belief_of_a_lid_the_depth_did_not_read(world, facing):
    """The networks read the open toolbox's lid shut (0.2): facing it, the depth says open; turned away, the repair
    says nothing of it (a repair after a search that backed off believed the opened toolbox shut: put-away 9802)."""
    lab = world.lab
    clear = Atom("clear", ("toolbox",))
    was = lab.scene.opening("toolbox")
    try:
        lab.scene.set_opening("toolbox", 1.0)
        _stand_and_look(lab, "toolbox")
        if not facing:
            lab.scene.robot.set_head(lab.rig.head.limits.pan_max, 0.0)
        camera = VisionChecks(SimCheckRig(lab), stream=None)._pose()
        seen = Perception({"toolbox": _object("toolbox", (0.0, 0.0, 320.0, 240.0), np.zeros((0, 3)), (1.0, 0.0))},
                          camera, (320, 240))
        checks = VisionChecks(SimCheckRig(lab), stream=_OneFrameStream(seen, {clear: 0.2}))
        out = checks.perceive_about(["toolbox"])
    finally:
        lab.scene.set_opening("toolbox", was)
    if facing:
        assert out[clear] > 0.8
    else:
        assert clear not in out and Atom("found", ("robot", "toolbox")) in out
