"""A robot's vision check is a goal: it turns the head and reads frames in a thread of its own while the tree ticks
(vexm_bt/worlds/robot.py, WorkerGoal in vexm_bt/drivers/goals.py); cancelled, its head halts; a device error in it
is raised by the check, as a check answering at once raised it."""

from __future__ import annotations

import threading
import time

import pytest

from tests.emulators.fake_robot import FakeArm, FakeBase, FakePanTilt
from tests.test_robot_skills import MAP, TABLE_STANCE, _FakeCamera, _FakeStream
from vexm_bt.atoms import Atom
from vexm_bt.drivers.goals import GoalStatus, Stopped, WorkerGoal
from vexm_bt.errors import DriverError
from vexm_bt.robot.lab_map import load_map
from vexm_bt.robot.rig import RobotRig
from vexm_bt.worlds import check_rig
from vexm_bt.worlds.robot import RobotWorld

ON_TABLE = Atom("on", ("cup", "table"))
HOLDING = Atom("holding", ("robot", "cup"))


class GatedCamera(_FakeCamera):
    """A camera whose frames stop coming (the same stamp again) until ``gate`` is set."""

    def __init__(self):
        super().__init__()
        self.gate = threading.Event()

    def read(self):
        frame = super().read()
        if not self.gate.is_set():
            frame = frame.__class__(frame.rgb, frame.depth, frame.intrinsics, 0.0)
        return frame


def vision_world(camera, head=None, holds=(ON_TABLE,)):
    rig = RobotRig({"base": FakeBase(*TABLE_STANCE), "arm": FakeArm(), "pan_tilt": head or FakePanTilt(), "camera": camera},
                   load_map(MAP))
    rig.connect()
    return RobotWorld(rig, checks="vision", stream=_FakeStream(holds=holds))


def test_a_vision_check_looks_in_a_goal_while_the_tree_ticks_on():
    camera = GatedCamera()
    world = vision_world(camera)
    look = world.look([ON_TABLE, HOLDING], [True, False])
    for _ in range(10):  # ten ticks: each poll returns at once, the look waits for its frames meanwhile
        started = time.perf_counter()
        assert look.poll() is GoalStatus.RUNNING
        assert time.perf_counter() - started < 0.05
        time.sleep(0.01)
    camera.gate.set()
    assert look.wait(5.0) is GoalStatus.SUCCEEDED
    assert look.elapsed_s >= 0.1  # what the check's event reports as its time (sense_s)
    assert world.check([ON_TABLE, HOLDING], [True, False]) == [1.0, 0.0]  # the look's answer, not a second look
    reads = camera.n
    assert world.check([ON_TABLE], [True]) == [1.0]  # a check with no look of its own answers at once
    assert camera.n > reads


def test_cancelling_a_look_halts_the_head_and_frees_the_checks():
    head = FakePanTilt(polls=10**9)  # a move that never ends
    world = vision_world(_FakeCamera(), head, holds=())  # the cup not seen on the table: the check re-aims at it
    look = world.look([ON_TABLE], [True])
    deadline = time.monotonic() + 5.0
    while not head.moves and time.monotonic() < deadline:  # the re-aim has begun
        time.sleep(0.01)
    assert head.moves and look.poll() is GoalStatus.RUNNING
    look.cancel()  # the check was preempted (Check.terminate)
    assert look.status is GoalStatus.CANCELLED
    assert head.stops >= 1  # the head's move was cancelled where it was
    assert not look._thread.is_alive()  # the work has ended: no device command of it comes later
    head.polls = 1
    again = world.look([ON_TABLE], [True])  # the checks are free for the next look
    assert again.wait(10.0) is GoalStatus.SUCCEEDED


def test_a_camera_gone_quiet_during_a_look_is_raised_by_the_check(monkeypatch):
    monkeypatch.setattr(check_rig, "FRAME_TIMEOUT", 0.2)
    world = vision_world(GatedCamera())  # never opened
    look = world.look([ON_TABLE], [True])
    assert look.wait(5.0) is GoalStatus.FAILED
    with pytest.raises(DriverError, match="no new frame"):
        world.check([ON_TABLE], [True])


def test_a_worker_goal_gives_its_result_its_error_or_stops_at_its_next_wait():
    assert WorkerGoal("sum", lambda stop: 1 + 2).wait(2.0) is GoalStatus.SUCCEEDED

    def broken(stop):
        raise ValueError("no")

    goal = WorkerGoal("broken", broken)
    assert goal.wait(2.0) is GoalStatus.FAILED and isinstance(goal.error, ValueError) and goal.reason == "no"

    def waits(stop):
        while True:
            if stop.wait(0.01):
                raise Stopped("cancelled")

    goal = WorkerGoal("waits", waits)
    assert goal.poll() is GoalStatus.RUNNING
    goal.cancel()
    assert goal.status is GoalStatus.CANCELLED and goal.error is None and not goal._thread.is_alive()


def test_a_search_that_finds_the_person_moves_where_the_robot_will_go_to_them():
    """With vision the approach goes where the checks last saw the person (SeenPerception); a search that found them
    after they walked off must update that place, or the approach that follows ends where it began (bring 9804 in
    the lab in-process: the robot stood still ten times)."""
    import numpy as np

    world = vision_world(_FakeCamera())
    walked_to = np.array([1.2, -0.8, 1.0])
    world.vision.target_probability = lambda target: 0.9 if target == "person" else 0.0
    world.vision.perceive_about = lambda names: {}
    before = world.poses.person_seen
    world.vision.located["person"] = walked_to
    search = world.search("person", 3)
    for _ in range(200):
        if search.poll().done:
            break
        time.sleep(0.01)
    assert search.status is GoalStatus.SUCCEEDED  # found
    assert world.poses.person_seen is not None and world.poses.person_seen[:2] == pytest.approx(tuple(walked_to[:2]))
    assert world.poses.person_seen != before
