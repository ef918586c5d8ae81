"""The lab robot's geometry: mounts, link lengths, the arm's analytic kinematics, head angles to a point.

Pure numbers and numpy (no pybullet): the simulator builds its body from these constants
(:mod:`vexm_bt.sim.robot`) and the robot's skills aim the real arm and head with them.
Frames: the *world* (the map's, which is the base's odometry frame); the robot's *base*
frame (x forward, y left, z up from the floor, at the base's centre); the arm's frame (the
shoulder, joint 2, at :data:`SHOULDER` in the base frame), in which ``Arm.move_cartesian``
takes its points. Arm kinematics: joint 1 turns the arm towards the target, joints 2 and 3
are a planar two-link chain, joint 5 sets the hand's pitch, joint 6 its roll (joint 4 stays 0).
"""

from __future__ import annotations

import dataclasses
import math
from collections.abc import Sequence

import numpy as np

# dimensions (metres): P3-DX footprint 0.455 x 0.381; Jaco 2 reach 0.9 m
HALF_LENGTH, HALF_WIDTH = 0.2275, 0.1905
ARM_MOUNT = (0.15, -0.14, 0.55)  # on a column at the deck's front right: table tops in easy reach
SHOULDER = (ARM_MOUNT[0], ARM_MOUNT[1], ARM_MOUNT[2] + 0.16)  # joint 2, the arm's base frame for Cartesian goals
L1, L2 = 0.41, 0.31  # upper arm, elbow to wrist pitch
WRIST_TO_J6, J6_TO_TCP = 0.08, 0.10
L_HAND = WRIST_TO_J6 + J6_TO_TCP
PAN_MOUNT = (-0.15, 0.0, 1.12)
TILT_HEIGHT = 0.07
CAMERA_OFFSET = (0.04, 0.0, 0.05)  # optical centre in the tilt frame

# the drivers speak Jaco's joint convention; internally 0 means "straight" for joints 2 and 3
JACO_OFFSET = (0.0, math.pi, math.pi, 0.0, 0.0, 0.0)
# internal angles: folded down the robot's right side, out of the camera's forward view, hand down
STOW = (-math.pi / 2, 0.2, 2.75, 0.0, math.pi - 2.95, 0.0)
FINGER_OPEN, FINGER_CLOSED = 0.0, 0.55
FINGER_HOLD = 0.6 * FINGER_CLOSED  # where closing fingers stop on an item between them

# hand pitches tried in order (from straight up: pi points the hand down, pi/2 straight ahead)
TOP_PITCHES = (math.pi, 5 * math.pi / 6, 3 * math.pi / 4, 2 * math.pi / 3, math.pi / 2)
FRONT_PITCHES = (math.pi / 2, 7 * math.pi / 12, 2 * math.pi / 3, 3 * math.pi / 4)

NEUTRAL_TILT = math.radians(-20)  # the head's tilt for driving


def to_jaco(q: Sequence[float]) -> tuple[float, ...]:
    """Internal joint angles -> Jaco's convention (what the drivers take)."""
    return tuple(a + o for a, o in zip(q, JACO_OFFSET))


def from_jaco(q: Sequence[float]) -> tuple[float, ...]:
    return tuple(a - o for a, o in zip(q, JACO_OFFSET))


@dataclasses.dataclass
class ArmSolution:
    joints: tuple[float, ...]  # internal angles
    error: float  # how far the hand ends from the requested point (m), > 0 when clamped to reach


def solve_arm(target: np.ndarray, pitch: float, roll: float = 0.0, clamp: bool = False) -> ArmSolution | None:
    """Joint angles putting the hand's grasp point at ``target`` (robot base frame).

    ``pitch`` is the hand's direction measured from straight up: pi points it down (a
    top grasp), pi/2 straight ahead. With ``clamp`` an unreachable point gives the pose
    reaching furthest towards it; otherwise None.
    """
    sx, sy, sz = SHOULDER
    dx, dy = float(target[0]) - sx, float(target[1]) - sy
    yaw = math.atan2(dy, dx) if math.hypot(dx, dy) > 1e-6 else 0.0
    r, z = math.hypot(dx, dy), float(target[2]) - sz
    wr, wz = r - L_HAND * math.sin(pitch), z - L_HAND * math.cos(pitch)
    dist = math.hypot(wr, wz)
    error = 0.0
    reach = L1 + L2 - 1e-4
    if dist > reach or dist < abs(L1 - L2) + 1e-4:
        if not clamp:
            return None
        scale = min(max(dist, abs(L1 - L2) + 1e-4), reach) / max(dist, 1e-9)
        error = abs(dist - dist * scale)
        wr, wz, dist = wr * scale, wz * scale, dist * scale
    c3 = (dist**2 - L1**2 - L2**2) / (2 * L1 * L2)
    q3 = math.acos(max(-1.0, min(1.0, c3)))  # elbow up: bend forwards
    q2 = math.atan2(wr, wz) - math.atan2(L2 * math.sin(q3), L1 + L2 * math.cos(q3))
    q5 = pitch - q2 - q3
    return ArmSolution((yaw, q2, q3, 0.0, q5, roll), error)


def grasp_point(q: Sequence[float]) -> np.ndarray:
    """Where internal joint angles ``q`` put the hand's grasp point (robot base frame): the forward kinematics of
    :func:`solve_arm` (joint 1 turns the chain, 2 and 3 bend it, 5 pitches the hand; 4 and 6 move no point)."""
    yaw, q2, q3, _, q5 = (float(a) for a in q[:5])
    pitch = q2 + q3 + q5
    r = L1 * math.sin(q2) + L2 * math.sin(q2 + q3) + L_HAND * math.sin(pitch)
    z = L1 * math.cos(q2) + L2 * math.cos(q2 + q3) + L_HAND * math.cos(pitch)
    sx, sy, sz = SHOULDER
    return np.array([sx + r * math.cos(yaw), sy + r * math.sin(yaw), sz + z])


def inside_base(xyz_arm: Sequence[float]) -> str | None:
    """Why a point of the arm's frame is inside the robot's own body (None when it is not)."""
    x, y, z = xyz_arm[0] + SHOULDER[0], xyz_arm[1] + SHOULDER[1], xyz_arm[2] + SHOULDER[2]
    if abs(x) < HALF_LENGTH + 0.02 and abs(y) < HALF_WIDTH + 0.02 and z < 0.3:
        return f"point {tuple(round(float(v), 3) for v in xyz_arm)} inside the robot's base"
    return None


def solve_reach(arm, xyz_base: np.ndarray, pitches: Sequence[float], clamp: bool = False,
                roll: float = 0.0) -> tuple[tuple[float, ...] | None, str]:
    """Internal joint angles reaching a point of the robot's base frame, trying hand pitches in order.

    ``arm`` is any :class:`~vexm_bt.drivers.base.Arm`: its ``check_cartesian`` and ``check_joints``
    (its limits) decide what is allowed, so the answer is what that arm's driver would accept.
    """
    shoulder = np.array(SHOULDER)
    local = tuple(float(v) for v in np.asarray(xyz_base, dtype=float) - shoulder)
    why = arm.check_cartesian(local) or inside_base(local)
    if why and not clamp:
        return None, why
    last = "no joint solution"
    for pitch in pitches:
        sol = solve_arm(xyz_base, pitch, roll=roll, clamp=clamp)
        if sol is None:
            last = f"point {tuple(round(v, 3) for v in local)} out of the arm's reach"
            continue
        why = arm.check_joints(to_jaco(sol.joints))
        if why:
            last = why
            continue
        return sol.joints, ""
    return None, last


def arm_yaw(xyz_base: Sequence[float]) -> float:
    """Joint 1's angle for a point of the base frame (the arm turns towards it)."""
    dx, dy = float(xyz_base[0]) - SHOULDER[0], float(xyz_base[1]) - SHOULDER[1]
    return math.atan2(dy, dx) if math.hypot(dx, dy) > 1e-6 else 0.0


def keep_heading_roll(yaw_then: float, yaw_now: float) -> float:
    """Joint 6's roll that keeps what a hand pointing down holds at the heading (in the base frame) it had
    when joint 1 stood at ``yaw_then`` and the roll at 0: with the hand down, its heading is joint 1 less joint 6.
    Taken modulo a half turn (a tool lies the same either way round)."""
    roll = yaw_now - yaw_then
    return math.atan2(math.sin(2 * roll), math.cos(2 * roll)) / 2


def stowed(jaco_joints: Sequence[float], tol: float = 0.05) -> bool:
    """Whether arm joints (Jaco convention) are at the stow pose."""
    q = from_jaco(jaco_joints)
    return len(q) == len(STOW) and max(abs(math.atan2(math.sin(a - b), math.cos(a - b))) for a, b in zip(q, STOW)) < tol


# ---------------------------------------------------------------- frames


def to_world(pose: Sequence[float], pt: Sequence[float]) -> np.ndarray:
    """A point of the base frame of a robot standing at ``pose`` (x, y, yaw) in the world."""
    x, y, yaw = pose
    c, s = math.cos(yaw), math.sin(yaw)
    return np.array([x + c * pt[0] - s * pt[1], y + s * pt[0] + c * pt[1], pt[2]])


def to_base(pose: Sequence[float], pt: Sequence[float]) -> np.ndarray:
    """A world point in the base frame of a robot standing at ``pose``."""
    x, y, yaw = pose
    c, s = math.cos(yaw), math.sin(yaw)
    dx, dy = pt[0] - x, pt[1] - y
    return np.array([c * dx + s * dy, -s * dx + c * dy, pt[2]])


def head_angles(base_point: Sequence[float]) -> tuple[float, float]:
    """Pan and tilt that put a point of the base frame on the camera's optical axis."""
    b = base_point
    dx, dy = b[0] - PAN_MOUNT[0], b[1] - PAN_MOUNT[1]
    pan = math.atan2(dy, dx)
    d, dz = math.hypot(dx, dy) - CAMERA_OFFSET[0], b[2] - (PAN_MOUNT[2] + TILT_HEIGHT)
    rng = math.hypot(d, dz)
    tilt = math.atan2(dz, d) - math.asin(min(1.0, CAMERA_OFFSET[2] / max(rng, 1e-6)))
    return pan, tilt


def towards(pose: Sequence[float], point: Sequence[float]) -> np.ndarray:
    """Horizontal unit vector from the shoulder of a robot at ``pose`` to a world point."""
    v = np.asarray(point, dtype=float) - to_world(pose, SHOULDER)
    v[2] = 0.0
    return v / max(float(np.linalg.norm(v)), 1e-9)
