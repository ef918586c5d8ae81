"""Small fake devices behind the Base, Arm, PanTilt interfaces, for the robot skills' tests.

Each motion finishes after ``polls`` polls (moving a fraction each poll), records what it was
asked, and stops where it is when cancelled or stopped.
"""

from __future__ import annotations

import math

from vexm_bt.drivers.base import (
    Arm,
    ArmLimits,
    ArmState,
    Base,
    BaseLimits,
    FlagConnection,
    PanTilt,
    PanTiltLimits,
    PanTiltState,
    Pose2D,
)
from vexm_bt.drivers.goals import DoneGoal, GoalHandle


class _Stepped(GoalHandle):
    def __init__(self, name: str, device, apply, polls: int):
        super().__init__(name)
        self.device, self.apply, self.polls, self.done = device, apply, polls, 0

    def _poll(self) -> None:
        if not self.device.is_connected:
            self.fail("device disconnected")
            return
        self.done += 1
        self.apply(self.done / self.polls)
        if self.done >= self.polls:
            self.succeed()

    def _cancel(self) -> None:
        self.device.stops += 1


class FakeBase(FlagConnection, Base):
    def __init__(self, x: float = 0.0, y: float = 0.0, theta: float = 0.0, polls: int = 3):
        self.limits = BaseLimits(max_distance=3.0)
        self.pose = Pose2D(x, y, theta)
        self.polls = polls
        self.moves: list[tuple[float, float]] = []
        self.velocities: list[tuple[float, float]] = []
        self.stops = 0
        self.goal: GoalHandle | None = None

    def set_velocity(self, linear: float, angular: float) -> None:
        self.velocities.append(self.clip_velocity(linear, angular))

    def move_relative(self, forward: float, rotate: float) -> GoalHandle:
        if abs(forward) > self.limits.max_distance:
            return DoneGoal("move_relative", f"refused: {forward} m")
        self.moves.append((forward, rotate))
        start = Pose2D(self.pose.x, self.pose.y, self.pose.theta)
        yaw = start.theta + rotate

        def apply(f: float) -> None:
            self.pose = Pose2D(start.x + f * forward * math.cos(yaw), start.y + f * forward * math.sin(yaw),
                               math.atan2(math.sin(start.theta + f * rotate), math.cos(start.theta + f * rotate)))
        self.goal = _Stepped(f"move_relative({forward:.2f}, {rotate:.2f})", self, apply, self.polls)
        return self.goal

    def odometry(self) -> Pose2D:
        return Pose2D(self.pose.x, self.pose.y, self.pose.theta)

    def stop(self) -> None:
        self.stops += 1
        if self.goal is not None and not self.goal.status.done:
            self.goal.cancel()


class FakeArm(FlagConnection, Arm):
    def __init__(self, joints: tuple[float, ...] | None = None, polls: int = 2, limits: ArmLimits | None = None):
        from vexm_bt.robot.body import STOW, to_jaco

        self.limits = limits or ArmLimits(workspace_min_z=-0.70)  # mounted as in the simulator: the floor is in reach
        self.joints = tuple(joints) if joints is not None else to_jaco(STOW)
        self.closed = False
        self.polls = polls
        self.commands: list[tuple[str, object]] = []
        self.stops = 0

    def move_joints(self, joints: tuple[float, ...]) -> GoalHandle:
        why = self.check_joints(tuple(joints))
        if why:
            return DoneGoal("move_joints", why)
        self.commands.append(("joints", tuple(joints)))
        start = self.joints

        def apply(f: float) -> None:
            self.joints = tuple(a + f * (b - a) for a, b in zip(start, joints))
        return _Stepped("move_joints", self, apply, self.polls)

    def move_cartesian(self, xyz):
        self.commands.append(("cartesian", tuple(xyz)))
        return DoneGoal("move_cartesian")

    def set_hand(self, closed: bool) -> GoalHandle:
        self.commands.append(("hand", closed))

        def apply(f: float) -> None:
            if f >= 1:
                self.closed = closed
        return _Stepped("set_hand", self, apply, 1)

    def state(self) -> ArmState:
        return ArmState(self.joints, self.closed)

    def stop(self) -> None:
        self.stops += 1


class FakePanTilt(FlagConnection, PanTilt):
    def __init__(self, polls: int = 1):
        self.limits = PanTiltLimits()
        self.pan = self.tilt = 0.0
        self.polls = polls
        self.moves: list[tuple[float, float]] = []
        self.stops = 0

    def move_to(self, pan: float, tilt: float) -> GoalHandle:
        why = self.check_angles(pan, tilt)
        if why:
            return DoneGoal("pan-tilt", why)
        self.moves.append((pan, tilt))

        def apply(f: float) -> None:
            if f >= 1:
                self.pan, self.tilt = pan, tilt
        return _Stepped("pan-tilt", self, apply, self.polls)

    def set_speed(self, speed: float) -> None:
        pass

    def state(self) -> PanTiltState:
        return PanTiltState(self.pan, self.tilt)

    def stop(self) -> None:
        self.stops += 1
