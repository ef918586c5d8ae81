import math

import numpy as np
import pytest

from vexm_bt.search.camera import BoxSet, CameraModel, camera_frame, look
from vexm_bt.search.env import ACTIONS, SearchEnv
from vexm_bt.search.scene import SceneCache, pose_free
from vexm_bt.search.starts import LIMITS, START_KINDS, aim
from vexm_bt.vision.mental_map import CLASSES, PALETTE, class_index

LOOK_LEFT, LOOK_RIGHT, LOOK_UP, LOOK_DOWN, FORWARD, BACKWARD, TURN_LEFT, TURN_RIGHT = range(8)


@pytest.fixture(scope="module")
def cache():
    return SceneCache()


@pytest.fixture
def env(cache):
    return SearchEnv(layout_seeds=range(3), cache=cache, drop_prob=0.0, box_jitter=0.0)


def test_spaces_and_observation_shapes(env):
    obs, info = env.reset(seed=0)
    assert env.observation_space.contains(obs)
    assert obs["map"].shape == (48, 64, 3) and obs["map"].dtype == np.uint8
    assert obs["prev_action"].shape == (len(ACTIONS),) and not obs["prev_action"].any()
    assert obs["target"].shape == (len(CLASSES),) and obs["target"].sum() == 1
    assert env.action_space.n == 8
    obs, reward, terminated, truncated, info = env.step(TURN_LEFT)
    assert env.observation_space.contains(obs)
    assert obs["prev_action"][TURN_LEFT] == 1 and obs["prev_action"].sum() == 1
    assert isinstance(reward, float) and info["steps"] == 1


@pytest.mark.parametrize("kind", START_KINDS)
def test_each_start_begins_with_the_target_out_of_the_map(env, kind):
    for seed in range(3):
        obs, info = env.reset(seed=seed, options={"start": kind, "layout_seed": seed})
        assert info["start"] == kind and not info["found"]
        assert obs["target"][class_index(env.target_cls)] == 1
        assert all(d.cls != env.target_cls for d in env.detections)
        if kind == "person_moved":
            assert env.target == "person"
        else:
            assert env.target_cls in ("spraybottle", "screwdriver", "hammer", "cup", "bottle", "spanner")


def test_reset_is_seeded(env):
    a, ia = env.reset(seed=5, options={"start": "fell"})
    b, ib = env.reset(seed=5, options={"start": "fell"})
    assert (a["map"] == b["map"]).all() and ia["pose"] == ib["pose"] and ia["target"] == ib["target"]


def test_unknown_start_kind(env):
    with pytest.raises(ValueError, match="unknown start kind"):
        env.reset(seed=0, options={"start": "teleported"})


def _viewpoint(env):
    """A free base pose 1.6-2.4 m from the target that sees it when the head is aimed at it."""
    centre = env.scene.things[env.target].boxes[:, :3].mean(axis=0)
    for dist in (1.6, 2.0, 2.4):
        for k in range(16):
            bearing = 2 * math.pi * k / 16
            x, y = centre[0] - dist * math.cos(bearing), centre[1] - dist * math.sin(bearing)
            pose = (x, y, bearing)
            if not pose_free(env.scene, *pose):
                continue
            head = aim(pose, centre)
            seen = look(env.boxes, env.camera, *pose, *head)
            if any(s.name == env.target and s.pixels >= 3 * env.min_pixels for s in seen):
                return pose, head
    raise AssertionError("no viewpoint")


def test_reward_when_the_target_is_brought_into_view(env):
    env.reset(seed=1, options={"start": "person_moved", "layout_seed": 1})
    pose, (pan, tilt) = _viewpoint(env)
    # one look-left short of aiming at the person: the step's 30 degrees brings them in
    env.pose, env.head = pose, (pan - math.radians(30), tilt)
    obs, reward, terminated, truncated, info = env.step(LOOK_LEFT)
    assert reward == 1.0 and terminated and not truncated and info["found"]
    assert any(d.cls == "person" for d in env.detections)
    hue = np.array(PALETTE["person"], dtype=float)
    hue /= np.linalg.norm(hue)
    pixels = obs["map"].reshape(-1, 3).astype(float)
    lit = pixels[pixels.any(axis=1)]
    # some map pixels carry the person's colour (any brightness): the same direction in RGB
    assert ((lit / np.linalg.norm(lit, axis=1, keepdims=True)) @ hue > 0.999).any()


def test_step_limit_cuts_the_episode_off(cache):
    env = SearchEnv(layout_seeds=range(3), cache=cache, max_steps=30, step_cost=0.01)
    env.reset(seed=2, options={"start": "fell", "layout_seed": 2})
    env.head = (0.0, LIMITS.tilt_max)  # staring at the ceiling: an item on the floor never shows
    for k in range(30):
        obs, reward, terminated, truncated, info = env.step(LOOK_UP)
        assert not terminated and reward == pytest.approx(-0.01)
        assert info["blocked"]  # the PTU is at its upper limit
        assert truncated == (k == 29)


def test_actions_move_by_their_fixed_quantities(env):
    env.reset(seed=0, options={"start": "base_turned", "layout_seed": 0})
    env.head = (0.0, math.radians(-20))
    env.step(LOOK_LEFT)
    assert env.head[0] == pytest.approx(math.radians(30))
    env.step(LOOK_DOWN)
    assert env.head[1] == pytest.approx(math.radians(-35))
    env.step(LOOK_DOWN)
    assert env.head[1] == pytest.approx(LIMITS.tilt_min)  # clamped to the PTU-46's -47 degrees
    x, y, yaw = env.pose
    env.step(TURN_LEFT)
    if not env.blocked:
        assert env.pose[2] == pytest.approx(math.atan2(math.sin(yaw + math.pi / 4), math.cos(yaw + math.pi / 4)))


def test_moves_stop_at_obstacles(env):
    env.reset(seed=0, options={"start": "fell", "layout_seed": 0})
    table = env.scene.layout.props["table"]
    # face the table from its approach pose: forward runs into it within a couple of steps
    env.pose = table.approach_pose()
    for _ in range(4):
        env.step(FORWARD)
        assert pose_free(env.scene, *env.pose)
    assert env.blocked
    assert table.rect.distance(*env.pose[:2]) < 0.55


def test_camera_frame_is_orthonormal_and_tilt_up_is_positive():
    eye, f, r, d = camera_frame(0.0, 0.0, 0.3, 0.2, math.radians(20))
    for v in (f, r, d):
        assert np.linalg.norm(v) == pytest.approx(1.0)
    assert f @ r == pytest.approx(0.0) and f @ d == pytest.approx(0.0) and r @ d == pytest.approx(0.0)
    assert f[2] > 0 and d[2] < 0
    assert eye[2] == pytest.approx(1.26, abs=0.02)


def test_occlusion_by_a_nearer_box():
    from vexm_bt.search.scene import Thing

    near = Thing("near", "toolbox", np.array([[2.0, 0.0, 1.2, 0.1, 0.5, 0.5, 0.0]]))
    far = Thing("far", "cup", np.array([[3.0, 0.0, 1.2, 0.05, 0.05, 0.05, 0.0]]))
    side = Thing("side", "bottle", np.array([[3.0, 1.0, 1.2, 0.05, 0.05, 0.05, 0.0]]))
    boxes = BoxSet.of({"near": near, "far": far, "side": side})
    seen = {s.name: s for s in look(boxes, CameraModel(), 0.15, 0.0, 0.0, 0.0, 0.0)}
    assert "near" in seen and "far" not in seen and "side" in seen
    assert seen["near"].depth == pytest.approx(2.0 - 0.1 - 0.06, abs=0.05)


def test_floor_seen_looking_down_with_nearer_rows_brighter(cache):
    env = SearchEnv(layout_seeds=range(3), cache=cache, floor=True, drop_prob=0.0, box_jitter=0.0)
    env.reset(seed=0, options={"start": "base_short", "layout_seed": 0})
    seen = look(env.boxes, env.camera, *env.pose, 0.0, LIMITS.tilt_min, env._floor_extent(env.scene))
    floor = [s for s in seen if s.name == "floor"]
    assert floor and floor[0].patch is not None
    patch = floor[0].patch
    rows = [r[r > 0].mean() for r in patch if (r > 0).any()]
    assert rows == sorted(rows, reverse=True)  # the image's lower rows see nearer floor
    assert all(0.8 <= d <= 3.5 for d in patch[patch > 0])
    # looking at the ceiling there is no floor
    up = look(env.boxes, env.camera, *env.pose, 0.0, LIMITS.tilt_max, env._floor_extent(env.scene))
    assert not any(s.name == "floor" for s in up)


def test_recall_by_pixels_is_the_lab_detectors_and_a_view_reads_alike(cache):
    """With ``recall`` a small thing is seldom in the map, a large one mostly, and the same view twice reads the same."""
    from types import SimpleNamespace

    from vexm_bt.search.env import recall_at

    assert recall_at(144.0, 144.0, 0.75) == pytest.approx(0.5)
    assert recall_at(30.0, 144.0, 0.75) < 0.12 < 0.88 < recall_at(1600.0, 144.0, 0.75)
    env = SearchEnv(layout_seeds=range(3), cache=cache, drop_prob=0.0, box_jitter=0.0, recall=(144.0, 0.75))
    env.reset(seed=1, options={"start": "fell", "layout_seed": 1})
    item = next(n for n, t in env.scene.things.items() if t.cls == "cup" or t.cls == "spanner" or t.cls == "hammer")
    rng = np.random.default_rng(0)
    small = [env._detected(SimpleNamespace(name=item, pixels=30.0), ("view", k), rng) for k in range(400)]
    large = [env._detected(SimpleNamespace(name=item, pixels=3000.0), ("other", k), rng) for k in range(400)]
    assert sum(small) < 60 and sum(large) > 360
    again = [env._detected(SimpleNamespace(name=item, pixels=144.0), ("view", 7), rng) for _ in range(20)]
    assert len(set(again)) == 1
    # the furniture is the robot's map: recall leaves it to drop_prob (0 here)
    assert env._detected(SimpleNamespace(name="table", pixels=30.0), ("view", 0), rng)
