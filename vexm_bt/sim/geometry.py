"""Plane geometry for the lab: oriented rectangles on the floor, angles and segments.

It lives in :mod:`vexm_bt.robot.plane`, which the robot's skills share without importing the simulator.
"""

from vexm_bt.robot.plane import Rect, quat_yaw, rect_overlap, wrap, yaw_quat

__all__ = ["Rect", "quat_yaw", "rect_overlap", "wrap", "yaw_quat"]
