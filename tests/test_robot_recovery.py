"""How the robot recovers what it lost: an approach to the floor goes to the item it searched for, a grasp off the
floor goes to the item however far, grasps that met nothing every way tell the vision checks it is not there, a
search looks round where the hand let go of the item or lost it first, and an unsure reading of the person's hand
leaves the belief as it was."""

from __future__ import annotations

import math

import numpy as np
import pytest

from tests.test_person_reads import MAP, _camera, _checks
from tests.test_robot_skills import CUP, _EmptyHandArm, _grasp_aims, make, run, step
from tests.test_vision_units import cup_on_table_perception
from vexm_bt.atoms import Atom
from vexm_bt.drivers.base import ArmState
from vexm_bt.drivers.goals import GoalStatus
from vexm_bt.robot.lab_map import load_map
from vexm_bt.robot.poses import Perception as PosePerception
from vexm_bt.robot.poses import Poses
from vexm_bt.robot.search import AROUND_APART, AROUND_STANDOFF, STAND_BACK, around
from vexm_bt.robot.stances import STEP_CLOSER
from vexm_bt.vision.geometry import ObjectGeometry
from vexm_bt.vision.perception import PerceivedObject, Perception
from vexm_bt.vision.stream import Channel
from vexm_bt.worlds.sim_vision import FELT_NEAR, UNSURE_FULL

FLOOR = ["(closeto robot floor)", "(free robot robothand)"]


def _bearing(pose, point) -> float:
    return math.atan2(point[1] - pose[1], point[0] - pose[0])


# ---------------------------------------------------------------- the floor


def test_the_approach_to_the_floor_goes_to_the_item_searched_for_not_the_nearest():
    near, far = (0.9, -1.6, 0.02), (1.6, -0.2, 0.02)
    atoms = FLOOR + ["(on hammer floor)", "(on screwdriver floor)"]
    for sought, want in ((None, near), ("screwdriver", far)):
        world, _ = make(pose=(0.2, -1.6, 0.0), atoms=atoms, poses={"hammer": near, "screwdriver": far})
        world.robot.memory.sought = sought
        assert run(world.start(step("approach", "robot", "table", "floor"))) is GoalStatus.SUCCEEDED
        x, y, _ = world.robot.pose()
        assert min((near, far), key=lambda p: math.dist(p[:2], (x, y))) == want


def test_a_search_for_the_floor_after_an_approach_there_seeks_the_item_it_went_to():
    near = (0.9, -1.6, 0.02)
    world, _ = make(pose=(0.2, -1.6, 0.0), atoms=FLOOR + ["(on hammer floor)"], poses={"hammer": near})
    assert world.search("floor", 30).target == "floor"  # no approach to the floor yet: the floor it is
    assert run(world.start(step("approach", "robot", "table", "floor"))) is GoalStatus.SUCCEEDED
    scan = world.search("floor", 30)
    assert scan.target == "hammer" and scan.visits  # an item's search: it tours the map's places
    assert world.search("table", 30).target == "table"


def test_items_on_the_floor_are_items_not_the_persons_hands_the_checks_place():
    class Seen(PosePerception):
        def pose(self, name):
            return np.array([1.0, -1.0, 0.4]) if name == "hanging hand" else np.array([1.5, -1.0, 0.02])

        def names(self):
            return ["cup", "hand beyond", "hanging hand", "person"]

    assert Poses(load_map(MAP), Seen()).items_on("floor") == ["cup"]


def test_a_grasp_off_the_floor_goes_to_an_item_beyond_a_step_and_does_not_step_back():
    lying = (1.5, -0.4, 0.02)
    start = (-1.0, -1.5, 0.0)
    assert math.dist(lying[:2], start[:2]) > STEP_CLOSER + 0.8
    world, _ = make(pose=start, atoms=FLOOR + ["(on screwdriver floor)", "(found robot screwdriver)"], poses={"screwdriver": lying})
    h = world.start(step("grasp", "robot", "robothand", "screwdriver", "floor"))
    assert run(h) is GoalStatus.SUCCEEDED, h.reason
    assert math.dist(world.robot.pose()[:2], lying[:2]) < 1.0  # it went there, and stayed
    # from a table the same item is the approach's to reach: a grasp moves at most a step
    world, _ = make(pose=start, atoms=["(on screwdriver table)", "(found robot screwdriver)", "(free robot robothand)"],
                    poses={"screwdriver": lying})
    h = world.start(step("grasp", "robot", "robothand", "screwdriver", "table"))
    assert run(h) is GoalStatus.FAILED and "out of the arm's reach" in h.reason


# ---------------------------------------------------------------- the hand's word


def test_grasps_that_met_nothing_every_way_tell_the_perception_the_item_is_not_there():
    """At the lowest aim and each of MISS_PROBES round the reading, the fingers closed on nothing: only then is the
    perception told."""
    from vexm_bt.robot.skills import MISS_PROBES

    lying = (1.5, -1.0, 0.02)
    world, _ = make(pose=(0.9, -1.0, 0.0), atoms=FLOOR + ["(on screwdriver floor)", "(found robot screwdriver)"],
                    poses={"screwdriver": lying}, arm=_EmptyHandArm())
    told = []
    world.poses.perception.felt_empty = lambda name, point: told.append((name, np.array(point)))
    aims = _grasp_aims(world, "screwdriver", "floor", 1)
    while not told:
        aims += _grasp_aims(world, "screwdriver", "floor", 1)
        assert len(aims) <= 10
    lowest = min(float(a[2]) for a in aims)
    assert sum(float(a[2]) <= lowest + 1e-3 for a in aims) == len(MISS_PROBES) + 1  # not one grasp sooner
    name, point = told[0]
    assert name == "screwdriver" and point[:2] == pytest.approx(aims[0][:2], abs=1e-3)  # where it was read


def _item(perception: Perception, name: str, depth: float) -> Perception:
    seg = cup_on_table_perception().objects["cup"].segment
    box = (150.0, 150.0, 170.0, 170.0)
    obj = PerceivedObject(name, 0.9, box, seg, ObjectGeometry(box, np.zeros((0, 3)), 0.0, 0.0), centre_depth=(depth, 0.0))
    return Perception({**perception.objects, name: obj}, perception.pose, (320, 240))


def test_the_vision_checks_stop_seeing_an_item_where_the_hand_found_nothing():
    checks = _checks()
    camera = _camera(yaw=math.pi / 2, tilt=0.6)
    there = _item(Perception({}, camera, (320, 240)), "screwdriver", 1.6)
    placed = checks._place_of(there.objects["screwdriver"], camera)[1]
    checks.sightings["screwdriver"] = [placed, placed + np.array([1.0, 0.0, 0.0])]
    checks.seen["screwdriver"] = checks.centres["screwdriver"] = placed
    checks.seen_p["screwdriver"] = 0.9
    assert "screwdriver" in checks.vet(there).objects
    checks.felt_empty("screwdriver", placed + np.array([0.5 * FELT_NEAR, 0.0, 0.0]))
    assert "screwdriver" not in checks.vet(there).objects
    assert "screwdriver" not in checks.centres and len(checks.sightings["screwdriver"]) == 1  # the other place stays
    elsewhere = _item(Perception({}, camera, (320, 240)), "screwdriver", 2.2)  # read further out along the same ray
    assert "screwdriver" in checks.vet(elsewhere).objects
    assert "cup" in checks.vet(_item(there, "cup", 1.6)).objects  # another item there is not vetted


# ---------------------------------------------------------------- the search


def test_stances_round_a_point_stand_off_it_facing_it_from_the_far_side():
    point, at = (1.0, 0.0), (0.0, 0.0, 0.0)
    visits = around(point, at)
    assert 1 <= len(visits) <= 2
    own = _bearing(point, at)
    for v in visits:
        x, y, yaw = v.stance
        assert math.dist((x, y), point) == pytest.approx(AROUND_STANDOFF)
        assert abs(math.remainder(yaw - _bearing((x, y), point), 2 * math.pi)) < 1e-9  # facing it
        assert abs(math.remainder(_bearing(point, (x, y)) - own, 2 * math.pi)) >= AROUND_APART - 1e-9
        assert v.points == ((1.0, 0.0, 0.0),)
    assert abs(math.remainder(_bearing(point, visits[0].stance) - own, 2 * math.pi)) == pytest.approx(math.pi)
    assert around(point, at, can_stand=lambda x, y, yaw: False) == []


class _SlippingArm(_EmptyHandArm):
    """Fingers that stop on what they close on until ``slip`` says they lost it."""

    slipped = False

    def state(self) -> ArmState:
        closure = (1.0 if self.slipped else 0.6) if self.closed else 0.0
        return ArmState(self.joints, self.closed, closure=closure)


def test_a_search_for_an_item_that_slipped_looks_round_where_the_step_it_slipped_in_began():
    cup = (-0.3, 0.8, 0.7975)
    atoms = ["(on cup table)", "(found robot cup)", "(free robot robothand)", "(closeto robot table)"]
    world, truth = make(pose=(-0.3, 0.15, math.pi / 2), atoms=atoms, poses={"cup": cup}, arm=_SlippingArm())
    assert run(world.start(step("grasp", "robot", "robothand", "cup", "table"))) is GoalStatus.SUCCEEDED
    began = world.robot.pose()
    truth.set(["(holding robot cup)", "(closeto robot table)"], {"person": (1.5, -1.2, 0.9)})
    handle = world.start(step("approach", "robot", "table", "person"))
    world.rig.devices.arm.slipped = True  # it fell as the base set off
    assert run(handle) is GoalStatus.SUCCEEDED
    scan = world.search("cup", 30)
    assert scan.visits[0].name == "round where it fell"
    assert scan.visits[0].points[0][:2] == pytest.approx(began[:2])
    # a search for something never held tours the map's places only
    assert all(v.name != "round where it fell" for v in world.search("hammer", 30).visits)


# ---------------------------------------------------------------- the person's hand


@pytest.mark.parametrize("p, opened_at_hand, untold", [
    (0.3, False, True),  # unsure, nothing given: their hand stays as the belief had it
    (UNSURE_FULL - 0.05, False, False),  # sure enough that it is full
    (0.3, True, False),  # the fingers opened at their hand: it may well hold what was let go
    (0.7, False, False)])  # free
def test_an_unsure_reading_that_the_persons_hand_is_full_is_not_believed(p, opened_at_hand, untold):
    checks = _checks()
    free = Atom("free", ("person", "hand"))
    checks.told = {free}  # a view saw their hand
    checks.last = Channel((free,), None, {free: p}, None, {})
    checks.opened_at_hand = lambda: opened_at_hand
    assert (free in checks.untold([free])) is untold


def test_a_search_for_the_persons_hand_goes_to_their_front_unless_the_base_stands_there():
    person = (1.5, -1.2, 0.9)
    world, _ = make(pose=(0.0, 0.3, 0.0), atoms=["(found robot person)"], poses={"person": person})
    world.poses.see_person()
    front = world.poses.person_approach()
    scan = world.search("hand", 30)
    assert [v.name for v in scan.visits] == ["the person's front"]
    assert scan.visits[0].stance == pytest.approx(front)
    world, _ = make(pose=front, atoms=["(found robot person)"], poses={"person": person})
    world.poses.see_person()
    assert world.search("hand", 30).visits == []
    assert world.search("person", 30).visits == []  # the person is looked for by turning, as before


def test_a_search_for_an_item_the_hand_found_not_there_looks_round_that_place_first():
    import types

    world, _ = make(pose=(0.2, -1.6, 0.0), atoms=FLOOR, poses={})
    felt = np.array([1.2, -1.0, 0.02])
    world.vision = types.SimpleNamespace(let_go=None, rig=types.SimpleNamespace(opened_at=None), felt={"hammer": [felt]})
    visits = world.search("hammer", 30).visits
    assert visits[0].name == "round where it fell" and visits[0].points[0][:2] == pytest.approx(felt[:2])
    assert all(v.name != "round where it fell" for v in world.search("cup", 30).visits)


def test_a_search_for_an_item_handed_over_looks_back_from_the_hand_it_was_given_to_first():
    import types

    world, _ = make(pose=(0.2, -1.6, 0.0), atoms=FLOOR, poses={})
    given = np.array([1.0, -1.6, 1.05])
    world.vision = types.SimpleNamespace(let_go="cup", rig=types.SimpleNamespace(opened_at=given), felt={},
                                         new_state=lambda args: None)
    assert world.search("cup", 30).visits[0].name == "round where it fell"  # let go, not handed over: it fell
    world.start(step("hand-over", "robot", "robothand", "cup", "person", "hand")).cancel()
    first = world.search("cup", 30).visits[0]
    x, y, yaw = first.stance
    assert first.name == "back from the hand it was given to" and first.points[0] == pytest.approx(tuple(given))
    assert math.dist((x, y), given[:2]) == pytest.approx(STAND_BACK)
    assert x < given[0]  # on the side of the hand where the base stands, facing it
    assert abs(math.atan2(math.sin(_bearing((x, y), given) - yaw), math.cos(_bearing((x, y), given) - yaw))) < 1e-6
    assert all(v.name != "back from the hand it was given to" for v in world.search("hammer", 30).visits)
    world.start(step("grasp", "robot", "robothand", "cup", "floor")).cancel()  # taken again: no longer given
    assert world.search("cup", 30).visits[0].name == "round where it fell"


def test_with_oracle_checks_a_search_for_an_item_handed_over_looks_back_from_where_the_fingers_opened():
    world, _ = make(pose=(0.2, -1.6, 0.0), atoms=FLOOR, poses={})
    assert world.vision is None
    world.start(step("hand-over", "robot", "robothand", "cup", "person", "hand")).cancel()
    assert all(v.name != "back from the hand it was given to" for v in world.search("cup", 30).visits)  # never opened
    world.start(step("hand-over", "robot", "robothand", "cup", "person", "hand")).cancel()
    world.hand.set_hand(False)  # the fingers open at the person's hand; the person drops it
    opened = world.hand.opened_at
    visits = world.search("cup", 30).visits
    assert visits[0].name == "back from the hand it was given to" and visits[0].points[0] == pytest.approx(tuple(opened))
    assert visits[1].name == "round where it fell" and visits[1].points[0][:2] == pytest.approx(opened[:2])
    world.start(step("grasp", "robot", "robothand", "cup", "floor")).cancel()  # taken again: no longer given
    assert all(v.name != "back from the hand it was given to" for v in world.search("cup", 30).visits)


def test_with_oracle_checks_a_search_for_an_item_that_slipped_as_the_grasp_lifted_it_looks_round_where_it_was_taken():
    atoms = ["(on cup floor)", "(found robot cup)", *FLOOR]
    world, _ = make(pose=(0.2, -1.6, 0.0), atoms=atoms, poses={"cup": (0.75, -1.6, 0.045)}, arm=_SlippingArm())
    assert run(world.start(step("grasp", "robot", "robothand", "cup", "floor"))) is GoalStatus.SUCCEEDED
    closed = world.hand.closed_at
    assert closed is not None
    world.rig.devices.arm.slipped = True  # it fell as the arm lifted it
    visits = world.search("cup", 30).visits
    assert visits[0].name == "round where it fell" and visits[0].points[0][:2] == pytest.approx(closed[:2])


def test_a_grasp_that_holds_leaves_no_place_where_the_item_fell():
    atoms = ["(on cup table)", "(found robot cup)", "(free robot robothand)", "(closeto robot table)"]
    world, _ = make(pose=(-0.3, 0.15, math.pi / 2), atoms=atoms, poses={"cup": CUP}, arm=_SlippingArm())
    assert run(world.start(step("grasp", "robot", "robothand", "cup", "table"))) is GoalStatus.SUCCEEDED
    assert all(v.name != "round where it fell" for v in world.search("cup", 30).visits)
