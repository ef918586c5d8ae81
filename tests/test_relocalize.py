"""Relocalisation against the map (vexm_bt/robot/relocalize.py): the base's pose from depth points on walls and
furniture, after a slip the odometry did not see; no fix where the view cannot tell."""

from __future__ import annotations

import math

import numpy as np
import pytest

from vexm_bt.robot import relocalize as rl
from vexm_bt.robot.plane import Rect, wrap

# a 6 x 6 m room, its doorway in the south wall, and furniture that breaks its symmetry
WALLS = [(-3, 3, 3, 3), (3, -3, 3, 3), (-3, -3, -3, 3), (-3, -3, -2.3, -3), (-1.3, -3, 3, -3)]
FURNITURE = [Rect(1.8, 2.2, 0.6, 0.4, 0.0), Rect(-2.6, 0.5, 0.25, 0.8, 0.0), Rect(0.3, -1.2, 0.25, 0.25, 0.4)]


def _outline(n_per_m: int = 60) -> np.ndarray:
    """World points on the walls and on the furniture's sides, as a depth camera sees them."""
    out = []
    for x0, y0, x1, y1 in WALLS:
        n = int(math.dist((x0, y0), (x1, y1)) * n_per_m)
        t = np.linspace(0, 1, n)[:, None]
        out.append((1 - t) * np.array([x0, y0]) + t * np.array([x1, y1]))
    for r in FURNITURE:
        c = np.array(r.corners())
        for a, b in zip(c, np.roll(c, -1, axis=0)):
            t = np.linspace(0, 1, int(np.linalg.norm(b - a) * n_per_m))[:, None]
            out.append((1 - t) * a + t * b)
    return np.concatenate(out)


def seen_from(pose, rng, reach: float = 3.5, outliers: float = 0.2) -> np.ndarray:
    """Base-frame points of the outline within ``reach`` of the base (all round but the back), with noise and a
    share of outliers (a person, items, things the map does not have)."""
    x, y, yaw = pose
    world = _outline()
    rel = world - np.array([x, y])
    c, s = math.cos(yaw), math.sin(yaw)
    base = rel @ np.array([[c, -s], [s, c]])
    bearing = np.arctan2(base[:, 1], base[:, 0])
    keep = (np.hypot(base[:, 0], base[:, 1]) <= reach) & (np.abs(bearing) <= math.radians(150))
    pts = base[keep] + rng.normal(0, 0.01, (int(keep.sum()), 2))
    junk = rng.uniform(-2.5, 2.5, (int(outliers * len(pts)), 2))
    return np.concatenate([pts, junk])


FIELD = rl.MapField(WALLS, FURNITURE)


def _error(fix, pose):
    return math.dist(fix.pose[:2], pose[:2]), abs(math.degrees(wrap(fix.pose[2] - pose[2])))


@pytest.mark.parametrize("seed", range(4))
def test_a_base_turned_and_short_is_found_where_it_is(seed):
    rng = np.random.default_rng(seed)
    for _ in range(100):
        pose = (rng.uniform(-2.0, 2.0), rng.uniform(-2.0, 2.0), rng.uniform(-math.pi, math.pi))
        if not any(r.grown(0.4).contains(*pose[:2]) for r in FURNITURE):
            break
    turn, back = rng.choice([-1, 1]) * rng.uniform(math.radians(110), math.radians(150)), rng.uniform(0.0, 0.7)
    odometry = (pose[0] + back * math.cos(pose[2]), pose[1] + back * math.sin(pose[2]), wrap(pose[2] + turn))
    fix = rl.relocalize(FIELD, seen_from(pose, rng), odometry)
    assert fix.pose is not None, fix.reason
    metres, degrees = _error(fix, pose)
    assert metres < 0.04 and degrees < 1.5
    assert fix.fit > 0.6 and fix.odometry_fit < fix.fit - rl.CLEARLY


def test_a_right_odometry_stays_about_where_it_is():
    rng = np.random.default_rng(7)
    pose = (0.5, 0.8, 0.3)
    fix = rl.relocalize(FIELD, seen_from(pose, rng), pose)
    metres, degrees = _error(fix, pose)
    assert metres < 0.03 and degrees < 1.0


def one_view(pose, rng, half_fov_deg: float = 29.0) -> np.ndarray:
    pts = seen_from(pose, rng, outliers=0.0)
    return pts[np.abs(np.arctan2(pts[:, 1], pts[:, 0])) <= math.radians(half_fov_deg)]


def test_one_view_of_a_corner_confirms_the_pose_and_not_a_turned_one():
    rng = np.random.default_rng(11)
    pose = (1.6, 1.0, math.radians(60))  # facing the north-east corner, the table in view
    view = one_view(pose, rng)
    fix = rl.confirm(FIELD, view, pose)
    assert fix is not None and fix.pose == pose and fix.fit >= rl.CONFIRM_FIT
    assert rl.confirm(FIELD, view, (pose[0], pose[1], pose[2] + math.radians(130))) is None
    assert rl.confirm(FIELD, view, (pose[0] - 0.6 * math.cos(pose[2]), pose[1] - 0.6 * math.sin(pose[2]), pose[2])) is None


def test_one_view_of_a_bare_wall_face_on_confirms_nothing():
    """Where along the wall the base stands the view cannot say: the sweep must."""
    rng = np.random.default_rng(12)
    pose = (0.0, 1.5, math.pi / 2)  # 1.5 m from the north wall, facing it, nothing else in view
    view = one_view(pose, rng, half_fov_deg=20.0)
    assert FIELD.fit(rl.thin(view), pose) > 0.9
    assert rl.confirm(FIELD, view, pose) is None


def test_too_few_points_give_no_fix():
    fix = rl.relocalize(FIELD, np.array([[1.0, 0.0], [1.0, 0.1]]), (0.0, 0.0, 0.0))
    assert fix.pose is None and "too few" in fix.reason


def test_a_view_the_map_does_not_explain_gives_no_fix():
    rng = np.random.default_rng(3)
    fix = rl.relocalize(FIELD, rng.uniform(-3, 3, (800, 2)), (0.0, 0.0, 0.0))
    assert fix.pose is None and "does not match" in fix.reason


def test_a_symmetric_room_seen_from_its_middle_gives_no_fix():
    """An empty square room from its centre looks the same every quarter turn: no answer, not a guess."""
    square = [(-2, 2, 2, 2), (2, -2, 2, 2), (-2, -2, -2, 2), (-2, -2, 2, -2)]
    field = rl.MapField(square, [])
    rng = np.random.default_rng(4)
    t = np.linspace(0, 1, 200)[:, None]
    world = np.concatenate([(1 - t) * np.array(w[:2]) + t * np.array(w[2:]) for w in square])
    fix = rl.relocalize(field, world + rng.normal(0, 0.01, world.shape), (0.0, 0.0, math.radians(40)))
    assert fix.pose is None and "alike" in fix.reason


def test_depth_points_keep_walls_and_furniture_not_the_floor_or_the_robot():
    from vexm_bt.vision.geometry import CameraPose

    # a camera 1.2 m up looking level along x: a wall 2 m ahead fills the upper half, the floor the lower
    cam = CameraPose(100.0, 100.0, 40.0, 30.0, np.array([0.0, 0.0, 1.2]), np.array([1.0, 0.0, 0.0]), np.array([0.0, 0.0, 1.0]))
    vs, us = np.mgrid[0:60, 0:80].astype(float)
    ray_down = (vs + 0.5 - 30.0) / 100.0  # metres of drop per metre ahead
    floor_at = np.where(ray_down > 0, 1.2 / np.maximum(ray_down, 1e-9), np.inf)
    depth = np.minimum(floor_at, 2.0).astype(np.float32)
    depth[:, :5] = 0.4  # something at the robot's own hand
    pts = rl.depth_points(depth, cam, stride=1)
    assert len(pts) and np.allclose(pts[:, 0], 2.0, atol=1e-6)  # only the wall: not the floor, not the hand


def test_a_map_file_gives_the_walls(tmp_path):
    from vexm_bt.errors import VexmError
    from vexm_bt.robot.lab_map import load_map

    good = tmp_path / "m.yaml"
    good.write_text("robot_start: [0, 0, 0]\nwalls: [[-3, 3, 3, 3], [3, -3, 3, 3]]\nlandmarks: {}\n")
    assert load_map(good).walls == ((-3.0, 3.0, 3.0, 3.0), (3.0, -3.0, 3.0, 3.0))
    bad = tmp_path / "bad.yaml"
    bad.write_text("robot_start: [0, 0, 0]\nwalls:\n  - [1, 1, 1, 1]\nlandmarks: {}\n")
    with pytest.raises(VexmError) as info:
        load_map(bad)
    assert "walls[0]" in str(info.value) and ":3" in str(info.value) and info.value.fix


def test_the_robot_rig_finds_a_turned_base_in_the_rendered_lab(tmp_path):
    """RobotCheckRig.localize over the simulator's own drivers (camera, head, base) and the map the served robot
    writes: the odometry told a pose turned 130 degrees and 0.4 m off; the sweep puts it back, the head returns."""
    import dataclasses
    import types

    pytest.importorskip("pybullet")
    from vexm_bt.robot.lab_map import load_map
    from vexm_bt.robot.motion import Localizer
    from vexm_bt.sim.lab_map_export import write_lab_map
    from vexm_bt.worlds.check_rig import HandRecord, RobotCheckRig
    from vexm_bt.worlds.sim import SimConfig, SimWorld

    world = SimWorld(SimConfig(seed=5, checks="oracle"))
    try:
        lab = world.lab
        dev = lab.rig
        localizer = Localizer(dev.base)
        body = lab.scene.robot
        truth = (body.x, body.y, body.yaw)
        wrong = (truth[0] + 0.4 * math.cos(truth[2]), truth[1] + 0.4 * math.sin(truth[2]), wrap(truth[2] + math.radians(130)))
        localizer.calibrate(wrong)
        class Camera:  # the sim's camera renders at each read, stamped by sim time: a robot's stamps each frame
            reads = 0

            def read(self):
                Camera.reads += 1
                return dataclasses.replace(dev.camera.read(), stamp=float(Camera.reads))

        rig = types.SimpleNamespace(devices=types.SimpleNamespace(camera=Camera(), head=dev.head, base=dev.base, arm=dev.arm),
                                    localizer=localizer, map=load_map(write_lab_map(lab.scene.layout, tmp_path / "m.yaml")))
        checks = RobotCheckRig(rig, HandRecord(dev.arm, localizer), lambda name: None)
        head = checks.head()
        fix = checks.localize()
        assert fix is not None and fix.pose is not None, fix and fix.reason
        now = localizer.pose()
        assert math.dist(now[:2], truth[:2]) < 0.05 and abs(math.degrees(wrap(now[2] - truth[2]))) < 2.0
        assert checks.head() == pytest.approx(head, abs=1e-3)
        assert checks.localize() is None  # the base has not moved since: nothing to do
    finally:
        world.close()


def test_one_surface_all_round_puts_the_base_nowhere():
    """Depth 1.2 m in every view (a fake camera, a robot boxed in) fits the map nowhere well: no fix, not a pose in
    the furniture or out of the window searched (it once put the base 1.7 m off, its centre in the table)."""
    from pathlib import Path

    from vexm_bt.drivers.base import Intrinsics
    from vexm_bt.robot.head import camera_pose
    from vexm_bt.robot.lab_map import load_map
    from vexm_bt.vision.geometry import CameraPose

    lab = load_map(Path(__file__).parent / "fixtures" / "lab_map.yaml")
    field = rl.MapField(lab.walls, [lm.rect for n, lm in lab.landmarks.items() if n != "floor"])
    k = Intrinsics.from_fov(64, 48, 58, 45)
    views = []
    for pan in (-120, -60, 0, 60, 120):
        eye, fwd, up = camera_pose((0.0, 0.0, 0.0), math.radians(pan), math.radians(-15))
        views.append(rl.depth_points(np.full((48, 64), 1.2, np.float32), CameraPose(k.fx, k.fy, k.cx, k.cy, eye, fwd, up)))
    odometry = (-0.3, 0.15, math.pi / 2)
    fix = rl.relocalize(field, np.concatenate(views), odometry)
    assert fix.pose is None or math.dist(fix.pose[:2], odometry[:2]) < 0.1, fix
    for pose in (odometry, (0.0, 0.0, 0.0)):
        assert field.clear(pose) == (field.lookup(field.distance, np.array(pose[:2])) >= rl.CLEARANCE)
