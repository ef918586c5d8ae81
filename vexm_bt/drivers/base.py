"""Driver interfaces: what the simulator and the real devices both implement.

Every motion command returns a :class:`~vexm_bt.drivers.goals.GoalHandle` at once, so a
tree leaf can start it in ``initialise()``, poll it in ``update()`` and cancel it in
``terminate()``. Safety limits live in each device's config and are enforced here, in the
driver layer, not by the caller.
"""

from __future__ import annotations

import abc
import dataclasses
import math
from typing import Any

import numpy as np

from vexm_bt.drivers.goals import GoalHandle


class Device(abc.ABC):
    """A connectable device; use as a context manager to be sure it stops and disconnects."""

    @abc.abstractmethod
    def connect(self) -> None: ...

    @abc.abstractmethod
    def disconnect(self) -> None: ...

    @property
    @abc.abstractmethod
    def is_connected(self) -> bool: ...

    def stop(self) -> None:
        """Bring the device to rest (motion devices override)."""

    def __enter__(self):
        self.connect()
        return self

    def __exit__(self, *exc) -> None:
        try:
            self.stop()
        finally:
            self.disconnect()


class FlagConnection:
    """Connection kept as a flag: for devices with no link of their own (the simulator's, the tests' fakes)."""

    _connected = False

    def connect(self) -> None:
        self._connected = True

    def disconnect(self) -> None:
        self._connected = False

    @property
    def is_connected(self) -> bool:
        return self._connected


# ---------------------------------------------------------------- base


@dataclasses.dataclass
class BaseLimits:
    """Safety limits of a differential base (Pioneer 3 DX defaults)."""

    max_linear: float = 1.2  # m/s, the P3-DX's top speed
    max_angular: float = math.radians(300)  # rad/s
    max_distance: float = 5.0  # m, longest single relative move accepted


@dataclasses.dataclass
class Pose2D:
    x: float = 0.0
    y: float = 0.0
    theta: float = 0.0


class Base(Device):
    """A differential-drive base."""

    limits: BaseLimits

    @abc.abstractmethod
    def set_velocity(self, linear: float, angular: float) -> None:
        """Command velocities (m/s, rad/s), clipped to the limits."""

    @abc.abstractmethod
    def move_relative(self, forward: float, rotate: float) -> GoalHandle:
        """Rotate by ``rotate`` rad, then drive ``forward`` m; non-blocking."""

    @abc.abstractmethod
    def odometry(self) -> Pose2D: ...

    def clip_velocity(self, linear: float, angular: float) -> tuple[float, float]:
        lim = self.limits
        return (
            float(np.clip(linear, -lim.max_linear, lim.max_linear)),
            float(np.clip(angular, -lim.max_angular, lim.max_angular)),
        )


# ---------------------------------------------------------------- arm


@dataclasses.dataclass
class ArmLimits:
    """Safety limits of a 6-DoF arm (Kinova Jaco 2 defaults)."""

    joint_lower: tuple[float, ...] = (
        -10 * math.pi,
        math.radians(47),
        math.radians(19),
        -10 * math.pi,
        -10 * math.pi,
        -10 * math.pi,
    )
    joint_upper: tuple[float, ...] = (
        10 * math.pi,
        math.radians(313),
        math.radians(341),
        10 * math.pi,
        10 * math.pi,
        10 * math.pi,
    )
    max_joint_speed: float = math.radians(36)  # rad/s
    reach: float = 0.9  # m, from the shoulder
    workspace_min_z: float = -0.1  # m, relative to the arm base: never drive into the base plate


FINGERS_ON_NOTHING = 0.95  # of the closed command's closure: fingers closed this far have nothing between them


@dataclasses.dataclass
class ArmState:
    joints: tuple[float, ...]
    hand_closed: bool
    holding: str | None = None  # what the hand holds, where the backend knows it
    closure: float | None = None  # the fingers' closure, 1 all the way (the closed command's), where the arm reports it

    @property
    def holds_nothing(self) -> bool:
        """What the arm itself says of its hand: open, or closed all the way (fingers that close on an item stop
        at its width; an item that slips out leaves them closing on nothing)."""
        return not self.hand_closed or (self.closure is not None and self.closure >= FINGERS_ON_NOTHING)

    @property
    def holds_something(self) -> bool:
        """What the arm itself says of its hand: closed, the fingers stopped short of all the way (on an item's
        width). False where the arm reports no closure: it cannot tell."""
        return self.hand_closed and self.closure is not None and self.closure < FINGERS_ON_NOTHING


class Arm(Device):
    """A manipulator with a hand."""

    limits: ArmLimits

    @abc.abstractmethod
    def move_joints(self, joints: tuple[float, ...]) -> GoalHandle: ...

    @abc.abstractmethod
    def move_cartesian(self, xyz: tuple[float, float, float]) -> GoalHandle:
        """Move the hand to a point in the arm's base frame (metres)."""

    @abc.abstractmethod
    def set_hand(self, closed: bool) -> GoalHandle: ...

    @abc.abstractmethod
    def state(self) -> ArmState: ...

    def check_joints(self, joints: tuple[float, ...]) -> str | None:
        """Why a joint goal is unsafe, or None."""
        lim = self.limits
        if len(joints) != len(lim.joint_lower):
            return f"expected {len(lim.joint_lower)} joints, got {len(joints)}"
        for i, (q, lo, hi) in enumerate(zip(joints, lim.joint_lower, lim.joint_upper)):
            if not lo <= q <= hi:
                return f"joint {i + 1} goal {q:.3f} rad outside [{lo:.3f}, {hi:.3f}]"
        return None

    def check_cartesian(self, xyz: tuple[float, float, float]) -> str | None:
        """Why a Cartesian goal is unsafe, or None."""
        if math.dist((0.0, 0.0, 0.0), xyz) > self.limits.reach:
            return f"point {tuple(round(v, 3) for v in xyz)} beyond the arm's reach of {self.limits.reach} m"
        if xyz[2] < self.limits.workspace_min_z:
            return f"point z={xyz[2]:.3f} m below the workspace floor {self.limits.workspace_min_z} m"
        return None


# ---------------------------------------------------------------- pan-tilt


@dataclasses.dataclass
class PanTiltLimits:
    """Ranges of a pan-tilt unit (Directed Perception PTU-46-17.5 defaults)."""

    pan_min: float = math.radians(-159)
    pan_max: float = math.radians(159)
    tilt_min: float = math.radians(-47)
    tilt_max: float = math.radians(31)
    max_speed: float = math.radians(300)  # rad/s
    resolution: float = math.radians(185.1428 / 3600)  # rad per position step (arc-seconds)


@dataclasses.dataclass
class PanTiltState:
    pan: float
    tilt: float
    moving: bool = False


class PanTilt(Device):
    """A pan-tilt head; angles in radians."""

    limits: PanTiltLimits

    @abc.abstractmethod
    def move_to(self, pan: float, tilt: float) -> GoalHandle: ...

    @abc.abstractmethod
    def set_speed(self, speed: float) -> None: ...

    @abc.abstractmethod
    def state(self) -> PanTiltState: ...

    def check_angles(self, pan: float, tilt: float) -> str | None:
        lim = self.limits
        # within half a position step of a limit is at it: angles read back from the unit, quantised to its steps,
        # may lie a hair outside the range they were clipped to
        slack = 0.5 * lim.resolution
        if not lim.pan_min - slack <= pan <= lim.pan_max + slack:
            return f"pan {math.degrees(pan):.1f} deg outside [{math.degrees(lim.pan_min):.1f}, {math.degrees(lim.pan_max):.1f}]"
        if not lim.tilt_min - slack <= tilt <= lim.tilt_max + slack:
            return (
                f"tilt {math.degrees(tilt):.1f} deg outside [{math.degrees(lim.tilt_min):.1f}, {math.degrees(lim.tilt_max):.1f}]"
            )
        return None


# ---------------------------------------------------------------- camera


@dataclasses.dataclass
class Intrinsics:
    width: int
    height: int
    fx: float
    fy: float
    cx: float
    cy: float

    @classmethod
    def from_fov(cls, width: int, height: int, hfov_deg: float, vfov_deg: float) -> Intrinsics:
        fx = width / (2 * math.tan(math.radians(hfov_deg) / 2))
        fy = height / (2 * math.tan(math.radians(vfov_deg) / 2))
        return cls(width, height, fx, fy, width / 2, height / 2)


@dataclasses.dataclass
class Frame:
    """Aligned RGB (uint8 HxWx3) and depth (float32 HxW metres, 0 where missing)."""

    rgb: np.ndarray
    depth: np.ndarray
    intrinsics: Intrinsics
    stamp: float
    meta: dict[str, Any] = dataclasses.field(default_factory=dict)


class Camera(Device):
    """An RGB-D camera."""

    @abc.abstractmethod
    def read(self) -> Frame: ...
