"""The lab's skills over the driver interfaces, against small fake devices and a hand-written map."""

from __future__ import annotations

import math
import subprocess
import sys
import textwrap
from pathlib import Path

import numpy as np
import pytest

from tests.emulators.fake_robot import FakeArm, FakeBase, FakePanTilt
from vexm_bt.atoms import Atom
from vexm_bt.drivers.base import ArmState
from vexm_bt.drivers.goals import GoalStatus
from vexm_bt.errors import VexmError
from vexm_bt.planning.steps import ActionKind, Step
from vexm_bt.robot import body
from vexm_bt.robot.lab_map import load_map
from vexm_bt.robot.rig import RobotRig
from vexm_bt.robot.truth import StaticTruth, parse_truth
from vexm_bt.worlds.robot import RobotWorld

MAP = Path(__file__).parent / "fixtures" / "lab_map.yaml"
TABLE_STANCE = (-0.3, 0.15, math.pi / 2)
CUP = (-0.3, 0.8, 0.7975)  # on the table's front band, 9.5 cm tall


def make(pose=(-1.8, -2.3, math.pi / 2), atoms=(), poses=None, arm=None):
    truth = StaticTruth(atoms, poses or {})
    rig = RobotRig({"base": FakeBase(*pose), "arm": arm or FakeArm(), "pan_tilt": FakePanTilt()}, load_map(MAP), truth)
    rig.connect()
    world = RobotWorld(rig)
    world.robot.settle_s = world.robot.edge_dwell_s = 0.0
    return world, truth


def step(action: str, *args: str) -> Step:
    return Step(action=action, args=tuple(args), kind=ActionKind.EGOCENTRIC, primal=args[-1], pre=(), post=())


def _found(search, truth, atoms, polls: int = 20) -> GoalStatus:
    """Poll a search with the truth saying ``atoms`` (each poll may take a new percept) until it ends, or ``polls``."""
    truth.set(atoms)
    for _ in range(polls):
        if search.poll().done:
            break
        truth.set(atoms)
    return search.status


def run(handle, polls: int = 2000) -> GoalStatus:
    for _ in range(polls):
        status = handle.poll()
        if status.done:
            return status
    raise AssertionError(f"{handle.name} still running after {polls} polls")


# ---------------------------------------------------------------- the map


def test_map_panel_from_the_served_map_samples_the_lids_plane(tmp_path):
    text = ("robot_start: [0, 0, 0]\nlandmarks:\n  box:\n    pose: [0, 0, 0]\n    half: [0.3, 0.15]\n    height: 0.3\n"
            "    approach: null\n    look: [0, 0, 0.3]\n    openable: true\n"
            "    panel: {closed: [[0, 0, 0.3], [0, 0.3, 0.3], [0.6, 0, 0.3], [0.6, 0.3, 0.3]],\n"
            "            open: [[0, 0, 0.3], [0, 0.3, 0.3], [0, 0, 0.9], [0, 0.3, 0.9]], half: 0.01}\n")
    path = tmp_path / "m.yaml"
    path.write_text(text)
    panel = load_map(path).landmarks["box"].panel
    closed, opened = panel.samples(False), panel.samples(True)
    assert closed.shape == opened.shape == (21 * 11, 3) and panel.half == 0.01
    assert closed[:, 2] == pytest.approx(0.3) and opened[:, 0] == pytest.approx(0.0)  # hinged up about x = 0
    assert closed.min(axis=0) == pytest.approx((0, 0, 0.3)) and opened.max(axis=0) == pytest.approx((0, 0.3, 0.9))


def test_map_fixture_loads():
    m = load_map(MAP)
    assert set(m.landmarks) >= {"table", "shelf", "toolbox", "door", "floor", "chair", "tvmonitor"}
    assert m.landmarks["toolbox"].inner is not None and m.landmarks["toolbox"].openable
    assert m.landmarks["table"].place_zones()[0].z == pytest.approx(0.75)
    assert m.support_under(-0.3, 0.8, 0.8) == ("table", 0.75)
    assert m.person.approach_pose() == pytest.approx((1.5, -2.05, math.pi / 2), abs=1e-3)


@pytest.mark.parametrize(("text", "line", "words"), [
    ("robot_start: [0, 0]\nlandmarks: {}\n", 1, "robot_start must be a list of 3 numbers"),
    ("robot_start: [0, 0, 0]\nlandmarks:\n  table:\n    pose: [0, 0, 0]\n    half: [0.5, 0.3]\n", 3, "needs 'height'"),
    ("robot_start: [0, 0, 0]\nlandmarks:\n  t:\n    pose: [0, 0, x]\n    half: [1, 1]\n    height: 1\n    approach: [0, 0, 0]\n"
     "    look: [0, 0, 0]\n", 4, "pose[2] must be a number"),
    ("robot_start: [0, 0, 0]\nlandmarks: {}\ncolour: red\n", 3, "unknown key 'colour'"),
    ("robot_start: [0, 0, 0\n", None, "bad YAML"),
    ("robot_start: [0, 0, 0]\nlandmarks:\n  t:\n    pose: [0, 0, 0]\n    half: [1, 1]\n    height: 1\n    approach: [0, 0, 0]\n"
     "    look: [0, 0, 0]\n    panel: {closed: [[0, 0, 0]], open: [[0, 0, 0]], half: 0.01}\n", 9, "panel.closed must be a list of 4"),
])
def test_map_errors_name_file_and_line(tmp_path, text, line, words):
    path = tmp_path / "m.yaml"
    path.write_text(text)
    with pytest.raises(VexmError) as err:
        load_map(path)
    assert words in err.value.message
    assert err.value.source == str(path)
    if line is not None:
        assert err.value.line == line


def test_truth_message_parses():
    snap = parse_truth('{"stamp": 3.5, "atoms": ["(on cup table)"], "poses": {"cup": [1, 2, 3], "person_hand": [0, 0, 1]}}')
    assert snap.atoms == {Atom("on", ("cup", "table"))}
    assert snap.pose("hand") == pytest.approx([0, 0, 1])
    with pytest.raises(ValueError):
        parse_truth("not json")


# ---------------------------------------------------------------- egocentric skills


def test_approach_stows_drives_through_move_relative_and_looks():
    world, _ = make()
    h = world.start(step("approach", "robot", "door", "table"))
    assert run(h) is GoalStatus.SUCCEEDED, h.reason
    x, y, yaw = world.rig.localizer.pose()
    assert (x, y) == pytest.approx(TABLE_STANCE[:2], abs=0.03)
    assert yaw == pytest.approx(TABLE_STANCE[2], abs=0.03)
    base, head = world.rig.devices.base, world.rig.devices.head
    assert base.moves, "the base moved only through move_relative"
    assert all(abs(f) <= base.limits.max_distance for f, _ in base.moves)
    # the last head move points at the table's look point
    pan, tilt = head.moves[-1]
    expect = body.head_angles(body.to_base(world.rig.localizer.pose(), (-0.3, 0.85, 0.75)))
    assert (pan, tilt) == pytest.approx(expect, abs=1e-6)


def test_approach_to_an_item_on_the_floor_ends_looking_at_it():
    cup = [1.5, -1.0, 0.04]  # on open floor (the fixture's map)
    world, _ = make(pose=(0.0, -1.0, 0.0), atoms=["(on cup floor)"], poses={"cup": cup})
    h = world.start(step("approach", "robot", "table", "floor"))
    assert run(h) is GoalStatus.SUCCEEDED, h.reason
    x, y, _ = world.rig.localizer.pose()
    assert math.dist((x, y), cup[:2]) < 1.0  # within reach of it
    head = world.rig.devices.head
    pan, tilt = head.moves[-1]  # the check that follows looks for it lying within reach
    want_pan, want_tilt = body.head_angles(body.to_base(world.rig.localizer.pose(), cup))
    assert (pan, tilt) == pytest.approx((want_pan, max(want_tilt, head.limits.tilt_min)), abs=1e-6)  # as low as it tilts


def test_approach_the_person_uses_where_they_were_seen():
    world, truth = make(pose=(0.0, -1.0, 0.0), poses={"person": [1.0, -2.0, 0.9], "hand": [1.0, -1.7, 1.0]})
    truth.set(["(found robot person)"])
    world.sense([Atom("found", ("robot", "person"))])  # seen: remembered where they are now
    h = world.start(step("approach", "robot", "table", "person"))
    assert run(h) is GoalStatus.SUCCEEDED, h.reason
    x, y, _ = world.rig.localizer.pose()
    assert math.dist((x, y), (1.0, -2.0)) == pytest.approx(0.85, abs=0.05)


def test_unknown_landmark_fails_with_a_reason():
    world, _ = make()
    h = world.start(step("approach", "robot", "door", "kitchen"))
    assert run(h) is GoalStatus.FAILED
    assert "no landmark 'kitchen'" in h.reason


def test_cancel_stops_the_base():
    world, _ = make()
    base = world.rig.devices.base
    base.polls = 50  # a long move
    h = world.start(step("approach", "robot", "door", "table"))
    for _ in range(10):
        h.poll()
    before = base.stops
    h.cancel()
    assert h.status is GoalStatus.CANCELLED
    assert base.stops > before


# ---------------------------------------------------------------- supply skills


class StallingBase(FakeBase):
    """Its wheels stall on any turn while the base is within 0.1 m of where it began (a table's corner at its side)."""

    def move_relative(self, forward, rotate):
        from vexm_bt.drivers.goals import DoneGoal

        if rotate and math.dist((self.pose.x, self.pose.y), self.start) < 0.1:
            self.moves.append((forward, rotate))
            return DoneGoal("move_relative", "Pioneer left and right wheel stalled")
        return super().move_relative(forward, rotate)


def test_a_drive_whose_wheels_stall_backs_out_and_tries_again():
    from vexm_bt.robot.motion import BACK_OUT, DriveGoal, Localizer

    base = StallingBase(0.0, 0.0, 0.0)
    base.connect()
    base.start = (0.0, 0.0)
    goal = DriveGoal(base, Localizer(base), [], math.pi / 2, "turn", free=lambda x, y, yaw: x < 0)  # clear behind only
    assert run(goal) is GoalStatus.SUCCEEDED
    assert base.moves[:2] == [(0.0, math.pi / 2), (-BACK_OUT, 0.0)]  # stalled, backed out, turned
    assert base.pose.theta == pytest.approx(math.pi / 2)
    base = StallingBase(0.0, 0.0, 0.0)
    base.connect()
    base.start = (0.3, 0.0)
    base.pose = base.pose.__class__(0.3, 0.0, 0.0)
    goal = DriveGoal(base, Localizer(base), [], math.pi / 2, "turn", free=lambda x, y, yaw: x > 0.4)  # clear ahead only
    assert run(goal) is GoalStatus.SUCCEEDED and base.moves[1] == (BACK_OUT, 0.0)


def test_a_drive_stalled_everywhere_fails_with_the_stall():
    from vexm_bt.robot.motion import BACK_OUTS, DriveGoal, Localizer

    class Stuck(FakeBase):
        def move_relative(self, forward, rotate):
            from vexm_bt.drivers.goals import DoneGoal

            self.moves.append((forward, rotate))
            return DoneGoal("move_relative", "Pioneer left wheel stalled")

    base = Stuck(0.0, 0.0, 0.0)
    base.connect()
    goal = DriveGoal(base, Localizer(base), [(1.0, 0.0)], None, "drive")
    assert run(goal) is GoalStatus.FAILED and "stalled" in goal.reason
    assert len(base.moves) == 2 and BACK_OUTS >= 1  # the move, one way out that stalled too, then it gives up


def test_grasp_from_the_table_then_place_it_back():
    atoms = ["(on cup table)", "(found robot cup)", "(free robot robothand)"]
    world, truth = make(pose=TABLE_STANCE, atoms=atoms, poses={"cup": CUP})
    arm = world.rig.devices.arm
    h = world.start(step("grasp", "robot", "robothand", "cup", "table"))
    assert run(h) is GoalStatus.SUCCEEDED, h.reason
    hands = [c[1] for c in arm.commands if c[0] == "hand"]
    assert hands == [False, True]
    assert body.stowed(arm.joints)
    assert world.robot.memory.held == "cup"
    assert world.robot.memory.hold_height == pytest.approx(0.095 - 0.04, abs=1e-3)
    # the grasp reached the cup's top: the joints sent put the hand there
    reach = [c[1] for c in arm.commands if c[0] == "joints"][1]
    q = body.from_jaco(reach)
    assert _tcp(world, q) == pytest.approx([CUP[0], CUP[1], 0.75 + 0.095 - 0.04], abs=1e-3)

    truth.set(["(holding robot cup)", "(found robot table)"], {})
    h = world.start(step("place", "robot", "robothand", "cup", "table"))
    assert run(h) is GoalStatus.SUCCEEDED, h.reason
    assert [c[1] for c in arm.commands if c[0] == "hand"][-1] is False
    assert world.robot.memory.held is None


def _tcp(world, q):
    """Forward kinematics of the internal joints, in the world (to check what was sent)."""
    yaw, q2, q3, _, q5, _ = q
    r = body.L1 * math.sin(q2) + body.L2 * math.sin(q2 + q3) + body.L_HAND * math.sin(q2 + q3 + q5)
    z = body.L1 * math.cos(q2) + body.L2 * math.cos(q2 + q3) + body.L_HAND * math.cos(q2 + q3 + q5)
    local = (body.SHOULDER[0] + r * math.cos(yaw), body.SHOULDER[1] + r * math.sin(yaw), body.SHOULDER[2] + z)
    return body.to_world(world.rig.localizer.pose(), local)


def test_grasp_without_a_pose_fails_with_the_reason():
    world, _ = make(pose=TABLE_STANCE, atoms=["(on cup table)", "(found robot cup)"])
    h = world.start(step("grasp", "robot", "robothand", "cup", "table"))
    assert run(h) is GoalStatus.FAILED
    assert "no pose for cup" in h.reason


def test_grasp_of_a_thing_out_of_view_fails():
    world, _ = make(pose=TABLE_STANCE, atoms=["(on cup table)"], poses={"cup": CUP})
    h = world.start(step("grasp", "robot", "robothand", "cup", "table"))
    assert run(h) is GoalStatus.FAILED
    assert "not in view" in h.reason


def test_grasp_steps_closer_when_out_of_reach_and_back_where_it_began():
    atoms = ["(on cup table)", "(found robot cup)"]
    start = (-0.3, -0.35, math.pi / 2)
    world, _ = make(pose=start, atoms=atoms, poses={"cup": CUP})  # half a metre short
    base = world.rig.devices.base
    h = world.start(step("grasp", "robot", "robothand", "cup", "table"))
    assert run(h) is GoalStatus.SUCCEEDED, h.reason
    assert world.robot.memory.held == "cup"
    assert sum(forward for forward, _ in base.moves if forward > 0) > 0.2  # it stepped closer to take the cup
    x, y, yaw = world.rig.localizer.pose()  # and ends where the plan's next step starts (the domain's grasp moves no base)
    assert math.hypot(x - start[0], y - start[1]) < 0.05 and abs(yaw - start[2]) < 0.05


def test_raise_arm_needs_the_hand_and_hand_over_lets_go():
    world, truth = make(pose=(1.5, -2.05, math.pi / 2), atoms=["(holding robot cup)"], poses={"person": [1.5, -1.2, 0.9]})
    h = world.start(step("raise-arm", "robot", "robothand", "person", "hand"))
    assert run(h) is GoalStatus.FAILED and "no pose for the person's hand" in h.reason
    truth.set(["(holding robot cup)"], {"person": [1.5, -1.2, 0.9], "hand": [1.45, -1.45, 1.0]})
    h = world.start(step("raise-arm", "robot", "robothand", "person", "hand"))
    assert run(h) is GoalStatus.SUCCEEDED, h.reason
    h = world.start(step("hand-over", "robot", "robothand", "cup", "person", "hand"))
    assert run(h) is GoalStatus.SUCCEEDED, h.reason
    assert world.rig.devices.arm.commands[-2] == ("hand", False) or ("hand", False) in world.rig.devices.arm.commands


def test_open_the_toolbox_sweeps_the_lid_edge_upwards():
    world, _ = make(pose=(-2.2, 0.4, math.pi / 2), atoms=["(free robot robothand)"])
    arm = world.rig.devices.arm
    h = world.start(step("open", "robot", "robothand", "toolbox"))
    assert run(h) is GoalStatus.SUCCEEDED, h.reason
    heights = [_tcp(world, body.from_jaco(c[1]))[2] for c in arm.commands if c[0] == "joints"][:-1]  # the last one stows
    assert len(heights) == 5 and heights[-1] > heights[0] + 0.15


def test_a_lid_that_swung_while_held_is_not_carried_round():
    world, truth = make(pose=(-2.2, 0.4, math.pi / 2), atoms=["(free robot robothand)", "(clear toolbox)"])
    arm = world.rig.devices.arm
    h = world.start(step("open", "robot", "robothand", "toolbox"))
    assert run(h) is GoalStatus.SUCCEEDED, h.reason
    assert len([c for c in arm.commands if c[0] == "joints"]) == 2  # to the edge, then stow


def test_every_action_has_a_skill():
    from vexm_bt.robot.skills import SIGNATURES

    domain = (Path(__file__).parents[1] / "domains" / "pddl" / "lab" / "domain.pddl").read_text()
    for action in SIGNATURES:
        assert f"(:action {action}" in domain


# ---------------------------------------------------------------- the world


def test_checks_wait_for_a_fresh_view_and_read_the_truth():
    world, truth = make(atoms=["(closeto robot door)"])
    look = world.look([Atom("closeto", ("robot", "door"))], [True])
    assert look.poll() is GoalStatus.RUNNING  # nothing newer than the look yet
    truth.set(["(closeto robot door)"])
    assert look.poll() is GoalStatus.SUCCEEDED
    assert world.check([Atom("closeto", ("robot", "door")), Atom("on", ("cup", "table"))], [True, True]) == [1.0, 0.0]


def test_search_turns_the_head_until_the_target_is_seen():
    world, truth = make(atoms=[])
    s = world.search("cup", 30)
    for _ in range(30):
        s.poll()
        truth.set([])
    assert s.status is GoalStatus.RUNNING and s.steps >= 1
    assert world.rig.devices.head.moves
    assert _found(s, truth, ["(found robot cup)", "(on cup table)"]) is GoalStatus.SUCCEEDED
    assert s.perceived[Atom("on", ("cup", "table"))] == 1.0



def test_search_folds_an_arm_held_out_before_it_looks():
    """An arm left out in front (a hand-over, a grasp from the floor) hides the floor where a dropped item lies."""
    from vexm_bt.robot.body import STOW, to_jaco

    held_out = tuple(j + 0.4 for j in to_jaco(STOW))
    world, truth = make(atoms=[], arm=FakeArm(joints=held_out))
    assert not world.robot.arm_stowed()
    s = world.search("cup", 30)
    for _ in range(10):
        if world.robot.arm_stowed():
            break
        s.poll()
        truth.set([])
    assert world.robot.arm_stowed() and world.rig.devices.arm.commands[0][0] == "joints"
    assert world.rig.devices.head.moves == [] and s.steps == 0  # folded first; the fold is not a search step
    assert _found(s, truth, ["(found robot cup)"]) is GoalStatus.SUCCEEDED

class _StalledBase(FakeBase):
    """Wheels that stall on every move (the base against the table)."""

    def move_relative(self, forward: float, rotate: float):
        from vexm_bt.drivers.goals import DoneGoal

        self.moves.append((forward, rotate))
        return DoneGoal("move_relative", "stalled")


def test_a_search_step_whose_move_fails_looks_from_where_it_stopped_and_goes_on():
    """A turn in place that stalled the wheels ended the whole search, and the run (served bring seed 3)."""
    truth = StaticTruth([], {})
    rig = RobotRig({"base": _StalledBase(*TABLE_STANCE), "arm": FakeArm(), "pan_tilt": FakePanTilt()}, load_map(MAP), truth)
    rig.connect()
    world = RobotWorld(rig)
    world.robot.settle_s = world.robot.edge_dwell_s = 0.0
    s = world.search("person", 30)
    for _ in range(5000):
        if s.poll().done or s.steps > 12:
            break
        truth.set([])
    assert s.status is GoalStatus.RUNNING and s.steps > 12  # past the turn, sweeping again
    assert rig.devices.base.moves and any(m.startswith("turn-left") for m in s.moves_failed)
    assert _found(s, truth, ["(found robot person)"], polls=50) is GoalStatus.SUCCEEDED


def test_an_item_not_seen_where_the_base_stands_is_looked_for_on_the_maps_surfaces_nearest_first():
    """The hammer is on the shelf, not on the table the task's problem put it on: after the sweep at the table the
    scan tours the map's surfaces (chair, toolbox, shelf) and finds it there."""
    world, truth = make(pose=TABLE_STANCE, atoms=[])
    s = world.search("hammer", 30)
    actions = []
    for _ in range(5000):
        x, y, _ = world.robot.pose()
        at_shelf = math.dist((x, y), (1.85, 1.3)) < 0.15
        truth.set(["(found robot hammer)", "(on hammer shelf)"] if at_shelf else [])
        status = s.poll()
        if not actions or actions[-1] != s.last_action:
            actions.append(s.last_action)
        if status.done:
            break
    assert s.status is GoalStatus.SUCCEEDED, s.reason
    assert [a for a in actions if a.startswith("visit")] == ["visit chair", "visit toolbox", "visit shelf"]
    assert "turn-left" not in actions  # the tour took the place of the turn
    assert s.steps == 13  # ten views of the sweep, then one per place
    assert s.perceived[Atom("on", ("hammer", "shelf"))] == 1.0


def test_the_tour_leaves_out_where_the_base_stands_and_stances_it_cannot_stand_at():
    from vexm_bt.robot.search import places_to_visit

    lab_map = load_map(MAP)
    assert [v.name for v in places_to_visit(lab_map, TABLE_STANCE)] == ["chair", "toolbox", "shelf"]  # not the table
    refuse_chair = lambda x, y, yaw: (x, y) != lab_map.landmarks["chair"].approach[:2]  # noqa: E731
    assert [v.name for v in places_to_visit(lab_map, TABLE_STANCE, refuse_chair)] == ["toolbox", "shelf"]
    shelf = places_to_visit(lab_map, TABLE_STANCE)[-1]
    assert shelf.points == ((2.54, 1.3, 0.465), (2.54, 1.3, 0.865))  # both of its surfaces
    assert places_to_visit(lab_map, TABLE_STANCE)[1].points == ((-2.2, 0.9, 0.02),)  # the toolbox's inside


def test_the_search_for_the_person_turns_and_tours_nothing():
    world, truth = make(pose=TABLE_STANCE, atoms=[])
    s = world.search("person", 30)
    actions = set()
    for _ in range(400):
        truth.set([])
        s.poll()
        actions.add(s.last_action)
        if s.steps > 11:
            break
    assert "turn-left" in actions and not any(a.startswith("visit") for a in actions if a)


def test_initial_state_is_static_facts_and_perception():
    world, _ = make(atoms=["(closeto robot door)", "(on cup table)"])
    init = world.initial_atoms()
    assert {Atom("hashand", ("robot", "robothand")), Atom("armstowed", ("robot",)), Atom("on", ("cup", "table"))} <= init


def test_close_stops_every_device():
    world, _ = make()
    devs = world.rig.devices
    world.close()
    assert devs.base.stops >= 1 and devs.arm.stops >= 1 and devs.head.stops >= 1
    assert not devs.base.is_connected


def test_a_lost_device_is_named():
    world, _ = make()
    world.rig.devices.head.disconnect()
    assert world.health().startswith("pan_tilt")


def test_the_robot_package_imports_no_simulator():
    code = textwrap.dedent("""
        import sys
        import vexm_bt.worlds.robot, vexm_bt.robot.rig, vexm_bt.robot.skills, vexm_bt.run.robot, vexm_bt.robot.head
        bad = sorted(m for m in sys.modules if m.startswith("vexm_bt.sim") or m == "pybullet")
        print(bad)
        sys.exit(1 if bad else 0)
    """)
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, cwd=Path(__file__).parents[1])
    assert out.returncode == 0, out.stdout + out.stderr


def test_geometry_is_shared_with_the_simulator():
    pytest.importorskip("pybullet")
    from vexm_bt.sim import drivers, robot

    assert robot.solve_arm is body.solve_arm and drivers.TOP_PITCHES is body.TOP_PITCHES
    np.testing.assert_allclose(robot.STOW, body.STOW)


def test_odometry_that_starts_at_zero_is_placed_at_the_maps_start():
    from vexm_bt.robot.motion import Localizer

    base = FakeBase(0.0, 0.0, 0.0)
    where = Localizer(base)
    where.calibrate(load_map(MAP).robot_start)
    assert where.pose() == pytest.approx((-1.8, -2.3, 1.5708), abs=1e-6)
    base.pose = type(base.pose)(1.0, 0.0, 0.0)  # a metre ahead in odometry: north in the world
    assert where.pose() == pytest.approx((-1.8, -1.3, 1.5708), abs=1e-4)


def test_robot_file_extras_are_read(tmp_path):
    from vexm_bt.drivers.registry import parse_robot, parse_robot_extras

    path = tmp_path / "r.yaml"
    path.write_text("base: {type: p2os}\nmap: m.yaml\ntruth: {host: h, port: 1, topic: /t}\nodometry: start\n")
    extras = parse_robot_extras(path)
    assert extras.map == (tmp_path / "m.yaml").resolve() and extras.map_line == 2
    assert (extras.truth.host, extras.truth.port, extras.truth.topic) == ("h", 1, "/t") and extras.odometry == "start"
    assert set(parse_robot(path)) == {"base"}
    path.write_text("base: {type: p2os}\ntruth: {host: h, prt: 1}\n")
    with pytest.raises(VexmError) as err:
        parse_robot_extras(path)
    assert err.value.line == 2 and "prt" in err.value.message


def test_camera_pose_matches_the_simulated_head():
    pytest.importorskip("pybullet")
    import pybullet as pb

    from vexm_bt.robot.head import camera_pose
    from vexm_bt.sim.robot import RobotBody

    client = pb.connect(pb.DIRECT)
    try:
        class _PB:
            def __getattr__(self, name):
                fn = getattr(pb, name)
                return lambda *a, **k: fn(*a, physicsClientId=client, **k)

        robot = RobotBody(_PB(), 0.4, -0.2, 0.7)
        for pan, tilt in ((0.0, -0.35), (0.8, 0.2), (-1.2, -0.6)):
            robot.set_head(pan, tilt)
            eye, fwd, up = robot.camera_pose()
            mine = camera_pose((0.4, -0.2, 0.7), pan, tilt)
            np.testing.assert_allclose(mine[0], eye, atol=1e-6)
            np.testing.assert_allclose(mine[1], fwd, atol=1e-6)
            np.testing.assert_allclose(mine[2], up, atol=1e-6)
    finally:
        pb.disconnect(client)


class _FakeCamera:
    """Frames with a new stamp on every read; depth 1.2 m everywhere."""

    def __init__(self):
        from vexm_bt.drivers.base import Intrinsics

        self.k = Intrinsics.from_fov(64, 48, 58, 45)
        self.n = 0
        self.is_connected = True

    def read(self):
        from vexm_bt.drivers.base import Frame

        self.n += 1
        return Frame(np.zeros((48, 64, 3), np.uint8), np.full((48, 64), 1.2, np.float32), self.k, float(self.n))

    def connect(self):
        pass

    def disconnect(self):
        pass

    def stop(self):
        pass


class _FakeStream:
    """The visual stream's interface as the vision checks use it: push, reset, frames, buffer, pose, open_channel; it
    sees a cup 1.2 m ahead of the base, at table height."""

    def __init__(self, holds=()):
        import types

        from vexm_bt.vision.geometry import CameraPose

        self.holds, self.buffer, self.frames, self.poses, self.pose = set(holds), 2, [], [], None
        geometry = types.SimpleNamespace(has_points=True, points=np.array([[1.2, 0.0, 0.8]] * 20))
        # its box from its top (0.85 m) to the table top (0.75 m), 1.3 m ahead of the camera below
        cup = types.SimpleNamespace(prob=0.9, geometry=geometry, box=(150.0, 208.6, 170.0, 230.8), centre_depth=(1.3, 0.0))
        self.perception = types.SimpleNamespace(objects={"cup": cup},
                                                pose=CameraPose(288.0, 288.0, 160.0, 120.0, np.array([-0.1, 0.0, 1.25]),
                                                                np.array([1.0, 0.0, 0.0]), np.array([0.0, 0.0, 1.0])))

    def reset(self):
        self.frames.clear()

    def push(self, rgb, depth, pose):
        self.frames.append((None, rgb, depth))
        self.poses.append(pose)
        self.pose = pose

    def open_channel(self, atoms):
        from vexm_bt.vision.stream import Channel

        return Channel(tuple(atoms), list(self.frames), {a: 1.0 if a in self.holds else 0.0 for a in atoms}, self.perception)


def test_vision_checks_on_the_robot_fill_the_buffer_then_answer_and_place_what_they_see():
    stream = _FakeStream(holds={Atom("on", ("cup", "table"))})
    camera = _FakeCamera()
    rig = RobotRig({"base": FakeBase(*TABLE_STANCE), "arm": FakeArm(), "pan_tilt": FakePanTilt(), "camera": camera},
                   load_map(MAP))
    rig.connect()
    world = RobotWorld(rig, checks="vision", stream=stream)
    atoms = [Atom("on", ("cup", "table")), Atom("holding", ("robot", "cup"))]
    assert not world.perceives_all  # what the camera does not show, a repair keeps (oracle checks tell everything)
    look = world.look(atoms, [True, False])  # the check reads its frames in a goal of its own
    assert look.wait(5.0) is GoalStatus.SUCCEEDED
    assert world.check(atoms, [True, False]) == [1.0, 0.0]  # the look's answer
    assert len(stream.frames) == 2  # the buffer filled (each frame read newer than the last)
    cup = world.poses.item("cup")  # where the stream saw it, placed in the world by the odometry
    assert cup == pytest.approx(body.to_world(TABLE_STANCE, (1.2, 0.0, 0.8)), abs=0.005)
    assert np.allclose(stream.poses[-1].eye, stream.poses[0].eye)  # the camera's pose in the base frame went with each frame


def test_a_path_from_beside_a_box_goes_round_it():
    world, _ = make(pose=(-2.2, 0.4, math.pi / 2))  # at the toolbox, facing it
    path = world.robot.path_to((-2.2, 1.45))  # to its far side
    assert len(path) > 1  # not straight through it
    box = world.rig.map.landmarks["toolbox"].rect
    prev = (-2.2, 0.4)
    for wp in path:
        assert not box.intersects_segment(prev, wp)
        prev = wp


def _vision_world(arm, stream) -> RobotWorld:
    """A robot world with vision checks at the table's stance, over ``arm`` and a fake stream."""
    rig = RobotRig({"base": FakeBase(*TABLE_STANCE), "arm": arm, "pan_tilt": FakePanTilt(), "camera": _FakeCamera()},
                   load_map(MAP))
    rig.connect()
    return RobotWorld(rig, checks="vision", stream=stream)


def test_with_vision_checks_what_the_hand_holds_is_the_arms_word_once_its_fingers_hold_nothing():
    arm = FakeArm()
    world = _vision_world(arm, _FakeStream())
    world.robot.memory.held = "cup"  # the grasp closed on the cup
    arm.closed = True
    assert world.robot.memory.held == "cup"
    arm.closed = False  # it slipped, or the fingers were opened: a retried grasp is not refused for a full hand
    assert world.robot.held() is None


def test_with_a_perception_of_poses_only_what_lies_on_a_surface_comes_from_the_map():
    from vexm_bt.robot.poses import Perception, Poses

    class Seen(Perception):
        where = {"cup": np.array([-0.3, 0.8, 0.8]), "hammer": np.array([1.5, -1.0, 0.03]), "person": np.array([1.5, -2.9, 1.0])}

        def pose(self, name):
            return self.where.get(name)

        def names(self):
            return list(self.where)

    m = load_map(MAP)
    assert m.support_under(1.5, -1.0, 0.03) == ("floor", 0.0)  # the fixture: open floor there
    poses = Poses(m, Seen())
    assert poses.items_on("table") == ["cup"] and poses.items_on("floor") == ["hammer"]  # the person is no item
    assert sorted(map(tuple, poses.others("cup"))) == [(1.5, -1.0, 0.03)]


class _EmptyHandArm(FakeArm):
    """An arm whose fingers close all the way: whatever was read there, they met nothing."""

    def state(self) -> ArmState:
        return ArmState(self.joints, self.closed, closure=1.0 if self.closed else 0.0)


def _grasp_aims(world, item: str, where: str, times: int) -> list[np.ndarray]:
    """Where each of ``times`` grasps in a row aimed (world points of the reach that closes the hand)."""
    arm = world.rig.devices.arm
    aims = []
    for _ in range(times):
        arm.commands.clear()
        assert run(world.start(step("grasp", "robot", "robothand", item, where))) is GoalStatus.SUCCEEDED
        reach = [c[1] for c in arm.commands if c[0] == "joints"][1]
        aims.append(np.array(_tcp(world, body.from_jaco(reach))))
    return aims


def test_a_top_grasp_that_closed_on_nothing_aims_lower_next_time():
    tall = (-0.3, 0.8, 0.85)  # read 20 cm tall on the table
    atoms = ["(on cup table)", "(found robot cup)", "(free robot robothand)"]
    world, _ = make(pose=TABLE_STANCE, atoms=atoms, poses={"cup": tall}, arm=_EmptyHandArm())
    heights = [round(float(aim[2]), 3) for aim in _grasp_aims(world, "cup", "table", 5)]
    # first where its top was read, then 4 cm lower for each miss there, never below 2 cm above the table
    assert heights == pytest.approx([0.91, 0.87, 0.83, 0.79, 0.77], abs=1e-3)
    assert len(world.robot.memory.missed["cup"]) == 5


def test_grasps_from_the_floor_at_their_lowest_aim_probe_round_the_reading_after_each_miss():
    """A screwdriver read beyond its middle (cut off by the picture's edge): at the lowest aim, grasps after a miss
    go MISS_PROBE nearer the robot, then beyond, then to either side."""
    from vexm_bt.robot.skills import MISS_PROBE

    lying = (1.5, -1.0, 0.02)  # flat on the open floor
    atoms = ["(on screwdriver floor)", "(found robot screwdriver)", "(free robot robothand)"]
    world, _ = make(pose=(0.9, -1.0, 0.0), atoms=atoms, poses={"screwdriver": lying}, arm=_EmptyHandArm())
    aims = _grasp_aims(world, "screwdriver", "floor", 6)
    lowest = min(float(a[2]) for a in aims)
    at_lowest = [k for k, a in enumerate(aims) if float(a[2]) <= lowest + 1e-3]
    first = at_lowest[0]
    assert len(at_lowest) >= 4 and at_lowest == list(range(first, 6))
    base = aims[first][:2]
    ahead = base - np.array(body.to_world(world.robot.pose(), body.SHOULDER))[:2]
    ahead /= np.linalg.norm(ahead)
    side = np.array([-ahead[1], ahead[0]])
    expected = [base - MISS_PROBE * ahead, base + MISS_PROBE * ahead, base + MISS_PROBE * side]
    for aim, want in zip(aims[first + 1:first + 4], expected):
        assert aim[:2] == pytest.approx(want, abs=0.01)


def test_raise_arm_steps_closer_when_the_hand_is_beyond_reach():
    hand = [1.45, -1.45, 1.0]
    world, _ = make(pose=(1.5, -2.6, math.pi / 2), atoms=["(holding robot cup)"], poses={"person": [1.5, -1.2, 0.9], "hand": hand})
    assert not world.robot.reachable(np.array(hand) - 0.08 * world.robot.towards(np.array(hand)), body.FRONT_PITCHES)
    base = world.rig.devices.base
    h = world.start(step("raise-arm", "robot", "robothand", "person", "hand"))
    assert run(h) is GoalStatus.SUCCEEDED, h.reason
    assert sum(forward for forward, _ in base.moves if forward > 0) > 0.1  # it stepped towards the hand
    q = body.from_jaco(world.rig.devices.arm.joints)
    assert float(np.linalg.norm(np.array(_tcp(world, q)) - hand)) < 0.12  # and its hand ended by the person's


def test_an_item_is_looked_for_where_the_plan_believes_it_lies_among_the_places_it_was_seen():
    from vexm_bt.robot.poses import Perception, Poses

    floor, table = np.array([1.5, -1.0, 0.03]), np.array([-0.3, 0.8, 0.8])

    class Seen(Perception):
        def pose(self, name):
            return table  # the newest sighting: a false detection on the table

        def sightings(self, name):
            return [table, floor]

    poses = Poses(load_map(MAP), Seen())
    assert poses.item("hammer") is table
    assert poses.item("hammer", on="floor") is floor  # the grasp from the floor aims where it was seen lying there
    assert poses.item("hammer", on="table") is table
    assert poses.item("hammer", on="shelf") is table  # seen over no shelf: where it was seen last


class _RepairStream(_FakeStream):
    """The fake stream, as a repair's look reads it: a cup in view, the robot's hand not (the arm stowed)."""

    def __init__(self):
        import types

        super().__init__()
        self.relations = types.SimpleNamespace(probabilities=lambda atoms, perception: {a: 0.0 for a in atoms})
        self.perception.prob = lambda name: self.perception.objects[name].prob if name in self.perception.objects else 0.0

    def perceive(self):
        return self.perception


def test_a_repairs_look_takes_the_robots_own_hand_from_the_arm_in_view_or_not():
    arm = _EmptyHandArm()
    world = _vision_world(arm, _RepairStream())
    free = Atom("free", ("robot", "robothand"))
    arm.closed = True  # closed all the way: what it held slipped out (out of view: the arm is stowed)
    assert world.vision.perceive_about(["robot", "cup"])[free] == 1.0
    assert free not in world.vision.perceive_about(["cup"])  # a look about the cup alone says nothing of the hand
    arm.state = lambda: ArmState(arm.joints, True, closure=0.4)  # the fingers stopped on an item: no word of a free hand
    assert free not in world.vision.perceive_about(["robot", "cup"])


def test_raise_arm_goes_round_to_the_front_of_a_person_seen_from_behind_and_reaches_where_their_hand_would_be():
    """The hand held out not seen (the perception's hand is the person's body) and the hand hanging at their left
    side saying they face away: the robot goes round to their front and reaches where their right hand held out
    to take something is."""
    person = [1.5, -1.2, 0.9]
    world, _ = make(pose=(1.5, -0.3, -math.pi / 2), atoms=["(holding robot cup)"],
                    poses={"person": person, "hand": person, "hanging hand": [1.74, -1.2, 0.8]})  # they face -y
    h = world.start(step("raise-arm", "robot", "robothand", "person", "hand"))
    assert run(h) is GoalStatus.SUCCEEDED, h.reason
    x, y, yaw = world.robot.pose()
    assert y < -1.2 - 0.5 and math.cos(yaw - math.pi / 2) > 0.9  # before them, facing them
    q = body.from_jaco(world.rig.devices.arm.joints)
    assert float(np.linalg.norm(np.array(_tcp(world, q)) - [1.26, -1.55, 1.1])) < 0.12


def test_a_stance_whose_step_there_stalled_is_not_chosen_again():
    """The served robot's grasp off the floor drove to the same stance ten times, the wheels stalling each time."""
    from vexm_bt.robot.body import TOP_PITCHES
    from vexm_bt.robot.skills import STALLED_NEAR

    truth = StaticTruth([], {})
    rig = RobotRig({"base": _StalledBase(0.2, -1.6, 0.0), "arm": FakeArm(), "pan_tilt": FakePanTilt()}, load_map(MAP), truth)
    rig.connect()
    robot = RobotWorld(rig).robot
    item = np.array([1.3, -1.6, 0.03])
    first = robot.pose_to_reach(item, TOP_PITCHES)
    assert first is not None
    assert run(robot.step_to(first)) is GoalStatus.FAILED
    second = robot.pose_to_reach(item, TOP_PITCHES)
    assert second is not None and math.dist(first[:2], second[:2]) >= STALLED_NEAR
    assert robot.memory.stalled == [pytest.approx(first)]


def test_a_step_that_failed_for_another_reason_leaves_its_stance_open():
    from vexm_bt.robot.body import TOP_PITCHES

    world, _ = make(pose=(0.2, -1.6, 0.0))
    robot = world.robot
    item = np.array([1.3, -1.6, 0.03])
    first = robot.pose_to_reach(item, TOP_PITCHES)
    goal = robot.step_to(first)
    goal.cancel()  # preempted, not stalled
    assert robot.pose_to_reach(item, TOP_PITCHES) == pytest.approx(first) and robot.memory.stalled == []
