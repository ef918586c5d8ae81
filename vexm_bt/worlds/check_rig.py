"""What the vision checks use of a robot, so that one implementation answers them in the sim and on the robot.

:class:`~vexm_bt.worlds.sim_vision.VisionChecks` reads the camera's frames, turns the head, and reads the
base's odometry, the arm's joints and fingers and the lab's map. A *check rig* gives it those:

* :class:`SimCheckRig`: the simulated lab's drivers, its body's kinematics and its layout (exact);
* :class:`RobotCheckRig`: a robot's drivers (:class:`~vexm_bt.robot.rig.RobotRig`), the arm's forward
  kinematics (:func:`vexm_bt.robot.body.grasp_point`) and the robot's map file (docs/robot-map.md). The
  camera gives frames at its own rate: a read waits for one taken after it began; a head move is polled
  to its end (bounded by their timeouts; the robot world runs a check in a thread of its own, a
  :class:`~vexm_bt.drivers.goals.WorkerGoal`, and these waits end when it is cancelled: ``stop``). Its
  odometry does not see the wheels slip:
  after the base drove, the first look checks the pose against the map (:meth:`RobotCheckRig.localize`,
  :mod:`vexm_bt.robot.relocalize`).

Both have ``localize()``: what the rig did to know where the base stands before the checks look (None: nothing;
the simulator's odometry is exact).

:class:`CheckMap` is the part of the map the checks read: fixed footprints, container insides, supports
and the lid and door panels.
"""

from __future__ import annotations

import dataclasses
import math
import time

import numpy as np

from vexm_bt.drivers.base import Arm, ArmState, Frame, Intrinsics
from vexm_bt.drivers.goals import GoalHandle, Stopped
from vexm_bt.errors import DriverError
from vexm_bt.robot import body as rb
from vexm_bt.robot.head import camera_pose
from vexm_bt.robot.lab_map import LabMap
from vexm_bt.robot.relocalize import Fix, MapField, confirm, depth_points, relocalize
from vexm_bt.vision.geometry import CameraPose

FRAME_TIMEOUT = 3.0  # s for the camera to give a frame newer than the last one read
HEAD_TIMEOUT = 10.0  # s for the head to reach a look
PANEL_STEP = 0.03  # m between the points sampled on a panel (as the simulator samples its own)
# the sweep a relocalisation looks in: five views 60 degrees apart (the Xtion sees 58) cover all round but the
# back, slightly down, where walls and furniture are within the depth sensor's 3.5 m
SWEEP_PANS = tuple(math.radians(a) for a in (-120, -60, 0, 60, 120))
SWEEP_TILT = math.radians(-15)
RELOCALIZE_AFTER = 0.25  # m the base drove since the pose was last checked (a turn in place does not slip far)


@dataclasses.dataclass
class CheckMap:
    """The lab's map as the checks read it. ``landmarks``: name -> (supports, inner) where each support has ``rect``
    and ``z`` and ``inner`` is (rect, z0, z1) or None."""

    footprints: dict  # fixed landmarks' footprints (not the person, who moves, nor the floor)
    landmarks: dict
    panels: dict  # name -> (closed points, open points, half thickness) of a lid or door

    def has(self, name: str) -> bool:
        return name in self.landmarks

    def supports(self, name: str):
        return self.landmarks[name][0]

    def inner(self, name: str):
        return self.landmarks[name][1]

    @property
    def insides(self) -> list:
        return [inner for _, inner in self.landmarks.values() if inner is not None]

    def support_height(self, point) -> float | None:
        """The top of the highest mapped support under a world point (within 2 cm of it across, at most 1 cm above
        it), or None where none is."""
        under = [sup.z for supports, _ in self.landmarks.values() for sup in supports
                 if sup.rect.contains(float(point[0]), float(point[1]), 0.02) and sup.z <= point[2] + 0.01]
        return max(under) if under else None

    @classmethod
    def of_layout(cls, layout) -> CheckMap:
        """The simulator's layout, exactly."""
        props = layout.props
        panels = {}
        for n, prop in props.items():
            closed, half = prop.lid_samples(0.0)
            if len(closed):
                panels[n] = (closed, prop.lid_samples(1.0)[0], half)
        return cls({n: p.rect for n, p in props.items() if n not in ("person", "floor")},
                   {n: (p.supports(), p.inner()) for n, p in props.items()}, panels)

    @classmethod
    def of_lab_map(cls, lab_map: LabMap) -> CheckMap:
        """A robot's map file."""
        marks = lab_map.landmarks
        inner = {n: (lm.inner.rect, lm.inner.z0, lm.inner.z1) if lm.inner is not None else None for n, lm in marks.items()}
        panels = {n: (lm.panel.samples(False, PANEL_STEP), lm.panel.samples(True, PANEL_STEP), lm.panel.half)
                  for n, lm in marks.items() if lm.panel is not None}
        return cls({n: lm.rect for n, lm in marks.items() if n != "floor"},
                   {n: (lm.supports, inner[n]) for n, lm in marks.items()}, panels)


def odometry_pose(base) -> tuple[float, float, float]:
    odo = base.odometry()
    return odo.x, odo.y, odo.theta


class SimCheckRig:
    """The simulated lab (:class:`~vexm_bt.sim.lab.Lab`): its drivers, its body's kinematics, its layout."""

    def __init__(self, lab):
        self.lab = lab
        self.body = lab.scene.robot
        self.map = CheckMap.of_layout(lab.scene.layout)
        self.layout = lab.scene.layout  # the learned search's box model is built from it
        self.head_limits = lab.rig.head.limits

    def intrinsics(self) -> Intrinsics:
        return self.lab.rig.camera.model.intrinsics

    def camera_in_base(self):
        return self.body.camera_in_base()

    def read_frame(self) -> Frame:
        return self.lab.rig.camera.read()  # renders a new frame

    def head(self) -> tuple[float, float]:
        return self.body.head()

    def head_angles_to(self, point) -> tuple[float, float]:
        return self.body.head_angles_to(point)

    def move_head(self, pan: float, tilt: float) -> None:
        """Through the pan-tilt driver, polled to the end (each poll is a slice of simulated time)."""
        goal = self.lab.rig.head.move_to(pan, tilt)
        for _ in range(1000):
            if goal.poll().done:
                break
        self.lab.scene.sync()

    def odometry(self) -> tuple[float, float, float]:
        return odometry_pose(self.lab.rig.base)

    def to_world(self, point) -> np.ndarray:
        return self.body.to_world(point)

    def tcp(self) -> np.ndarray:
        return self.body.tcp()

    def own_hand(self) -> np.ndarray:
        return self.body.to_base(self.body.tcp())

    def arm_state(self) -> ArmState:
        return self.lab.rig.arm.state()

    @property
    def closed_at(self) -> np.ndarray | None:
        return self.lab.rig.arm.closed_at

    @property
    def opened_at(self) -> np.ndarray | None:
        return self.lab.rig.arm.opened_at

    def look_point(self, name: str) -> np.ndarray | None:
        return self.lab.look_point(name)

    def localize(self) -> Fix | None:
        return None  # the simulated base's odometry is its pose: a slip moves both


class ViewCheckRig:
    """One view of a random scene (vexm_bt/dataset/views.py) as a check rig for reading it: the scene's layout as
    the map, the robot's pose as its odometry; no arm acted (no grasp, no release) and the stream keeps no own hand
    (the networks' evaluation does not either)."""

    closed_at = None
    opened_at = None

    def __init__(self, layout, pose: tuple[float, float, float]):
        self.map = CheckMap.of_layout(layout)
        self.pose = pose

    def odometry(self) -> tuple[float, float, float]:
        return self.pose

    def to_world(self, point) -> np.ndarray:
        return rb.to_world(self.pose, point)


class HandRecord:
    """An arm driver that notes where the grasp point was (world frame) when the fingers were last told to close
    (None once told to open) and to open, as the simulator's arm notes it: the checks ask the stream what it saw
    there. Everything else goes to the driver."""

    def __init__(self, arm: Arm, where):
        self._arm, self._where = arm, where
        self.closed_at: np.ndarray | None = None
        self.opened_at: np.ndarray | None = None

    def __getattr__(self, name: str):
        return getattr(self._arm, name)

    def grasp_point_world(self) -> np.ndarray:
        return rb.to_world(self._where.pose(), rb.grasp_point(rb.from_jaco(self._arm.state().joints)))

    def set_hand(self, closed: bool) -> GoalHandle:
        point = self.grasp_point_world()
        self.closed_at = point if closed else None
        if not closed:
            self.opened_at = point
        return self._arm.set_hand(closed)


class RobotCheckRig:
    """A robot's drivers, its arm's kinematics and its map file (``hand``: the :class:`HandRecord` its skills use)."""

    def __init__(self, rig, hand: HandRecord, look_point):
        self.rig, self.dev, self.hand = rig, rig.devices, hand
        self.map = CheckMap.of_lab_map(rig.map)
        self.layout = None  # no simulator's layout: the learned search draws the furniture from the map (search/map_boxes.py)
        self.lab_map = rig.map
        self.head_limits = self.dev.head.limits
        self._look_point = look_point
        self._last: Frame | None = None
        marks = list(self.map.footprints.values())  # the fixed landmarks' footprints, as the checks read them
        self.field = MapField(rig.map.walls, marks) if (rig.map.walls or marks) else None
        self._checked_at: tuple[float, float] | None = None  # the raw odometry where the pose was last checked
        self.stop = None  # the event of the worker goal looking now (set: it was cancelled; its waits end), or None

    def _stopped(self) -> bool:
        return self.stop is not None and self.stop.is_set()

    def intrinsics(self) -> Intrinsics:
        return (self._last or self.dev.camera.read()).intrinsics

    def camera_in_base(self):
        return camera_pose((0.0, 0.0, 0.0), *self.head())

    def read_frame(self) -> Frame:
        """A frame taken after this read began: newer than the newest the camera has now (which may have been taken
        while the head or the arm still moved, or be the one the last read gave). The camera's stamps tell."""
        deadline = time.monotonic() + FRAME_TIMEOUT
        stale = self.dev.camera.read().stamp
        while True:
            if self._stopped():
                raise Stopped("the look was cancelled")
            frame = self.dev.camera.read()
            if frame.stamp != stale:
                self._last = frame
                return frame
            if time.monotonic() > deadline:
                raise DriverError(f"the camera gave no new frame within {FRAME_TIMEOUT} s", source="camera",
                                  fix="check that the camera's topics are published")
            time.sleep(0.005)

    def head(self) -> tuple[float, float]:
        state = self.dev.head.state()
        return state.pan, state.tilt

    def head_angles_to(self, point) -> tuple[float, float]:
        return rb.head_angles(rb.to_base(self.odometry(), point))

    def move_head(self, pan: float, tilt: float) -> None:
        if self._stopped():
            raise Stopped("the look was cancelled")
        goal = self.dev.head.move_to(pan, tilt)
        deadline = time.monotonic() + HEAD_TIMEOUT
        while not goal.poll().done:
            if self._stopped():
                goal.cancel()  # the head halts where it is
                raise Stopped("the look was cancelled")
            if time.monotonic() > deadline:
                goal.cancel()
                break
            time.sleep(0.01)

    def odometry(self) -> tuple[float, float, float]:
        return tuple(self.rig.localizer.pose())

    def to_world(self, point) -> np.ndarray:
        return rb.to_world(self.odometry(), point)

    def own_hand(self) -> np.ndarray:
        return rb.grasp_point(rb.from_jaco(self.dev.arm.state().joints))

    def tcp(self) -> np.ndarray:
        return self.to_world(self.own_hand())

    def arm_state(self) -> ArmState:
        return self.dev.arm.state()

    @property
    def closed_at(self) -> np.ndarray | None:
        return self.hand.closed_at

    @property
    def opened_at(self) -> np.ndarray | None:
        return self.hand.opened_at

    def look_point(self, name: str) -> np.ndarray | None:
        if name == "floor":  # the floor has no one place: the patch ahead of the base
            return self.to_world((1.0, 0.0, 0.0))
        return self._look_point(name)

    def localize(self) -> Fix | None:
        """Where the base drove RELOCALIZE_AFTER or more since its pose was last checked (or never was), check it
        against the map (:mod:`vexm_bt.robot.relocalize`): in the current view if that pins it down (one frame),
        else in a sweep of the head (SWEEP_PANS) matched at any heading near the odometry's place; a sure fix
        becomes the localizer's pose. The head returns to where it was. None where there was nothing to do."""
        odo = self.dev.base.odometry()
        if self.field is None or (self._checked_at is not None and math.dist(self._checked_at, (odo.x, odo.y)) < RELOCALIZE_AFTER):
            return None
        self._checked_at = (odo.x, odo.y)
        fix = confirm(self.field, self._view_points(), self.odometry())
        if fix is not None:
            return dataclasses.replace(fix, views=1)
        back_to = self.head()
        lim = self.head_limits
        pans = sorted((float(np.clip(p, lim.pan_min, lim.pan_max)) for p in SWEEP_PANS), reverse=back_to[0] > 0)
        points = []
        try:
            for pan in pans:  # from the end nearer the head's pan
                self.move_head(pan, float(np.clip(SWEEP_TILT, lim.tilt_min, lim.tilt_max)))
                self.read_frame()  # the first frame after a move may have been taken as the head settled
                points.append(self._view_points())
        finally:
            self.move_head(*back_to)
        fix = dataclasses.replace(relocalize(self.field, np.concatenate(points), self.odometry()), views=len(pans))
        if fix.pose is not None:
            self.rig.localizer.calibrate(fix.pose)
        return fix

    def _view_points(self) -> np.ndarray:
        """The floor-plane points (base frame) of walls and furniture in a new frame."""
        frame = self.read_frame()
        return depth_points(frame.depth, CameraPose.of(frame.intrinsics, self.camera_in_base()))
