"""From a buffer of frames to perceived objects: stable boxes, their segmentation and their 3-D points.

The detectors' class names become the language's objects here: the hands model's
``robothand_empty`` / ``robothand_holding`` are one object ``robothand`` whose holding
probability is the share of the holding class in the two classes' stable probabilities when
their boxes are the same hand (the person's ``hand`` alike; a holding hand seen apart from an
empty one is the person's hand that holds, the other being their left hand). Of the person's two hands the
stream keeps the one that takes things (:func:`the_taking_hand`). ``distractor`` boxes are drawn in mental maps but
take part in no relation.
"""

from __future__ import annotations

import dataclasses
import math
from collections.abc import Sequence

import numpy as np

from vexm_bt.vision.detect import FrameDetections, StableBox, box_iou, stable_boxes
from vexm_bt.vision.geometry import CameraPose, ObjectGeometry, object_geometry
from vexm_bt.vision.grasp import at_hand
from vexm_bt.vision.segment import Segment, Segmenter, box_slice, saliency

HANDS = {"robothand": ("robothand_empty", "robothand_holding"), "hand": ("hand_empty", "hand_holding")}
OWN_HAND_MARGIN = 0.15  # of the box's size on each side: the arm's forward kinematics may put the grasp point at the edge
HAND_SIZE = 0.11  # m: the robot hand's box at its depth (the median of the true boxes in random views)
SAME_HAND = 0.3  # IoU from which an empty and a holding box are one hand (merge_hands)
HAND_DEPTH, HAND_HIDDEN = 0.1, 0.5  # the hand is hidden where this share of its box reads nearer than it by this
IGNORED = ("distractor",)


@dataclasses.dataclass
class PerceivedObject:
    name: str
    prob: float  # p(ob | phi), eq. 1
    box: tuple[float, float, float, float]
    segment: Segment
    geometry: ObjectGeometry
    holding: float | None = None  # hands only: probability that the hand holds something
    grasp: dict[str, float] | None = None  # the robot's hand, with a grasp classifier: P(empty), P(item) from its crop
    arm_empty: bool = False  # the robot's own hand, and its arm says it holds nothing (ArmState.holds_nothing)
    centre_depth: tuple[float, float] = (0.0, 0.0)  # the box's central half: median depth read, share without one


@dataclasses.dataclass
class Perception:
    """What one channel's buffer shows: the objects by name, the camera pose and the image size."""

    objects: dict[str, PerceivedObject]
    pose: CameraPose
    image_size: tuple[int, int]
    own_hand: np.ndarray | None = None  # where the arm's kinematics puts the robot's grasp point (base frame), if told
    own_hand_holds: bool = False  # the arm says its fingers stopped on something (ArmState.holds_something)
    pair_cache: dict = dataclasses.field(default_factory=dict)  # (a, b) -> pair features: four relations read each pair

    def prob(self, name: str) -> float:
        if name == "robot":
            return 1.0  # the viewer
        obj = self.objects.get(name)
        return obj.prob if obj is not None else 0.0


def merge_hands(stable: Sequence[StableBox]) -> list[tuple[str, StableBox, float | None]]:
    """(object name, stable box, holding probability or None) for each object; the two classes of a hand become one."""
    by_cls = {s.cls: s for s in stable}
    out = [(s.cls, s, None) for s in stable if s.cls not in IGNORED and not any(s.cls in pair for pair in HANDS.values())]
    for hand, (empty_cls, holding_cls) in HANDS.items():
        empty, holding = by_cls.get(empty_cls), by_cls.get(holding_cls)
        if empty is None and holding is None:
            continue
        pe, ph = (empty.prob if empty else 0.0), (holding.prob if holding else 0.0)
        if empty is not None and holding is not None and box_iou(empty.box, holding.box) >= SAME_HAND:
            # the two classes on one hand: one object, its probability adds up, the state is their share
            best = holding if ph > pe else empty
            out.append((hand, dataclasses.replace(best, prob=min(pe + ph, 1.0)), ph / (pe + ph)))
        elif holding is not None and ph >= 0.5:
            # a holding hand elsewhere than an empty one: the person's other hand is the empty one
            out.append((hand, holding, 1.0))
        else:
            best = empty or holding
            out.append((hand, best, ph / (pe + ph)))
    return out


def the_taking_hand(stable: Sequence[StableBox], pixel: tuple[float, float, float] | None,
                    pose: CameraPose) -> list[StableBox]:
    """``stable`` with the person's hand boxes (every track of both classes) cut down to those of one hand, the one
    that takes things: of the sure ones (p >= 0.5; else the likeliest), the one at the robot's gripper where the
    arm puts it in view (``pixel``: its grasp point's pixel and depth), else the highest in the picture (held out,
    it is raised; the other hangs at their side); with it, the other class's box on the same hand. The stream
    kept the likelier track, and it was often the hanging hand: the robot's arm was sent to it seven times."""
    person = [s for s in stable if s.cls in HANDS["hand"]]
    rest = [s for s in stable if s.cls not in HANDS["hand"]]
    if not person:
        return rest
    sure = [s for s in person if s.prob >= 0.5] or [max(person, key=lambda s: s.prob)]
    at_gripper = [s for s in sure if pixel is not None and near_gripper(s.box, pixel, pose)]
    if at_gripper:
        chosen = min(at_gripper, key=lambda s: math.dist(_centre(s.box), pixel[:2]))
    else:
        chosen = min(sure, key=lambda s: _centre(s.box)[1])
    same = {chosen.cls: chosen}  # and the likeliest box of the other class on the same hand
    for s in person:
        if s.cls != chosen.cls and box_iou(s.box, chosen.box) >= SAME_HAND and (s.cls not in same or s.prob > same[s.cls].prob):
            same[s.cls] = s
    return sorted(rest + list(same.values()), key=lambda s: -s.prob)


def _centre(box: Sequence[float]) -> tuple[float, float]:
    return 0.5 * (box[0] + box[2]), 0.5 * (box[1] + box[3])


def near_gripper(box: Sequence[float], pixel: tuple[float, float, float], pose: CameraPose) -> bool:
    """Whether a quarter of ``box`` lies in the crop region of the robot's hand at ``pixel`` (a HAND_SIZE square at
    its depth, as the grasp classifier crops it)."""
    u, v, d = pixel
    if d <= 0:
        return False
    half = 0.5 * HAND_SIZE * pose.fx / d
    return at_hand(box, (u - half, v - half, u + half, v + half))


def perceive(frames: Sequence[FrameDetections], rgbs: Sequence[np.ndarray], depths: Sequence[np.ndarray], pose: CameraPose,
             segmenter: Segmenter, grasp=None, own_hand: np.ndarray | None = None, own_hand_empty: bool = False,
             own_hand_holds: bool = False) -> Perception:
    """Stable boxes over the buffer, each segmented (eq. 2) in the frame it came from and back-projected. With a
    grasp classifier (vexm_bt/vision/grasp.py) the robot's hand's crop says what it holds, and its holding
    probability is 1 - P(empty). ``own_hand``: where the arm's forward kinematics puts the robot's grasp point
    (base frame); a robot-hand box around its pixel is the robot's own hand for certain (p = 1), whatever the
    detector's confidence: the robot knows where its hand is, the pixels say what is in it; where the detector
    finds no robot hand there, the box is drawn around that pixel (:func:`kinematic_hand_box`), and a robot-hand
    box elsewhere is dropped (the hand out of view or hidden is not in the picture). ``own_hand_empty``: the
    arm says its hand holds nothing (fingers open, or closed all the way on nothing), whatever its crop shows
    (after a hand-over the crop sees the item in the person's hand beside the gripper and cannot tell whose hand
    it is in; after a slip it read the empty fingers as holding a spanner). ``own_hand_holds``: the arm says its
    fingers stopped on something (:func:`vexm_bt.vision.relations.given_at_gripper` reads it)."""
    stable = stable_boxes(frames, every_track=HANDS["hand"])
    h, w = depths[0].shape
    saliencies: dict[int, np.ndarray] = {}
    objects = {}
    pixel = pose.project(own_hand) if own_hand is not None else None
    hands = merge_hands(the_taking_hand(stable, pixel, pose))
    if pixel is not None and not any(n == "robothand" and _box_holds(sb.box, pixel) for n, sb, _ in hands):
        # the robot has one hand and its arm says where: a robot-hand box elsewhere is something else, and where
        # the detector missed the hand in view its box is drawn around that pixel
        hands = [x for x in hands if x[0] != "robothand"]
        box = kinematic_hand_box(pixel, depths[-1], pose)
        if box is not None:
            hands.append(("robothand", StableBox("robothand", box, 1.0, len(frames) - 1), 0.5))
    for name, sb, holding in hands:
        f = sb.frame
        if f not in saliencies:
            saliencies[f] = saliency(frames[f].features, (w, h))
        seg_cls = name if holding is None else HANDS[name][holding > 0.5]
        seg = segmenter.segment(seg_cls, sb.box, rgbs[f], depths[f], saliencies[f])
        geom = object_geometry(sb.box, seg.us, seg.vs, seg.depth, pose)
        contents = grasp.of_box(rgbs, sb.box) if grasp is not None and name == "robothand" else None
        if contents is not None:
            holding = 1.0 - contents["empty"]
        own = name == "robothand" and pixel is not None and _box_holds(sb.box, pixel)
        if own and own_hand_empty:
            holding = 0.0
        prob = 1.0 if own else sb.prob
        objects[name] = PerceivedObject(name, prob, sb.box, seg, geom, holding, contents, own and own_hand_empty,
                                        centre_depth(sb.box, depths[f]))
    return Perception(objects, pose, (w, h), None if own_hand is None else np.asarray(own_hand, dtype=float),
                      own_hand_holds=own_hand_holds)


def centre_depth(box: Sequence[float], depth: np.ndarray) -> tuple[float, float]:
    """The median depth read in the box's central half (half its width and height: where a large object is,
    rather than what is around it; 0 where nothing reads) and the share there that reads no depth. The
    segmentation finds an object by its colour and the depth near the box's, and where the two are unlike
    (a grey shirt before a grey wall) it can settle on the background; the centre reads the object itself.
    An object nearer than the sensor's least range, or beyond its greatest, leaves a hole there."""
    x0, y0, x1, y1 = box
    qx, qy = 0.25 * (x1 - x0), 0.25 * (y1 - y0)
    patch = depth[box_slice((x0 + qx, y0 + qy, x1 - qx, y1 - qy), depth.shape)]
    if not patch.size:
        return 0.0, 0.0
    read = patch[patch > 0]
    return (float(np.median(read)) if read.size else 0.0), 1.0 - read.size / patch.size


def kinematic_hand_box(pixel: tuple[float, float, float], depth: np.ndarray, pose: CameraPose) -> tuple | None:
    """The robot hand's box where the arm's kinematics puts its grasp point: a square of HAND_SIZE at that depth
    around its pixel; None where it lies outside the image or something nearer hides it (HAND_HIDDEN of the box's
    depth readings nearer than the hand by HAND_DEPTH; a hand within the sensor's least range gives no reading,
    and the open fingers show what lies behind)."""
    u, v, d = pixel
    h, w = depth.shape
    if not (d > 0 and 0 <= u < w and 0 <= v < h):
        return None
    half = 0.5 * HAND_SIZE * pose.fx / d
    x0, y0, x1, y1 = max(0.0, u - half), max(0.0, v - half), min(float(w), u + half), min(float(h), v + half)
    patch = depth[int(y0):int(np.ceil(y1)), int(x0):int(np.ceil(x1))]
    readings = patch[patch > 0]
    if readings.size and np.mean(readings < d - HAND_DEPTH) >= HAND_HIDDEN:
        return None
    return (x0, y0, x1, y1)


def _box_holds(box: Sequence[float], pixel: tuple[float, float, float]) -> bool:
    u, v, depth = pixel
    x0, y0, x1, y1 = box
    mx, my = OWN_HAND_MARGIN * (x1 - x0), OWN_HAND_MARGIN * (y1 - y0)
    return depth > 0 and x0 - mx <= u <= x1 + mx and y0 - my <= v <= y1 + my


def mental_map(perception: Perception, values: dict | None = None, size: tuple[int, int] = (160, 120)) -> np.ndarray:
    """The mental map of a perception (paper Sec. V): stable boxes in class colours with their segmented
    depth, and a link for each binary relation in ``values`` (atom -> probability) that holds (p >= 0.5)."""
    from vexm_bt.vision.mental_map import Detection, Relation, render_mental_map

    names = list(perception.objects)
    dets = [Detection(n, o.box, o.prob, o.segment.depth_patch) for n, o in perception.objects.items()]
    links = []
    for atom, p in (values or {}).items():
        a, b = atom.args[0], atom.args[-1]
        if p >= 0.5 and len(atom.args) == 2 and a in names and b in names and a != b:
            links.append(Relation(atom.predicate, names.index(a), names.index(b)))
    return render_mental_map(dets, links, size=size, reference=perception.image_size)
