"""A robot backend's injected faults, read and scored as the sim world's: the records, the wait for them, the scoring.

Fake devices, a hand-set truth and hand-written fault records; the served robot end to end is in
tests/test_robot_e2e.py (slow).
"""

from __future__ import annotations

import dataclasses
import json
import math
import time
from pathlib import Path
from types import SimpleNamespace

import pytest

from tests.emulators.fake_robot import FakeArm, FakeBase, FakePanTilt
from vexm_bt.atoms import Atom
from vexm_bt.drivers.goals import GoalHandle, GoalStatus
from vexm_bt.fault_tally import score_faults
from vexm_bt.planning.steps import ActionKind, Step
from vexm_bt.records import FaultRecord
from vexm_bt.robot.faults import FaultFeed, Settled, parse_fault
from vexm_bt.robot.lab_map import load_map
from vexm_bt.robot.rig import RobotRig
from vexm_bt.robot.truth import FaultStatus, StaticTruth, TruthSnapshot, parse_truth
from vexm_bt.runlog import RunLog
from vexm_bt.runtime import Runtime
from vexm_bt.worlds.robot import RobotWorld

MAP = Path(__file__).parent / "fixtures" / "lab_map.yaml"
SLIP = {"fault": "grasp_slip", "step": "lift cup", "changed": ["+(on cup floor)", "-(holding robot cup)"], "effective": True,
        "seq": 1, "stamp": 1.0, "sim_time": 2.0, "item": "cup"}


def status(published: int = 0, pending: bool = False) -> FaultStatus:
    return FaultStatus("/vexm/faults", "grasp_slip:0.5", published, pending)


class SubscribingTruth(StaticTruth):
    """A hand-set truth stamped with this machine's clock, as the served robot's, whose backend also has other
    topics: a test delivers their messages itself."""

    def __init__(self, *args, **kwargs):
        super().__init__(*args, **kwargs)
        self.topics: dict[str, object] = {}

    def set(self, *args, **kwargs) -> None:
        super().set(*args, **kwargs)
        self._snap = dataclasses.replace(self._snap, stamp=time.time())

    def subscribe(self, topic, callback) -> bool:
        self.topics[topic] = callback
        return True


def make_world(truth: StaticTruth, feed: FaultFeed | None):
    rig = RobotRig({"base": FakeBase(-1.8, -2.3, math.pi / 2), "arm": FakeArm(), "pan_tilt": FakePanTilt()}, load_map(MAP), truth)
    rig.connect()
    return RobotWorld(rig, fault_feed=feed)


def step(action: str, *args: str) -> Step:
    return Step(action=action, args=tuple(args), kind=ActionKind.EGOCENTRIC, primal=args[-1], pre=(), post=())


def poll_until_done(handle, polls: int = 2000, between=lambda: None) -> GoalStatus:
    for _ in range(polls):
        if handle.poll().done:
            return handle.status
        between()
    return handle.status


# ---------------------------------------------------------------- messages


def test_a_fault_record_parses_into_the_sim_worlds_fields():
    seq, record = parse_fault(json.dumps(SLIP))
    assert seq == 1
    assert record == FaultRecord(kind="grasp_slip", step="lift cup", changed=SLIP["changed"], effective=True)
    for bad in ("not json", "[1]", json.dumps({**SLIP, "effective": "yes"}), json.dumps({**SLIP, "changed": "x"}),
                json.dumps({k: v for k, v in SLIP.items() if k != "fault"})):
        with pytest.raises(ValueError):
            parse_fault(bad)


def test_truth_tells_of_faults_and_the_robots_pose():
    snap = parse_truth(json.dumps({"stamp": 1, "atoms": [], "poses": {}, "robot": [1.0, 2.0, 0.5],
                                   "faults": {"topic": "/vexm/faults", "spec": "base_turned:0.5", "published": 2, "pending": True}}))
    assert snap.robot == (1.0, 2.0, 0.5)
    assert snap.faults == FaultStatus("/vexm/faults", "base_turned:0.5", 2, True)
    plain = parse_truth('{"stamp": 1, "atoms": [], "poses": {}}')
    assert plain.faults is None and plain.robot is None
    with pytest.raises(ValueError):
        parse_truth('{"atoms": [], "faults": {"topic": "/f", "published": -1, "pending": false}}')


def test_the_feed_keeps_records_until_taken_and_counts_bad_ones():
    feed = FaultFeed("/vexm/faults", published=3)  # three before this run: not its faults
    assert not feed.caught_up(TruthSnapshot(0.0, 0.0, frozenset(), {}, faults=status(4)))
    feed.on_message(json.dumps({**SLIP, "seq": 4}))
    feed.on_message("garbage")
    assert feed.seen == 4 and feed.bad_messages == 1
    assert [r.kind for r in feed.take()] == ["grasp_slip"] and feed.take() == []


def test_a_robot_that_tells_of_no_faults_has_no_feed():
    assert FaultFeed.attach(None) is None
    assert FaultFeed.attach(SubscribingTruth()) is None  # its truth says nothing of faults
    told = StaticTruth()
    told.set([], faults=status())
    assert FaultFeed.attach(told) is None  # it tells of faults, but this feed cannot subscribe to them
    truth = SubscribingTruth()
    truth.set([], faults=status(published=2))
    feed = FaultFeed.attach(truth)
    assert feed is not None and "/vexm/faults" in truth.topics and feed.seen == 2 and feed.spec == "grasp_slip:0.5"


# ---------------------------------------------------------------- waiting for an action's faults


class Manual(GoalHandle):
    """A goal the test finishes (cancel recorded)."""

    cancelled = False

    def _cancel(self) -> None:
        self.cancelled = True


def test_an_action_ends_only_when_its_faults_are_in():
    truth, feed, inner = StaticTruth(), FaultFeed("/vexm/faults"), Manual("grasp")
    handle = Settled(inner, feed, truth)
    assert handle.poll() is GoalStatus.RUNNING
    inner.succeed()
    truth.set([], faults=status(0, pending=True))  # a message from before the action ended
    assert handle.poll() is GoalStatus.RUNNING
    handle.ended = (handle.ended[0], handle.ended[1] - 2.0)  # later messages are made after it ended
    truth.set([], faults=status(0, pending=True))
    assert handle.poll() is GoalStatus.RUNNING  # the item is still falling
    truth.set([], faults=status(1, pending=False))
    assert handle.poll() is GoalStatus.RUNNING  # published, but not here yet
    feed.on_message(json.dumps(SLIP))
    assert handle.poll() is GoalStatus.SUCCEEDED


def test_a_failed_action_keeps_its_reason_and_cancel_reaches_the_skill():
    truth = StaticTruth()
    truth.set([], faults=status())
    inner = Manual("place")
    handle = Settled(inner, FaultFeed("/vexm/faults"), truth, timeout=0.0)
    inner.fail("arm stalled")
    handle.poll()
    time.sleep(0.01)
    assert handle.poll() is GoalStatus.FAILED and handle.reason == "arm stalled"
    other = Manual("approach")
    running = Settled(other, FaultFeed("/vexm/faults"), truth)
    running.cancel()
    assert other.cancelled and running.status is GoalStatus.CANCELLED


# ---------------------------------------------------------------- scoring, with the sim world's code


def test_served_faults_are_logged_and_scored_as_the_sim_worlds(tmp_path):
    truth = SubscribingTruth()
    truth.set([], faults=status())
    world = make_world(truth, FaultFeed.attach(truth))
    assert world.faults_scored
    log = RunLog(tmp_path / "run")
    rt = Runtime(SimpleNamespace(initial_state=()), world, log)
    turn = step("turn", "robot", "table")
    handle = world.start(turn)
    assert isinstance(handle, Settled)

    def backend_publishes():  # once the action ended, the fault comes out, and the truth says it was published
        if handle.ended is not None and not feed_sent:
            truth.topics["/vexm/faults"](json.dumps({**SLIP, "fault": "base_turned", "changed": ["-(infront robot table)"]}))
            feed_sent.append(True)
        truth.set([], faults=status(1 if feed_sent else 0))

    feed_sent: list[bool] = []
    assert poll_until_done(handle, between=backend_publishes) is GoalStatus.SUCCEEDED
    rt.collect_faults(plan_id=7)
    # the post-check that fails next detects it; the plan's goal check that holds then recovers it
    log.event("check", plan=7, step=turn.name, phase="post", atoms={}, loss=1.0, holds=False)
    log.event("check", plan=7, step="goal", phase="goal", atoms={}, loss=0.0, holds=True)
    log.close()
    events = [json.loads(line) for line in (tmp_path / "run" / "events.jsonl").read_text().splitlines()]
    fault = next(e for e in events if e["event"] == "fault")
    assert {k: fault[k] for k in ("kind", "step", "changed", "effective", "plan")} == {
        "kind": "base_turned", "step": turn.name, "changed": ["-(infront robot table)"], "effective": True, "plan": 7}
    score = score_faults(events)
    assert [ids for _, ids in score.detections] == [[0]]
    assert score.faults[0]["id"] == 0 and score.faults[0]["detected"] and score.faults[0]["recovered"]


def test_a_repair_takes_the_bases_pose_from_the_truth():
    truth = StaticTruth()
    world = make_world(truth, None)
    assert not world.faults_scored
    truth.set(["(on cup table)"], robot=(-1.8, -2.3, math.pi / 2 + 2.0))  # the wheels slipped: the odometry did not see it
    assert world.rig.localizer.pose()[2] == pytest.approx(math.pi / 2, abs=1e-6)
    assert world.perceive_about(["cup"]) == {Atom("on", ("cup", "table")): 1.0}
    assert world.rig.localizer.pose() == pytest.approx((-1.8, -2.3, math.pi / 2 + 2.0 - 2 * math.pi), abs=1e-6)


def test_the_served_backend_numbers_its_records_and_says_when_one_may_still_come():
    import io

    from vexm_bt.serve.faults import ServedFaults

    sent = []
    lab = SimpleNamespace(scene=SimpleNamespace(time=1.5, unsettled=False))
    truth = SimpleNamespace(atoms_now=lambda fresh=False: {Atom("on", ("cup", "floor"))})
    faults = ServedFaults("grasp_slip:0.5", 1, lab, truth, lambda topic, msg: sent.append((topic, json.loads(msg["data"]))),
                          stream=io.StringIO())
    assert faults.status() == {"topic": "/vexm/faults", "spec": "grasp_slip:0.5", "published": 0, "pending": False}
    assert faults.status(motion_pending=True)["pending"]  # a base motion that has not ended may still draw one
    faults.when_settled("grasp_slip", "lift cup", {Atom("holding", ("robot", "cup"))}, item="cup")
    assert faults.status()["pending"]
    faults.step(0.02)
    assert not faults.status()["pending"] and faults.status()["published"] == 1
    assert [(t, m["seq"], m["changed"]) for t, m in sent] == [("/vexm/faults", 1, ["+(on cup floor)", "-(holding robot cup)"])]
    assert not ServedFaults("", 1, lab, truth, sent.append).status(motion_pending=True)["pending"]  # nothing armed


def test_an_effect_under_way_is_pending_after_an_experiment_disarmed_its_last_kind():
    import io

    from vexm_bt.experiment.faults import OnceInjector
    from vexm_bt.serve.faults import ServedFaults

    lab = SimpleNamespace(scene=SimpleNamespace(time=1.5, unsettled=False))
    truth = SimpleNamespace(atoms_now=lambda fresh=False: set())
    faults = ServedFaults("", 1, lab, truth, lambda topic, msg: None, stream=io.StringIO())
    faults.injector = OnceInjector(["person_moved"])  # as an experiment arms an episode
    assert faults.draw("approach", ("robot", "here", "person")) == "person_moved" and not faults.armed
    walked = []
    faults.run(lambda dt: walked.append(dt) or len(walked) >= 3)  # the person walks off for three steps
    assert faults.status()["pending"]  # the robot run waits for its record
    for _ in range(3):
        faults.step(0.1)
    assert not faults.status()["pending"]


def test_a_miss_is_recorded_against_where_the_let_go_item_would_have_landed(monkeypatch):
    """The served lab's place_miss record, as the sim world's, starts from the item where the let-go would have put
    it (in the container under the hand, else on the highest support), so the failing Inside is one it changed."""
    import io

    import numpy as np

    pytest.importorskip("pybullet")
    from vexm_bt.serve.faults import ServedFaults
    from vexm_bt.worlds.sim import SimConfig, SimWorld

    world = SimWorld(SimConfig(seed=3, checks="oracle", search="scan"))
    try:
        lab = world.lab
        faults = ServedFaults("", 1, lab, world.truth, lambda topic, msg: None, stream=io.StringIO())
        props = lab.scene.layout.props
        rect, z0, _ = props["toolbox"].inner()
        table = max(props["table"].supports(), key=lambda s: s.z)
        for point, want in (((rect.cx, rect.cy, z0 + 0.15), Atom("inside", ("hammer", "toolbox"))),
                            ((table.rect.cx, table.rect.cy, table.z + 0.1), Atom("on", ("hammer", "table"))),
                            ((table.rect.cx, table.rect.cy, table.z - 0.3), Atom("on", ("hammer", "floor")))):
            monkeypatch.setattr(lab.scene.robot, "tcp", lambda p=point: np.asarray(p, dtype=float))
            assert faults._landing("hammer") == {want}
    finally:
        world.close()
