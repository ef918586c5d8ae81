"""The checks' map reads in the lab (vexm_bt/worlds/sim_vision.py): On and Inside raised from an item's points against
the map, and the floor made close by an item resting on it within reach; an item the hand holds rests on nothing."""

from __future__ import annotations

import math

import numpy as np
import pytest

pytest.importorskip("pybullet")

from tests.test_vision_units import cup_on_table_perception  # noqa: E402
from vexm_bt.atoms import Atom  # noqa: E402
from vexm_bt.robot.body import FINGER_CLOSED  # noqa: E402
from vexm_bt.robot.map_reads import base_points  # noqa: E402
from vexm_bt.vision.geometry import CameraPose, ObjectGeometry  # noqa: E402
from vexm_bt.vision.grasp import CLASSES, CLOSE  # noqa: E402
from vexm_bt.vision.perception import PerceivedObject, Perception  # noqa: E402
from vexm_bt.worlds.check_rig import SimCheckRig  # noqa: E402
from vexm_bt.worlds.sim import SimConfig, SimWorld  # noqa: E402
from vexm_bt.worlds.sim_vision import VisionChecks  # noqa: E402


@pytest.fixture(scope="module")
def lab():
    world = SimWorld(SimConfig(seed=0, checks="oracle", search="scan"))
    yield world.lab
    world.close()


def _base_frame(lab, world_pts: np.ndarray) -> np.ndarray:
    odo = lab.rig.base.odometry()
    return base_points(world_pts, (odo.x, odo.y, odo.theta))


def _perception_with(lab, name: str, world_centre, prob: float = 0.8, box=(150.0, 150.0, 170.0, 180.0), grasp=None):
    rng = np.random.default_rng(1)
    x, y, z = world_centre
    pts = np.column_stack([x + rng.normal(0, 0.02, 40), y + rng.normal(0, 0.02, 40), z + rng.uniform(0.0, 0.15, 40)])
    p = cup_on_table_perception()
    seg = p.objects["cup"].segment
    p.objects = {name: PerceivedObject(name, prob, box, seg, ObjectGeometry(box, _base_frame(lab, pts), 0.5, 1.5))}
    if grasp is not None:
        p.objects["robothand"] = PerceivedObject("robothand", 0.9, (140.0, 140.0, 180.0, 190.0), seg,
                                                 ObjectGeometry(box, np.zeros((0, 3)), 0.0, 0.0), 1 - grasp["empty"], grasp)
    return p


def _floor_spot_near_robot(lab, distance: float):
    body = lab.scene.robot
    return body.x + distance * math.cos(body.yaw + 1.2), body.y + distance * math.sin(body.yaw + 1.2)


def test_an_item_on_the_floor_within_reach_raises_on_floor_and_the_floors_closeness(lab):
    checks = VisionChecks(SimCheckRig(lab), stream=None)
    x, y = _floor_spot_near_robot(lab, 0.7)
    p = _perception_with(lab, "cup", (x, y, 0.0))
    on_floor, on_table = Atom("on", ("cup", "floor")), Atom("on", ("cup", "table"))
    values = {on_floor: 0.1, on_table: 0.3}
    checks._map_values([on_floor, on_table], p, values)
    assert values[on_floor] == pytest.approx(0.8) and values[on_table] == 0.3  # raised where the points agree only
    close = Atom("closeto", ("robot", "floor"))
    odo = lab.rig.base.odometry()
    at_landmark = any(r.distance(odo.x, odo.y) <= 0.85 for r in checks.footprints.values())
    assert at_landmark  # the robot starts at the door: by the map alone the floor is not close
    assert checks._place_values([close], None)[close] == 0.0
    assert checks._place_values([close], p)[close] == pytest.approx(0.8)
    far = _perception_with(lab, "cup", (*_floor_spot_near_robot(lab, 1.6), 0.0))
    assert checks._place_values([close], far)[close] == 0.0  # out of reach: an approach is needed


def test_only_the_atoms_given_are_raised_and_a_held_item_rests_on_nothing(lab):
    checks = VisionChecks(SimCheckRig(lab), stream=None)
    x, y = _floor_spot_near_robot(lab, 0.7)
    on_floor = Atom("on", ("cup", "floor"))
    values = {on_floor: 0.1}
    checks._map_values([], _perception_with(lab, "cup", (x, y, 0.0)), values)
    assert values[on_floor] == 0.1  # a check that expects it absent does not pass it on
    holding = {c: 0.0 for c in CLASSES} | {"cup": 0.9, "empty": 0.1, CLOSE: 0.0}
    # the cup's box at the hand's: it may be in the hand, whose box holds the floor behind it
    assert VisionChecks._at_robot_hand("cup", _perception_with(lab, "cup", (x, y, 0.0), grasp=holding))
    away = _perception_with(lab, "cup", (x, y, 0.0), box=(10.0, 200.0, 30.0, 230.0), grasp=holding)
    assert not VisionChecks._at_robot_hand("cup", away)
    assert not VisionChecks._at_robot_hand("cup", _perception_with(lab, "cup", (x, y, 0.0)))  # no hand in view
    let_go = _perception_with(lab, "cup", (x, y, 0.0), grasp=holding)
    let_go.objects["robothand"].arm_empty = True  # the fingers opened: the cup below them rests where its points say
    assert not VisionChecks._at_robot_hand("cup", let_go)
    values = {on_floor: 0.1}
    checks._map_values([on_floor], let_go, values)
    assert values[on_floor] == pytest.approx(0.8)


def test_inside_the_toolbox_is_not_on_the_floor(lab):
    checks = VisionChecks(SimCheckRig(lab), stream=None)
    rect, z0, _ = lab.scene.layout.props["toolbox"].inner()
    p = _perception_with(lab, "cup", (rect.cx, rect.cy, z0))
    inside, on_floor = Atom("inside", ("cup", "toolbox")), Atom("on", ("cup", "floor"))
    values = {inside: 0.0, on_floor: 0.0}
    checks._map_values([inside, on_floor], p, values)
    assert values[inside] == pytest.approx(0.8) and values[on_floor] == 0.0


def test_a_repair_keeps_what_the_stream_cannot_see():
    from vexm_bt.worlds.sim_vision import what_a_repair_may_believe

    prob = {"screwdriver": 0.2, "shelf": 0.9, "hammer": 0.8, "table": 0.95, "robot": 1.0, "cup": 0.9, "floor": 0.9,
            "robothand": 1.0}.get
    seen = {Atom("on", ("screwdriver", "shelf")): 0.1,  # unsure it sees the screwdriver: nothing said of where it rests
            Atom("found", ("robot", "screwdriver")): 0.2,  # found is said either way
            Atom("on", ("hammer", "shelf")): 0.3, Atom("on", ("hammer", "table")): 0.2,  # seen, its place untold: kept
            Atom("on", ("cup", "table")): 0.1, Atom("on", ("cup", "floor")): 0.9,  # seen on the floor: it left the table
            Atom("holding", ("robot", "cup")): 0.05, Atom("closeto", ("robot", "table")): 1.0}
    out = what_a_repair_may_believe(seen, prob)
    assert out == {Atom("found", ("robot", "screwdriver")): 0.2, Atom("on", ("cup", "table")): 0.1,
                   Atom("on", ("cup", "floor")): 0.9, Atom("holding", ("robot", "cup")): 0.05,
                   Atom("closeto", ("robot", "table")): 1.0}


def test_free_read_in_no_view_that_saw_the_hand_is_untold(lab):
    checks = VisionChecks(SimCheckRig(lab), stream=None)
    person, robot = Atom("free", ("person", "hand")), Atom("free", ("robot", "robothand"))
    on = Atom("on", ("cup", "table"))
    checks.told = {robot}  # the person seen, their hand not
    assert checks.untold([person, robot, on]) == {person}
    checks.told = set()
    assert checks.untold([person, robot, on]) == {person}  # the robot's own hand is its arm's word
    checks.told = {person}
    assert checks.untold([person, robot, on]) == set()
    from types import SimpleNamespace

    from vexm_bt.worlds.sim_vision import _told_in

    view = SimpleNamespace(objects={"person": SimpleNamespace(prob=0.9), "hand": SimpleNamespace(prob=0.4)})
    assert _told_in([person, on], view) == set()  # the hand unsure in that view
    view.objects["hand"].prob = 0.93
    assert _told_in([person, on], view) == {person}


@pytest.mark.parametrize("where, below, free_after", [("at the hand", 0.9, 0.9), ("at the hand", 0.0, 0.1),
                                                      ("elsewhere", 0.9, 0.1)])
def test_an_item_let_go_at_the_persons_hand_and_lying_below_leaves_their_hand_free(lab, where, below, free_after):
    """The crop at the gripper read the person's hand holding after the hammer had slipped from it; the hammer lay
    on the floor below, and the hand it was meant for got nothing. Not where the fingers opened elsewhere."""
    from types import SimpleNamespace

    checks = VisionChecks(SimCheckRig(lab), stream=None)
    hand = np.array([1.0, 0.5, 0.9])
    checks.located["hand"] = hand
    checks.let_go = "hammer"
    opened = hand + (np.array([0.05, 0.0, 0.0]) if where == "at the hand" else np.array([1.0, 0.0, -0.5]))
    checks.rig = SimpleNamespace(opened_at=opened)
    looked = []
    checks._turn_to = lambda point: looked.append(point) or True
    checks._read_view = lambda atoms: SimpleNamespace(perception=None)
    checks._map_values = lambda atoms, perception, read: read.update({a: below for a in atoms})
    free = Atom("free", ("person", "hand"))
    values = {free: 0.1, Atom("holding", ("person", "hammer")): 0.2}
    checks._look_below_the_hand_over(list(values), None, values)
    assert values[free] == pytest.approx(free_after)
    assert (free in checks.told) is (free_after >= 0.5)
    assert bool(looked) is (where == "at the hand")


@pytest.mark.parametrize("offset, counts", [((0.3, 0.0), True), ((0.0, -0.4), True), ((0.55, 0.3), False)])
def test_an_item_seen_on_the_floor_far_from_where_it_could_have_fallen_is_not_the_one_let_go(lab, offset, counts):
    """A false "cup" seen at the picture's corner 0.47 m from below where the fingers opened, 0.57 m from the person's
    hand that held the cup, had the hand-over read failed. A dropped item lies within DROP_SPREAD of below the
    fingers or the person's hand."""
    from types import SimpleNamespace

    from vexm_bt.worlds.sim_vision import DROP_SPREAD

    checks = VisionChecks(SimCheckRig(lab), stream=None)
    hand = np.array([1.0, 0.5, 0.9])
    opened = hand + np.array([0.1, 0.0, 0.1])
    checks.located["hand"] = hand
    checks.let_go = "cup"
    checks.rig = SimpleNamespace(opened_at=opened)
    lying = np.array([hand[0] + offset[0], hand[1] + offset[1], 0.0])
    checks._place_of = lambda obj, camera: (lying, lying)
    view = SimpleNamespace(objects={"cup": SimpleNamespace(prob=0.72)}, pose=None)
    checks._turn_to = lambda point: True
    checks._read_view = lambda atoms: SimpleNamespace(perception=view)
    checks._map_values = lambda atoms, perception, read: read.update({a: 0.72 for a in atoms})
    held = Atom("holding", ("person", "cup"))
    values = {held: 1.0}
    checks._look_below_the_hand_over([held], None, values)
    assert values[held] == pytest.approx(0.28 if counts else 1.0)
    nearest = min(np.linalg.norm(lying[:2] - opened[:2]), np.linalg.norm(lying[:2] - hand[:2]))
    assert bool(nearest <= DROP_SPREAD) is counts


@pytest.mark.parametrize("opened_off, holding, arm_open, taken", [(0.1, 1.0, True, 0.98), (0.1, 0.0, True, 0.0),
                                                                 (0.8, 1.0, True, 0.0), (0.1, 1.0, False, 0.0)])
def test_the_hand_the_fingers_opened_at_seen_holding_took_what_they_let_go_of(lab, opened_off, holding, arm_open, taken):
    """The gripper drawn back after a hand-over left its crop no person's hand to read, and the cup in that hand was
    read as a bottle; the hands detector saw the hand holding at 0.98. A hand-over needs the hand free: what it
    holds now is what it was given. Not where the fingers opened elsewhere, nor while they still hold."""
    from types import SimpleNamespace

    checks = VisionChecks(SimCheckRig(lab), stream=None)
    hand = np.array([1.0, 0.5, 1.1])
    checks.located["hand"] = hand
    checks.let_go = "cup"
    checks.rig = SimpleNamespace(opened_at=hand + np.array([opened_off, 0.0, 0.0]))
    view = SimpleNamespace(objects={"hand": SimpleNamespace(prob=0.98, holding=holding)})
    arm = SimpleNamespace(holds_nothing=arm_open)
    assert checks._taken_at_hand(view, arm) == pytest.approx(taken)
    assert checks._taken_at_hand(SimpleNamespace(objects={}), arm) == 0.0  # the hand not in view: nothing said


def test_the_item_the_fingers_closed_on_is_the_one_held_and_then_the_one_handed_over(lab):
    from vexm_bt.vision.grasp import HOLDS

    checks = VisionChecks(SimCheckRig(lab), stream=None)
    arm = lab.rig.arm
    grip = np.array([1.0, 2.0, 0.8])
    # the stream saw the screwdriver there, named a spanner too (less sure), and the hammer elsewhere
    checks.seen = {"screwdriver": grip + 0.03, "spanner": grip - 0.02, "hammer": grip + np.array([0.5, 0.0, 0.0])}
    checks.seen_p = {"screwdriver": 0.9, "spanner": 0.6, "hammer": 0.95}
    held = Atom("holding", ("robot", "screwdriver"))
    # the crop reads the held screwdriver as a hammer (their handles alike)
    crop = {c: 0.0 for c in CLASSES} | {"empty": 0.2, "hammer": 0.8, CLOSE: 0.0, HOLDS: 0.0}
    p = _perception_with(lab, "cup", (0.0, 0.0, 0.5), grasp=crop)
    try:
        arm.closed_at = grip.copy()
        checks._note_grasp()
        assert checks.in_hand[1] == "screwdriver"
        values = {held: 0.05, Atom("holding", ("robot", "spanner")): 0.0}
        checks._held_values(list(values), p, values)
        assert values[held] == pytest.approx(0.9 * 0.8) and values[Atom("holding", ("robot", "spanner"))] == 0.0
        checks.seen["screwdriver"] = grip + np.array([0.0, 0.0, 0.5])  # seen again at the stowed hand: still the one
        checks._note_grasp()
        assert checks.in_hand[1] == "screwdriver"
        empty = _perception_with(lab, "cup", (0.0, 0.0, 0.5), grasp=crop | {"empty": 0.95, "hammer": 0.05})
        values = {held: 0.0}
        checks._held_values([held], empty, values)
        assert values[held] == pytest.approx(0.9 * 0.05)  # a slip: the crop says the hand is empty, and so it stays
        # the fingers open at the person's hand: the crop shows that hand holding something, so it is the screwdriver
        arm.closed_at = None
        checks._note_grasp()
        assert checks.in_hand is None and checks.let_go == "screwdriver"
        given = crop | {"empty": 0.3, CLOSE: 0.9, HOLDS: 0.8}
        at_person = _perception_with(lab, "cup", (0.0, 0.0, 0.5), grasp=given)
        at_person.objects["robothand"].arm_empty = True
        theirs = Atom("holding", ("person", "screwdriver"))
        values = {theirs: 0.0, Atom("holding", ("person", "cup")): 0.0}
        checks._held_values(list(values), at_person, values)
        assert values[theirs] == pytest.approx(0.9 * 0.9 * 0.8) and values[Atom("holding", ("person", "cup"))] == 0.0
        arm.closed_at = grip + 5.0  # closing somewhere nothing was seen: no item is known to be held
        checks._note_grasp()
        assert checks.in_hand[1] is None and checks.let_go is None
        # two items seen where the fingers close: the one the grasp aimed at, however sure the other's name
        arm.closed_at = None
        checks._note_grasp()
        checks.seen["screwdriver"] = grip + 0.03
        checks.acting_on = ("robot", "robothand", "spanner", "table")  # what new_state(step.args) keeps
        arm.closed_at = grip.copy()
        checks._note_grasp()
        assert checks.in_hand[1] == "spanner"
        arm.closed_at = None
        checks._note_grasp()
        checks.acting_on = ("robot", "robothand", "hammer", "table")  # aimed at an item not seen there
        arm.closed_at = grip.copy()
        checks._note_grasp()
        assert checks.in_hand[1] == "screwdriver"
        arm.closed_at = None
        checks._note_grasp()
        arm.closed_at = grip + 5.0  # and closing where nothing was seen at all: the item it aimed at
        checks._note_grasp()
        assert checks.in_hand[1] == "hammer"
    finally:
        arm.closed_at = None


def test_the_person_close_by_their_feet_on_the_floor_and_a_filled_container_is_not_empty(lab):
    checks = VisionChecks(SimCheckRig(lab), stream=None)
    seg = cup_on_table_perception().objects["cup"].segment
    tilt = 0.6  # the head tilted down, as at an approach's standoff
    pose = CameraPose(290.0, 290.0, 160.0, 120.0, np.array([0.0, 0.0, 1.2]), np.array([math.cos(tilt), 0.0, -math.sin(tilt)]),
                      np.array([math.sin(tilt), 0.0, math.cos(tilt)]))
    close = Atom("closeto", ("robot", "person"))

    def with_person(bottom_v: float) -> Perception:
        box = (120.0, 10.0, 200.0, bottom_v)
        person = PerceivedObject("person", 0.9, box, seg, ObjectGeometry(box, np.zeros((0, 3)), 0.0, 0.0))
        return Perception({"person": person}, pose, (320, 240))

    # the rows whose floor point lies within place.CLOSE of the robot's centre, and those beyond
    rows = [(v, pose.on_floor(160.0, v - 1.0)) for v in range(121, 241)]
    near_v = next(v for v, pt in rows if pt is not None and math.hypot(pt[0], pt[1]) <= 0.85)
    far_v = max(v for v, pt in rows if pt is not None and math.hypot(pt[0], pt[1]) > 0.85)
    values = {close: 0.45}
    checks._person_values([close], with_person(float(near_v)), values)
    assert values[close] == pytest.approx(0.9)
    values = {close: 0.45}
    checks._person_values([close], with_person(float(far_v)), values)
    assert values[close] == 0.0  # feet beyond reach: depth places the person there, whatever the network read
    values = {close: 0.45}
    checks._person_values([close], Perception({}, pose, (320, 240)), values)
    assert values[close] == 0.45  # the person not placed by depth: the network's reading stays
    # near the person the floor is not close (the truth's rule counts the person as a landmark)
    assert checks._person_close(with_person(float(near_v))) == pytest.approx(0.9)
    assert checks._person_close(with_person(float(far_v))) == 0.0
    # Empty(toolbox) can be no likelier than the cup not being in it
    empty, inside = Atom("empty", ("toolbox",)), Atom("inside", ("cup", "toolbox"))
    values = {empty: 0.7, inside: 0.8}
    checks._container_values([empty, inside], values)
    assert values[empty] == pytest.approx(0.2)
    values = {empty: 0.7}
    checks._container_values([empty], values)
    assert values[empty] == 0.7  # no item read in it: the network's Empty stays


def test_the_person_filling_the_image_is_close_by_the_depth_at_their_centre_or_its_hole(lab):
    """At an approach's standoff with the head level the person fills the image: no feet in view, and the
    segmentation may settle on the wall behind a shirt of its colour. The depth at the box's centre reads the body."""
    checks = VisionChecks(SimCheckRig(lab), stream=None)
    seg = cup_on_table_perception().objects["cup"].segment
    level = CameraPose(290.0, 290.0, 160.0, 120.0, np.array([-0.09, 0.0, 1.24]), np.array([1.0, 0.0, 0.0]),
                       np.array([0.0, 0.0, 1.0]))
    wall = ObjectGeometry((37.0, 0.0, 251.0, 240.0), np.array([[2.35, -0.6, 2.0]]), 2.38, 2.44)  # what the segmentation found

    def person(box, centre_depth) -> Perception:
        obj = PerceivedObject("person", 0.9, box, seg, wall, centre_depth=centre_depth)
        return Perception({"person": obj}, level, (320, 240))

    full = (37.0, 0.0, 251.0, 240.0)
    assert checks._person_close(person(full, (0.82, 0.01))) == pytest.approx(0.9)  # the body 0.82 m ahead
    assert checks._person_close(person(full, (1.6, 0.01))) == 0.0  # 1.5 m away: not close
    assert checks._person_close(person(full, (0.0, 0.9))) == pytest.approx(0.9)  # nearer than the sensor reads
    # a hole in a box that does not fill the image's height may be a person beyond the sensor's far limit
    assert checks._person_close(person((150.0, 60.0, 180.0, 150.0), (0.0, 0.9))) == 0.0


def test_centre_depth_reads_the_middle_of_the_box():
    from vexm_bt.vision.perception import centre_depth

    depth = np.full((240, 320), 2.4, dtype=np.float32)  # the wall
    depth[20:240, 90:230] = 0.82  # the body in the middle of its box
    d, holes = centre_depth((37.0, 0.0, 251.0, 240.0), depth)
    assert d == pytest.approx(0.82) and holes == 0.0
    depth[:, :] = 0.0
    assert centre_depth((37.0, 0.0, 251.0, 240.0), depth) == (0.0, 1.0)
    assert centre_depth((400.0, 0.0, 420.0, 10.0), depth) == (0.0, 0.0)  # outside the image: nothing to say


def test_the_persons_hand_close_to_the_grasp_point_by_depth_or_by_its_hole(lab):
    """The item the robot holds hides the person's fingers from the crop: the hand's box and the arm's kinematics say."""
    checks = VisionChecks(SimCheckRig(lab), stream=None)
    seg = cup_on_table_perception().objects["cup"].segment
    pose = CameraPose(290.0, 290.0, 160.0, 120.0, np.array([-0.09, 0.0, 1.24]), np.array([1.0, 0.0, 0.0]),
                      np.array([0.0, 0.0, 1.0]))
    box = (130.0, 100.0, 170.0, 134.0)
    centre = pose.back_project(np.array([150.0]), np.array([117.0]), np.array([0.5]))[0]  # the box's centre 0.5 m ahead

    def seen(centre_depth, tcp) -> Perception:
        hand = PerceivedObject("hand", 0.9, box, seg, ObjectGeometry(box, np.zeros((0, 3)), 0.0, 0.0),
                               holding=0.0, centre_depth=centre_depth)
        return Perception({"hand": hand}, pose, (320, 240), own_hand=None if tcp is None else np.asarray(tcp))

    near_tcp = centre + np.array([0.0, -0.1, 0.0])
    assert checks._hands_close(seen((0.0, 1.0), near_tcp)) == pytest.approx(0.9)  # a hole: nearer than the sensor reads
    assert checks._hands_close(seen((0.0, 1.0), centre + np.array([0.0, -0.4, 0.0]))) == 0.0  # the gripper 0.4 m aside
    assert checks._hands_close(seen((2.0, 0.0), near_tcp)) == 0.0  # the hand read 2 m away: behind, not at the gripper
    far = pose.back_project(np.array([150.0]), np.array([117.0]), np.array([2.0]))[0]
    assert checks._hands_close(seen((2.0, 0.0), far + np.array([0.0, 0.0, 0.1]))) == pytest.approx(0.9)
    assert checks._hands_close(seen((0.0, 1.0), None)) == 0.0  # no kinematics told: nothing to say
    close = Atom("closeto", ("robothand", "hand"))
    values = {close: 0.04}
    checks._person_values([close], seen((0.0, 1.0), near_tcp), values)
    assert values[close] == pytest.approx(0.9)


def test_an_item_seen_in_the_container_the_hand_let_go_over_is_the_one_let_go_whatever_its_name(lab):
    checks = VisionChecks(SimCheckRig(lab), stream=None)
    rect, z0, _ = lab.scene.layout.props["toolbox"].inner()
    inside = Atom("inside", ("spanner", "toolbox"))
    seen_as_other = _perception_with(lab, "spraybottle", (rect.cx, rect.cy, z0), prob=0.7)  # a spanner seen end-on
    arm = lab.rig.arm
    saved = arm.opened_at
    try:
        checks.let_go = "spanner"
        arm.opened_at = np.array([rect.cx, rect.cy, 0.4])  # the fingers opened over the toolbox
        values = {inside: 0.0}
        checks._map_values([inside], seen_as_other, values)
        assert values[inside] == pytest.approx(0.7)
        missed = _perception_with(lab, "spraybottle", (*_floor_spot_near_robot(lab, 0.7), 0.0))  # it fell outside
        values = {inside: 0.0}
        checks._map_values([inside], missed, values)
        assert values[inside] == 0.0
        arm.opened_at = np.array([rect.cx + 1.0, rect.cy, 0.4])  # opened elsewhere: what is in the box is not it
        values = {inside: 0.0}
        checks._map_values([inside], seen_as_other, values)
        assert values[inside] == 0.0
        checks._remember(_perception_with(lab, "spanner", (*_floor_spot_near_robot(lab, 0.7), 0.0)))
        assert checks.let_go_seen is not None  # the spanner itself seen since, outside the box
        values = {inside: 0.0}
        checks._map_values([inside], seen_as_other, values)
        assert values[inside] == 0.0  # what is read in the box is something else
        checks.let_go_seen = None
        checks.let_go = "hammer"  # and the rule is about the item let go only
        arm.opened_at = np.array([rect.cx, rect.cy, 0.4])
        values = {inside: 0.0}
        checks._map_values([inside], seen_as_other, values)
        assert values[inside] == 0.0
    finally:
        arm.opened_at = saved


def test_an_item_seen_surely_clear_of_the_toolbox_is_not_in_it_whatever_the_network_read(lab):
    checks = VisionChecks(SimCheckRig(lab), stream=None)
    rect, z0, _ = lab.scene.layout.props["toolbox"].inner()
    inside = Atom("inside", ("hammer", "toolbox"))
    off = rect.hx + 0.3  # on the floor 0.3 m beyond the inside's end
    beside = (rect.cx + off * math.cos(rect.yaw), rect.cy + off * math.sin(rect.yaw), 0.0)
    for prob, where, expected in ((0.95, beside, 0.05), (0.6, beside, 0.59), (0.95, (rect.cx, rect.cy, z0), 0.95)):
        values = {inside: 0.59}  # the network read it in the box
        checks._map_values([inside], _perception_with(lab, "hammer", where, prob=prob), values)
        assert values[inside] == pytest.approx(expected), (prob, where)  # lowered; not surely seen: kept; in it: raised


def test_a_spot_behind_the_near_wall_is_hidden_and_one_by_the_far_wall_is_seen(lab):
    from vexm_bt.robot.head import seen_over_walls
    inner = lab.scene.layout.props["toolbox"].inner()
    rect, z0, top = inner
    # a robot 0.9 m from the box's centre, facing it along the box's own x axis
    pose = (rect.cx - 0.9 * math.cos(rect.yaw), rect.cy - 0.9 * math.sin(rect.yaw), rect.yaw)
    near = np.array([*rect.to_world(-rect.hx + 0.02, 0.0), z0 + 0.01])
    far = np.array([*rect.to_world(rect.hx - 0.02, 0.0), z0 + 0.01])
    assert not seen_over_walls(inner, pose, near)
    assert seen_over_walls(inner, pose, far)
    assert seen_over_walls(inner, pose, np.array([*rect.to_world(-rect.hx + 0.02, 0.0), top + 0.05]))  # above the walls


def test_a_dispose_drops_where_the_camera_sees_over_the_walls(lab):
    from vexm_bt.sim.drivers import TOP_PITCHES
    prop, body = lab.scene.layout.props["toolbox"], lab.scene.robot
    rect = prop.inner()[0]
    saved = (body.x, body.y, body.yaw)
    side = rect.yaw + math.pi / 2  # off the box's long side, where the reachable half is the near one
    try:
        for item in sorted(lab.scene.items):
            hold = lab.hold_height(item, False)
            body.set_pose(rect.cx - 0.75 * math.cos(side), rect.cy - 0.75 * math.sin(side), side)
            here = (body.x, body.y, body.yaw)
            spots = [sp for sp in lab._open_spots(item, "toolbox") if lab.reachable(np.array([sp[0], sp[1], sp[2] + hold]), TOP_PITCHES)]
            if spots and all(not lab.spot_seen(item, "toolbox", sp[:3], here) for sp in spots):
                stance = lab.pose_to_place(item, "toolbox", TOP_PITCHES, hold, seen=True)  # the dispose steps there
                assert stance is not None, item
                body.set_pose(*stance)
            spot = lab.free_spot(item, "toolbox", TOP_PITCHES, hold)
            assert spot is not None and lab.spot_seen(item, "toolbox", spot[:3], (body.x, body.y, body.yaw)), item
    finally:
        body.set_pose(*saved)


def test_the_arm_that_holds_nothing_makes_its_hand_free_in_view_or_not(lab):
    checks = VisionChecks(SimCheckRig(lab), stream=None)
    free = Atom("free", ("robot", "robothand"))
    arm, body = lab.rig.arm, lab.scene.robot
    nothing_in_view = Perception({}, cup_on_table_perception().pose, (320, 240))
    saved = body.fingers()
    try:
        body.set_fingers(0.0)  # open
        values = {free: 0.0}
        checks._held_values([free], nothing_in_view, values)
        assert values[free] == 1.0
        body.set_fingers(0.6 * FINGER_CLOSED)  # closed on an item's width
        assert arm.state().hand_closed and not arm.state().holds_nothing
        values = {free: 0.0}
        checks._held_values([free], nothing_in_view, values)
        assert values[free] == 0.0  # the arm cannot say which item, nor that it holds one: the stream's reading stays
        body.set_fingers(FINGER_CLOSED)  # closed all the way: what it held slipped out
        values = {free: 0.0}
        checks._held_values([free], nothing_in_view, values)
        assert values[free] == 1.0
        holding = Atom("holding", ("robot", "cup"))
        checks.in_hand, checks.seen_p["cup"] = (body.tcp(), "cup"), 0.8  # the fingers closed where the cup was seen
        values = {holding: 0.3}
        checks._held_values([holding], nothing_in_view, values)
        assert values[holding] == 0.3  # closed on nothing: no word for the cup
        body.set_fingers(0.6 * FINGER_CLOSED)
        on_table = Atom("on", ("cup", "table"))
        values[on_table] = values[free] = 0.9
        checks._held_values([holding, on_table, free], nothing_in_view, values)
        assert values[holding] == pytest.approx(0.8)  # stopped on something: the cup, as surely as it was seen
        assert values[on_table] == pytest.approx(0.2) == values[free]  # the hand is not free, the cup on nothing
        checks.in_hand = (body.tcp(), None)
        values = {holding: 0.3}
        checks._held_values([holding], nothing_in_view, values)
        assert values[holding] == 0.3  # nothing seen where they closed: the arm cannot say what it holds
    finally:
        body.set_fingers(saved)


def test_the_person_in_front_of_the_base_not_of_the_head(lab):
    """InFront(robot, person) is about the base's heading: a head turned back to a person behind the base sees them."""
    checks = VisionChecks(SimCheckRig(lab), stream=None)
    seg = cup_on_table_perception().objects["cup"].segment

    def seen_with_head_at(pan: float) -> Perception:
        fwd = np.array([math.cos(pan), math.sin(pan), 0.0])
        pose = CameraPose(290.0, 290.0, 160.0, 120.0, np.array([-0.09, 0.0, 1.24]), fwd, np.array([0.0, 0.0, 1.0]))
        box = (37.0, 0.0, 251.0, 240.0)
        person = PerceivedObject("person", 0.9, box, seg, ObjectGeometry(box, np.zeros((0, 3)), 0.0, 0.0), centre_depth=(0.9, 0.0))
        return Perception({"person": person}, pose, (320, 240))

    assert checks._person_in_front(seen_with_head_at(0.0)) == pytest.approx(0.9)
    assert checks._person_in_front(seen_with_head_at(math.radians(120))) == 0.0  # the base turned away
    assert checks._person_in_front(Perception({}, seen_with_head_at(0.0).pose, (320, 240))) is None  # not seen: the network's


def test_the_item_let_go_still_where_the_fingers_opened_is_in_the_persons_hand(lab):
    """After a hand-over the crop may read the person's hand empty with the item in it; seen still where the fingers
    opened (here too near for the depth sensor), with the hand open, it did not fall: the person holds it."""
    from vexm_bt.robot.map_reads import world_points

    checks = VisionChecks(SimCheckRig(lab), stream=None)
    arm, body = lab.rig.arm, lab.scene.robot
    seg = cup_on_table_perception().objects["cup"].segment
    pose = CameraPose(290.0, 290.0, 160.0, 120.0, np.array([-0.09, 0.0, 1.24]), np.array([1.0, 0.0, -0.3]) / math.hypot(1.0, 0.3),
                      np.array([0.3, 0.0, 1.0]) / math.hypot(1.0, 0.3))
    opened = pose.back_project(np.array([150.0]), np.array([117.0]), np.array([0.6]))[0]  # base frame, inside the near limit
    odo = lab.rig.base.odometry()
    holding, free = Atom("holding", ("person", "spraybottle")), Atom("free", ("person", "hand"))

    def read(box, centre_depth) -> dict:
        item = PerceivedObject("spraybottle", 0.9, box, seg, ObjectGeometry(box, np.zeros((0, 3)), 0.0, 0.0),
                               centre_depth=centre_depth)
        values = {holding: 0.0, free: 0.9}
        checks._held_values([holding, free], Perception({"spraybottle": item}, pose, (320, 240)), values)
        return values

    saved, saved_open = body.fingers(), arm.opened_at
    try:
        arm.opened_at = world_points(opened[None, :], (odo.x, odo.y, odo.theta))[0]
        checks.let_go, checks.in_hand = "spraybottle", None
        body.set_fingers(0.0)  # the hand open: it holds nothing
        at_fingers = (130.0, 95.0, 170.0, 139.0)
        assert read(at_fingers, (0.0, 1.0)) == {holding: pytest.approx(0.9), free: pytest.approx(0.1)}
        assert read(at_fingers, (2.4, 0.0)) == {holding: 0.0, free: 0.9}  # read 2.4 m away: on the floor beyond, not there
        assert read((0.0, 5.0, 40.0, 49.0), (0.0, 1.0)) == {holding: 0.0, free: 0.9}  # seen up and aside, not there
        body.set_fingers(0.6 * FINGER_CLOSED)  # the fingers stopped on something: it was not let go
        assert read(at_fingers, (0.0, 1.0)) == {holding: 0.0, free: 0.9}
    finally:
        body.set_fingers(saved)
        arm.opened_at = saved_open


def _ahead(lab, distance: float, bearing: float):
    """A floor spot ``distance`` from the robot at ``bearing`` from its heading (the test perception's camera looks
    along the base's x)."""
    body = lab.scene.robot
    return body.x + distance * math.cos(body.yaw + bearing), body.y + distance * math.sin(body.yaw + bearing)


def _two_items(lab, cup_at, bottle_at, bottle_prob: float = 0.8):
    p = _perception_with(lab, "cup", (*cup_at, 0.0))
    p.objects.update(_perception_with(lab, "bottle", (*bottle_at, 0.0), prob=bottle_prob).objects)
    for obj in p.objects.values():  # each box round its own points, as the detector draws it
        u, v, _ = p.pose.project_points(obj.geometry.points)
        obj.box = (float(u.min()), float(v.min()), float(u.max()), float(v.max()))
    return p


def test_left_right_and_behind_are_read_from_where_the_two_things_lie(lab):
    checks = VisionChecks(SimCheckRig(lab), stream=None)
    left, right = Atom("left", ("cup", "bottle")), Atom("right", ("cup", "bottle"))
    side_by_side = _two_items(lab, _ahead(lab, 1.5, 0.35), _ahead(lab, 1.5, -0.35))
    values = {left: 0.1, right: 0.9}  # the networks' reading, the wrong way round
    checks._footprint_values([left, right], side_by_side, values)
    assert values[left] >= 0.5 > values[right]
    behind, in_front = Atom("behind", ("bottle", "cup")), Atom("behind", ("cup", "bottle"))
    one_after_the_other = _two_items(lab, _ahead(lab, 1.2, 0.0), _ahead(lab, 2.2, 0.0))
    values = {behind: 0.2, in_front: 0.6}
    checks._footprint_values([behind, in_front], one_after_the_other, values)
    assert values[behind] >= 0.5 > values[in_front]
    unsure = _two_items(lab, _ahead(lab, 1.5, 0.35), _ahead(lab, 1.5, -0.35), bottle_prob=0.2)
    values = {left: 0.1, right: 0.9}
    checks._footprint_values([left, right], unsure, values)
    assert values == {left: 0.1, right: 0.9}  # a detection this unsure says nothing of where it lies: the networks' stand


def test_closeness_to_an_item_is_raised_where_it_lies_within_reach_and_never_lowered(lab):
    checks = VisionChecks(SimCheckRig(lab), stream=None)
    close = Atom("closeto", ("robot", "cup"))
    values = {close: 0.2}
    checks._footprint_values([close], _perception_with(lab, "cup", (*_ahead(lab, 0.6, 0.2), 0.0)), values)
    assert values[close] >= 0.5
    values = {close: 0.7}  # far off by its points, which may be the surface behind an item nearer than the sensor reads
    checks._footprint_values([close], _perception_with(lab, "cup", (*_ahead(lab, 2.0, 0.2), 0.0)), values)
    assert values[close] == 0.7


def test_a_view_is_read_with_the_robots_place_from_the_map_as_a_check_reads_it(lab):
    checks = VisionChecks(SimCheckRig(lab), stream=None)
    at_door, at_shelf = Atom("closeto", ("robot", "door")), Atom("closeto", ("robot", "shelf"))
    values = {at_door: 0.0, at_shelf: 0.9}  # the networks' reading
    checks.read_one_view([at_door, at_shelf], _perception_with(lab, "cup", (*_ahead(lab, 1.5, 0.0), 0.0)), values)
    assert values == {at_door: 1.0, at_shelf: 0.0}  # the robot starts at the door (the test above)


def test_an_item_with_no_segmented_pixel_is_placed_by_the_depth_at_its_box_centre(lab):
    import dataclasses

    from vexm_bt.robot.map_reads import world_points

    checks = VisionChecks(SimCheckRig(lab), stream=None)
    p = _perception_with(lab, "hammer", (*_ahead(lab, 1.2, 0.0), 0.0), prob=0.9)
    obj = p.objects["hammer"]
    bare = dataclasses.replace(obj, geometry=ObjectGeometry(obj.box, np.zeros((0, 3)), 0.0, 0.0))
    assert checks._place_of(bare, p.pose) is None  # no points and no depth: nothing says where
    seen, middle = checks._place_of(dataclasses.replace(bare, centre_depth=(1.3, 0.0)), p.pose)
    odo = lab.rig.base.odometry()
    eye = world_points(p.pose.eye[None, :], (odo.x, odo.y, odo.theta))[0]
    assert float(np.linalg.norm(seen - eye)) == pytest.approx(1.3, abs=0.15)  # the box's centre at the depth read
    assert np.hypot(*(middle - eye)[:2]) > np.hypot(*(seen - eye)[:2])  # its middle behind the face seen


def test_a_person_cut_off_by_the_pictures_bottom_edge_is_no_further_than_it_not_there(lab):
    checks = VisionChecks(SimCheckRig(lab), stream=None)
    seg = cup_on_table_perception().objects["cup"].segment
    level = CameraPose(290.0, 290.0, 160.0, 120.0, np.array([0.0, 0.0, 1.2]), np.array([1.0, 0.0, 0.0]), np.array([0.0, 0.0, 1.0]))
    close = Atom("closeto", ("robot", "person"))

    def person(box, centre_depth):
        obj = PerceivedObject("person", 0.9, box, seg, ObjectGeometry(box, np.zeros((0, 3)), 0.0, 0.0), centre_depth=centre_depth)
        return Perception({"person": obj}, level, (320, 240))

    near = person((100.0, 1.6, 220.0, 240.0), (0.0, 1.0))  # fills the picture but for regressed edges, no depth at its centre
    prob, points = checks._person_points(near)
    assert len(points) == 1 and float(np.hypot(*points[0][:2])) == pytest.approx(0.8, abs=0.05)  # nearer than the sensor reads
    assert checks._person_close(near) == pytest.approx(0.9)
    cut_far = person((120.0, 30.0, 200.0, 240.0), (2.4, 0.0))  # the head level: the bottom edge meets the floor ~2.4 m out
    prob, points = checks._person_points(cut_far)
    assert len(points) == 1 and float(np.hypot(*points[0][:2])) == pytest.approx(2.4, abs=0.1)  # the body, not the cut feet
    values = {close: 0.7}
    checks._person_values([close], person((120.0, 30.0, 200.0, 240.0), (0.0, 0.2)), values)
    assert values[close] == 0.7  # cut off, no depth: where the edge meets the floor is only a far bound, the network's stays
    body_before_footprint = person((120.0, 30.0, 200.0, 200.0), (0.87, 0.0))
    assert checks._person_close(body_before_footprint) == pytest.approx(0.9)  # its footprint reaches 4 cm nearer
