"""Paths for the base: the shortest way round the furniture (shared with the robot: :mod:`vexm_bt.robot.nav`)."""

from vexm_bt.robot.nav import CLEARANCE, plan_path

__all__ = ["CLEARANCE", "plan_path"]
