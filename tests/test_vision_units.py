"""Unit tests of the visual stream's modules, on hand-built inputs (no model files, no rendering, no training)."""

from __future__ import annotations

import json
import math

import numpy as np
import pytest

from vexm_bt.atoms import Atom
from vexm_bt.errors import ModelFileError
from vexm_bt.vision.detect import FrameDetections, StableBox, box_iou, stable_boxes
from vexm_bt.vision.detection_eval import average_precision, iou_matrix, mean_ap
from vexm_bt.vision.geometry import (
    CONFIGURATIONS,
    PAIR_NAMES,
    UNARY_NAMES,
    CameraPose,
    ObjectGeometry,
    configurations,
    pair_features,
    unary_features,
)
from vexm_bt.vision.nmf import ard_nmf
from vexm_bt.vision.perception import PerceivedObject, Perception
from vexm_bt.vision.relations import (
    AGENT_HAND,
    CONTAINERS,
    ENTITIES,
    ITEMS,
    OPENABLE,
    RELATIONS,
    SURFACES,
    RelationModel,
    candidate_atoms,
)
from vexm_bt.vision.segment import ClassMixture, Segment, Segmenter

# ---------------------------------------------------------------------------------------------- helpers


def kl(v: np.ndarray, r: np.ndarray) -> float:
    """Generalised KL divergence D(v || r) of non-negative matrices."""
    return float(np.sum(np.where(v > 0, v * np.log(np.where(v > 0, v, 1.0) / r), 0.0) - v + r))


def pose_along_x(eye=(0.0, 0.0, 1.0)) -> CameraPose:
    return CameraPose(fx=300.0, fy=300.0, cx=160.0, cy=120.0, eye=np.array(eye), forward=np.array([1.0, 0.0, 0.0]),
                      up=np.array([0.0, 0.0, 1.0]))


def frame(boxes, classes, scores) -> FrameDetections:
    return FrameDetections(np.array(boxes, float).reshape(-1, 4), list(classes), np.array(scores, float), np.zeros((128, 2, 2)))


def geom(box, lo, hi, points=None) -> ObjectGeometry:
    return ObjectGeometry(tuple(float(v) for v in box), np.ones((5, 3)) if points is None else points, lo, hi)


def logit(p: float) -> float:
    return math.log(p / (1 - p))


def assert_model_error(exc: ModelFileError, path, rebuild: str) -> None:
    text = str(exc)
    assert str(path) in text, text
    assert rebuild in text, text


# ---------------------------------------------------------------------------------------------- nmf.py


@pytest.mark.parametrize("seed", [0, 1])
@pytest.mark.parametrize("r", [2, 3, 5])
def test_ard_nmf_recovers_rank_and_fits(r, seed):
    rng = np.random.default_rng(100 * r + seed)
    W, H = rng.gamma(1.0, 1.0, (30, r)), rng.gamma(1.0, 1.0, (r, 40))
    truth = W @ H * 30.0 / r  # about 30 counts per cell: enough signal for every component
    V = rng.poisson(truth).astype(float)
    res = ard_nmf(V, max_rank=15)
    assert res.W.shape == (30, 15) and res.H.shape == (15, 40) and res.relevance.shape == (15,)
    assert res.rank == r, np.sort(res.relevance)[::-1]
    R = res.reconstruction()
    assert np.all(R >= 0)
    null = kl(V, np.full_like(V, V.mean()))
    assert kl(V, R) / null < 0.15  # explains most of what a constant does not
    assert kl(V, R) < 1.1 * kl(V, truth)  # fits the data about as well as the generating product does


def test_ard_nmf_rejects_negative_and_non_matrix_input():
    V = np.ones((4, 5))
    V[2, 3] = -0.1
    with pytest.raises(ValueError):
        ard_nmf(V)
    with pytest.raises(ValueError):
        ard_nmf(np.ones(5))


# ---------------------------------------------------------------------------------------------- detection_eval.py


def test_iou_matrix_values_and_shapes():
    a = np.array([[0, 0, 10, 10], [0, 0, 10, 10]], float)
    b = np.array([[0, 0, 10, 10], [5, 0, 15, 10], [20, 20, 30, 30]], float)
    m = iou_matrix(a, b)
    assert m.shape == (2, 3)
    np.testing.assert_allclose(m[0], [1.0, 50 / 150, 0.0])
    assert iou_matrix(np.zeros((0, 4)), b).shape == (0, 3)
    assert iou_matrix(a, np.zeros((0, 4))).shape == (2, 0)


def test_average_precision_perfect_false_positive_and_misses():
    assert average_precision(np.array([0.9, 0.8, 0.7]), np.array([True, True, True]), 3) == pytest.approx(1.0)
    # a false positive ranked first: precision 1/2 at recall 1/2, 2/3 at recall 1 (interpolated: 2/3 everywhere)
    fp_first = average_precision(np.array([0.95, 0.9, 0.8]), np.array([False, True, True]), 2)
    assert fp_first == pytest.approx(2 / 3)
    # the same false positive ranked last costs nothing
    assert average_precision(np.array([0.5, 0.9, 0.8]), np.array([False, True, True]), 2) == pytest.approx(1.0)
    # two of four true boxes found, perfectly ranked: AP is the recall reached
    assert average_precision(np.array([0.9, 0.8]), np.array([True, True]), 4) == pytest.approx(0.5)
    assert average_precision(np.array([]), np.array([], bool), 3) == pytest.approx(0.0)
    assert math.isnan(average_precision(np.array([0.9]), np.array([False]), 0))


def _pred(boxes, labels, scores) -> dict:
    return {"boxes": np.array(boxes, float).reshape(-1, 4), "labels": np.array(labels, int), "scores": np.array(scores, float)}


def _truth(boxes, labels) -> tuple[np.ndarray, np.ndarray]:
    return np.array(boxes, float).reshape(-1, 4), np.array(labels, int)


def test_mean_ap_keys_ignore_and_duplicates():
    classes = ("cup", "table", "distractor", "hammer")
    truths = [_truth([[0, 0, 10, 10], [50, 50, 100, 100]], [1, 2]),
              _truth([[20, 20, 30, 30], [0, 0, 10, 10], [60, 0, 80, 20]], [1, 3, 2])]
    predictions = [
        _pred([[0, 0, 10, 10], [50, 50, 100, 100], [0, 0, 5, 5]], [1, 2, 4], [0.9, 0.8, 0.99]),  # a hammer no one has
        _pred([[20, 20, 30, 30], [60, 0, 80, 20], [200, 200, 220, 220]], [1, 2, 3], [0.7, 0.6, 0.9]),  # distractor missed
    ]
    out = mean_ap(predictions, truths, classes, ignore=("distractor",))
    # per-class keys: only classes with true boxes (no hammer), the ignored one included
    assert set(out["per_class"]) == {"cup", "table", "distractor"}
    assert out["per_class"]["cup"] == pytest.approx(1.0)
    assert out["per_class"]["table"] == pytest.approx(1.0)
    assert out["per_class"]["distractor"] == pytest.approx(0.0)
    assert out["boxes"] == {"cup": 2, "table": 2, "distractor": 1}  # what each AP rests on
    assert out["mAP50"] == pytest.approx(1.0)  # the distractor's 0 is left out of the mean
    assert mean_ap(predictions, truths, classes)["mAP50"] == pytest.approx(round(2 / 3, 4))  # ... unless not ignored


def test_mean_ap_duplicate_detection_is_a_false_positive():
    classes = ("cup",)
    truths = [_truth([[0, 0, 10, 10], [50, 50, 60, 60]], [1, 1])]
    # the first box is found twice (0.9, 0.8) before the second (0.7): hits T, F, T
    predictions = [_pred([[0, 0, 10, 10], [0, 0, 10, 10.5], [50, 50, 60, 60]], [1, 1, 1], [0.9, 0.8, 0.7])]
    out = mean_ap(predictions, truths, classes)
    assert out["per_class"]["cup"] == pytest.approx(round(0.5 * 1 + 0.5 * 2 / 3, 4))
    # a box below IoU 0.5 is no hit either
    shifted = [_pred([[0, 0, 10, 10], [56, 50, 66, 60]], [1, 1], [0.9, 0.8])]
    assert mean_ap(shifted, truths, classes)["per_class"]["cup"] == pytest.approx(0.5)


# ---------------------------------------------------------------------------------------------- detect.py


def test_box_iou():
    assert box_iou((0, 0, 10, 10), (0, 0, 10, 10)) == pytest.approx(1.0)
    assert box_iou((0, 0, 10, 10), (5, 0, 15, 10)) == pytest.approx(1 / 3)
    assert box_iou((0, 0, 10, 10), (10, 0, 20, 10)) == 0.0
    assert box_iou((0, 0, 10, 10), (30, 30, 40, 40)) == 0.0
    assert box_iou((0, 0, 0, 0), (0, 0, 0, 0)) == 0.0


def test_stable_boxes_object_seen_in_two_of_three_frames():
    frames = [
        frame([[10, 10, 50, 50]], ["cup"], [0.6]),
        frame(np.zeros((0, 4)), [], []),
        frame([[12, 11, 52, 51]], ["cup"], [0.9]),
    ]
    out = stable_boxes(frames)
    assert len(out) == 1
    sb = out[0]
    assert isinstance(sb, StableBox) and sb.cls == "cup"
    assert sb.prob == pytest.approx((0.6 + 0.9) / 3)
    assert sb.box == (12.0, 11.0, 52.0, 51.0)  # the box of the most confident frame
    assert sb.frame == 2


def test_stable_boxes_one_box_per_class_the_best_track():
    frames = [
        frame([[0, 0, 20, 20], [100, 100, 140, 140]], ["cup", "cup"], [0.9, 0.5]),
        frame([[101, 100, 141, 140], [200, 0, 260, 60]], ["cup", "table"], [0.6, 0.8]),
        frame([[100, 101, 140, 141]], ["cup"], [0.55]),
    ]
    out = stable_boxes(frames)
    assert sorted(s.cls for s in out) == ["cup", "table"]
    cup = next(s for s in out if s.cls == "cup")
    # the track at (100, 100) sums 0.5 + 0.6 + 0.55 = 1.65 > 0.9 of the single confident box
    assert cup.prob == pytest.approx(1.65 / 3)
    assert cup.box == (101.0, 100.0, 141.0, 140.0) and cup.frame == 1
    table = next(s for s in out if s.cls == "table")
    assert table.prob == pytest.approx(0.8 / 3)
    assert [s.prob for s in out] == sorted((s.prob for s in out), reverse=True)


def test_stable_boxes_empty_buffer():
    assert stable_boxes([]) == []
    assert stable_boxes([frame(np.zeros((0, 4)), [], [])]) == []


# ---------------------------------------------------------------------------------------------- geometry.py


def test_back_project_along_x():
    pose = pose_along_x()
    np.testing.assert_allclose(pose.right, [0.0, -1.0, 0.0])
    us, vs = np.array([160.0, 260.0, 160.0]), np.array([120.0, 120.0, 220.0])
    pts = pose.back_project(us, vs, np.full(3, 2.0))
    assert pts.shape == (3, 3)
    np.testing.assert_allclose(pts[0], [2.0, 0.0, 1.0], atol=0.01)  # the centre pixel, 2 m ahead at the eye's height
    assert pts[1, 1] < -0.5 and pts[1, 0] == pytest.approx(2.0) and pts[1, 2] == pytest.approx(1.0, abs=0.01)  # right: -y
    assert pts[2, 2] < 0.5 and pts[2, 0] == pytest.approx(2.0) and pts[2, 1] == pytest.approx(0.0, abs=0.01)  # below: lower
    # the pinhole model exactly: 100.5 px at f = 300 and 2 m is 0.67 m
    np.testing.assert_allclose(pts[1], [2.0, -100.5 * 2 / 300, 1.0 - 0.5 * 2 / 300])
    np.testing.assert_allclose(pts[2], [2.0, -0.5 * 2 / 300, 1.0 - 100.5 * 2 / 300])
    # depth scales the offsets
    far = pose.back_project(np.array([260.0]), np.array([120.0]), np.array([4.0]))
    assert far[0, 1] == pytest.approx(2 * pts[1, 1])


@pytest.mark.parametrize("expected, a, b", [
    ("disjoint", geom((10, 10, 50, 50), 2.0, 2.2), geom((200, 100, 260, 160), 2.0, 2.2)),
    ("inside", geom((100, 100, 120, 120), 2.05, 2.1), geom((50, 50, 250, 200), 1.8, 2.4)),
    ("contains", geom((50, 50, 250, 200), 1.8, 2.4), geom((100, 100, 120, 120), 2.05, 2.1)),
    ("equal", geom((50, 50, 150, 150), 2.0, 2.3), geom((50, 50, 150, 150), 2.0, 2.3)),
    ("overlap", geom((50, 50, 100, 100), 2.0, 2.2), geom((75, 75, 125, 125), 2.05, 2.25)),
    ("separated_in_depth", geom((50, 50, 150, 150), 1.0, 1.2), geom((60, 60, 160, 160), 3.0, 3.2)),
])
def test_configurations_prototypes(expected, a, b):
    c = configurations(a, b)
    assert c.shape == (len(CONFIGURATIONS),)
    assert np.all(c >= 0) and c.sum() == pytest.approx(1.0)
    assert CONFIGURATIONS[int(np.argmax(c))] == expected, dict(zip(CONFIGURATIONS, np.round(c, 3)))


@pytest.mark.parametrize("a, b", [
    # every edge far from the other's (relative to the sizes): `touching` overflows
    (geom((0, 0, 10, 10), 1.0, 1.1), geom((100, 100, 110, 110), 3.0, 3.1)),
    # a gap above ~35 sizes: sig(TOUCH - abs(gap)) of "meet" overflows
    (geom((0, 0, 8, 40), 2.0, 2.2), geom((312, 0, 320, 40), 2.0, 2.2)),
    (geom((0, 0, 100, 100), 1.0, 1.02), geom((150, 0, 250, 100), 3.0, 3.02)),
])
def test_configurations_far_apart_small_volumes_are_disjoint(a, b):
    c = configurations(a, b)
    assert np.all(np.isfinite(c)) and c.sum() == pytest.approx(1.0)
    assert CONFIGURATIONS[int(np.argmax(c))] == "disjoint"


@pytest.mark.parametrize("with_points", [True, False])
def test_unary_and_pair_features_lengths_and_finite(with_points):
    pose = pose_along_x(eye=(0.0, 0.0, 1.2))
    rng = np.random.default_rng(0)
    pa = np.column_stack([rng.uniform(1.0, 1.1, 30), rng.uniform(-0.05, 0.05, 30), rng.uniform(0.75, 0.85, 30)])
    pb = np.column_stack([rng.uniform(0.8, 1.4, 60), rng.uniform(-0.5, 0.5, 60), rng.uniform(0.70, 0.72, 60)])
    if not with_points:
        pa, pb = np.zeros((0, 3)), np.zeros((0, 3))
    a = ObjectGeometry((150.0, 100.0, 170.0, 130.0), pa, 1.0, 1.1)
    b = ObjectGeometry((80.0, 110.0, 260.0, 200.0), pb, 0.8, 1.4)
    assert a.has_points is with_points
    u = unary_features(a, (320, 240))
    assert u.shape == (len(UNARY_NAMES),) and np.all(np.isfinite(u))
    assert u[UNARY_NAMES.index("has_points")] == float(with_points)
    assert u[UNARY_NAMES.index("box_cx")] == pytest.approx(160 / 320)
    assert u[UNARY_NAMES.index("box_bottom")] == pytest.approx(130 / 240)
    for x, y in ((a, b), (b, a)):
        f = pair_features(x, y, pose, (320, 240))
        assert f.shape == (len(PAIR_NAMES),) and np.all(np.isfinite(f))
        assert f[PAIR_NAMES.index("both_points")] == float(with_points)
        cfg = f[[PAIR_NAMES.index(f"cfg_{c}") for c in CONFIGURATIONS]]
        assert cfg.sum() == pytest.approx(1.0)
    if with_points:
        f = pair_features(a, b, pose, (320, 240))
        assert f[PAIR_NAMES.index("a_z_lo")] == pytest.approx(np.percentile(pa[:, 2], 3))
        assert f[PAIR_NAMES.index("a_bottom_to_b_top")] > 0  # the cup stands above the table top


# ---------------------------------------------------------------------------------------------- segment.py

RED, BLUE = (1.0, 0.0, 0.0, 0.0), (0.0, 0.0, 1.0, 0.0)


def mixture(means, weights=None, sigma=0.1) -> ClassMixture:
    means = np.array(means, float)
    k = len(means)
    w = np.full(k, 1.0 / k) if weights is None else np.array(weights, float)
    return ClassMixture(w, means, np.repeat(np.eye(4)[None] / sigma, k, axis=0))


def test_best_component_picks_the_mean_the_observations_sit_on():
    m = mixture([BLUE, RED, (0.0, 1.0, 0.0, 0.0)])
    rng = np.random.default_rng(1)
    on_red = np.array(RED) + rng.normal(0, 0.03, (25, 4))
    on_green = np.array((0.0, 1.0, 0.0, 0.0)) + rng.normal(0, 0.03, (25, 4))
    assert m.best_component(on_red) == 1
    assert m.best_component(on_green) == 2
    # equal likelihoods: the weight decides
    same = ClassMixture(np.array([0.2, 0.8]), np.array([RED, RED]), np.repeat(np.eye(4)[None] * 10, 2, axis=0))
    assert same.best_component(on_red) == 1


def test_segmenter_save_load_round_trip(tmp_path):
    seg = Segmenter({"cup": mixture([RED]), "table": mixture([BLUE, RED], weights=[0.3, 0.7], sigma=0.2)})
    path = tmp_path / "segmentation_dpm.npz"
    seg.save(path)
    back = Segmenter.load(path)
    assert set(back.mixtures) == {"cup", "table"}
    for name, m in seg.mixtures.items():
        b = back.mixtures[name]
        np.testing.assert_array_equal(b.weights, m.weights)
        np.testing.assert_array_equal(b.means, m.means)
        np.testing.assert_array_equal(b.prec_chol, m.prec_chol)


def test_segmenter_load_missing_garbage_and_wrong_shape(tmp_path):
    missing = tmp_path / "nothing.npz"
    with pytest.raises(ModelFileError) as exc:
        Segmenter.load(missing)
    assert_model_error(exc.value, missing, "vexm train dpm")

    garbage = tmp_path / "garbage.npz"
    garbage.write_bytes(b"this is not a model file\n" * 20)
    with pytest.raises(ModelFileError) as exc:
        Segmenter.load(garbage)
    assert_model_error(exc.value, garbage, "vexm train dpm")

    wrong = tmp_path / "wrong.npz"
    np.savez(wrong, classes=np.array(json.dumps(["cup"])), **{"cup/weights": np.ones(1), "cup/means": np.zeros((1, 3)),
                                                              "cup/prec_chol": np.eye(4)[None]})
    with pytest.raises(ModelFileError) as exc:
        Segmenter.load(wrong)
    assert_model_error(exc.value, wrong, "vexm train dpm")

    lacking = tmp_path / "lacking.npz"  # a class listed without its arrays
    np.savez(lacking, classes=np.array(json.dumps(["cup"])))
    with pytest.raises(ModelFileError) as exc:
        Segmenter.load(lacking)
    assert_model_error(exc.value, lacking, "vexm train dpm")


@pytest.mark.parametrize("damage", ["truncated", "empty"])
def test_model_loaders_reject_truncated_npz(tmp_path, damage):
    seg_path = tmp_path / "segmentation_dpm.npz"
    Segmenter({"cup": mixture([RED])}).save(seg_path)
    n = len(ENTITIES)
    rel_path = tmp_path / "relations.npz"
    RelationModel({}, {r: np.full((n, n), 0.5) for r in RELATIONS}, {"entities": list(ENTITIES)}).save(rel_path)
    for path, load, rebuild in ((seg_path, Segmenter.load, "vexm train dpm"), (rel_path, RelationModel.load, "vexm train relations")):
        raw = path.read_bytes()
        path.write_bytes(raw[: len(raw) // 2] if damage == "truncated" else b"")
        with pytest.raises(ModelFileError) as exc:
            load(path)
        assert_model_error(exc.value, path, rebuild)


def square_scene():
    """40 x 40: blue, with a red square at rows 10-24, columns 12-26; depth 2 m; saliency on the square."""
    rgb = np.zeros((40, 40, 3), np.uint8)
    rgb[..., 2] = 255
    rgb[10:25, 12:27] = (255, 0, 0)
    depth = np.full((40, 40), 2.0)
    sal = np.zeros((40, 40), np.float32)
    sal[10:25, 12:27] = 1.0
    return rgb, depth, sal


def test_segment_red_square_with_a_red_mixture():
    rgb, depth, sal = square_scene()
    seg = Segmenter({"cup": mixture([RED])}).segment("cup", (5, 5, 35, 35), rgb, depth, sal)
    assert isinstance(seg, Segment)
    assert seg.prob.shape == (30, 30) and seg.depth_patch.shape == (30, 30)
    got = set(zip(seg.vs.tolist(), seg.us.tolist()))
    red = {(v, u) for v in range(10, 25) for u in range(12, 27)}
    assert got == red  # image coordinates: all of the square, none of the blue
    np.testing.assert_allclose(seg.depth, 2.0)
    assert len(seg.depth) == len(red)
    patch_red = np.zeros((30, 30), bool)
    patch_red[5:20, 7:22] = True
    assert np.all(seg.prob[patch_red] > 0.9) and np.all(seg.prob[~patch_red] == 0)
    assert np.all(seg.depth_patch[patch_red] == 2.0) and np.all(seg.depth_patch[~patch_red] == 0)


def test_segment_without_mixture_keeps_depth_near_the_box():
    rgb, depth, sal = square_scene()
    depth[:] = 4.0
    depth[10:25, 12:27] = 2.0
    seg = Segmenter({}).segment("chair", (5, 5, 35, 35), rgb, depth, sal)
    assert set(zip(seg.vs.tolist(), seg.us.tolist())) == {(v, u) for v in range(10, 25) for u in range(12, 27)}


# ---------------------------------------------------------------------------------------------- relations.py


def test_candidate_atoms_type_correct_and_about_the_names():
    perceived = ["cup", "hammer", "table", "floor", "toolbox", "door", "robothand"]
    atoms = candidate_atoms(["cup"], perceived)
    assert atoms and all("cup" in a.args for a in atoms)
    assert len(set(atoms)) == len(atoms)
    expected = {Atom("found", ("robot", "cup")), Atom("closeto", ("robot", "cup")), Atom("holding", ("robot", "cup")),
                Atom("on", ("cup", "table")), Atom("on", ("cup", "floor")), Atom("inside", ("cup", "toolbox"))}
    assert set(atoms) == expected
    everything = candidate_atoms(perceived + ["robot"], perceived)
    for a in everything:
        assert all(x == "robot" or x in perceived for x in a.args), a
        if a.predicate == "on":
            assert a.args[0] in ITEMS and a.args[1] in SURFACES, a
        elif a.predicate == "inside":
            assert a.args[0] in ITEMS and a.args[1] in CONTAINERS, a
        elif a.predicate == "holding":
            assert a.args[0] in AGENT_HAND and AGENT_HAND[a.args[0]] in perceived and a.args[1] in ITEMS, a
        elif a.predicate == "free":
            assert AGENT_HAND.get(a.args[0]) == a.args[1] and a.args[1] in perceived, a
        elif a.predicate == "infront":
            assert a.args[0] == "robot" and a.args[1] not in ITEMS + ("robothand", "hand"), a
        elif a.predicate == "clear":
            assert a.args[0] in OPENABLE, a
        elif a.predicate == "empty":
            assert a.args[0] in CONTAINERS, a
    assert Atom("holding", ("robot", "hammer")) in everything
    assert Atom("free", ("robot", "robothand")) in everything
    assert not any(a.predicate in ("holding", "free") and a.args[0] == "person" for a in everything)  # hand not seen
    assert {Atom("clear", ("toolbox",)), Atom("clear", ("door",)), Atom("empty", ("toolbox",))} <= set(everything)
    # the person's hand seen: holding and free for the person, not for the robot
    with_hand = candidate_atoms(["cup", "hand"], ["cup", "table", "hand"])
    assert Atom("holding", ("person", "cup")) in with_hand and Atom("free", ("person", "hand")) in with_hand
    assert not any(a.args[0] == "robot" and a.predicate in ("holding", "free") for a in with_hand)
    assert candidate_atoms(["spanner"], perceived) == []


def relation_model(nu: float, lam: float = 0.5) -> RelationModel:
    n = len(ENTITIES)
    d = len(PAIR_NAMES) + 2 * n  # pair features and the two one-hots
    net = {"mean": np.zeros(d), "scale": np.ones(d), "W0": np.zeros((d, 1)), "b0": np.array([logit(nu)])}
    lambdas = {r: np.full((n, n), lam) for r in RELATIONS}
    return RelationModel({"on": net}, lambdas, {"entities": list(ENTITIES), "note": "hand-built"})


def cup_on_table_perception() -> Perception:
    rng = np.random.default_rng(0)
    cup_pts = np.column_stack([rng.uniform(1.0, 1.1, 30), rng.uniform(-0.05, 0.05, 30), rng.uniform(0.73, 0.85, 30)])
    table_pts = np.column_stack([rng.uniform(0.8, 1.4, 60), rng.uniform(-0.5, 0.5, 60), rng.uniform(0.70, 0.72, 60)])

    def obj(name, prob, box, pts, lo, hi):
        segment = Segment(np.ones((2, 2)), np.full((2, 2), lo), np.arange(len(pts)), np.arange(len(pts)), np.full(len(pts), lo))
        return PerceivedObject(name, prob, box, segment, ObjectGeometry(box, pts, lo, hi))

    objects = {"cup": obj("cup", 0.9, (150.0, 100.0, 170.0, 130.0), cup_pts, 1.0, 1.1),
               "table": obj("table", 0.7, (80.0, 110.0, 260.0, 200.0), table_pts, 0.8, 1.4)}
    return Perception(objects, pose_along_x(eye=(0.0, 0.0, 1.2)), (320, 240))


@pytest.mark.parametrize("nu", [0.8, 0.3])
def test_relation_probabilities_eq3(nu):
    p = cup_on_table_perception()
    model = relation_model(nu)
    on = Atom("on", ("cup", "table"))
    assert model.nu("on", np.zeros(len(PAIR_NAMES) + 2 * len(ENTITIES))) == pytest.approx(nu)
    out = model.probabilities([on, Atom("found", ("robot", "cup")), Atom("closeto", ("robot", "cup")), Atom("fly", ("cup",)),
                               Atom("on", ("cup", "shelf"))], p)
    z = nu * 0.5 / (nu * 0.5 + (1 - nu) * 0.5)
    assert out[on] == pytest.approx(z * 0.9 * 0.7)
    assert out[Atom("found", ("robot", "cup"))] == pytest.approx(0.9)
    assert out[Atom("closeto", ("robot", "cup"))] == 0.0  # no network for it
    assert out[Atom("fly", ("cup",))] == 0.0  # unknown predicate
    assert out[Atom("on", ("cup", "shelf"))] == 0.0  # the shelf is not perceived
    # a prior other than 1/2, read at (cup, table) and not at (table, cup)
    model.lambdas["on"][ENTITIES.index("cup"), ENTITIES.index("table")] = 0.3
    model.lambdas["on"][ENTITIES.index("table"), ENTITIES.index("cup")] = 0.9
    z = nu * 0.3 / (nu * 0.3 + (1 - nu) * 0.7)
    assert model.probabilities([on], p)[on] == pytest.approx(z * 0.9 * 0.7)


def test_relation_model_save_load_round_trip(tmp_path):
    model = relation_model(0.8, lam=0.4)
    model.lambdas["inside"][3, 10] = 0.9
    path = tmp_path / "relations.npz"
    model.save(path)
    back = RelationModel.load(path)
    assert back.info == model.info
    assert set(back.nets) == {"on"} and set(back.nets["on"]) == set(model.nets["on"])
    for k, v in model.nets["on"].items():
        np.testing.assert_array_equal(back.nets["on"][k], v)
    assert set(back.lambdas) == set(RELATIONS)
    for r in RELATIONS:
        np.testing.assert_array_equal(back.lambdas[r], model.lambdas[r])
    x = np.random.default_rng(0).normal(size=len(PAIR_NAMES) + 2 * len(ENTITIES))
    assert back.nu("on", x) == pytest.approx(model.nu("on", x))


def test_relation_model_load_errors(tmp_path):
    missing = tmp_path / "relations.npz"
    with pytest.raises(ModelFileError) as exc:
        RelationModel.load(missing)
    assert_model_error(exc.value, missing, "vexm train relations")

    other = relation_model(0.8)
    other.info["entities"] = list(ENTITIES[:-1])
    wrong_entities = tmp_path / "wrong_entities.npz"
    other.save(wrong_entities)
    with pytest.raises(ModelFileError) as exc:
        RelationModel.load(wrong_entities)
    assert_model_error(exc.value, wrong_entities, "vexm train relations")

    lacking = relation_model(0.8)
    del lacking.lambdas["under"]
    no_lambda = tmp_path / "no_lambda.npz"
    lacking.save(no_lambda)
    with pytest.raises(ModelFileError) as exc:
        RelationModel.load(no_lambda)
    assert_model_error(exc.value, no_lambda, "vexm train relations")
    assert "under" in str(exc.value)

    bad = relation_model(0.8)
    bad.lambdas["on"] = np.full((3, 3), 0.5)
    bad_shape = tmp_path / "bad_shape.npz"
    bad.save(bad_shape)
    with pytest.raises(ModelFileError) as exc:
        RelationModel.load(bad_shape)
    assert_model_error(exc.value, bad_shape, "vexm train relations")


# ---------------------------------------------------------------------------------------------- model_files.py


@pytest.fixture(scope="module")
def detector_parts():
    import torch

    from vexm_bt.vision.detector import HAND_CLASSES, OBJECT_CLASSES, Backbone, DetectorHeads

    torch.manual_seed(0)
    return Backbone(), DetectorHeads(OBJECT_CLASSES), DetectorHeads(HAND_CLASSES), Backbone


CONFIG = {"seed": 7, "epochs": 0}


def test_load_objects_missing(tmp_path):
    from vexm_bt.vision import model_files

    with pytest.raises(ModelFileError) as exc:
        model_files.load_objects(tmp_path)
    assert_model_error(exc.value, tmp_path / "detector_objects.pt", "vexm train detector")


def test_save_model_load_objects_round_trip_and_checksum(tmp_path, detector_parts):
    import torch

    from vexm_bt.vision import model_files
    from vexm_bt.vision.detector import OBJECT_CLASSES

    backbone, heads, _, _ = detector_parts
    manifest = model_files.save_model(tmp_path, "objects", backbone, heads, CONFIG, {"mAP50": 0.5}, "vexm train detector")
    weights = tmp_path / "detector_objects.pt"
    assert manifest["sha256"] == model_files.sha256(weights) and manifest["seed"] == 7
    assert manifest["classes"] == list(OBJECT_CLASSES)
    assert json.loads((tmp_path / "detector_objects.manifest.json").read_text()) == manifest

    b2, h2, m2 = model_files.load_objects(tmp_path)
    assert m2 == manifest and h2.classes == OBJECT_CLASSES
    assert not b2.training and not h2.training
    for mine, theirs in ((backbone, b2), (heads, h2)):
        want, got = mine.state_dict(), theirs.state_dict()
        assert set(want) == set(got)
        assert all(torch.equal(want[k], got[k]) for k in want)

    weights.write_bytes(weights.read_bytes() + b"\0")  # the weights no longer match the manifest
    with pytest.raises(ModelFileError) as exc:
        model_files.load_objects(tmp_path)
    assert_model_error(exc.value, weights, "vexm train detector")
    assert "checksum" in str(exc.value)


def test_load_hands_checks_the_backbone(tmp_path, detector_parts):
    from vexm_bt.vision import model_files
    from vexm_bt.vision.detector import HAND_CLASSES

    backbone, heads, hands, Backbone = detector_parts
    objects = model_files.save_model(tmp_path, "objects", backbone, heads, CONFIG, {}, "vexm train detector")
    hands_manifest = model_files.save_model(tmp_path, "hands", None, hands, CONFIG, {}, "vexm train hands")
    assert hands_manifest["backbone_sha256"] == objects["sha256"]
    h2, m2 = model_files.load_hands(tmp_path, objects)
    assert h2.classes == HAND_CLASSES and m2 == hands_manifest
    model_files.load_hands(tmp_path)  # reads the objects file's checksum itself
    with pytest.raises(ModelFileError):  # the caller's objects model is another one than the hands were trained on
        model_files.load_hands(tmp_path, {**objects, "sha256": "0" * 64})

    hands_path = tmp_path / "detector_hands.pt"
    # the objects file replaced by one with another backbone
    retrained = model_files.save_model(tmp_path, "objects", Backbone(), heads, CONFIG, {}, "vexm train detector")
    assert retrained["sha256"] != objects["sha256"]
    for given in (retrained, None):
        with pytest.raises(ModelFileError) as exc:
            model_files.load_hands(tmp_path, given)
        assert str(hands_path) in str(exc.value) and "backbone" in str(exc.value)

    # the hands manifest naming another backbone
    manifest_path = tmp_path / "detector_hands.manifest.json"
    edited = json.loads(manifest_path.read_text())
    edited["backbone_sha256"] = retrained["sha256"]
    manifest_path.write_text(json.dumps(edited))
    model_files.load_hands(tmp_path, retrained)  # consistent again
    edited["backbone_sha256"] = "0" * 64
    manifest_path.write_text(json.dumps(edited))
    with pytest.raises(ModelFileError) as exc:
        model_files.load_hands(tmp_path, retrained)
    assert str(hands_path) in str(exc.value)


def test_project_inverts_back_project():
    pose = CameraPose(fx=280.0, fy=270.0, cx=160.0, cy=120.0, eye=np.array([0.1, 0.0, 1.2]),
                      forward=np.array([math.cos(0.3), 0.0, -math.sin(0.3)]), up=np.array([math.sin(0.3), 0.0, math.cos(0.3)]))
    us, vs, ds = np.array([10.0, 160.0, 300.5]), np.array([20.0, 119.5, 230.0]), np.array([0.9, 1.5, 3.0])
    for point, u, v, d in zip(pose.back_project(us, vs, ds), us, vs, ds):
        assert pose.project(point) == pytest.approx((u, v, d), abs=1e-6)
    assert math.isnan(pose.project(pose.eye - pose.forward)[0])  # behind the camera: no pixel


def test_the_robots_own_hand_is_certain_where_its_arm_puts_it():
    from vexm_bt.vision import perception as perc

    pose = pose_along_x()
    grasp_point = np.array([1.0, 0.0, 1.0])  # on the optical axis: pixel (159.5, 119.5)
    hand_box = (140.0, 100.0, 180.0, 140.0)

    class Flat:  # a segmenter that keeps every pixel of the box at 1 m
        def segment(self, cls, box, rgb, depth, sal):
            x0, y0, x1, y1 = (int(v) for v in box)
            us, vs = np.meshgrid(np.arange(x0, x1), np.arange(y0, y1))
            return Segment(np.ones((y1 - y0, x1 - x0)), np.ones((y1 - y0, x1 - x0)), us.ravel(), vs.ravel(), np.ones(us.size))

    frames = [frame([hand_box], ["robothand_empty"], [0.62])]
    rgb, depth = np.zeros((240, 320, 3), np.uint8), np.ones((240, 320))
    at_hand = perc.perceive(frames, [rgb], [depth], pose, Flat(), own_hand=grasp_point)
    assert at_hand.objects["robothand"].prob == 1.0
    without_arm = perc.perceive(frames, [rgb], [depth], pose, Flat()).objects["robothand"]
    assert without_arm.prob == pytest.approx(0.62, abs=0.05) and without_arm.box == hand_box
    # the arm puts its hand 150 px to the left, where the detector found none: the hand's box is drawn there
    elsewhere = perc.perceive(frames, [rgb], [depth], pose, Flat(), own_hand=np.array([1.0, 0.5, 1.0])).objects["robothand"]
    assert elsewhere.prob == 1.0
    half = 0.5 * perc.HAND_SIZE * pose.fx / 1.0
    assert elsewhere.box == pytest.approx((0.0, 119.5 - half, 9.5 + half, 119.5 + half))  # clipped to the image
    # ... unless something nearer hides it there, or it is out of the picture: then no robot hand is in view
    near = depth.copy()
    near[:, :60] = 0.5
    hidden = perc.perceive(frames, [rgb], [near], pose, Flat(), own_hand=np.array([1.0, 0.5, 1.0])).objects.get("robothand")
    out_of_view = perc.perceive(frames, [rgb], [depth], pose, Flat(), own_hand=np.array([1.0, 2.0, 1.0])).objects.get("robothand")
    for unseen in (hidden, out_of_view):
        assert unseen is None  # and the detector's box is something else: the robot has one hand
    # a hand within the sensor's least range reads no depth: it is not hidden for that
    blind = np.zeros_like(depth)
    assert perc.perceive(frames, [rgb], [blind], pose, Flat(), own_hand=np.array([1.0, 0.5, 1.0])).objects["robothand"].prob == 1.0


def test_an_open_hand_holds_nothing_and_what_it_let_go_of_is_in_the_persons_hand():
    from vexm_bt.vision import perception as perc
    from vexm_bt.vision.grasp import CLOSE, HOLDS

    pose = pose_along_x()

    class Flat:
        def segment(self, cls, box, rgb, depth, sal):
            x0, y0, x1, y1 = (int(v) for v in box)
            us, vs = np.meshgrid(np.arange(x0, x1), np.arange(y0, y1))
            return Segment(np.ones((y1 - y0, x1 - x0)), np.ones((y1 - y0, x1 - x0)), us.ravel(), vs.ravel(), np.ones(us.size))

    class Crop:  # after a hand-over the crop sees the item beside the gripper and calls the hand holding
        def of_box(self, rgbs, box):
            return {"empty": 0.1, "cup": 0.9, CLOSE: 0.95, HOLDS: 0.9}

    hand_box, cup_box = (140.0, 100.0, 180.0, 140.0), (125.0, 105.0, 150.0, 135.0)
    frames = [frame([hand_box, cup_box], ["robothand_empty", "cup"], [0.9, 0.8])]
    rgb, depth = np.zeros((240, 320, 3), np.uint8), np.ones((240, 320))
    model = RelationModel({}, {}, {})
    atoms = [Atom("holding", ("robot", "cup")), Atom("free", ("robot", "robothand")), Atom("holding", ("person", "cup")),
             Atom("free", ("person", "hand"))]
    readings = {}
    for opened in (False, True):
        p = perc.perceive(frames, [rgb], [depth], pose, Flat(), Crop(), own_hand=np.array([1.0, 0.0, 1.0]), own_hand_empty=opened)
        assert p.objects["robothand"].arm_empty is opened
        readings[opened] = model.probabilities(atoms, p)
    closed, opened = readings[False], readings[True]
    assert closed[atoms[0]] > 0.5 and closed[atoms[2]] < 0.5  # the crop alone: the robot still holds the cup
    assert opened[atoms[0]] == 0.0 and opened[atoms[1]] == 1.0  # open fingers hold nothing
    # the person's hand at the gripper holds what is there, and the cup lies at the hand
    assert opened[atoms[2]] == pytest.approx(0.95 * 0.9 * 0.8) and opened[atoms[3]] == pytest.approx(0.95 - 0.95 * 0.9)


def test_the_stream_takes_the_cores_it_is_given(monkeypatch):
    from vexm_bt.vision.stream import DEFAULT_THREADS, free_cores

    for value, cores in (("1", 1), ("3", 3), ("", DEFAULT_THREADS), ("0", DEFAULT_THREADS), ("two", DEFAULT_THREADS)):
        monkeypatch.setenv("OMP_NUM_THREADS", value)
        assert free_cores() == cores
    monkeypatch.delenv("OMP_NUM_THREADS")
    assert free_cores() == DEFAULT_THREADS


def test_a_pixels_ray_meets_the_floor_where_back_projection_puts_it():
    tilt = 0.5
    pose = CameraPose(fx=280.0, fy=270.0, cx=160.0, cy=120.0, eye=np.array([0.1, 0.0, 1.2]),
                      forward=np.array([math.cos(tilt), 0.0, -math.sin(tilt)]), up=np.array([math.sin(tilt), 0.0, math.cos(tilt)]))
    for u, v in ((160.0, 200.0), (20.0, 239.0), (300.0, 130.0)):
        point = pose.on_floor(u, v)
        assert point[2] == pytest.approx(0.0, abs=1e-9)
        assert pose.project(point)[:2] == pytest.approx((u, v), abs=1e-6)
    assert pose.on_floor(160.0, 0.0) is None or pose.on_floor(160.0, 0.0)[2] == pytest.approx(0.0)
    level = pose_along_x()  # looking level: the upper half of the image never meets the floor
    assert level.on_floor(160.0, 60.0) is None and level.on_floor(160.0, 200.0) is not None


def test_stable_boxes_keeps_every_track_of_the_classes_asked():
    frames = [frame([[0, 0, 20, 20], [100, 100, 140, 140]], ["hand_empty", "hand_empty"], [0.9, 0.6]),
              frame([[1, 0, 21, 20], [101, 100, 141, 140]], ["hand_empty", "hand_empty"], [0.8, 0.7])]
    assert len(stable_boxes(frames)) == 1
    both = stable_boxes(frames, every_track=("hand_empty",))
    assert sorted(s.prob for s in both) == pytest.approx([0.65, 0.85])


def _hand(cls: str, box, prob: float) -> StableBox:
    return StableBox(cls, tuple(float(v) for v in box), prob, 0)


@pytest.mark.parametrize("pixel, chosen", [(None, "raised"), ((75.0, 178.0, 0.5), "hanging"), ((250.0, 30.0, 0.5), "raised")])
def test_the_taking_hand_is_the_one_at_the_gripper_else_the_one_held_up(pixel, chosen):
    """The person has two hands and the stream one box per class: the hand that takes things is the one at the
    robot's gripper where it is in view, else the one held out (raised; the other hangs at their side)."""
    from vexm_bt.vision.geometry import CameraPose
    from vexm_bt.vision.perception import the_taking_hand

    pose = CameraPose(280.0, 280.0, 160.0, 120.0, np.zeros(3), np.array([1.0, 0, 0]), np.array([0, 0, 1.0]))
    raised, raised_holding = _hand("hand_empty", (140, 60, 160, 80), 0.7), _hand("hand_holding", (141, 61, 161, 81), 0.6)
    hanging = _hand("hand_empty", (70, 170, 85, 190), 0.95)
    cup = _hand("cup", (10, 10, 20, 20), 0.9)
    out = the_taking_hand([cup, hanging, raised, raised_holding], pixel, pose)
    hands = {s.box for s in out if s.cls.startswith("hand_")}
    assert cup in out
    assert hands == ({raised.box, raised_holding.box} if chosen == "raised" else {hanging.box})
    unsure = _hand("hand_empty", (140, 10, 160, 30), 0.3)  # higher still, but unsure: not a hand to go to
    assert {s.box for s in the_taking_hand([hanging, unsure], None, pose)} == {hanging.box}
