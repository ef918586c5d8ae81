"""Goals over the driver interfaces: drive a path with ``Base.move_relative``, aim the head, reach a world point.

Everything here talks to :class:`~vexm_bt.drivers.base.Base`, ``Arm`` and ``PanTilt`` only, and
returns goal handles that never block a tick and stop their device when cancelled.
"""

from __future__ import annotations

import dataclasses
import math
import time
from collections.abc import Sequence
from typing import Any

import numpy as np

from vexm_bt.drivers.base import Arm, Base, Camera, PanTilt
from vexm_bt.drivers.goals import DoneGoal, GoalHandle, GoalStatus
from vexm_bt.robot import body
from vexm_bt.robot.plane import wrap

POSITION_TOLERANCE = 0.03  # m: the last waypoint is reached
WAYPOINT_TOLERANCE = 0.10  # m: a waypoint on the way (a corner round furniture, with clearance to spare) is passed
ANGLE_TOLERANCE = 0.03  # rad: a heading is reached
REVERSE_WITHIN = 0.4  # m: a short move to a point behind backs off instead of turning round
CORRECTIONS = 3  # extra moves a leg may take to make up for what odometry says was missed
TIMEOUT_RETRIES = 4  # moves of one drive that may run out of time and be taken up again (a backend behind real time)
BACK_OUT = 0.15  # m a drive whose wheels stalled moves straight out of the tight spot before it tries again
BACK_OUTS = 2  # times one drive may do so


class WallClock:
    """A robot's time is the wall's: while a skill waits, the world moves on by itself."""

    now = staticmethod(time.monotonic)
    inline_work = False  # a look's work runs in a thread of its own while the devices move (drivers.goals.WorkerGoal)

    def idle(self) -> None:
        """Nothing to do: time passes anyway."""


WALL = WallClock()


@dataclasses.dataclass
class Devices:
    """The robot's devices by role (the camera is optional: oracle checks need none)."""

    base: Base
    arm: Arm
    head: PanTilt
    camera: Camera | None = None
    clock: Any = WALL  # the time the devices run on (WallClock; a lockstep lab's own)


class Localizer:
    """The base's pose in the map's world frame, from odometry.

    The map's world frame is the odometry frame (``offset`` identity), unless ``calibrate``
    was told where the robot stands now (``odometry: start`` in the robot file: the odometry
    starts at zero where the map's ``robot_start`` is).
    """

    def __init__(self, base: Base):
        self.base = base
        self.offset = (0.0, 0.0, 0.0)  # world pose of the odometry frame's origin

    def calibrate(self, world_pose: Sequence[float]) -> None:
        o = self.base.odometry()
        yaw = wrap(world_pose[2] - o.theta)
        c, s = math.cos(yaw), math.sin(yaw)
        self.offset = (world_pose[0] - (c * o.x - s * o.y), world_pose[1] - (s * o.x + c * o.y), yaw)

    def pose(self) -> tuple[float, float, float]:
        o = self.base.odometry()
        ox, oy, oyaw = self.offset
        c, s = math.cos(oyaw), math.sin(oyaw)
        return ox + c * o.x - s * o.y, oy + s * o.x + c * o.y, wrap(oyaw + o.theta)


class Wait(GoalHandle):
    """Let time pass (things settle after the hand opens) on the devices' clock: the wall's on a robot; on a
    lab stepped in lockstep (vexm_bt.serve.loopback) each poll moves it on, since nothing else would."""

    def __init__(self, seconds: float, name: str = "wait", clock=WALL):
        super().__init__(name)
        self.clock = clock
        self.until = clock.now() + seconds

    def _poll(self) -> None:
        if self.clock.now() >= self.until:
            self.succeed()
        else:
            self.clock.idle()


class DriveGoal(GoalHandle):
    """Follow waypoints (world x, y), then turn to a final heading, one ``move_relative`` per leg.

    Each leg's move is computed from the pose when it starts (closed loop on odometry); legs
    longer than the base's ``max_distance`` are split; a short leg to a point behind backs off.
    Where the wheels stall (the base pushed against something: a turn in place beside a table's corner),
    it moves BACK_OUT straight back, or ahead where ``free(x, y, yaw)`` says only that is clear, and tries
    again from there (BACK_OUTS times): the same move from the same spot stalls again.
    """

    def __init__(self, base: Base, where: Localizer, waypoints: Sequence[tuple[float, float]], final_yaw: float | None,
                 name: str = "drive", reverse_ok: bool = True, free=None):
        super().__init__(name)
        self.base, self.where, self.free = base, where, free
        self.backing_out = False
        self.back_outs = 0
        self.stall_reason = ""
        self.legs = [tuple(map(float, w)) for w in waypoints]
        self.final_yaw = final_yaw
        self.reverse_ok = reverse_ok
        self.current: GoalHandle | None = None
        self.tries = 0
        self.moves = 0
        self.timeouts = 0

    @property
    def feedback(self) -> str:
        return f"{self.name}: {len(self.legs)} legs left"

    def _next(self) -> GoalHandle | None:
        while True:
            x, y, yaw = self.where.pose()
            if self.legs:
                gx, gy = self.legs[0]
                dist = math.hypot(gx - x, gy - y)
                tolerance = POSITION_TOLERANCE if len(self.legs) == 1 else WAYPOINT_TOLERANCE
                if dist < tolerance or self.tries > CORRECTIONS:
                    self.legs.pop(0)
                    self.tries = 0
                    continue
                rotate = wrap(math.atan2(gy - y, gx - x) - yaw)
                forward = dist
                if self.reverse_ok and dist < REVERSE_WITHIN and abs(rotate) > math.pi / 2:
                    rotate, forward = wrap(rotate + math.pi), -dist
                forward = math.copysign(min(abs(forward), self.base.limits.max_distance), forward)
                self.tries += 1
                return self.base.move_relative(forward, rotate)
            if self.final_yaw is not None:
                err = wrap(self.final_yaw - yaw)
                if abs(err) < ANGLE_TOLERANCE or self.tries > CORRECTIONS:
                    self.final_yaw = None
                    self.tries = 0
                    continue
                self.tries += 1
                return self.base.move_relative(0.0, err)
            return None

    def _poll(self) -> None:
        if self.current is None:
            self.current = self._next()
            if self.current is None:
                self.succeed()
                return
            self.moves += 1
        status = self.current.poll()
        if status is GoalStatus.RUNNING:
            return
        if self.backing_out:
            self.backing_out = False
            if status is not GoalStatus.SUCCEEDED:  # no way out either: the stall it backed out of is the reason
                self.fail(self.stall_reason)
                return
            self.current, self.tries = None, 0
            return
        if status is not GoalStatus.SUCCEEDED:
            # a move that ran out of time (a slow base, a long way) is taken up again from where odometry says it is
            if "did not finish" in self.current.reason and self.timeouts < TIMEOUT_RETRIES:
                self.timeouts += 1
                self.current = None
                return
            if "stall" in self.current.reason and self.back_outs < BACK_OUTS:
                self.back_outs += 1
                self.stall_reason = f"{self.current.name}: {self.current.reason}"
                self.current, self.backing_out = self.base.move_relative(self._way_out(), 0.0), True
                return
            self.fail(f"{self.current.name}: {self.current.reason}")
            return
        self.current = None

    def _way_out(self) -> float:
        """Straight back, unless only ahead is clear."""
        x, y, yaw = self.where.pose()
        if self.free is None:
            return -BACK_OUT
        clear = [d for d in (-BACK_OUT, BACK_OUT) if self.free(x + d * math.cos(yaw), y + d * math.sin(yaw), yaw)]
        return clear[0] if clear else -BACK_OUT

    def _cancel(self) -> None:
        if self.current is not None:
            self.current.cancel()
        try:
            self.base.stop()
        except Exception:  # a lost link: the driver already stopped what it could
            pass


def point_head(head: PanTilt, pose: Sequence[float], point, name: str = "look") -> GoalHandle:
    """Turn the head towards a world point, as far as its ranges allow."""
    if point is None:
        return DoneGoal(name)
    pan, tilt = body.head_angles(body.to_base(pose, point))
    return move_head(head, pan, tilt)


def move_head(head: PanTilt, pan: float, tilt: float) -> GoalHandle:
    lim = head.limits
    return head.move_to(float(np.clip(pan, lim.pan_min, lim.pan_max)), float(np.clip(tilt, lim.tilt_min, lim.tilt_max)))


def reach(arm: Arm, pose: Sequence[float], point, pitches=body.TOP_PITCHES, clamp: bool = False, name: str = "reach",
          roll: float = 0.0) -> GoalHandle:
    """Put the hand's grasp point at a world point: the joints from the arm's kinematics, sent with ``move_joints``."""
    joints, why = body.solve_reach(arm, body.to_base(pose, np.asarray(point, dtype=float)), pitches, clamp=clamp, roll=roll)
    if joints is None:
        return DoneGoal(name, f"{name}: {why}")
    return arm.move_joints(body.to_jaco(joints))


def stow(arm: Arm) -> GoalHandle:
    return arm.move_joints(body.to_jaco(body.STOW))
