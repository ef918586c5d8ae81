"""The served lab's robot in-process and in lockstep: the robot world on the simulator without its protocols.

``vexm sim serve`` puts the lab's core (:class:`~vexm_bt.serve.core.LabCore`: the device bridges, the
device-level faults, the ground truth) behind the P2OS, PTU-46 and rosbridge protocols, in real time.
Here the same core is driven by in-process devices that implement the driver interfaces the skills
use (``Base``, ``Arm``, ``PanTilt``, ``Camera`` and a truth feed), so :class:`~vexm_bt.worlds.robot.RobotWorld`
runs a tree on the simulator through the same skills, bridges and faults as on the served robot, minus
the wire. Time is the simulator's: it advances by one slice (:data:`SLICE` s) each time a device goal is
polled, and while the run waits on faults still settling, so a run takes as long as its computing,
not as long as the robot's motions, and the same seed gives the same run.

Each device follows the protocol driver it stands in for: the base rotates then drives on its
odometry, as :class:`~vexm_bt.drivers.p2os.P2OSBase` does (its control step is that driver's), and a stall
fails the move; the head moves at its speed to positions quantised to the PTU-46's steps; the arm's
goals are the kinova-ros goals :class:`~vexm_bt.drivers.jaco_rosbridge.JacoRosbridge` sends, in finger
encoder units and Jaco degrees; the camera's depth is the topic's millimetres.
"""

from __future__ import annotations

import io
import itertools
import json
import math
import shutil
import tempfile
import threading
from pathlib import Path

import numpy as np

from vexm_bt.drivers.base import (
    Arm,
    ArmLimits,
    ArmState,
    Base,
    BaseLimits,
    Camera,
    FlagConnection,
    Frame,
    PanTilt,
    PanTiltLimits,
    PanTiltState,
    Pose2D,
)
from vexm_bt.drivers.goals import DoneGoal, GoalHandle, GoalStatus
from vexm_bt.drivers.jaco_rosbridge import JacoConfig, pose_goal
from vexm_bt.drivers.p2os import P2OSConfig, _MoveRelative
from vexm_bt.emulate.actionlib import PREEMPTED, SUCCEEDED
from vexm_bt.robot.truth import TruthFeed, TruthSnapshot, parse_truth
from vexm_bt.serve.core import LabCore
from vexm_bt.serve.faults import TOPIC as FAULT_TOPIC
from vexm_bt.serve.truth import TruthPublisher
from vexm_bt.sim.render import sensor_depth

SLICE = 0.1  # s of sim time per poll of a device goal: the P2OS's SIP period
RATE = 50.0  # core steps a second of sim time, as vexm sim serve's loop
# the devices as vexm sim serve's robot file sets them (vexm_bt/serve/loop.py: LabServer.write_files)
BASE = P2OSConfig(limits=BaseLimits(max_linear=0.5, max_angular=1.0, max_distance=5.0), move_linear=0.5, move_angular=1.0)
ARM = JacoConfig(limits=ArmLimits(reach=0.9, workspace_min_z=-0.7))
HEAD_SPEED = 2.0  # rad/s


class Lockstep:
    """The core and its clock: :meth:`advance` runs the core's fixed steps for a slice of sim time."""

    inline_work = True  # nothing moves unless polled: a look's work runs in the tick (drivers.goals.WorkerGoal)

    def __init__(self, core: LabCore, slice_s: float = SLICE, rate: float = RATE):
        self.core, self.slice, self.dt = core, slice_s, 1.0 / rate
        self.lock = threading.RLock()  # pybullet is one client: a look's thread and the tree's take turns

    def now(self) -> float:
        return self.core.scene.time

    def idle(self) -> None:
        """A skill waits (vexm_bt.robot.motion.Wait): the lab moves on by a slice."""
        self.advance()

    def advance(self, seconds: float | None = None) -> None:
        with self.lock:
            for _ in range(max(1, round((self.slice if seconds is None else seconds) / self.dt))):
                self.core.step(self.dt)


# ------------------------------------------------------------------ base


class _BaseMove(_MoveRelative):
    """The P2OS driver's move, its control step run on each poll, then the lab moved on by a slice."""

    sliced = False  # the stall flag speaks of this move only after its first slice (before, of the last one's bump)

    def _poll(self) -> None:
        stalled = self.sliced and self.base.bridge.stalled()
        self.control(stalled, stalled)
        if not self.status.done:
            self.base.clock.advance()
            self.sliced = True


class LoopbackBase(FlagConnection, Base):
    """The Pioneer over :class:`~vexm_bt.serve.base.BaseBridge`: velocities in, odometry (slips unseen) out."""

    def __init__(self, clock: Lockstep, config: P2OSConfig = BASE):
        self.clock, self.bridge, self.config = clock, clock.core.base, config
        self.limits = config.limits
        self._goal: GoalHandle | None = None

    def _preempt(self, why: str) -> None:
        goal = self._goal
        if goal is not None and not goal.status.done:
            goal._finish(GoalStatus.CANCELLED, why)

    def set_velocity(self, linear: float, angular: float) -> None:
        self._preempt("preempted by set_velocity")
        self._command_velocity(linear, angular)

    def stop(self) -> None:
        self._preempt("stopped")
        self._halt()

    def move_relative(self, forward: float, rotate: float) -> GoalHandle:
        name = f"loopback move_relative({forward:.3f} m, {math.degrees(rotate):.1f} deg)"
        if not self.is_connected:
            return DoneGoal(name, error="Pioneer not connected (the lab was closed)")
        if abs(forward) > self.limits.max_distance:
            return DoneGoal(name, error=f"refused: {abs(forward):.2f} m is beyond max_distance {self.limits.max_distance} m")
        self._preempt("preempted by a newer move_relative")
        self._goal = goal = _BaseMove(self, name, forward, rotate, now=self.clock.now)
        return goal

    def odometry(self) -> Pose2D:
        return Pose2D(*self.bridge.odometry())

    @property
    def stalled(self) -> bool:
        return self.bridge.stalled()

    # what the P2OS move calls
    def _command_velocity(self, linear: float, angular: float) -> None:
        self.bridge.drive(*self.clip_velocity(linear, angular))

    def _halt(self) -> None:
        self.bridge.drive(0.0, 0.0)


# ------------------------------------------------------------------ head


class _HeadMove(GoalHandle):
    def __init__(self, head: LoopbackHead, name: str, target: tuple[float, float]):
        super().__init__(name)
        self.head, self.target = head, target
        self.deadline = head.clock.now() + 10.0  # s: the PTU-46 driver's move_timeout

    def _poll(self) -> None:
        head = self.head
        step = head.speed * head.clock.slice
        head.position = tuple(p + max(-step, min(step, t - p)) for p, t in zip(head.position, self.target))
        head.bridge.moved(*head.position)
        head.clock.advance()
        if all(abs(p - t) < 1e-9 for p, t in zip(head.position, self.target)):
            self.succeed()
        elif head.clock.now() > self.deadline:
            self.fail("PTU-46 did not reach the goal within 10.0 s")


class LoopbackHead(FlagConnection, PanTilt):
    """The PTU-46 over :class:`~vexm_bt.serve.head.HeadBridge`: both axes at one speed, to whole position steps."""

    def __init__(self, clock: Lockstep, speed: float = HEAD_SPEED, limits: PanTiltLimits | None = None):
        self.clock, self.bridge = clock, clock.core.head
        self.limits = limits or PanTiltLimits()
        self.speed = min(abs(speed), self.limits.max_speed)
        self.position: tuple[float, float] = tuple(self.bridge.start())
        self._goal: GoalHandle | None = None

    def move_to(self, pan: float, tilt: float) -> GoalHandle:
        name = f"loopback move_to({math.degrees(pan):.1f}, {math.degrees(tilt):.1f}) deg"
        reason = self.check_angles(pan, tilt)
        if reason:
            return DoneGoal(name, error=f"refused, not sent: {reason}")
        res = self.limits.resolution
        target = (round(pan / res) * res, round(tilt / res) * res)
        if self._goal is not None and not self._goal.status.done:
            self._goal._finish(GoalStatus.CANCELLED, "preempted by a newer move_to")
        self._goal = goal = _HeadMove(self, name, target)
        return goal

    def set_speed(self, speed: float) -> None:
        self.speed = min(abs(speed), self.limits.max_speed)

    def state(self) -> PanTiltState:
        moving = self._goal is not None and not self._goal.status.done
        return PanTiltState(*self.position, moving=moving)

    def stop(self) -> None:
        if self._goal is not None and not self._goal.status.done:
            self._goal.cancel()


# ------------------------------------------------------------------ arm


class _ArmGoal(GoalHandle):
    """One kinova-ros goal given to :class:`~vexm_bt.serve.arm.ArmBridge`; finished by its result."""

    def __init__(self, arm: LoopbackArm, name: str, kind: str, message: dict):
        super().__init__(name)
        self.arm, self.kind, self.gid = arm, kind, f"loopback-{next(arm.ids)}"
        self.deadline = arm.clock.now() + arm.config.goal_timeout
        self.outcome: tuple[int, str] | None = None
        arm.bridge.start_goal(kind, self.gid, message, self._done)

    def _done(self, code: int, text: str, _result: dict) -> None:
        self.outcome = (code, text)

    def _poll(self) -> None:
        if self.outcome is None:
            self.arm.clock.advance()
        if self.outcome is not None:
            code, text = self.outcome
            if code == SUCCEEDED:
                self.succeed()
            elif code == PREEMPTED:
                self.fail(f"{self.kind} goal preempted by the kinova driver {text}".strip())
            else:
                self.fail(f"{self.kind} goal aborted by the kinova driver{': ' + text if text else ''}")
        elif self.arm.clock.now() > self.deadline:
            self.fail(f"{self.kind} goal timed out after {self.arm.config.goal_timeout} s (cancelled)")
            self.arm.bridge.cancel_goal(self.kind, self.gid)

    def _cancel(self) -> None:
        self.arm.bridge.cancel_goal(self.kind, self.gid)


class LoopbackArm(FlagConnection, Arm):
    """The Jaco over :class:`~vexm_bt.serve.arm.ArmBridge`, with the goals the rosbridge driver sends."""

    def __init__(self, clock: Lockstep, config: JacoConfig = ARM):
        self.clock, self.bridge, self.config = clock, clock.core.arm, config
        self.limits = config.limits
        self.ids = itertools.count(1)
        self._goals: list[_ArmGoal] = []
        self._needs_start = False

    def _send(self, name: str, kind: str, message: dict) -> GoalHandle:
        if self._needs_start:  # after a stop the driver calls in/start before the next goal
            self.bridge.call("start")
            self._needs_start = False
        goal = _ArmGoal(self, name, kind, message)
        self._goals = [g for g in self._goals if not g.status.done] + [goal]
        return goal

    def move_joints(self, joints: tuple[float, ...]) -> GoalHandle:
        name = f"loopback move_joints({', '.join(f'{math.degrees(q):.1f}' for q in joints)}) deg"
        reason = self.check_joints(tuple(joints))
        if reason:
            return DoneGoal(name, error=f"refused, not sent: {reason}")
        return self._send(name, "joints", {"angles": {f"joint{i + 1}": math.degrees(q) for i, q in enumerate(joints)}})

    def move_cartesian(self, xyz: tuple[float, float, float]) -> GoalHandle:
        name = f"loopback move_cartesian({', '.join(f'{v:.3f}' for v in xyz)}) m"
        reason = self.check_cartesian(tuple(xyz))
        if reason:
            return DoneGoal(name, error=f"refused, not sent: {reason}")
        return self._send(name, "pose", pose_goal(self.config, xyz))

    def set_hand(self, closed: bool) -> GoalHandle:
        value = self.config.finger_closed if closed else self.config.finger_open
        return self._send(f"loopback set_hand({'closed' if closed else 'open'})", "fingers",
                          {"fingers": {f"finger{i}": value for i in (1, 2, 3)}})

    def state(self) -> ArmState:
        joints, fingers = self.bridge.joint_state()
        mean = sum(fingers) / len(fingers)
        closure = mean / self.config.finger_closed if self.config.finger_closed > 0 else None
        return ArmState(joints=tuple(math.radians(q) for q in joints[:len(self.limits.joint_lower)]),
                        hand_closed=mean > (self.config.finger_open + self.config.finger_closed) / 2, closure=closure)

    def stop(self) -> None:
        for goal in self._goals:
            if not goal.status.done:
                goal.cancel()
        self.bridge.call("stop")
        self._needs_start = True


# ------------------------------------------------------------------ camera and truth


class LoopbackCamera(FlagConnection, Camera):
    """The Xtion: the shared render as it is now, depth with the sensor's noise in whole millimetres (as the topic)."""

    def __init__(self, clock: Lockstep, seed: int):
        self.clock, self.view = clock, clock.core.view
        self.rng = np.random.default_rng(seed + 2)  # the served camera topics' stream
        self._stamp = 0.0

    def read(self) -> Frame:
        with self.clock.lock:
            shot = self.view.current(fresh=True)
            model = self.view.model
            depth = (np.round(sensor_depth(shot.depth, model, self.rng) * 1000.0) / 1000.0).astype(np.float32)
            self._stamp = max(self.clock.now(), self._stamp + 1e-6)  # a newer frame reads newer
            return Frame(shot.rgb.copy(), depth, model.intrinsics, self._stamp)


class LoopbackTruth(TruthFeed):
    """The truth messages of ``/vexm/truth``, made when asked; the fault records delivered to their subscribers.

    While a fault may still come of what just happened (an item settling, a base motion not yet counted
    as ended), each message moves the lab on by a slice: the run waits on the backend, and time passes.
    """

    def __init__(self, clock: Lockstep, subscribers: dict[str, list]):
        self.clock = clock
        self._publisher = TruthPublisher(clock.core.truth, server=None, faults=clock.core.fault_status)
        self._subscribers = subscribers  # topic -> callbacks, which the lab's fault records are handed to

    def subscribe(self, topic: str, callback) -> bool:
        if topic != FAULT_TOPIC:
            return False
        self._subscribers.setdefault(topic, []).append(callback)
        return True

    def latest(self) -> TruthSnapshot | None:
        with self.clock.lock:
            if self.clock.core.fault_status()["pending"]:
                self.clock.advance()
            return parse_truth(json.dumps(self._publisher.message()))


class LoopbackLab:
    """The core, its lockstep clock and its devices; :meth:`rig` makes the robot rig over them."""

    def __init__(self, seed: int, faults: str = "", init_atoms=None):
        self._subscribers: dict[str, list] = {}
        # the records go to the run's log as its fault events: no copy on stderr, as vexm sim serve's own output
        self.core = LabCore(seed, faults, self._publish, init_atoms, lockstep=True, fault_stream=io.StringIO())
        self.clock = Lockstep(self.core)
        self.truth = LoopbackTruth(self.clock, self._subscribers)
        self.seed = seed
        self._dir = Path(tempfile.mkdtemp(prefix="vexm-loopback-"))

    def _publish(self, topic: str, message: dict) -> None:
        for callback in self._subscribers.get(topic, ()):
            callback(message["data"])

    def rig(self):
        from vexm_bt.robot.lab_map import load_map
        from vexm_bt.robot.rig import Backend, RobotRig
        from vexm_bt.sim.lab_map_export import write_lab_map

        lab_map = load_map(write_lab_map(self.core.scene.layout, self._dir / "lab.map.yaml",
                                         f"the simulated lab of seed {self.seed}, in-process"))
        clock = self.clock
        devices = {"base": LoopbackBase(clock), "arm": LoopbackArm(clock), "pan_tilt": LoopbackHead(clock),
                   "camera": LoopbackCamera(clock, self.seed)}
        backends = {role: Backend(role, "loopback", f"{type(d).__module__}:{type(d).__name__}", f"in-process lab, seed {self.seed}")
                    for role, d in {**devices, "truth": self.truth}.items()}
        return RobotRig(devices, lab_map, self.truth, backends, odometry="world", source="", clock=clock)

    def close(self) -> None:
        self.core.close()
        shutil.rmtree(self._dir, ignore_errors=True)
