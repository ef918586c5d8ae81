"""The robot's body: a Pioneer-3DX-sized base, a Jaco-2-like arm with a three-finger hand, a PTU head with an Xtion.

The body is one static articulated pybullet body moved kinematically (its pose and joints
are set, never pushed by physics); it collides with nothing, so it cannot knock the scene
over while it is driven through its goals. Arm kinematics are analytic: joint 1 turns the
arm towards the target, joints 2 and 3 are a planar two-link chain, joint 5 sets the hand's
pitch, joint 6 its roll (joint 4 stays at 0).
"""

from __future__ import annotations

import math

import numpy as np

# the body's dimensions, the arm's kinematics and the head's geometry are shared with the robot's skills
from vexm_bt.robot.body import (  # noqa: F401  (re-exported: the simulator's modules read them from here)
    ARM_MOUNT,
    CAMERA_OFFSET,
    FINGER_CLOSED,
    FINGER_HOLD,
    FINGER_OPEN,
    HALF_LENGTH,
    HALF_WIDTH,
    J6_TO_TCP,
    JACO_OFFSET,
    L1,
    L2,
    L_HAND,
    PAN_MOUNT,
    SHOULDER,
    STOW,
    TILT_HEIGHT,
    WRIST_TO_J6,
    ArmSolution,
    head_angles,
    solve_arm,
)
from vexm_bt.sim.geometry import Rect, yaw_quat
from vexm_bt.sim.shapes import LinkSpec, box, build_articulated, cyl, sphere

# link indices
ARM = (0, 1, 2, 3, 4, 5)
HAND = 5
FINGERS = (6, 7, 8)
PAN, TILT, CAMERA = 9, 10, 11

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

    def camera_in_base(self) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """Eye, forward and up of the camera in the base frame (x ahead, z up, origin on the floor)."""
        eye, fwd, up = self.camera_pose()
        c, s = math.cos(self.yaw), math.sin(self.yaw)
        rot = np.array([[c, s, 0.0], [-s, c, 0.0], [0.0, 0.0, 1.0]])
        return self.to_base(eye), rot @ fwd, rot @ up

    def head_angles_to(self, point) -> tuple[float, float]:
        """Pan and tilt that put a world point on the optical axis."""
        return head_angles(self.to_base(point))
