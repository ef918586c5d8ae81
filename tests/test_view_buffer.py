"""A search's look: the frame buffer holds one view (the camera's pose is in the base's frame, so a turn or a drive of
the base must empty it too: a look after a turn stacked two frames of the last view with one of the new), and a find
cut by the frame's border is looked at whole before it counts."""

from __future__ import annotations

import collections
import math
import types

import numpy as np

from vexm_bt.atoms import Atom
from vexm_bt.drivers.base import Frame, Intrinsics
from vexm_bt.vision.detect import FrameDetections
from vexm_bt.vision.geometry import CameraPose
from vexm_bt.vision.perception import PerceivedObject, Perception
from vexm_bt.vision.stream import VisualStream
from vexm_bt.worlds.check_rig import CheckMap
from vexm_bt.worlds.sim_vision import VisionChecks

K = Intrinsics(8, 6, 7.0, 7.0, 4.0, 3.0)
NOTHING = FrameDetections(np.zeros((0, 4)), [], np.zeros(0), np.zeros((1, 2, 2)))


class _Stream(VisualStream):
    """The stream's buffer without its models: every frame detects nothing."""

    def __init__(self, buffer: int = 3):
        self.buffer, self.frames, self.pose, self._last, self.vet = buffer, collections.deque(maxlen=buffer), None, None, None
        self.detectors = types.SimpleNamespace(detect=lambda rgb: NOTHING)


class _Rig:
    """A base that turns and drives with its head still: each frame's colour is the number of the base's pose."""

    map = CheckMap({}, {}, {})

    def __init__(self):
        self.pose, self.view = (0.0, 0.0, 0.0), 0

    def odometry(self):
        return self.pose

    def intrinsics(self):
        return K

    def camera_in_base(self):
        return np.array([0.0, 0.0, 1.2]), np.array([1.0, 0.0, 0.0]), np.array([0.0, 0.0, 1.0])

    def read_frame(self):
        return Frame(np.full((6, 8, 3), self.view, np.uint8), np.ones((6, 8), np.float32), K, 0.0)

    def move_base(self, pose):
        self.pose, self.view = pose, self.view + 1


def _views(stream) -> list[int]:
    return [int(rgb[0, 0, 0]) for _, rgb, _ in stream.frames]


def test_a_turn_of_the_base_empties_the_buffer():
    rig, stream = _Rig(), _Stream()
    checks = VisionChecks(rig, stream, vet_stream=False)
    checks._fill()
    assert _views(stream) == [0, 0, 0]
    rig.move_base((0.0, 0.0, 0.8))  # a turn in place: the camera's pose in the base is the same
    checks._fill()
    assert _views(stream) == [1, 1, 1]
    rig.move_base((0.4, 0.0, 0.8))  # a drive
    checks._fill()
    assert _views(stream) == [2, 2, 2]


def test_a_base_standing_still_keeps_its_frames():
    rig, stream = _Rig(), _Stream()
    checks = VisionChecks(rig, stream, vet_stream=False)
    checks._fill()
    rig.view = 5  # the same view, a new frame (the scene moved)
    checks._fill()
    assert _views(stream) == [0, 0, 5]  # one new frame joins the buffer: the view is the same


class _Head:
    """A rig whose head turns to any world point (the world is the base frame) and notes its moves."""

    map = CheckMap({}, {}, {})
    head_limits = types.SimpleNamespace(pan_min=-2.7, pan_max=2.7, tilt_min=-0.82, tilt_max=0.52)

    def __init__(self):
        self.angles, self.moves = (0.0, 0.0), []

    def head(self):
        return self.angles

    def head_angles_to(self, point):
        x, y, z = point
        return math.atan2(y, x), math.atan2(1.2 - z, math.hypot(x, y))

    def move_head(self, pan, tilt):
        self.angles = (pan, tilt)
        self.moves.append((pan, tilt))

    def to_world(self, point):
        return np.asarray(point, dtype=float)

    def localize(self):
        return None


def _seen(box, p: float, depth: float = 1.5):
    pose = CameraPose(290.0, 290.0, 160.0, 120.0, np.array([0.0, 0.0, 1.2]), np.array([1.0, 0.0, 0.0]), np.array([0.0, 0.0, 1.0]))
    spanner = PerceivedObject("spanner", p, box, None, None, centre_depth=(depth, 0.0))
    return types.SimpleNamespace(V={Atom("found", ("robot", "spanner")): p}, perception=Perception({"spanner": spanner}, pose, (320, 240)))


def _searching(reads, whole_looks: bool = True):
    rig = _Head()
    checks = VisionChecks(rig, stream=None, whole_looks=whole_looks)
    views = iter(reads)
    checks._read_view = lambda atoms: next(views)
    return rig, checks


def test_a_find_cut_by_the_border_is_looked_at_whole():
    rig, checks = _searching([_seen((0.0, 98.0, 40.0, 125.0), 0.58), _seen((130.0, 100.0, 190.0, 124.0), 0.2)])
    assert checks.target_probability("spanner") == 0.2  # the whole view says it was not the spanner
    assert len(rig.moves) == 1 and rig.moves[0][0] > 0.3  # turned left, to the box's middle 140 px left of the centre


def test_a_find_inside_the_frame_is_taken_as_it_is():
    rig, checks = _searching([_seen((100.0, 98.0, 140.0, 125.0), 0.58)])
    assert checks.target_probability("spanner") == 0.58
    assert rig.moves == []


def test_a_world_that_does_not_look_at_whole_takes_the_find_as_it_is():
    rig, checks = _searching([_seen((0.0, 98.0, 40.0, 125.0), 0.58)], whole_looks=False)
    assert checks.target_probability("spanner") == 0.58 and rig.moves == []
