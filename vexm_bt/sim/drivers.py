"""Simulated devices over one shared pybullet scene: Pioneer base, Jaco arm, PTU head, Xtion camera.

Goals are non-blocking: each ``poll()`` advances the device by one slice of simulated time
(``poll_dt`` seconds, kinematic interpolation at the device's speed) and lets dropped items
settle for as long, so a tick never waits on the simulator. Limits come from each device's
config dataclass and are enforced here.
"""

from __future__ import annotations

import dataclasses
import math
from collections.abc import Callable, Sequence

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
from vexm_bt.drivers.goals import DoneGoal, GoalHandle
from vexm_bt.robot.body import FRONT_PITCHES, TOP_PITCHES, from_jaco, inside_base, solve_reach, to_jaco  # noqa: F401
from vexm_bt.sim import robot as rb
from vexm_bt.sim.geometry import wrap
from vexm_bt.sim.render import CameraModel, render, sensor_depth

DEFAULT_POLL_DT = 0.4  # simulated seconds per poll


def sim_arm_limits(reach: float = 0.9, max_joint_speed: float = math.radians(36)) -> ArmLimits:
    """Jaco 2 limits for the simulated mount: its shoulder sits 0.71 m up, so the workspace floor is the room's."""
    return ArmLimits(max_joint_speed=max_joint_speed, reach=reach, workspace_min_z=-(rb.SHOULDER[2] - 0.01))


class _Device(FlagConnection):
    """Connection bookkeeping shared by the simulated devices."""

    def __init__(self, scene, poll_dt: float):
        self.scene = scene
        self.poll_dt = poll_dt
        self._connected = True  # the scene exists, so the device does


class _Motion(GoalHandle):
    """A goal that advances by one time slice per poll."""

    def __init__(self, name: str, device: _Device):
        super().__init__(name)
        self.device = device

    def _poll(self) -> None:
        if not self.device.is_connected:
            self.fail("device disconnected")
            return
        done = self.step(self.device.poll_dt)
        self.device.scene.sync()
        self.device.scene.advance(self.device.poll_dt)
        if done:
            self.succeed()

    def step(self, dt: float) -> bool:
        """Move for ``dt`` seconds; True when the goal is reached."""
        raise NotImplementedError


# ------------------------------------------------------------------ base


class _BaseMove(_Motion):
    """Rotate then drive, for each leg of a path; ends turning to a final heading."""

    def __init__(self, base: SimBase, legs: list[tuple[float, float]], final_yaw: float | None, name: str):
        super().__init__(name, base)
        self.base = base
        self.legs = list(legs)  # waypoints (x, y) in the world
        self.final_yaw = final_yaw

    def step(self, dt: float) -> bool:
        body = self.base.scene.robot
        budget = dt
        while budget > 1e-9:
            if self.legs:
                gx, gy = self.legs[0]
                dist = math.hypot(gx - body.x, gy - body.y)
                if dist < 1e-3:
                    self.legs.pop(0)
                    continue
                heading = math.atan2(gy - body.y, gx - body.x)
                reverse = self.base.reverse_ok and dist < 0.4 and abs(wrap(heading - body.yaw)) > math.pi / 2
                if reverse:  # short moves backwards: back off instead of turning round
                    heading = wrap(heading + math.pi)
                budget = self._turn(heading, budget)
                if budget <= 1e-9:
                    break
                v = self.base.cruise_linear
                d = min(dist, v * budget)
                sign = -1.0 if reverse else 1.0
                body.set_pose(body.x + sign * d * math.cos(body.yaw), body.y + sign * d * math.sin(body.yaw), body.yaw)
                budget -= d / v
                if d >= dist - 1e-9:
                    body.set_pose(gx, gy, body.yaw)
                    self.legs.pop(0)
            elif self.final_yaw is not None:
                budget = self._turn(self.final_yaw, budget)
                if abs(wrap(self.final_yaw - body.yaw)) < 1e-6:
                    self.final_yaw = None
            else:
                return True
        return not self.legs and self.final_yaw is None

    def _turn(self, heading: float, budget: float) -> float:
        body = self.base.scene.robot
        err = wrap(heading - body.yaw)
        w = self.base.cruise_angular
        turn = math.copysign(min(abs(err), w * budget), err)
        body.set_pose(body.x, body.y, wrap(body.yaw + turn))
        return budget - abs(turn) / w

    def _cancel(self) -> None:
        self.legs, self.final_yaw = [], None


class SimBase(_Device, Base):
    """The Pioneer 3 DX: a differential base driven kinematically at its cruise speeds."""

    def __init__(self, scene, limits: BaseLimits | None = None, cruise_linear: float = 0.8,
                 cruise_angular: float = math.radians(90), poll_dt: float = DEFAULT_POLL_DT):
        super().__init__(scene, poll_dt)
        self.limits = limits or BaseLimits()
        self.cruise_linear, self.cruise_angular = self.clip_velocity(cruise_linear, cruise_angular)
        self.reverse_ok = True
        self.velocity = (0.0, 0.0)
        scene.tickers.append(self._integrate)

    def set_velocity(self, linear: float, angular: float) -> None:
        self.velocity = self.clip_velocity(linear, angular)

    def _integrate(self, dt: float) -> None:
        v, w = self.velocity
        if v or w:
            body = self.scene.robot
            yaw = wrap(body.yaw + w * dt)
            body.set_pose(body.x + v * dt * math.cos(yaw), body.y + v * dt * math.sin(yaw), yaw)
            self.scene.sync()

    def stop(self) -> None:
        self.velocity = (0.0, 0.0)

    def move_relative(self, forward: float, rotate: float) -> GoalHandle:
        if abs(forward) > self.limits.max_distance:
            return DoneGoal("move_relative", f"move of {forward:.2f} m exceeds the {self.limits.max_distance} m limit")
        body = self.scene.robot
        yaw = wrap(body.yaw + rotate)
        goal = (body.x + forward * math.cos(yaw), body.y + forward * math.sin(yaw))
        return _RelativeMove(self, yaw, goal, f"move_relative({forward:.2f}, {rotate:.2f})")

    def go_to(self, waypoints: Sequence[tuple[float, float]], final_yaw: float | None, name: str = "go_to") -> GoalHandle:
        """Follow waypoints, then turn to ``final_yaw``; legs longer than the distance limit are split."""
        body = self.scene.robot
        prev, legs = (body.x, body.y), []
        for wp in waypoints:
            pieces = max(1, math.ceil(math.dist(prev, wp) / self.limits.max_distance))
            legs += [(prev[0] + (wp[0] - prev[0]) * k / pieces, prev[1] + (wp[1] - prev[1]) * k / pieces) for k in range(1, pieces + 1)]
            prev = wp
        return _BaseMove(self, legs, final_yaw, name)

    def odometry(self) -> Pose2D:
        body = self.scene.robot
        return Pose2D(body.x, body.y, body.yaw)


class _RelativeMove(_BaseMove):
    """move_relative: rotate in place, then drive straight along the new heading (either way)."""

    def __init__(self, base: SimBase, yaw: float, goal: tuple[float, float], name: str):
        super().__init__(base, [], yaw, name)
        self.yaw, self.goal = yaw, goal
        self.turned = False

    def step(self, dt: float) -> bool:
        body = self.base.scene.robot
        budget = dt
        if not self.turned:
            budget = self._turn(self.yaw, budget)
            self.turned = abs(wrap(self.yaw - body.yaw)) < 1e-6
        if self.turned and budget > 0:
            dist = math.dist((body.x, body.y), self.goal)
            d = min(dist, self.base.cruise_linear * budget)
            if dist > 1e-9:
                ux, uy = (self.goal[0] - body.x) / dist, (self.goal[1] - body.y) / dist
                body.set_pose(body.x + d * ux, body.y + d * uy, body.yaw)
            return d >= dist - 1e-9
        return False


# ------------------------------------------------------------------ arm


class _JointMove(_Motion):
    """Interpolate joints so all arrive together, no joint faster than its limit."""

    def __init__(self, device: _Device, getter, setter, target: Sequence[float], speed: float, name: str):
        super().__init__(name, device)
        self.getter, self.setter, self.target, self.speed = getter, setter, tuple(target), speed

    def step(self, dt: float) -> bool:
        q = np.array(self.getter(), dtype=float)
        delta = np.array(self.target) - q
        biggest = float(np.max(np.abs(delta))) if delta.size else 0.0
        frac = 1.0 if biggest <= self.speed * dt else self.speed * dt / biggest
        self.setter(tuple(q + frac * delta))
        return frac >= 1.0


class SimArm(_Device, Arm):
    """The Jaco 2 with its three-finger hand. Joint goals are in Jaco's convention (radians)."""

    def __init__(self, scene, limits: ArmLimits | None = None, poll_dt: float = DEFAULT_POLL_DT):
        super().__init__(scene, poll_dt)
        self.limits = limits or sim_arm_limits()
        self.hand_speed = 1.2  # rad/s of the fingers
        # where the grasp point was (world frame) when the fingers were last told to close; None once told to open:
        # the arm's own record of where it took hold (the vision checks ask the stream what it saw there)
        self.closed_at: np.ndarray | None = None
        # and where it was when they were last told to open (None until then): where the hand let go
        self.opened_at: np.ndarray | None = None
        # what lies between the fingers now (the lab's grasp rule), where they stop when closing; None: nothing known
        self.between_fingers: Callable[[], str | None] | None = None

    def _set(self, q) -> None:
        self.scene.robot.set_arm(q)

    def move_joints(self, joints: tuple[float, ...]) -> GoalHandle:
        why = self.check_joints(tuple(joints))
        if why:
            return DoneGoal("move_joints", why)
        return _JointMove(self, self.scene.robot.arm, self._set, from_jaco(joints), self.limits.max_joint_speed, "move_joints")

    def check_cartesian(self, xyz: tuple[float, float, float]) -> str | None:
        # the arm's base frame is the shoulder; keep the hand out of the robot's own body
        return super().check_cartesian(xyz) or inside_base(xyz)

    def solve(self, xyz_base: np.ndarray, pitches: Sequence[float], clamp: bool = False) -> tuple[tuple[float, ...] | None, str]:
        """Internal joint angles reaching a point of the robot's base frame, trying hand pitches in order."""
        return solve_reach(self, xyz_base, pitches, clamp)

    def move_cartesian(self, xyz: tuple[float, float, float]) -> GoalHandle:
        target = np.array(xyz, dtype=float) + np.array(rb.SHOULDER)
        joints, why = self.solve(target, TOP_PITCHES)
        if joints is None:
            return DoneGoal("move_cartesian", why)
        return _JointMove(self, self.scene.robot.arm, self._set, joints, self.limits.max_joint_speed, "move_cartesian")

    def move_world(self, point, pitches: Sequence[float] = TOP_PITCHES, clamp: bool = False, name: str = "reach") -> GoalHandle:
        """Put the grasp point at a world point (a sim helper the lab actions use)."""
        target = self.scene.robot.to_base(np.asarray(point, dtype=float))
        joints, why = self.solve(target, pitches, clamp=clamp)
        if joints is None:
            return DoneGoal(name, why)
        return _JointMove(self, self.scene.robot.arm, self._set, joints, self.limits.max_joint_speed, name)

    def stow(self) -> GoalHandle:
        return self.move_joints(to_jaco(rb.STOW))

    def set_hand(self, closed: bool) -> GoalHandle:
        # fingers stop on what they hold, or on what lies between them
        on_item = self.scene.held_by("robot") or (self.between_fingers is not None and self.between_fingers())
        target = (rb.FINGER_HOLD if on_item else rb.FINGER_CLOSED) if closed else rb.FINGER_OPEN
        body = self.scene.robot
        self.closed_at = body.tcp().copy() if closed else None
        if not closed:
            self.opened_at = body.tcp().copy()
        return _JointMove(self, lambda: (body.fingers(),), lambda q: body.set_fingers(q[0]), (target,), self.hand_speed,
                          "close hand" if closed else "open hand")

    def state(self) -> ArmState:
        body = self.scene.robot
        return ArmState(to_jaco(body.arm()), body.fingers() > rb.FINGER_CLOSED / 2, self.scene.held_by("robot"),
                        body.fingers() / rb.FINGER_CLOSED)

    def stop(self) -> None:
        """Kinematic joints stop the moment nothing moves them."""


# ------------------------------------------------------------------ pan-tilt


class SimPanTilt(_Device, PanTilt):
    """The PTU-46-17.5: angles quantised to its position resolution, moved at the set speed."""

    def __init__(self, scene, limits: PanTiltLimits | None = None, speed: float = math.radians(120), poll_dt: float = DEFAULT_POLL_DT):
        super().__init__(scene, poll_dt)
        self.limits = limits or PanTiltLimits()
        self.speed = min(speed, self.limits.max_speed)
        self._goal: GoalHandle | None = None

    def _quantise(self, angle: float) -> float:
        return round(angle / self.limits.resolution) * self.limits.resolution

    def move_to(self, pan: float, tilt: float) -> GoalHandle:
        why = self.check_angles(pan, tilt)
        if why:
            return DoneGoal("pan-tilt", why)
        body = self.scene.robot
        lim = self.limits
        target = (float(np.clip(self._quantise(pan), lim.pan_min, lim.pan_max)), float(np.clip(self._quantise(tilt), lim.tilt_min, lim.tilt_max)))
        self._goal = _JointMove(self, body.head, lambda q: body.set_head(*q), target, self.speed, "pan-tilt")
        return self._goal

    def point_at(self, point) -> GoalHandle:
        """Turn the head towards a world point, as far as the ranges allow (a sim helper)."""
        pan, tilt = self.scene.robot.head_angles_to(point)
        lim = self.limits
        return self.move_to(float(np.clip(pan, lim.pan_min, lim.pan_max)), float(np.clip(tilt, lim.tilt_min, lim.tilt_max)))

    def set_speed(self, speed: float) -> None:
        self.speed = float(np.clip(speed, 1e-3, self.limits.max_speed))

    def state(self) -> PanTiltState:
        pan, tilt = self.scene.robot.head()
        return PanTiltState(pan, tilt, self._goal is not None and not self._goal.status.done)


# ------------------------------------------------------------------ camera


class SimCamera(_Device, Camera):
    """The Xtion on the head: RGB plus depth in metres with the sensor's noise and holes."""

    def __init__(self, scene, model: CameraModel | None = None, seed: int = 0):
        super().__init__(scene, 0.0)
        self.model = model or CameraModel()
        self.rng = np.random.default_rng(seed)

    def read(self) -> Frame:
        eye, fwd, up = self.scene.robot.camera_pose()
        shot = render(self.scene.pb, self.model, eye, fwd, up, self.scene.layout.lighting)
        depth = sensor_depth(shot.depth, self.model, self.rng)
        pose = {"eye": eye.tolist(), "forward": fwd.tolist(), "up": up.tolist()}
        return Frame(shot.rgb, depth, self.model.intrinsics, self.scene.time, {"segmentation": shot.seg, "camera_pose": pose})


@dataclasses.dataclass
class SimRig:
    """The four simulated devices of the robot, over one scene."""

    base: SimBase
    arm: SimArm
    head: SimPanTilt
    camera: SimCamera

    @classmethod
    def create(cls, scene, camera: CameraModel | None = None, seed: int = 0) -> SimRig:
        cfg = scene.layout.robot_config
        b, a, h = cfg.get("base", {}), cfg.get("arm", {}), cfg.get("pantilt", {})
        dt = float(cfg.get("poll_dt", DEFAULT_POLL_DT))
        limits = BaseLimits(max_linear=b.get("max_linear", 1.2), max_angular=math.radians(b.get("max_angular_deg", 300)),
                            max_distance=b.get("max_distance", 5.0))
        base = SimBase(scene, limits, b.get("cruise_linear", 0.8), math.radians(b.get("cruise_angular_deg", 90)), dt)
        arm = SimArm(scene, sim_arm_limits(a.get("reach", 0.9), math.radians(a.get("max_joint_speed_deg", 36))), dt)
        head = SimPanTilt(scene, speed=math.radians(h.get("speed_deg", 120)), poll_dt=dt)
        return cls(base, arm, head, SimCamera(scene, camera, seed))
