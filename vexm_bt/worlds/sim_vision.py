"""Checks answered by the visual stream on the Xtion's frames (``--checks vision``), in the sim and on the robot.

One implementation for both worlds: what it uses of a robot (camera, head, odometry, arm, map) comes
through a check rig (vexm_bt/worlds/check_rig.py), the simulated lab's or a robot's over its drivers.

Each check opens a channel (vexm_bt/vision/stream.py): the camera's frames of the current
execution state fill the buffer (up to L; an action or a search step starts a new state),
the stream gives every atom of the check its probability. The robot looks at what it checks:
the actions already point the head at their landmark or item, so the check is read in the
current view first; the atoms that do not hold there are read again, each group in a view of what
it is about: the robot's own hand (where the arm's forward kinematics puts it), an item (where the
stream last saw it, else the landmark the check puts it on or in), a landmark (where the map has
it) or the person (where they were last seen); then the head turns back (or to an item it found).
Every head move goes through the pan-tilt driver. The robot's own place (CloseTo and InFront of a
mapped landmark) is read from the base's pose against the map (vexm_bt/robot/place.py says why): on a
robot, whose odometry does not see the wheels slip, the first look after the base drove checks that
pose against the map in the depth (the rig's ``localize``), and its hand's state partly from the arm
(where the fingers closed, whether they are open: see ``_held_values``). Nothing here reads the simulator's ground truth (the look points come from the
robot's map, its odometry, its arm and what the stream saw).
"""

from __future__ import annotations

import dataclasses
import math
import time
from collections.abc import Collection, Sequence
from pathlib import Path

import numpy as np

from vexm_bt.atoms import Atom
from vexm_bt.errors import VexmError
from vexm_bt.planning.vocabulary import lab as vocabulary
from vexm_bt.robot import place, spatial
from vexm_bt.robot.map_reads import (
    INNER_MARGIN,
    MIN_POINTS,
    base_points,
    clear_of_box,
    distance_to,
    empty_probability,
    lying_inside,
    rests_on,
    share_in_box,
    world_points,
)
from vexm_bt.robot.opening_read import open_probability
from vexm_bt.robot.plane import Rect, wrap
from vexm_bt.robot.poses import HAND_AHEAD, HAND_REACH
from vexm_bt.robot.xtion import XTION
from vexm_bt.vision.geometry import CameraPose
from vexm_bt.vision.grasp import at_hand
from vexm_bt.vision.perception import mental_map
from vexm_bt.vision.relations import candidate_atoms, given_at_gripper
from vexm_bt.vision.stream import Channel, VisualStream, same_pose
from vexm_bt.worlds.check_focus import LANDMARKS, focus_of, support_of

NEAR_PERSON = Atom("closeto", ("robot", "person"))
PLACE_OF = ("on", "inside", "holding")  # where an item is: on a surface, in a container, in a hand
SEEN = 0.5  # an object's detection probability from which its relations count as seen, in a repair
MAX_MAPS = 400  # per run: a long run with many failures still writes a bounded folder
AIM_TOLERANCE = 0.05  # rad: a head this close to the focus already looks at it
ITEMS = vocabulary().items
GRASP_REACH = 0.25  # m: an item last seen this close to where the fingers closed is the one they took (a tall
# one's points centre well below a grasp at its top; a spray bottle's lay 0.2 m from it)
DEPTH_RANGE = (XTION.min_depth, XTION.max_depth)  # m: what the depth sensor reads; nearer or further reads nothing
PERSON_TALLEST = 2.0  # m: a person filling the image's height is within PERSON_TALLEST * fy / height of the camera
EDGE_SLACK = 3.0  # px: a box edge this near the image's edge is cut by it (the detector's boxes are regressed)
PERSON_FRONT = 0.04  # m the person's footprint reaches before the body the depth reads (the map's half depth 0.16 m, the
# torso's 0.12 m; their shoes reach 0.15 m)
PERSON_CLEAR = 0.08  # m: the least a person's front or feet (what the depth reads of them) stand off a wall or a piece
# of furniture (their torso is 0.24 m deep, their shoes reach 0.15 m before it)
UNREAD_SLACK = 0.3  # m within the sensor's far limit where a body stands that the depth must read
PERSON_HAND = 0.07  # m: the width of a hand, so that a hand's box this wide at the sensor's far limit is none
FLAT = 0.035  # m: an item whose points rise less than this lies flat, its whole top in view
CENTRE_SHIFT = 0.06  # m: the most an item's middle lies behind the median of the surface seen (half a large item)
HAND_KEYS = ("hand", "hand beyond", "hanging hand")  # the person's hands in ``located`` (see _locate_hand)
BEYOND_SLACK = 0.05  # m: a hand read this much further than the person's body is beyond them (seen from their side,
# the hand held out read 2 cm nearer than the body: bring 9827)
HAND_BEYOND = 0.3  # m past a person's body, away from the robot, that a hand held out beyond them is put
HAND_HELD_OUT = 0.95  # m up: a hand held out to take something is raised (seen at 1.1 m); one hanging at the side
# is lower (seen at 0.7-0.8 m) and says only which way the person faces
ITEM_WIDTH = 0.04  # m: the least width of a held item (a screwdriver's handle), likewise
NO_DEPTH = 0.5  # the share of a box's centre without depth from which the object is nearer than the sensor reads
NEAR_SLACK = 0.05  # m beyond the sensor's least range that an item without depth may still lie
SUPPORT_BAND = 0.01  # m above a support within which an item's points are the support itself
OFF_SUPPORT_SHARE = 0.2  # of an item's points that must lie above its support for those alone to place it
BACKGROUND_GAP = 0.05  # m: segmented points this much deeper than the box's centre reads are what lies behind the item
DROP_SPREAD = 0.45  # m: the farthest from below where it fell that a dropped item lies (measured: items tumbling from
# 0.3-1.1 m above the floor came to rest with their middles at most 0.43 m from below where they fell, p99 0.40)
DROP_REACH = 0.2  # m from where the fingers opened over a container that what they let go of lands (it tips, it rolls)
MIN_LYING = 40  # depth pixels of something lying in a container's inside: a spanner at 1.3 m fills some 600
STEEPEST_TOP_RAY = 0.75  # m of descent per m of the ray through an item's box's top edge beyond which the box's height is not used
MAX_ITEM_HEIGHT = 0.4  # m: the tallest item the lab's skills handle (a grasp's height is clipped there too)
LET_GO_AT_HAND = 0.5  # m: fingers that opened this near where the person's hand was last seen let go at that hand (its
# point is the depth at its box: a hand-over let go 0.3 m from it)
LYING_P = 0.8  # what that depth says of the item let go lying there: something does, whatever the detector missed
SIGHTINGS = 6  # an item's places kept, newest first: a false detection elsewhere does not erase where it really was
SAME_SIGHTING = 0.1  # m between two middles read of the same place
UNSURE_FULL = 0.2  # Free(person, hand) read from here to 0.5 says too little to believe their hand full (VisionChecks._unsure_full)
FELT_NEAR = 0.06  # m: an item read this near where the hand found nothing (VisionChecks.felt_empty) is not seen there
VIEW_RELATIONS = ("left", "right", "behind")  # read from where things lie as the camera sees them (_footprint_values)
VIEW_SURE = 0.3  # p of a detection from which where it lies tells those
FOOTPRINT_HALF = (0.02, 0.3)  # m: the least and most half width of a floor rectangle read from points
CLEAR_SEEN = 0.8  # p(item) from which its points seen clear of a container say it is not in it
BASE_SAME = 1e-3  # m and rad: the base moved less than this between two frames, they are one view
PERSON_WIDEST = 1.5  # m: a person with an arm held out to the side spans less than this
EDGE_SURE = 0.3  # p(target) from which a search's look at a box cut by the border looks at it whole
EDGE_LOOK_DEPTH = 2.0  # m along the ray to a box's middle where the depth reads nothing there


def _wider_than_a_person(perception) -> bool:
    """Whether the person's box, at the depth read at its centre, is wider than anyone with their arm held out. Not
    where most of that centre has no depth (NO_DEPTH: nearer than the sensor reads, the few points read are what lies
    behind): a person filling the picture at 0.99, 1% of its centre read 3.2 m off, is no box 2.8 m across."""
    person = perception.objects["person"]
    depth, holes = person.centre_depth
    return depth > 0 and holes < NO_DEPTH and (person.box[2] - person.box[0]) * depth / perception.pose.fx > PERSON_WIDEST


def _same_base(a: tuple[float, float, float], b: tuple[float, float, float]) -> bool:
    return abs(a[0] - b[0]) < BASE_SAME and abs(a[1] - b[1]) < BASE_SAME and abs(wrap(a[2] - b[2])) < BASE_SAME


class VisionChecks:
    """The stream over a robot's camera: ``rig`` is a check rig (vexm_bt/worlds/check_rig.py), the simulated lab's
    or a robot's."""

    def __init__(self, rig, stream: VisualStream, vet_stream: bool = True, whole_looks: bool = True):
        self.rig = rig
        self.stream = stream
        self.last: Channel | None = None
        self.map_dir: Path | None = None  # where mental maps go (the run folder's mental_maps/), None: nowhere
        self.maps_written = 0
        self.seen: dict[str, np.ndarray] = {}  # item -> world point where the stream last saw it (odometry + depth)
        self.seen_p: dict[str, float] = {}  # item -> its detection probability there
        self.in_hand: tuple[np.ndarray, str | None] | None = None  # where the hand closed, the item seen there
        self.let_go: str | None = None  # the item the hand held when the fingers last opened
        self.let_go_seen: np.ndarray | None = None  # where the stream saw it since (world point), None: not seen
        self.acting_on: tuple[str, ...] = ()  # the arguments of the step acting now
        self.located: dict[str, np.ndarray] = {}  # the person and their hand: world points where last seen
        self.centres: dict[str, np.ndarray] = {}  # item -> where its middle is, behind the surface seen (_centre_behind)
        self.sightings: dict[str, list[np.ndarray]] = {}  # item -> its middles where last seen, newest first (SIGHTINGS kept)
        self.located_at: float | None = None  # when anything was last seen (time.monotonic())
        self.felt: dict[str, list[np.ndarray]] = {}  # item -> world points where the hand found it not there
        # the robot's map of the lab: the fixed landmarks' footprints (the person moves: pixels find them), the
        # container insides (world boxes), the lids' and doors' panels closed and open (world points, half thickness)
        self.map = rig.map
        self.footprints = self.map.footprints
        self.insides = self.map.insides
        self.panels = self.map.panels
        self._furniture = None  # the fixed furniture as the search environment's boxes, built at the first search
        self.told: set[Atom] = set()  # the Free atoms of the last check read in a view that saw their hand
        self.fixes: list = []  # the rig's relocalisations since the world last drained them (vexm_bt/robot/relocalize.py)
        self._base_at: tuple[float, float, float] | None = None  # the odometry when the buffer's frames were taken
        self.whole_looks = whole_looks  # a search's find cut by the frame's border is looked at whole (_look_at_whole)
        if stream is not None and hasattr(rig, "own_hand"):  # the arm's joints say where the robot's own hand is (its kinematics)
            stream.own_hand = rig.own_hand
            stream.own_hand_empty = lambda: rig.arm_state().holds_nothing  # and its fingers whether it holds nothing
            stream.own_hand_holds = lambda: rig.arm_state().holds_something  # or stopped on something
        if stream is not None and vet_stream:  # what the stream perceives goes through the map (:meth:`vet`)
            stream.vet = self.vet

    def _write_map(self, tag: str) -> None:
        """A mental map of the last channel: written for failing checks and search steps, the moments worth seeing."""
        if self.map_dir is None or self.last is None or self.maps_written >= MAX_MAPS:
            return
        import cv2

        self.map_dir.mkdir(parents=True, exist_ok=True)
        image = mental_map(self.last.perception, self.last.V)
        name = f"{self.maps_written:04d}-{tag}.png"
        cv2.imwrite(str(self.map_dir / name), image[:, :, ::-1])
        self.maps_written += 1

    def _localize(self) -> None:
        """Before looking: where the base stands, if the rig must check it (it drove since; see check_rig.py)."""
        fix = self.rig.localize()
        if fix is not None:
            self.fixes.append(fix)

    def new_state(self, acting_on: Sequence[str] = ()) -> None:
        """The world changed: the buffer starts afresh. ``acting_on``: the arguments of the step that acts now (a
        grasp's item is the one its fingers close on where the stream saw it there, see :meth:`_note_grasp`)."""
        self.stream.reset()
        self.acting_on = tuple(acting_on)

    def _pose(self) -> CameraPose:
        return CameraPose.of(self.rig.intrinsics(), self.rig.camera_in_base())

    def _capture(self, frames: int) -> None:
        pose = self._pose()
        for _ in range(frames):
            shot = self.rig.read_frame()
            self.stream.push(shot.rgb, shot.depth, pose)

    def _fill(self) -> None:
        # a new frame every time, and enough to fill the buffer when the state (or the view) is new. The camera's pose
        # is in the base's frame, so a turn or a drive of the base leaves it as it was: the odometry tells that view
        # apart. Without it a search's look after a turn stacked two frames of the last view with one of the new: a
        # person the new view showed at 0.99 read 0.33, and the next turn's view, without them, 0.66 (lab search 3006)
        base = self.rig.odometry()
        if self._base_at is not None and not _same_base(base, self._base_at):
            self.stream.reset()
        self._base_at = base
        pose = self._pose()
        same_view = self.stream.pose is not None and same_pose(self.stream.pose, pose)
        self._capture(max(1, self.stream.buffer - (len(self.stream.frames) if same_view else 0)))

    def _read_view(self, atoms: Sequence[Atom]) -> Channel:
        """A channel of ``atoms`` in the current view, the buffer filled for it; the items seen there are remembered."""
        self._fill()
        channel = self.stream.open_channel(atoms)
        self._remember(channel.perception)
        return channel

    def _remember(self, perception) -> None:
        """Where each item in view is, in the world: the centre of its back-projected points, by the odometry; or
        where its box puts it, when those points are the surface behind it (:meth:`_resting_too_near`,
        :meth:`_before_its_points`)."""
        if perception is None:
            return
        rig = self.rig
        for name, obj in perception.objects.items():
            if name in LANDMARKS or name in ("robothand", "hand") or obj.prob < 0.5:
                continue
            placed = self._place_of(obj, perception.pose)
            if placed is None:
                continue
            self.seen[name], self.centres[name] = placed
            earlier = [c for c in self.sightings.get(name, ()) if float(np.linalg.norm(c - placed[1])) > SAME_SIGHTING]
            self.sightings[name] = [placed[1], *earlier][:SIGHTINGS]
            self.seen_p[name] = obj.prob
            if name == self.let_go:
                self.let_go_seen = self.seen[name]
        # the person (the surest reading of where they stand) and their hand, for the skills that go to them: the
        # hand by the ray reading of _point_towards (held out to the robot it is often nearer than the sensor
        # reads), and only within HAND_REACH of the person seen with it (the robot's own hand read as a person's
        # put it 2.8 m from them, at the table)
        prob, points = self._person_points(perception)
        if prob >= 0.5 and points:
            self.located["person"] = rig.to_world(points[0])
            hand = perception.objects.get("hand")  # the hand that takes things (perception.the_taking_hand)
            # nearer than the depth reads, a hand held out is HAND_AHEAD before their body on its ray, not at its far end
            # by the body: read 0.8 m off, at the sensor's least range, a hand 0.53 m off was put 0.16 m from the
            # person's middle, and the robot's gripper, sent there, stopped 0.2 m short of it (bring 9826, 9820)
            point = (_point_towards(perception.pose, hand, points[0], PERSON_HAND, ahead=HAND_AHEAD)
                     if hand is not None and hand.prob >= 0.5 else None)
            if point is not None and float(np.hypot(*(point - points[0])[:2])) <= HAND_REACH:
                self._locate_hand(perception.pose, hand, point, points[0])
            person = self.located["person"]  # a hand seen before they walked off is not where they are now
            for name in HAND_KEYS:
                if name in self.located and float(np.hypot(*(self.located[name] - person)[:2])) > HAND_REACH:
                    del self.located[name]
        self.located_at = time.monotonic()

    def _locate_hand(self, pose: CameraPose, hand, point: np.ndarray, person: np.ndarray) -> None:
        """Where the person's hand seen at ``point`` (base frame; ``person``: where they are) goes in ``located``: below
        HAND_HELD_OUT it is the hand hanging at their side; held out and read by the depth BEYOND_SLACK further than
        their body, it is held out beyond them, the robot behind them, and "hand beyond" is a point HAND_BEYOND past them on
        the line of sight; else it is their hand held out. Seen from behind, beside their body, the hand held out
        read 0.11 m beyond the body's depth and 0.36 m from where it was, and ten raise-arms aimed there (bring
        9828)."""
        world = self.rig.to_world(point)
        if world[2] < HAND_HELD_OUT:
            self.located["hanging hand"] = world
            return
        reach = float(np.hypot(*(point - pose.eye)[:2]))
        body = float(np.hypot(*(person - pose.eye)[:2]))
        if hand.centre_depth[0] > 0 and reach >= body + BEYOND_SLACK:
            away = (person - pose.eye)[:2] / max(body, 1e-9)
            beyond = np.array([person[0] + HAND_BEYOND * away[0], person[1] + HAND_BEYOND * away[1], point[2]])
            self.located["hand beyond"] = self.rig.to_world(beyond)
            self.located.pop("hand", None)
        else:
            self.located["hand"] = world
            self.located.pop("hand beyond", None)

    def _place_of(self, obj, camera: CameraPose) -> tuple[np.ndarray, np.ndarray] | None:
        """Where a perceived item is (world points): where it was seen (its points' median) and its middle (where a
        grasp aims); where its points are the surface behind it, both where its box puts it
        (:meth:`_resting_too_near`, :meth:`_before_its_points`); where it has no points, by the depth at its box's
        centre. None: nothing says where."""
        near = self._resting_too_near(obj, camera)
        if near is None:
            near = self._before_its_points(obj, camera)
        if near is not None:
            return near, near
        if not obj.geometry.has_points:
            # the segmentation kept no pixel of it: the box's centre at the depth read there (as _where_seen reads it),
            # its middle half its depth behind (a hammer on the floor seen at 0.94 at the picture's edge was read on the
            # floor there, but its place stayed where it had lain before, on the table, and ten grasps aimed there)
            depth = obj.centre_depth[0]
            if depth <= 0:
                return None
            front = _box_centre_at(camera, obj.box, depth)
            return self.rig.to_world(front), self._half_depth_behind(obj.box, camera, front, depth)
        points = self._off_the_support(obj.geometry.points)
        middle = _at_box_bearing(camera, obj.box, _centre_behind(points, camera.eye))
        return self.rig.to_world(np.median(points, axis=0)), self._middle_height(obj.box, camera, middle)

    def _footprint(self, name: str, perception) -> tuple[Rect, float] | None:
        """The floor rectangle a thing in view covers, and how sure that is: a fixed landmark's from the map (sure);
        anything else's (an item, the person) round its middle (:meth:`_place_of`), as wide as its points reach across
        the line of sight (its box, where it has none) and as deep, with its detection probability; None where
        nothing says, or the detection is below VIEW_SURE."""
        if name in self.footprints:
            return self.footprints[name], 1.0
        obj = perception.objects.get(name)
        if obj is None or obj.prob < VIEW_SURE:
            return None
        camera = perception.pose
        placed = self._place_of(obj, camera)
        if placed is None:
            return None
        middle = placed[1]
        eye = self.rig.to_world(camera.eye)
        bearing = math.atan2(middle[1] - eye[1], middle[0] - eye[0])
        if obj.geometry.has_points:
            across = world_points(obj.geometry.points, self.rig.odometry())[:, :2] @ np.array([-math.sin(bearing), math.cos(bearing)])
            half = 0.5 * float(np.percentile(across, 98) - np.percentile(across, 2))
        else:
            half = 0.5 * (obj.box[2] - obj.box[0]) / camera.fx * float(np.hypot(*(middle - eye)[:2]))
        half = float(np.clip(half, *FOOTPRINT_HALF))
        return Rect(float(middle[0]), float(middle[1]), half, half, bearing), float(obj.prob)

    def _footprint_values(self, atoms: Sequence[Atom], perception, values: dict[Atom, float]) -> None:
        """Left, Right and Behind as the camera sees them (:mod:`vexm_bt.robot.spatial`, the truth's own reading), from
        the head's heading and the two things' floor rectangles (:meth:`_footprint`), where both are known; and
        CloseTo(robot, item) by the truth's rule on the item's rectangle, raised only (the mapped landmarks' are the
        robot's place, :meth:`_place_values`; the person's, :meth:`_person_values`). p = c + (1 - c) / 2 where the
        geometry says the relation holds, (1 - c) / 2 where it does not, c the lesser of the two things' sureness: a
        detection that is not there says nothing either way. The networks read Left, Right and Behind weighed by the pair's
        co-occurrence prior, low for most pairs, and read true under half the atoms that hold (Left 87.3%, Right
        87.6%, Behind 89.5% of 2,732 atoms each); the map and the points say it directly."""
        wanted = [a for a in atoms if len(a.args) == 2 and (a.predicate in VIEW_RELATIONS or self._robot_near_item(a))]
        if perception is None or not wanted:
            return
        camera = perception.pose
        eye = self.rig.to_world(camera.eye)
        pose = self.rig.odometry()
        heading = pose[2] + camera.heading()
        known: dict[str, tuple[Rect, float] | None] = {"robot": None}
        for atom in wanted:
            a, b = atom.args
            for name in (a, b):
                if name not in known:
                    known[name] = self._footprint(name, perception)
            if known[b] is None or (known[a] is None and a != "robot"):
                continue
            if atom.predicate == "closeto":
                # raised only: an item nearer than the sensor reads has the points behind it, further off
                if known[b][0].distance(pose[0], pose[1]) <= place.CLOSE:
                    values[atom] = max(values.get(atom, 0.0), 0.5 + 0.5 * known[b][1])
                continue
            va, vb = (spatial.view_of(known[n][0], float(eye[0]), float(eye[1]), heading) for n in (a, b))
            if va is None or vb is None:
                holds = False
            elif atom.predicate == "left":
                holds = spatial.left_of(va, vb)
            elif atom.predicate == "right":
                holds = spatial.left_of(vb, va)
            else:
                holds = spatial.behind(va, vb)
            sure = min(known[a][1], known[b][1])
            values[atom] = (sure if holds else 0.0) + 0.5 * (1.0 - sure)

    @staticmethod
    def _robot_near_item(atom: Atom) -> bool:
        return atom.predicate == "closeto" and atom.args[0] == "robot" and atom.args[1] in ITEMS

    def _off_the_support(self, points: np.ndarray) -> np.ndarray:
        """An item's segmented points (base frame) without those that lie on the mapped support under them (within
        SUPPORT_BAND of its top): those are the support, which the segmentation took with the item. Kept whole where
        fewer than OFF_SUPPORT_SHARE of them rise above it. Seen from 0.83 m, half a cup's points were the table
        round its foot; placed by them (behind their median, as a standing thing) it lay 6 cm beyond its middle, and
        the grasp closed on nothing ten times."""
        z0 = self.map.support_height(self.rig.to_world(np.median(points, axis=0)))
        if z0 is None:
            return points
        above = points[points[:, 2] > z0 + SUPPORT_BAND]
        return above if len(above) >= OFF_SUPPORT_SHARE * len(points) else points

    def _middle_height(self, box, camera: CameraPose, middle: np.ndarray) -> np.ndarray:
        """The world point of an item's middle (base-frame ``middle``, from its points) at the height its box gives
        where it rests on a mapped support and is seen from the side: halfway between the support and where the ray
        through the box's top edge passes above the middle. The points alone often miss the item's height: a cup's
        read at 2 mm above the table top where the segmentation took the table behind it (the grasp from above then
        closed on the table), a spray bottle's 10 cm too high. The points are kept where the box gives less than
        half their height (a box short of the item: a bottle's cap), and where that ray comes down steeper than
        STEEPEST_TOP_RAY: seen from above (things on the floor), a pixel of slack in the box or a centimetre of
        depth misjudged moves the top by a centimetre or more (a hammer on the floor read 15 cm tall)."""
        world = self.rig.to_world(middle)
        z0 = self.map.support_height(world)
        if z0 is None:
            return world
        top = camera.back_project(np.array([0.5 * (box[0] + box[2])]), np.array([box[1]]), np.array([1.0]))[0] - camera.eye
        slope = -float(top[2]) / max(float(np.hypot(*top[:2])), 1e-6)
        if slope > STEEPEST_TOP_RAY:
            return world
        box_height = camera.eye[2] - slope * float(np.hypot(*(middle - camera.eye)[:2])) - z0
        if box_height < (world[2] - z0):  # half the points' height: the box is short of the item
            return world
        return np.array([world[0], world[1], z0 + 0.5 * min(box_height, MAX_ITEM_HEIGHT)])

    def _resting_too_near(self, obj, camera: CameraPose) -> np.ndarray | None:
        """The middle of an item resting on a mapped support nearer than the depth sensor reads (world point), from
        its box alone; None where it is not. Most of its box's centre reads no depth, and the ray through the
        middle of the box's bottom edge meets a support (the map's, the floor's) within the sensor's least range:
        there its front rests. Its height is where the ray through the top edge passes above that, its middle half
        its depth behind (:meth:`_half_depth_behind`). At the standoff of an approach a cup at the table's front edge lay
        0.75 m from the camera, and the points in its box were the table top 18 cm behind it (the grasp closed
        there); a hammer at the shelf's edge, the shelf's back."""
        x0, y0, x1, y1 = obj.box
        if obj.centre_depth[1] < NO_DEPTH or y1 >= camera.cy * 2 - 1:  # depth read, or its bottom out of the picture
            return None
        u = np.array([0.5 * (x0 + x1)])
        ray = camera.back_project(u, np.array([y1]), np.array([1.0]))[0] - camera.eye  # base frame, 1 m axial
        if ray[2] >= -1e-6:
            return None
        best = None
        for supports, _ in self.map.landmarks.values():
            for sup in supports:
                t = (sup.z - camera.eye[2]) / ray[2]
                hit = camera.eye + t * ray
                wx, wy = self.rig.to_world(hit)[:2]
                if t > 0 and sup.rect.contains(float(wx), float(wy), 0.02) and (best is None or t < best[0]):
                    best = (t, hit, sup.z)
        # t is the depth along the optical axis (the ray is 1 m axial), which is what the sensor's range bounds: an item
        # off to the side of the picture lies further by the straight line than it reads (a cup at the picture's left
        # edge, 0.865 m away, lay 0.77 m deep, before the sensor's least range; its points were the table behind it)
        if best is None or best[0] > DEPTH_RANGE[0] + NEAR_SLACK:
            return None
        t, front, z0 = best
        flat = float(np.hypot(*(front - camera.eye)[:2]))
        top = camera.back_project(u, np.array([y0]), np.array([1.0]))[0] - camera.eye
        height = float(np.clip(camera.eye[2] + top[2] * flat / max(float(np.hypot(*top[:2])), 1e-6) - z0, 0.01, 0.4))
        return self._half_depth_behind(obj.box, camera, front, t, z0 + 0.5 * height)

    def _before_its_points(self, obj, camera: CameraPose) -> np.ndarray | None:
        """The middle of an item whose box's centre reads clearly nearer than its segmented points (world point): the
        segmentation settled on what lies behind it (re-aimed at the cup of seed 4's lab, 0.81 m off, its points
        were the table top 10 cm behind, where the grasp closed on nothing). Its front is the box's centre at the
        depth read there, its middle half its depth behind (:meth:`_half_depth_behind`). None where the two agree."""
        depth, holes = obj.centre_depth
        if holes >= NO_DEPTH or depth <= 0 or not obj.geometry.has_points:
            return None
        behind = float(np.median((obj.geometry.points - camera.eye) @ camera.forward))
        if behind <= depth + BACKGROUND_GAP:
            return None
        front = _box_centre_at(camera, obj.box, depth)
        return self._half_depth_behind(obj.box, camera, front, depth)

    def _half_depth_behind(self, box, camera: CameraPose, front: np.ndarray, axial: float, z: float | None = None) -> np.ndarray:
        """The world point half the item's depth behind the base-frame point ``front``, along the line of sight on the
        floor plane; at height ``z`` where given. Its depth: the lesser of its box's width and height at ``axial``
        depth (a cup is as deep as it is wide; a hammer lying across the view is wide, not deep), at most
        2 * CENTRE_SHIFT."""
        x0, y0, x1, y1 = box
        half_width = min(0.5 * min((x1 - x0) / camera.fx, (y1 - y0) / camera.fy) * axial, CENTRE_SHIFT)
        along = (front - camera.eye)[:2]
        along = along / max(float(np.hypot(*along)), 1e-6)
        middle = np.array([front[0] + half_width * along[0], front[1] + half_width * along[1], front[2] if z is None else z])
        return self.rig.to_world(middle)

    def _look_point(self, focus: str, atoms: Sequence[Atom]) -> np.ndarray | None:
        if focus == "robothand":
            return self.rig.tcp()
        if focus in self.seen:
            return self.seen[focus]
        if focus not in LANDMARKS:  # an item never seen: look at what the check puts it on or in
            support = support_of(focus, atoms)
            return None if support is None else self.rig.look_point(support)
        return self.rig.look_point(focus)

    def _move_head(self, pan: float, tilt: float) -> None:
        """Through the pan-tilt driver, to the end of the move."""
        self.rig.move_head(pan, tilt)

    def _aim(self, focus: str, atoms: Sequence[Atom]) -> bool:
        """Point the head at ``focus`` (see :meth:`_look_point`); False when the robot does not know where that
        is or the head already points there."""
        point = self._look_point(focus, atoms)
        return point is not None and self._turn_to(point)

    def _turn_to(self, point: np.ndarray) -> bool:
        """Point the head at a world point, within its limits; False where it already points there."""
        lim = self.rig.head_limits
        pan, tilt = self.rig.head_angles_to(point)
        pan, tilt = float(np.clip(pan, lim.pan_min, lim.pan_max)), float(np.clip(tilt, lim.tilt_min, lim.tilt_max))
        old_pan, old_tilt = self.rig.head()
        if abs(pan - old_pan) < AIM_TOLERANCE and abs(tilt - old_tilt) < AIM_TOLERANCE:
            return False
        self._move_head(pan, tilt)
        return True

    def channel(self, atoms: Sequence[Atom], expected: Sequence[bool] | None = None) -> Channel:
        """Read the check in the current view; the atoms expected to hold (all, when not told) that do not
        hold there are read again, each group in a view of what they are about (the own hand, a landmark,
        the person), then the head turns back, or to where an item the check looked for was found (a grasp
        reaches for what the camera sees). What is expected absent and not in view counts as absent."""
        self._localize()
        self._fill()
        self._note_grasp()  # before this view's sightings move the held item's last-seen place to the hand
        first = self.stream.open_channel(atoms)
        self._remember(first.perception)
        self.told = _told_in(atoms, first.perception)
        values = dict(first.V)
        wanted = [a for k, a in enumerate(atoms) if expected is None or expected[k]]
        self._read_beyond_the_stream(atoms, wanted, atoms, first.perception, values)
        values.update(self._place_values(atoms, first.perception))
        groups: dict[str, list[Atom]] = {}
        for k, atom in enumerate(atoms):
            focus = focus_of([atom], self.seen)
            wanted = expected is None or expected[k]
            if focus is not None and wanted and values.get(atom, 0.0) < 0.5 and not place.answers(atom, self.footprints):
                groups.setdefault(focus, []).append(atom)
        head = self.rig.head
        back_to = head()
        try:
            for focus, group in groups.items():
                if self._aim(focus, atoms):
                    channel = self._read_view(group)
                    self.told |= _told_in(group, channel.perception)
                    values.update(channel.V)
                    self._read_beyond_the_stream(group, group, atoms, channel.perception, values)
                    if any(a.predicate == "found" and values.get(a, 0.0) >= 0.5 for a in group):
                        back_to = head()  # the action that follows works on the item where it was found
            self._look_below_the_hand_over(atoms, expected, values)
        finally:
            if max(abs(a - b) for a, b in zip(head(), back_to)) > 1e-6:
                self._move_head(*back_to)
        self.last = Channel(tuple(atoms), first.F, values, first.perception, first.timings_ms)
        return self.last

    def untold(self, atoms: Sequence[Atom]) -> set[Atom]:
        """Of ``atoms``, read by the last check, those it could not tell: Free(agent, hand) of a hand other than the
        robot's own, read in no view that saw that hand (p >= SEEN). Eq. 3 reads it near 0 then (p(hand) is a
        factor), which says nothing of whether that hand holds anything: a repair that wrote it (the person's hand
        too small to be seen from where the robot stood after picking a dropped hammer off the floor) believed the
        person's hand full, and no hand-over could be planned again. The robot's own hand is its arm's word."""
        untold = {a for a in atoms if a.predicate == "free" and a.args[0] != "robot" and a not in self.told}
        read = self.last.V if self.last is not None else {}
        return untold | {a for a in atoms if a in read and self._unsure_full(a, read[a])}

    def _unsure_full(self, atom: Atom, p: float) -> bool:
        """Whether ``p``, read for Free(person, hand), says too little to believe their hand full: from UNSURE_FULL
        to 0.5, with nothing let go of at their hand since (what fills it is what the robot gives). The hands
        detector read the empty hand of a person waiting for a cup holding at 0.71; the repair believed the hand
        full, and no hand-over could be planned (bring 9843 in the robot world, faults off)."""
        return atom == Atom("free", ("person", "hand")) and UNSURE_FULL <= p < 0.5 and not self.opened_at_hand()

    def _look_below_the_hand_over(self, atoms: Sequence[Atom], expected: Sequence[bool] | None,
                                  values: dict[Atom, float]) -> None:
        """Holding(person, x), for the item the fingers let go of, no higher than 1 - p(x seen lying on the floor
        below where they opened); Free(person, hand), where they opened at the person's hand, no lower than that p.
        The crop at the gripper read the person's hand holding at 1.0 after the spray bottle had slipped from it,
        and nothing else sees the hand then; a dropped item lies below, and the hand it was meant for (free, or no
        hand-over could have started) got nothing."""
        opened_at = self.rig.opened_at
        if opened_at is None or self.let_go is None:
            return
        held = [a for k, a in enumerate(atoms) if a.predicate == "holding" and a.args == ("person", self.let_go)
                and (expected is None or expected[k]) and values.get(a, 0.0) >= 0.5]
        free = Atom("free", ("person", "hand"))
        hand = self.located.get("hand")
        unsure_free = free in atoms and self.opened_at_hand() and values.get(free, 0.0) < 0.5
        if not held and not unsure_free:
            return
        self._turn_to(np.array([opened_at[0], opened_at[1], 0.0]))
        on_floor = Atom("on", (self.let_go, "floor"))
        channel = self._read_view([on_floor])
        read: dict[Atom, float] = {}
        self._map_values([on_floor], channel.perception, read)
        below = read.get(on_floor, 0.0) if self._fell_there(channel.perception, opened_at, hand) else 0.0
        for atom in held:
            values[atom] = min(values[atom], 1.0 - below)
        if unsure_free:
            values[free] = max(values.get(free, 0.0), below)
            if below >= 0.5:
                self.told.add(free)

    def _fell_there(self, perception, opened_at, hand: np.ndarray | None) -> bool:
        """Whether the item the fingers let go of, seen on the floor in ``perception``, lies where a fall from the
        fingers or from the person's hand could have put it: within DROP_SPREAD of below either. True where nothing
        says where it lies. A false "cup" seen at the picture's corner 0.47 m from below where the fingers opened
        (0.57 m from the person's hand, who held the cup) had the hand-over read failed, and no plan was found."""
        obj = None if perception is None else perception.objects.get(self.let_go)
        placed = None if obj is None else self._place_of(obj, perception.pose)
        if placed is None:
            return True
        middle = placed[1][:2]
        sources = [np.asarray(opened_at, dtype=float)[:2]] + ([] if hand is None else [np.asarray(hand, dtype=float)[:2]])
        return min(float(np.linalg.norm(middle - src)) for src in sources) <= DROP_SPREAD

    def _read_beyond_the_stream(self, atoms: Sequence[Atom], wanted: Sequence[Atom], check: Sequence[Atom], perception,
                                values: dict[Atom, float]) -> None:
        """What the map, the arm and the floor add to one view's reading of ``atoms`` (``wanted``: those expected to
        hold; ``check``: all the check's atoms, whose Inside readings bound its Empty ones)."""
        self._map_values(wanted, perception, values)
        self._held_values(atoms, perception, values)
        self._read_the_room(atoms, wanted, check, perception, values)

    def _read_the_room(self, atoms: Sequence[Atom], wanted: Sequence[Atom], check: Sequence[Atom], perception,
                       values: dict[Atom, float]) -> None:
        """What the depth and the map say of the person, the containers' insides and the lids and doors."""
        self._person_values(wanted, perception, values)
        in_front = Atom("infront", ("robot", "person"))
        if in_front in atoms:
            geometric = self._person_in_front(perception)
            if geometric is not None:
                values[in_front] = geometric
        self._container_values(check, values)
        self._opening_values(atoms, values)
        self._footprint_values(atoms, perception, values)

    def read_one_view(self, atoms: Sequence[Atom], perception, values: dict[Atom, float]) -> None:
        """Every reading the map and the depth add to the relation networks' ``values`` for one view, but those of the
        arm (a grasp's item, a hand-over's release): how a check reads a view of a scene no arm acted in, every atom
        taken as expected, and the robot's own place from its pose against the map (:meth:`_place_values`), as a check
        reads it. ``vexm eval relations`` measures it beside the networks alone."""
        self._map_values(atoms, perception, values)
        self._read_the_room(atoms, atoms, atoms, perception, values)
        values.update(self._place_values(atoms, perception))

    def _latest_depth(self):
        """The depth image of the stream's latest frame and the camera pose it was taken from (None: no frame)."""
        if self.stream is None or not self.stream.frames:
            return None
        return self.stream.frames[-1][2], self.stream.pose

    def _opening_values(self, atoms: Sequence[Atom], values: dict[Atom, float]) -> set[Atom]:
        """Clear(c) of a lid or door in the map from the depth of the latest frame (vexm_bt/robot/opening_read.py),
        where enough of its panel's two poses is in view; else what the relation network read. Returns the atoms the
        depth read."""
        latest = self._latest_depth()
        if latest is None:
            return set()
        depth, camera = latest
        pose = self.rig.odometry()
        read = set()
        for atom in atoms:
            if atom.predicate == "clear" and atom.args[0] in self.panels:
                closed, opened, half = self.panels[atom.args[0]]
                p = open_probability(opened, closed, half, depth, camera, pose, DEPTH_RANGE)
                if p is not None:
                    values[atom] = p
                    read.add(atom)
        return read

    def _map_values(self, atoms: Sequence[Atom], perception, values: dict[Atom, float]) -> None:
        """Inside(item, container) and On(item, surface) where the map has the container's inside or the surface's
        supports: p(item) when the item's back-projected points (placed in the world by the odometry) lie in that
        box or rest on that support (vexm_bt/robot/map_reads.py), else what the relation network read. The network
        has few views of items in the open toolbox or on the floor to learn from; the points and the map say it
        directly. Raised, and only for the atoms given (a check passes the ones it expects to hold); never On for an
        item whose box lies at the robot's hand (see :meth:`_at_robot_hand`). Inside is also lowered, to no more than
        1 - p(item), where the item is seen surely (CLEAR_SEEN) with its points clear of the container
        (:func:`~vexm_bt.robot.map_reads.clear_of_box`): the network read a hammer lying on the floor 0.2 m beside
        the open toolbox in it at 0.59, and a put-away whose dispose had missed ended in success."""
        if perception is None:
            return
        pose = self.rig.odometry()
        for atom in atoms:
            if atom.predicate not in ("inside", "on") or len(atom.args) != 2:
                continue
            item, where = atom.args
            obj = perception.objects.get(item)
            if obj is None or not self.map.has(where):
                continue
            points = _where_seen(perception.pose, obj)
            if not len(points):
                continue
            if atom.predicate == "inside":
                inner = self.map.inner(where)
                agrees = inner is not None and share_in_box(points, pose, *inner) >= 0.5
            else:
                agrees = self._rests_on(atom, obj, where, pose, perception, points)
            if agrees:
                values[atom] = max(values.get(atom, 0.0), obj.prob)
        for atom in atoms:
            if atom.predicate == "inside" and len(atom.args) == 2 and atom.args[0] == self.let_go:
                values[atom] = max(values.get(atom, 0.0), self._let_go_inside(atom.args[1], perception, pose))
        for atom in atoms:
            if atom.predicate != "inside" or len(atom.args) != 2 or not self.map.has(atom.args[1]):
                continue
            obj, inner = perception.objects.get(atom.args[0]), self.map.inner(atom.args[1])
            if (obj is not None and obj.prob >= CLEAR_SEEN and inner is not None and obj.geometry.has_points
                    and clear_of_box(obj.geometry.points, pose, *inner)):
                values[atom] = min(values.get(atom, 0.0), 1.0 - obj.prob)

    def _let_go_inside(self, container: str, perception, pose) -> float:
        """p of the item the hand let go of lying in ``container``, by what is seen there: where the arm says the
        fingers opened over the container's inside, an item seen in that inside is the one let go, whatever the
        detector calls it (a spanner seen end-on in the toolbox reads as a spray bottle). 0 where the hand
        opened elsewhere, where nothing item-like is seen in it (a drop that missed leaves it empty), or
        where the item itself has been seen since, outside it (a drop that missed, and a hammer read in the
        box the spanner fell beside). Where the segmentation kept no pixel of the item, its box's centre says
        where it is (see :func:`_seen_in`). The depth says it too, whatever the detector saw: MIN_LYING pixels of
        something lying on the inside's floor within DROP_REACH of where the fingers opened say LYING_P (a hammer
        at the image's edge in the toolbox, its box missed; a hammer just dropped in, read as a spanner at 0.34
        with 829 such pixels, whose check failed on it)."""
        inner = self.map.inner(container) if self.map.has(container) else None
        opened_at = self.rig.opened_at
        if perception is None or inner is None or opened_at is None:
            return 0.0
        if not inner[0].contains(float(opened_at[0]), float(opened_at[1])):
            return 0.0
        seen = self.let_go_seen
        if seen is not None and not inner[0].contains(float(seen[0]), float(seen[1]), INNER_MARGIN):
            return 0.0
        seen_in = max((obj.prob for name, obj in perception.objects.items()
                       if name in ITEMS and _seen_in(perception.pose, obj, pose, inner)), default=0.0)
        if seen_in >= LYING_P:
            return seen_in
        points, pose = self._latest_points()
        if points is None:
            return seen_in
        rect, z0, z1 = inner
        lying = lying_inside(points, pose, rect, z0, z1, (float(opened_at[0]), float(opened_at[1])), DROP_REACH)
        return max(seen_in, LYING_P if lying >= MIN_LYING else 0.0)

    def _note_grasp(self) -> None:
        """Which item the fingers closed on, once per closing (see :meth:`_held_values`)."""
        closed_at = self.rig.closed_at
        if closed_at is None:
            if self.in_hand is not None:
                self.let_go, self.let_go_seen = self.in_hand[1], None
            self.in_hand = None
        elif self.in_hand is None or self.in_hand[0] is not closed_at:
            self.let_go = None
            near = [(name in self.acting_on, self.seen_p[name], name) for name, point in self.seen.items()
                    if float(np.linalg.norm(point - closed_at)) <= GRASP_REACH]
            # none seen there (a grasp at a spot the camera had not seen up close): the item the grasp aimed at
            aimed = next((a for a in self.acting_on if a in ITEMS), None)
            self.in_hand = (closed_at, max(near)[2] if near else aimed)

    def _held_values(self, atoms: Sequence[Atom], perception, values: dict[Atom, float]) -> None:
        """Holding(robot, x) for the item the hand closed on: whether the hand holds something is its crop's to say
        (grasp.py), which item it is the stream remembers: the item it last saw within GRASP_REACH of the point
        where the arm says its fingers closed (where several were seen there, the one the grasp aimed at, else
        the most probable: the detector may call one screwdriver a spanner too, and a hammer grasped by its
        handle has its centre as far from the fingers as the screwdriver beside it; where none was, the item
        the grasp aimed at), kept while they stay closed. The crop alone misnames a held screwdriver as a
        hammer (their handles alike, the rest hidden by the fingers); a slip still reads as an empty hand. Likewise Holding(person, x) for the item the fingers
        let go of, where the crop shows the person's hand at the gripper holding something
        (relations.given_at_gripper): the detector often misses a small item in the person's fingers; or where the
        item is seen still where the fingers opened (:meth:`_let_go_still_there`).
        Free(robot, robothand) where the arm says its hand holds nothing
        (ArmState.holds_nothing: open, or closed all the way), whether the hand is in view or not; and where it
        says its fingers stopped on something, Holding(robot, x) for the item seen where they closed, at the
        probability it was seen with (the crop read a held screwdriver or spray bottle 0.35-0.49 and the
        repair, believing the hand neither free nor holding, found no plan), and Free(robot, robothand) and
        On(x, s) no higher than the rest: the network read a screwdriver held in front of the shelf on it at
        0.9, and the hand free at 0.87. Otherwise only ever raised."""
        item = self.in_hand[1] if self.in_hand is not None else None
        arm = self.rig.arm_state()
        if arm.holds_nothing:  # the arm's word on its own hand, in view or not
            for atom in atoms:
                if atom == Atom("free", ("robot", "robothand")):
                    values[atom] = 1.0
        elif arm.closure is not None and item is not None:  # closed on something: the item seen where they closed
            held = self.seen_p.get(item, 0.0)
            for atom in atoms:
                if atom == Atom("holding", ("robot", item)):
                    values[atom] = max(values.get(atom, 0.0), held)
                elif atom in values and (atom == Atom("free", ("robot", "robothand")) or
                                         (atom.predicate == "on" and atom.args[:1] == (item,))):
                    # a hand that holds is not free, and what it holds rests on nothing
                    values[atom] = min(values[atom], 1.0 - held)
        taken = max(self._let_go_still_there(perception, arm), self._taken_at_hand(perception, arm))
        if taken > 0.0:
            given, free = Atom("holding", ("person", self.let_go)), Atom("free", ("person", "hand"))
            if given in atoms:
                values[given] = max(values.get(given, 0.0), taken)
            if free in atoms and free in values:
                values[free] = min(values[free], 1.0 - taken)  # a hand that holds is not free
        hand = perception.objects.get("robothand") if perception is not None else None
        if hand is None or hand.grasp is None:
            return
        given = given_at_gripper(perception) if self.let_go is not None else None
        for atom in atoms:
            if atom.predicate == "holding" and atom.args == ("robot", item) and not hand.arm_empty:
                values[atom] = max(values.get(atom, 0.0), hand.prob * (1.0 - hand.grasp["empty"]))
            elif atom.predicate == "holding" and atom.args == ("person", self.let_go) and given is not None:
                values[atom] = max(values.get(atom, 0.0), given)

    def _taken_at_hand(self, perception, arm) -> float:
        """p(the person's hand holds the item the fingers let go of) where they opened at that hand (within
        LET_GO_AT_HAND of where it was last located), the arm's hand open, and the hands detector sees it holding:
        a hand-over needs the hand free, so what it holds now is what it was given. The gripper drawn back after a
        hand-over left the crop no person's hand to read (P(close) 0.15), and the cup in it was read as a bottle;
        the hand was seen holding at 0.98. A dropped item lies below (:meth:`_look_below_the_hand_over`)."""
        hand = perception.objects.get("hand") if perception is not None else None
        if hand is None or hand.holding is None or self.let_go is None or not arm.holds_nothing or not self.opened_at_hand():
            return 0.0
        return hand.prob * hand.holding

    def opened_at_hand(self) -> bool:
        """Whether the fingers last opened within LET_GO_AT_HAND of where the person's hand was last located."""
        opened_at, hand = self.rig.opened_at, self.located.get("hand")
        return (opened_at is not None and hand is not None
                and float(np.linalg.norm(np.asarray(opened_at, dtype=float) - hand)) <= LET_GO_AT_HAND)

    def _let_go_still_there(self, perception, arm) -> float:
        """p(the item the fingers let go of) where it is seen still at the point where they opened, the arm's hand
        open: it did not fall, so the hand it was given to holds it. After a second hand-over the crop read the
        person's hand at the gripper empty (hands 0.09) with the spray bottle seen in it at 0.91, too near for the
        depth sensor; a dropped item lies below (:meth:`_look_below_the_hand_over` reads there)."""
        opened_at = self.rig.opened_at
        obj = perception.objects.get(self.let_go) if perception is not None and self.let_go is not None else None
        if obj is None or opened_at is None or not arm.holds_nothing:
            return 0.0
        target = base_points(np.asarray(opened_at, dtype=float)[None, :], self.rig.odometry())[0]
        point = _point_towards(perception.pose, obj, target, ITEM_WIDTH)
        return obj.prob if point is not None and float(np.linalg.norm(point - target)) <= place.HANDS_CLOSE else 0.0

    def vet(self, perception):
        """``perception`` without its person where the surest reading of where they stand (:meth:`_person_points`:
        the depth at their box's centre, else where its bottom meets the floor) is where no one can
        (:meth:`_no_one_stands`). The person detector saw a person at 0.54 over a shelf and at 0.61 over half a
        wall (fault-started searches on lab seeds 3000 and 3002 took them for the person found), and the robot
        drove to the wall where such a person was read (bring 9822). The box over the shelf reached the floor
        0.4 m before it: where the feet would be says less than the depth the body is read at. Nor is it a person
        where the depth reads nothing at their box's centre (not one that fills the image's height) and the feet
        stand well within the sensor's range (a box over a far wall, its feet 2.75 m off: seed 3002). Nor where their
        box, at the depth read at its centre, is wider than PERSON_WIDEST (a box over a shelf and the wall 277 px wide
        read 3.2 m off, 3 m across, found for the person at 0.93: lab search 3003)."""
        perception = self._without_felt_empty(perception)
        prob, body, feet = self._person_readings(perception)
        if prob == 0.0:
            return perception
        if body is not None:
            misplaced = self._no_one_stands(self.rig.to_world(body)) or _wider_than_a_person(perception)
        elif feet is not None:
            unread = perception.objects["person"].centre_depth[1] >= NO_DEPTH
            near = float(np.hypot(*(feet - perception.pose.eye)[:2])) <= DEPTH_RANGE[1] - UNREAD_SLACK
            misplaced = (unread and near) or self._no_one_stands(self.rig.to_world(feet))
        else:
            misplaced = False
        return _without(perception, {"person"}) if misplaced else perception

    def felt_empty(self, name: str, point) -> None:
        """The robot's hand closed on nothing at ``point`` (world) every way it tried there, where ``name`` was read:
        from now on ``name`` read within FELT_NEAR of it is not seen (:meth:`vet`), and where it was seen there is
        forgotten. The hand's word beats the pixels': a false screwdriver by the shelf was seen anew at every check,
        and ten grasps closed on air there (put-away 9839 in the robot world)."""
        point = np.asarray(point, dtype=float)
        self.felt.setdefault(name, []).append(point)
        near = lambda c: float(np.hypot(*(c - point)[:2])) <= FELT_NEAR  # noqa: E731
        self.sightings[name] = [c for c in self.sightings.get(name, ()) if not near(c)]
        if name in self.centres and near(self.centres[name]):
            for table in (self.seen, self.centres, self.seen_p):
                table.pop(name, None)

    def _without_felt_empty(self, perception):
        """``perception`` without the items read where :meth:`felt_empty` says the hand found them not to be."""
        drop = set()
        for name, points in self.felt.items():
            obj = perception.objects.get(name)
            placed = None if obj is None else self._place_of(obj, perception.pose)
            if placed is not None and any(float(np.hypot(*(placed[1] - p)[:2])) <= FELT_NEAR for p in points):
                drop.add(name)
        return _without(perception, drop) if drop else perception

    def _no_one_stands(self, point) -> bool:
        """Whether a world point is one no person's front can be at: within PERSON_CLEAR of the room's walls or
        beyond, or of a fixed landmark's footprint or in it."""
        x, y = float(point[0]), float(point[1])
        if self.map.has("floor") and not any(s.rect.contains(x, y, -PERSON_CLEAR) for s in self.map.supports("floor")):
            return True
        return any(rect.contains(x, y, PERSON_CLEAR) for rect in self.footprints.values())

    @classmethod
    def _person_points(cls, perception) -> tuple[float, list[np.ndarray]]:
        """p(person) and where the person is (base-frame points), the surest first (none: not seen): the body's
        reading and the feet's of :meth:`_person_readings`."""
        prob, body, feet = cls._person_readings(perception)
        return prob, [p for p in (body, feet) if p is not None]

    @staticmethod
    def _person_readings(perception) -> tuple[float, np.ndarray | None, np.ndarray | None]:
        """p(person) and two readings of where they are (base-frame points; None: not read). The body: the depth read
        at the centre of their box (the segmentation can settle on the wall behind a shirt of the wall's colour). A
        hole there, with the person filling the image's height (within EDGE_SLACK pixels: a box's edges are
        regressed): a person under PERSON_TALLEST seen so is nearer than the sensor's far limit, so the hole means
        nearer than its least range (the point at that range on the ray through the box's centre, the furthest they
        can be). The feet: where the bottom of their box meets the floor, but not where the image's bottom edge cuts
        the box: the feet are nearer than that then (:meth:`_person_beyond`; a person 0.8 m off with the head level
        was placed 2.6 m off there, and the approach went there)."""
        person = perception.objects.get("person") if perception is not None else None
        if person is None:
            return 0.0, None, None
        pose = perception.pose
        x0, y0, x1, y1 = person.box
        depth, holes = person.centre_depth
        height = perception.image_size[1]
        cut = y1 >= height - EDGE_SLACK
        fills_height = y0 <= EDGE_SLACK and cut and PERSON_TALLEST * pose.fy / height < DEPTH_RANGE[1]
        body = None
        if depth > 0:
            body = _box_centre_at(pose, person.box, depth)
        elif fills_height and holes >= NO_DEPTH:
            body = _box_centre_at(pose, person.box, DEPTH_RANGE[0])
        feet = None if cut else pose.on_floor(0.5 * (x0 + x1), y1 - 1.0)
        return person.prob, body, feet

    @staticmethod
    def _person_beyond(perception) -> np.ndarray | None:
        """A point the person is no further than (base frame): where the image's bottom edge, which cuts their box,
        meets the floor below its middle; None where it does not cut it."""
        person = perception.objects.get("person") if perception is not None else None
        if person is None or person.box[3] < perception.image_size[1] - EDGE_SLACK:
            return None
        return perception.pose.on_floor(0.5 * (person.box[0] + person.box[2]), person.box[3] - 1.0)

    @classmethod
    def _person_distances(cls, perception) -> tuple[float, list[float], bool]:
        """p(person), how far the readings put the person's footprint from the robot's centre (the body's less
        PERSON_FRONT, the feet's, or the far bound of :meth:`_person_beyond`), and whether the body or the feet were
        read (a far bound alone does not place them)."""
        prob, body, feet = cls._person_readings(perception)
        near = [float(np.hypot(body[0], body[1])) - PERSON_FRONT] if body is not None else []
        near += [float(np.hypot(p[0], p[1])) for p in (feet, cls._person_beyond(perception)) if p is not None]
        return prob, near, body is not None or feet is not None

    @classmethod
    def _person_close(cls, perception) -> float:
        """p(person) where a reading of :meth:`_person_distances` puts the person within place.CLOSE of the robot's
        centre; 0: too far, or not told. The truth's rule is the distance to the person's footprint, whose edge lies
        PERSON_FRONT before the body the depth reads. The relation network read CloseTo(robot, person) 0.27-0.5 at an
        approach's standoff, where the person fills the image with the head level."""
        prob, near, _ = cls._person_distances(perception)
        return prob if any(d <= place.CLOSE for d in near) else 0.0

    @classmethod
    def _person_in_front(cls, perception) -> float | None:
        """InFront(robot, person) by the truth's rule for a landmark, the base's heading within place.FACING of
        the person and they within place.FACING_RANGE, from the surest reading of :meth:`_person_points`
        (None: the person not seen). The relation network reads the image, whose heading is the head's: with the
        base turned away and the head turned back to the person it read 0.63."""
        prob, points = cls._person_points(perception)
        if not points:
            return None
        x, y = float(points[0][0]), float(points[0][1])
        return prob if abs(math.atan2(y, x)) <= place.FACING and math.hypot(x, y) <= place.FACING_RANGE else 0.0

    @staticmethod
    def _hands_close(perception) -> float:
        """p(person's hand) where it lies within place.HANDS_CLOSE of the robot's grasp point (the arm's
        kinematics; 0: not told, or further). The hand is where the centre of its box is, at the depth read there;
        where that reads no depth and the box is wider than a hand at the sensor's far limit, the hand is nearer
        than the sensor's least range, and the nearest point to the grasp point on that stretch of its ray
        counts. The robot hand's crop says whether the person's hand is at the gripper, and it read 0.01-0.04
        where the item the robot held hid the person's fingers behind it."""
        hand = perception.objects.get("hand") if perception is not None else None
        tcp = perception.own_hand if perception is not None else None
        if hand is None or tcp is None:
            return 0.0
        point = _point_towards(perception.pose, hand, np.asarray(tcp, dtype=float), PERSON_HAND)
        return hand.prob if point is not None and float(np.linalg.norm(point - np.asarray(tcp))) <= place.HANDS_CLOSE else 0.0

    def _person_values(self, atoms: Sequence[Atom], perception, values: dict[Atom, float]) -> None:
        """CloseTo(robot, person) by :meth:`_near_person` and CloseTo(robothand, hand) raised by :meth:`_hands_close`
        (only for the atoms given: those expected)."""
        hands = Atom("closeto", ("robothand", "hand"))
        for atom in atoms:
            if atom == NEAR_PERSON:
                values[atom] = self._near_person(perception, values.get(atom, 0.0))
            elif atom == hands:
                values[atom] = max(values.get(atom, 0.0), self._hands_close(perception))

    @classmethod
    def _near_person(cls, perception, network: float) -> float:
        """CloseTo(robot, person): where depth places the person (:meth:`_person_points`), :meth:`_person_close`
        says it; else the relation network's reading. The network read a person 2 m away close at 0.58 after
        they had walked off, and the raise-arm planned from there met no hand, ten times over."""
        prob, near, placed = cls._person_distances(perception)
        close = any(d <= place.CLOSE for d in near)
        if not placed and not close:  # nothing read, or only a far bound beyond the closeness: it says nothing
            return network
        return prob if close else 0.0

    def _container_values(self, atoms: Sequence[Atom], values: dict[Atom, float]) -> None:
        """Empty(c) of a container in the map from the depth of the latest frame, where it shows enough of the inside
        (:func:`~vexm_bt.robot.map_reads.empty_probability`; else what the relation network read), and no higher
        than 1 - Inside(x, c) for an item the same check reads in it: the network reads Empty from its own Inside,
        and a toolbox just filled read empty at 0.5-0.75 while the map read the item in it."""
        points = None
        for atom in atoms:
            if atom.predicate != "empty":
                continue
            inner = self.map.inner(atom.args[0]) if self.map.has(atom.args[0]) else None
            if inner is not None:
                if points is None:
                    points, pose = self._latest_points()
                if points is not None:
                    read = empty_probability(points, pose, *inner, MIN_LYING, LYING_P)
                    if read is not None:
                        values[atom] = read
            inside = [v for a, v in values.items() if a.predicate == "inside" and a.args[1:] == atom.args]
            if inside:
                values[atom] = min(values.get(atom, 1.0), 1.0 - max(inside))

    def _latest_points(self):
        """The latest frame's depth as base-frame points, and the base's pose (None, None: no frame)."""
        latest = self._latest_depth()
        if latest is None:
            return None, None
        depth, camera = latest
        vs, us = np.nonzero(depth > 0)
        return camera.back_project(us.astype(float), vs.astype(float), depth[vs, us]), self.rig.odometry()

    def _rests_on(self, atom: Atom, obj, where: str, pose, perception, points: np.ndarray) -> bool:
        """Whether the item of ``atom`` (on(item, where)), seen at ``points`` (:func:`_where_seen`), rests on one of the
        map's supports of ``where``, the item neither in a container nor at the robot's hand."""
        return (rests_on(points, pose, self.map.supports(where), min_points=_points_needed(obj))
                and not self._in_a_container(points, pose) and not self._at_robot_hand(atom.args[0], perception))

    def _in_a_container(self, points, pose) -> bool:
        return any(share_in_box(points, pose, *inner) >= 0.5 for inner in self.insides)

    def _place_values(self, atoms: Sequence[Atom], perception=None) -> dict[Atom, float]:
        """The atoms about the robot's place, from the base's odometry and the map; for the floor the larger of
        that and p(item) of an item in view resting on the floor within ``FLOOR_REACH`` (an item lying within
        reach makes the floor close too: picking it up needs no approach), the ground truth's rule. Not the
        relation network's CloseTo(robot, floor): the floor is in every view, and its 0.95 at a shelf with the
        dropped item 2 m away planned a grasp from there that could not reach."""
        pose = self.rig.odometry()
        out = {}
        for atom in atoms:
            if place.answers(atom, self.footprints):
                p = place.probability(atom, pose, self.footprints)
                if atom.args[1] == "floor":  # the person counts as a landmark here, as in the truth's rule
                    p = max(min(p, 1.0 - self._person_close(perception)), self._item_on_floor_within_reach(perception, pose))
                out[atom] = p
        return out

    def _item_on_floor_within_reach(self, perception, pose) -> float:
        if perception is None or not self.map.has("floor"):
            return 0.0
        best = 0.0
        for name, obj in perception.objects.items():
            if name in LANDMARKS or name in ("robothand", "hand"):
                continue
            points = _where_seen(perception.pose, obj)
            if (distance_to(points, pose, pose[:2], min_points=_points_needed(obj)) <= place.FLOOR_REACH
                    and self._rests_on(Atom("on", (name, "floor")), obj, "floor", pose, perception, points)):
                best = max(best, obj.prob)
        return best

    def sense(self, atoms: Sequence[Atom], expected: Sequence[bool] | None = None) -> list[float]:
        values = self.channel(atoms, expected).V
        out = [values.get(a, 0.0) for a in atoms]
        if any(p < 0.5 for p in out):
            self._write_map("check")
        return out

    def target_probability(self, target: str) -> float:
        """p(target | phi) in a fresh view (a search step moved the camera), where the head points: a search step
        looks, it does not turn the head to where the target was last seen (that is the check's re-aim)."""
        atom = Atom("found", ("robot", target))
        self._localize()
        self.last = self._read_view([atom])
        p = self.last.V.get(atom, 0.0)
        if self.whole_looks and p >= EDGE_SURE and self._look_at_whole(self.last.perception.objects.get(target),
                                                                       self.last.perception):
            self.last = self._read_view([atom])
            p = self.last.V.get(atom, 0.0)
        self._write_map(f"search-{target}")
        return p

    def _look_at_whole(self, obj, perception) -> bool:
        """Turn the head to the middle of ``obj``'s box where the frame's border cuts it; False where it does not, or
        the head points there already. A box at the border is part of a thing, or a thing the detector half made up:
        of a policy's fault-started lab searches, eight of the thirteen that failed ended on one (a spanner half out of
        view read 0.58, a cup 9 px wide at the border 0.69, a bottle in the top corner where none was 0.64), and the
        whole view tells them apart."""
        if obj is None:
            return False
        width, height = perception.image_size
        x0, y0, x1, y1 = obj.box
        if min(x0, y0, width - x1, height - y1) > EDGE_SLACK:
            return False
        depth = obj.centre_depth[0] if obj.centre_depth[0] > 0 else EDGE_LOOK_DEPTH  # unread: the ray is what matters
        return self._turn_to(self.rig.to_world(_box_centre_at(perception.pose, obj.box, depth)))

    def policy_map(self, size: tuple[int, int], min_pixels: float = 30.0) -> np.ndarray:
        """The search policy's observation in a fresh view, drawn as the environment it trained in draws it: the
        fixed furniture and the floor from the robot's map, seen from the odometry's pose with the head's angles
        (the box model the policy learned on: vexm_bt/search/camera.py), and the movable things from the visual
        stream: items and the person in its stable boxes with p >= 0.5, linked to the drawn support the stream
        puts them on or in. Drawing the whole map from the stream's boxes (furniture half-seen, misnamed or at
        the wrong depth, low-probability boxes) found 57% of 37 fault-started lab searches against 100% with
        the ground-truth boxes; the furniture is what the robot's map knows anyway."""
        from vexm_bt.search.camera import look
        from vexm_bt.vision.mental_map import CLASSES, Detection, Relation, render_mental_map

        if self._furniture is None:
            self._furniture = self._search_furniture()
        self._fill()
        perception = self.stream.perceive()
        boxes, camera, floor = self._furniture
        (x, y, yaw), (pan, tilt) = self.rig.odometry(), self.rig.head()
        dets, names = [], []
        for seen in look(boxes, camera, x, y, yaw, pan, tilt, floor):
            if seen.pixels >= min_pixels and (seen.name in CLASSES or seen.name == "floor"):
                dets.append(Detection(seen.name, seen.box, 1.0, seen.patch if seen.patch is not None else seen.depth))
                names.append(seen.name)
        movable = [n for n, o in perception.objects.items()
                   if n in CLASSES and n not in self.footprints and n != "floor" and o.prob >= 0.5]
        for n in movable:
            o = perception.objects[n]
            dets.append(Detection(n, o.box, 1.0, o.segment.depth_patch))
            names.append(n)
        supports = [Atom(pred, (n, where)) for n in movable for where in names if where not in movable
                    for pred in ("on", "inside")]
        values = self.stream.relations.probabilities(supports, perception) if supports else {}
        self._map_values(supports, perception, values)
        links = [Relation(a.predicate, names.index(a.args[0]), names.index(a.args[1])) for a, v in values.items() if v >= 0.5]
        return render_mental_map(dets, links, size=size, reference=(camera.width, camera.height),
                                 depth_range=(camera.min_depth, camera.max_depth))

    def _search_furniture(self):
        """The fixed furniture's boxes, the search's camera and the floor's extent: from the simulator's layout where
        the rig has it (its parts, as the policy trained on them), else from the robot's map file, a box per landmark
        (:mod:`vexm_bt.search.map_boxes`)."""
        from vexm_bt.search.camera import BoxSet, CameraModel

        if self.rig.layout is not None:
            from vexm_bt.search.scene import build_scene

            box_scene = build_scene(self.rig.layout)
            fixed = {n: t for n, t in box_scene.things.items() if n in self.footprints}
            return BoxSet.of(fixed), CameraModel(), box_scene.floor_extent
        lab_map = getattr(self.rig, "lab_map", None)
        if lab_map is None:
            raise VexmError("the learned search's map needs the lab's layout or a map file", fix="search with the scan (--search scan)")
        from vexm_bt.search.map_boxes import floor_extent, map_things

        return BoxSet.of(map_things(lab_map)), CameraModel(), floor_extent(lab_map)

    @staticmethod
    def _at_robot_hand(name: str, perception) -> bool:
        """Whether the item may be in the robot's hand: its box lies at the hand's (an item the hand holds rests
        on nothing, and its box holds the floor or the table behind it: those points lie), and the fingers are
        not open (an item just let go of lies below the open hand)."""
        hand, item = perception.objects.get("robothand"), perception.objects.get(name)
        return hand is not None and item is not None and hand.prob >= 0.5 and not hand.arm_empty and at_hand(item.box, hand.box)

    def perceive_about(self, names: Sequence[str]) -> dict[Atom, float]:
        """The probability of every sensed atom about ``names`` over the objects in view."""
        self._localize()
        self._fill()
        perception = self.stream.perceive()
        atoms = candidate_atoms(names, perception.objects)
        out = self.stream.relations.probabilities(atoms, perception)
        self._map_values(atoms, perception, out)
        read = self._opening_values(atoms, out)
        # a repair keeps what the belief knows of a mapped lid or door the depth did not read: the network's Clear of
        # a toolbox seen from afar (0.2) told a repair after a search had backed off that the toolbox opened before
        # was shut, and the plan put the item down to open it again, where no spot was free (put-away 9802, 9808,
        # 9820 with the learned search, 2026-12-24)
        for atom in [a for a in out if a.predicate == "clear" and a.args[0] in self.panels and a not in read]:
            del out[atom]
        if NEAR_PERSON in out:
            out[NEAR_PERSON] = self._near_person(perception, out[NEAR_PERSON])
        # the floor is in the map, detected or not (a view of the floor by a door read the floor as the door): an item
        # seen lying on it is on it, by its points alone (after a slip, no place for the item found: no plan)
        on_floor = [Atom("on", (n, "floor")) for n in names if n in ITEMS and Atom("on", (n, "floor")) not in out]
        read: dict[Atom, float] = {}
        self._map_values(on_floor, perception, read)
        out.update(read)
        out = what_a_repair_may_believe(out, perception.prob, mapped=read)
        out = {a: p for a, p in out.items() if not self._unsure_full(a, p)}
        free = Atom("free", ("robot", "robothand"))
        if (free in out or "robot" in names) and self.rig.arm_state().holds_nothing:
            # the arm's word on its own hand, as in a check, in view or not (a served search's repair read it 0.4; an
            # item that slipped during an approach left the hand free out of view, the repair kept it full, and no
            # plan could open the toolbox or pick the item up: no plan)
            out[free] = 1.0
        # where the robot stands is known in view or not: its place relative to every mapped landmark named, and
        # to all of them and the floor when the robot itself is asked about (a repair then believes "on the floor"
        # where it is close to nothing, as the ground truth says, and can plan an approach from there)
        around = [*self.footprints, "floor"] if "robot" in names else names
        mine = [Atom(pred, ("robot", n)) for n in around for pred in place.PLACE_PREDICATES]
        out.update(self._place_values(mine, perception))  # it keeps the atoms place answers (mapped landmarks, the floor)
        return out


def _without(perception, names: Collection[str]):
    """``perception`` without the objects ``names`` (its pair features, read with them, dropped too)."""
    objects = {name: obj for name, obj in perception.objects.items() if name not in names}
    return dataclasses.replace(perception, objects=objects, pair_cache={})


def _told_in(atoms: Sequence[Atom], perception) -> set[Atom]:
    """The Free atoms of ``atoms`` whose hand this view saw (see :meth:`VisionChecks.untold`)."""
    seen = {name for name, obj in perception.objects.items() if obj.prob >= SEEN}
    return {a for a in atoms if a.predicate == "free" and a.args[-1] in seen}


def what_a_repair_may_believe(values: dict[Atom, float], prob, mapped: Collection[Atom] = ()) -> dict[Atom, float]:
    """The atoms a repair may write into the belief, of what the stream perceived (``prob(name)``: an object's
    detection probability). Two kinds are left out, so the belief keeps what it said of them:

    * a relation of an object the stream is unsure it sees (p < SEEN): eq. 3's p(objects) factor makes it low,
      which says nothing of the relation (it deleted "on(screwdriver, shelf)" for a screwdriver out of view,
      and no plan could look for it there); Found says it either way;
    * the place of an item in view that the stream cannot tell (no On, Inside or Holding of it reaches SEEN):
      not seeing where it rests is no evidence that it left (a small item on a far shelf).

    The atoms in ``mapped`` were read from the item's points against the map alone, its landmark detected or not.
    """
    out = {a: p for a, p in values.items() if a.predicate == "found" or a in mapped or all(prob(x) >= SEEN for x in a.args)}

    def item_of(atom: Atom) -> str:
        return atom.args[-1] if atom.predicate == "holding" else atom.args[0]

    places: dict[str, list[Atom]] = {}
    for atom in out:
        if atom.predicate in PLACE_OF:
            places.setdefault(item_of(atom), []).append(atom)
    for atoms in places.values():
        if max(out[a] for a in atoms) < SEEN:
            for a in atoms:
                del out[a]
    return out


def _seen_in(camera: CameraPose, obj, pose, inner) -> bool:
    """Whether a perceived object lies in the world box ``inner`` (the base at ``pose``): half its segmented points
    do; where the segmentation kept none (a thin spanner lying on the toolbox's red floor: its colour model found
    no pixel of it, and the detector saw it at 0.84), the point at its box's centre at the depth read there."""
    points = _where_seen(camera, obj)
    return len(points) > 0 and share_in_box(points, pose, *inner) >= 0.5


def _where_seen(camera: CameraPose, obj) -> np.ndarray:
    """The base-frame points that say where a perceived object is: its segmented points; where the segmentation
    kept none, the point at its box's centre at the depth read there (a hammer dropped on the floor, seen at 0.7
    with no pixel of it kept, had no place read, and the repair found no plan); else none."""
    if obj.geometry.has_points:
        return obj.geometry.points
    depth = obj.centre_depth[0]
    return _box_centre_at(camera, obj.box, depth)[None, :] if depth > 0 else np.zeros((0, 3))


def _points_needed(obj) -> int:
    """How many of :func:`_where_seen`'s points say where ``obj`` is: MIN_POINTS of its segmented ones, or the one at
    its box's centre (it says as much as it can)."""
    return MIN_POINTS if obj.geometry.has_points else 1


def _point_towards(pose: CameraPose, obj, target: np.ndarray, width: float, ahead: float | None = None) -> np.ndarray | None:
    """Where a perceived object is, as seen from ``pose``, for a reading of whether it is at ``target`` (base frame):
    its box's centre at the depth read there; where that reads no depth and the box is wider than ``width`` metres
    at the sensor's far limit, the object is nearer than the sensor's least range, and on that stretch of the ray
    through the box's centre the point nearest ``target`` counts, or with ``ahead`` the first point that far from
    ``target`` across the floor (a hand held out before a body at ``target``; the nearest point where the ray comes
    no nearer). None: nothing to tell."""
    x0, y0, x1, y1 = obj.box
    depth, holes = obj.centre_depth
    if depth > 0:
        return _box_centre_at(pose, obj.box, depth)
    if holes < NO_DEPTH or min(x1 - x0, y1 - y0) < width * pose.fx / DEPTH_RANGE[1]:
        return None
    far = _box_centre_at(pose, obj.box, DEPTH_RANGE[0])  # the ray, from the eye to the least range
    ray = far - pose.eye
    t = float(np.clip((target - pose.eye) @ ray / (ray @ ray), 0.0, 1.0))
    if ahead is not None:
        t = _first_at(pose.eye[:2] - target[:2], ray[:2], ahead, t)
    return pose.eye + t * ray


def _first_at(offset: np.ndarray, step: np.ndarray, radius: float, otherwise: float) -> float:
    """The least t in [0, 1] where ``offset + t * step`` (a 2-vector) is ``radius`` long, where it starts longer;
    else ``otherwise``."""
    a, b, c = float(step @ step), 2.0 * float(offset @ step), float(offset @ offset) - radius * radius
    disc = b * b - 4.0 * a * c
    if a <= 0.0 or c <= 0.0 or disc < 0.0:
        return otherwise
    t = (-b - math.sqrt(disc)) / (2.0 * a)
    return t if 0.0 <= t <= 1.0 else otherwise


def _centre_behind(points: np.ndarray, eye) -> np.ndarray:
    """Where the middle of an item is, from its segmented points (base frame) seen from ``eye``: across the line of
    sight, halfway between the points' extremes (their 2nd and 98th percentiles: a hammer's median lies towards its
    head, which shows more points than its handle); along it, behind their median by as far as the points reach
    beyond it (their 90th percentile; at most CENTRE_SHIFT), since the camera sees the near surface (a cup's
    median lay 4 cm short of its middle, and grasps aimed there closed in front of it); but for a thing lying flat
    (its points rise less than FLAT) halfway between their extremes there too, since all its top is seen (a
    hammer lying along the line of sight was put 6 cm beyond its middle). Items seen from their approach
    stances and laid on the floor, lab seeds 48-55 (bench/bench_item_middles.py): horizontal error 2.6 -> 1.8 cm
    on average, on the floor 3.0 -> 1.6 cm."""
    median = np.median(points, axis=0)
    u = median[:2] - np.asarray(eye, dtype=float)[:2]
    norm = float(np.hypot(*u))
    if norm < 1e-6:
        return median
    u = u / norm
    v = np.array([-u[1], u[0]])
    along, across = points[:, :2] @ u, points[:, :2] @ v
    if float(np.percentile(points[:, 2], 97) - np.percentile(points[:, 2], 3)) < FLAT:  # lying flat: all of it is seen
        depth = 0.5 * float(np.percentile(along, 2) + np.percentile(along, 98))
    else:
        depth = float(np.median(along)) + float(np.clip(np.percentile(along, 90) - np.median(along), 0.0, CENTRE_SHIFT))
    side = 0.5 * float(np.percentile(across, 2) + np.percentile(across, 98))
    xy = depth * u + side * v
    return np.array([xy[0], xy[1], median[2]])


def _at_box_bearing(pose: CameraPose, box, point: np.ndarray) -> np.ndarray:
    """``point`` (base frame) turned about the eye to the bearing of the ray through ``box``'s centre, at the same
    range and height. Across the line of sight the detector's box says where an item is better than its segmented
    points, which lean to the part the segmentation kept (a hammer's head): items read from their stances and on
    the floor, lab seeds 60-71 (96 items; bench/bench_item_middles.py), the hammer's middle 4.5 -> 2.0 cm
    off on the table and shelf, 6.0 -> 4.7 cm on the floor; 8 -> 6 items off by more than 4.5 cm (a closing
    grasp takes what lies within 5 cm)."""
    eye = np.asarray(pose.eye, dtype=float)
    ray = _box_centre_at(pose, box, 1.0) - eye
    bearing = float(np.hypot(ray[0], ray[1]))
    offset = np.asarray(point, dtype=float)[:2] - eye[:2]
    reach = float(np.hypot(*offset))
    if bearing < 1e-6 or reach < 1e-6:
        return np.asarray(point, dtype=float)
    xy = eye[:2] + reach * ray[:2] / bearing
    return np.array([xy[0], xy[1], float(point[2])])


def _box_centre_at(pose: CameraPose, box, depth: float) -> np.ndarray:
    """The base-frame point at the centre of an image box, ``depth`` metres along the optical axis."""
    x0, y0, x1, y1 = box
    return pose.back_project(np.array([0.5 * (x0 + x1)]), np.array([0.5 * (y0 + y1)]), np.array([depth]))[0]


def view_reader(stream: VisualStream):
    """``reader(view, perception, atoms, values)`` for ``vexm eval relations``: the relation networks' ``values`` of
    one dataset view, read further as a check reads them (:meth:`VisionChecks.read_one_view`) with the scene's
    layout as the robot's map (the stream holds that view's frame)."""
    from vexm_bt.worlds.check_rig import ViewCheckRig

    def reader(view, perception, atoms: Sequence[Atom], values: dict[Atom, float]) -> dict[Atom, float]:
        checks = VisionChecks(ViewCheckRig(view.layout, view.robot_pose), stream, vet_stream=False)
        vetted = checks.vet(perception)  # as the stream of a check hands it over (the networks' own score is of it raw)
        out = dict(values) if vetted is perception else stream.relations.probabilities(atoms, vetted)
        checks.read_one_view(atoms, vetted, out)
        return out

    return reader

