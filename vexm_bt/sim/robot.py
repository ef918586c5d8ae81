"""The robot's body: a Pioneer-3DX-sized base, a Jaco-2-like arm with a three-finger hand, a PTU head with an Xtion.

The body is one static articulated pybullet body moved kinematically (its pose and joints
are set, never pushed by physics); it collides with nothing, so it cannot knock the scene
over while it is driven through its goals. Arm kinematics are analytic: joint 1 turns the
arm towards the target, joints 2 and 3 are a planar two-link chain, joint 5 sets the hand's
pitch, joint 6 its roll (joint 4 stays at 0).
"""

from __future__ import annotations

import dataclasses
import math

import numpy as np

from vexm_bt.sim.geometry import Rect, yaw_quat
from vexm_bt.sim.shapes import LinkSpec, box, build_articulated, cyl, sphere

# link indices
ARM = (0, 1, 2, 3, 4, 5)
HAND = 5
FINGERS = (6, 7, 8)
PAN, TILT, CAMERA = 9, 10, 11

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

_RED, _BLACK, _GREY, _DARK = (0.75, 0.1, 0.08), (0.08, 0.08, 0.08), (0.55, 0.55, 0.58), (0.22, 0.22, 0.25)


def _links() -> list[LinkSpec]:
    links = [
        LinkSpec("arm_yaw", -1, [cyl(0.05, 0.16, (0, 0, 0.08), _DARK)], pos=ARM_MOUNT, axis=(0, 0, 1)),
        LinkSpec("upper_arm", 0, [cyl(0.042, L1, (0, 0, L1 / 2), _DARK), sphere(0.05, (0, 0, 0), _GREY)], pos=(0, 0, 0.16), axis=(0, 1, 0)),
        LinkSpec("forearm", 1, [cyl(0.036, 0.15, (0, 0, 0.075), _DARK), sphere(0.044, (0, 0, 0), _GREY)], pos=(0, 0, L1), axis=(0, 1, 0)),
        LinkSpec("wrist1", 2, [cyl(0.033, 0.16, (0, 0, 0.08), _DARK)], pos=(0, 0, 0.15), axis=(0, 0, 1)),
        LinkSpec("wrist2", 3, [cyl(0.031, 0.08, (0, 0, 0.04), _GREY), sphere(0.035, (0, 0, 0), _DARK)], pos=(0, 0, L2 - 0.15), axis=(0, 1, 0)),
        LinkSpec("hand", 4, [cyl(0.045, 0.05, (0, 0, 0.025), _DARK)], pos=(0, 0, WRIST_TO_J6), axis=(0, 0, 1)),
    ]
    for k in range(3):
        a = 2 * math.pi * k / 3
        # the axis is tangential, signed so that a positive angle bends the finger inwards
        links.append(LinkSpec(f"finger{k}", HAND, [box((0.008, 0.012, 0.045), (0, 0, 0.045), _GREY)],
                              pos=(0.032 * math.cos(a), 0.032 * math.sin(a), 0.05), axis=(math.sin(a), -math.cos(a), 0)))
    links += [
        LinkSpec("pan", -1, [box((0.04, 0.045, 0.03), (0, 0, 0.03), _BLACK)], pos=PAN_MOUNT, axis=(0, 0, 1)),
        LinkSpec("tilt", PAN, [box((0.03, 0.05, 0.02), (0, 0, 0.02), _DARK)], pos=(0, 0, TILT_HEIGHT), axis=(0, -1, 0)),
        LinkSpec("camera", TILT, [box((0.02, 0.09, 0.015), (0, 0, 0), _BLACK), cyl(0.008, 0.004, (0.02, 0.03, 0), _GREY, rpy=(0, math.pi / 2, 0))],
                 joint="fixed", pos=CAMERA_OFFSET),
    ]
    return links


def _base_parts() -> list:
    return [
        box((0.2, 0.16, 0.08), (0, 0, 0.17), _RED),
        cyl(0.0975, 0.05, (0, 0.165, 0.0975), _BLACK, rpy=(math.pi / 2, 0, 0)),
        cyl(0.0975, 0.05, (0, -0.165, 0.0975), _BLACK, rpy=(math.pi / 2, 0, 0)),
        sphere(0.04, (-0.17, 0, 0.04), _BLACK),
        box((HALF_LENGTH - 0.01, 0.17, 0.01), (0, 0, 0.26), _BLACK),
        box((0.025, 0.025, 0.425), (PAN_MOUNT[0], 0, 0.27 + 0.425), _GREY),
        box((0.05, 0.05, (ARM_MOUNT[2] - 0.27) / 2), (ARM_MOUNT[0], ARM_MOUNT[1], (ARM_MOUNT[2] + 0.27) / 2), _DARK),
    ]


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


class RobotBody:
    """The robot in the pybullet world: pose, joints, where its hand and camera are."""

    def __init__(self, pb, x: float, y: float, yaw: float):
        self.pb = pb
        self.body = build_articulated(pb, _base_parts(), _links(), (x, y, 0.0), yaw_quat(yaw))
        for link in range(-1, CAMERA + 1):
            pb.setCollisionFilterGroupMask(self.body, link, 0, 0)  # a ghost: kinematic, never pushes things
        self.x, self.y, self.yaw = x, y, yaw
        self.set_arm(STOW)
        self.set_fingers(FINGER_OPEN)
        self.set_head(0.0, math.radians(-20))

    # -------------------------------------------------------------- state
    def set_pose(self, x: float, y: float, yaw: float) -> None:
        self.x, self.y, self.yaw = x, y, yaw
        self.pb.resetBasePositionAndOrientation(self.body, (x, y, 0.0), yaw_quat(yaw))

    def arm(self) -> tuple[float, ...]:
        return tuple(self.pb.getJointState(self.body, j)[0] for j in ARM)

    def set_arm(self, q) -> None:
        for j, v in zip(ARM, q):
            self.pb.resetJointState(self.body, j, float(v))

    def fingers(self) -> float:
        return self.pb.getJointState(self.body, FINGERS[0])[0]

    def set_fingers(self, angle: float) -> None:
        for j in FINGERS:
            self.pb.resetJointState(self.body, j, float(angle))

    def head(self) -> tuple[float, float]:
        return self.pb.getJointState(self.body, PAN)[0], self.pb.getJointState(self.body, TILT)[0]

    def set_head(self, pan: float, tilt: float) -> None:
        self.pb.resetJointState(self.body, PAN, float(pan))
        self.pb.resetJointState(self.body, TILT, float(tilt))

    def arm_stowed(self, tol: float = 0.05) -> bool:
        return max(abs(a - b) for a, b in zip(self.arm(), STOW)) < tol

    # -------------------------------------------------------------- frames
    def footprint(self) -> Rect:
        return Rect(self.x, self.y, HALF_LENGTH, HALF_WIDTH, self.yaw)

    def to_world(self, pt) -> np.ndarray:
        c, s = math.cos(self.yaw), math.sin(self.yaw)
        return np.array([self.x + c * pt[0] - s * pt[1], self.y + s * pt[0] + c * pt[1], pt[2]])

    def to_base(self, pt) -> np.ndarray:
        c, s = math.cos(self.yaw), math.sin(self.yaw)
        dx, dy = pt[0] - self.x, pt[1] - self.y
        return np.array([c * dx + s * dy, -s * dx + c * dy, pt[2]])

    def link_frame(self, link: int) -> tuple[np.ndarray, np.ndarray]:
        """World position and rotation matrix of a link frame."""
        state = self.pb.getLinkState(self.body, link, computeForwardKinematics=True)
        return np.array(state[4]), np.array(self.pb.getMatrixFromQuaternion(state[5])).reshape(3, 3)

    def tcp(self) -> np.ndarray:
        """The grasp point between the fingers, in the world."""
        pos, rot = self.link_frame(HAND)
        return pos + rot @ np.array([0.0, 0.0, J6_TO_TCP])

    def camera_pose(self) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """Eye, forward and up vectors of the camera (it looks along its link's x axis)."""
        pos, rot = self.link_frame(CAMERA)
        return pos + rot @ np.array([0.02, 0.0, 0.0]), rot[:, 0], rot[:, 2]

    def head_angles_to(self, point) -> tuple[float, float]:
        """Pan and tilt that put a world point on the optical axis."""
        b = self.to_base(point)
        dx, dy = b[0] - PAN_MOUNT[0], b[1] - PAN_MOUNT[1]
        pan = math.atan2(dy, dx)
        d, dz = math.hypot(dx, dy) - CAMERA_OFFSET[0], b[2] - (PAN_MOUNT[2] + TILT_HEIGHT)
        rng = math.hypot(d, dz)
        tilt = math.atan2(dz, d) - math.asin(min(1.0, CAMERA_OFFSET[2] / max(rng, 1e-6)))
        return pan, tilt
