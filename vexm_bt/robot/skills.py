"""The lab's fifteen actions as skills over the driver interfaces: each a goal handle of phases.

A skill is written against ``Base``, ``Arm``, ``PanTilt`` (and a source of poses) only: the
base follows paths with ``move_relative``, the head is aimed with ``move_to`` from the head's
kinematics, the arm reaches world points with ``move_joints`` from the arm's. Targets are
computed when a phase is reached, from the poses as they are then; where a skill needs a
pose it does not have, it fails with the reason. What the hand does to the world (an object
comes along when the hand closes on it, a lid swings when the hand lifts its edge) is the
world's business, as on a real robot: the post-check looks.

Conventions the map does not spell out: a container's lid is hinged along its back edge
(the landmark's local +y side) and opens upwards; a door is hinged at its local -x side and
swings away from the room (towards its local +y).
"""

from __future__ import annotations

import dataclasses
import math
from collections.abc import Callable, Sequence

import numpy as np

from vexm_bt.atoms import Atom
from vexm_bt.drivers.goals import GoalHandle, GoalStatus, Phase, PhasedGoal, instant_phase
from vexm_bt.robot import body
from vexm_bt.robot.body import FRONT_PITCHES, NEUTRAL_TILT, SHOULDER, TOP_PITCHES
from vexm_bt.robot.motion import Devices, DriveGoal, Localizer, Wait, move_head, point_head, reach, stow
from vexm_bt.robot.nav import CLEARANCE, plan_path
from vexm_bt.robot.plane import Rect
from vexm_bt.robot.poses import Poses
from vexm_bt.robot.stances import STEP_CLOSER, footprint_free, nearest_stance, stance_cost

# the lab domain's parameter lists (domains/pddl/lab/domain.pddl); the simulator's actions share them
SIGNATURES: dict[str, tuple[str, ...]] = {
    "approach": ("r", "from", "to"),
    "turn": ("r", "l"),
    "look-down": ("r", "x", "s"),
    "look-in": ("r", "x", "c"),
    "localize": ("r", "p"),
    "raise-arm": ("r", "h", "p", "ph"),
    "lower-arm": ("r", "h", "p", "ph"),
    "grasp": ("r", "h", "x", "s"),
    "lift": ("r", "h", "x", "c"),
    "place": ("r", "h", "x", "s"),
    "dispose": ("r", "h", "x", "c"),
    "hand-over": ("r", "h", "x", "p", "ph"),
    "open": ("r", "h", "c"),
    "close": ("r", "h", "c"),
    "push": ("r", "h", "d"),
}

GRIP_CLEARANCE = 0.003  # m above the arm's workspace floor
SETTLE_S = 0.6  # s for a released thing to come to rest
MISS_SAME = 0.05  # m across within which a top grasp aims where an earlier one closed on nothing
MISS_LOWER = 0.04  # m lower each such grasp goes
MISS_ABOVE_BOTTOM = 0.02  # m above the item's bottom the fingers still close
MISS_PROBE = 0.035  # m off the reading that grasps at the lowest aim go after a miss there (a closing hand takes
# what lies within 5 cm: probes this far cover a reading up to 8 cm off)
MISS_PROBES = ((-1.0, 0.0), (1.0, 0.0), (0.0, 1.0), (0.0, -1.0))  # (along the line from the robot, across it)
LID_OPEN = math.radians(110)
DOOR_OPEN = math.radians(90)
SPOT_CLEARANCE = 0.12  # m between a spot and another item's centre
TILT_DROP = 0.06  # m: the extra height a thing taken from the front is let go from a hand pointing down
IN_FRONT_COS = 0.5  # the robot stands before a person within 60 degrees of the way they face
STALLED_NEAR = 0.15  # m from a stance whose step there stalled that no step closer goes (the next nearest stance instead)
EDGE_DWELL_S = 1.5  # s the hand holds a lid's or door's edge before carrying it round (an emulated lid swings meanwhile)


@dataclasses.dataclass
class Memory:
    """What the robot remembers between skills."""

    held: str | None = None  # what it took (perception overrides where it can tell)
    hold_height: float = 0.04  # how far above the held thing's bottom the hand holds it
    tcp: np.ndarray | None = None  # the last point the hand was sent to (world)
    grip_yaw: float | None = None  # joint 1's angle (base frame) when the hand closed on what it holds
    grip_front: bool = False  # taken from the front (a hand pointing down later may tilt it)
    missed: dict[str, list[np.ndarray]] = dataclasses.field(default_factory=dict)  # top grasps that closed on nothing
    sought: str | None = None  # the item a search last looked for: where it lies on the floor, an approach there goes
    floor_item: str | None = None  # the item the last approach to the floor went to (a search for the floor seeks it)
    stalled: list[tuple[float, float, float]] = dataclasses.field(default_factory=list)  # stances whose step there stalled
    stepping: tuple | None = None  # (stance, drive goal) of the last step closer


class Robot:
    """The devices, where the robot is, where things are, and the phases skills are built from."""

    def __init__(self, devices: Devices, where: Localizer, poses: Poses):
        self.dev, self.where, self.poses = devices, where, poses
        self.memory = Memory()
        self.settle_s = SETTLE_S
        self.edge_dwell_s = EDGE_DWELL_S

    def pose(self) -> tuple[float, float, float]:
        return self.where.pose()

    # -------------------------------------------------------------- phases
    do = staticmethod(instant_phase)

    def look_at(self, point_fn: Callable[[], np.ndarray | None]) -> Phase:
        def phase():
            point = point_fn()
            return None if point is None else point_head(self.dev.head, self.pose(), point)
        return phase

    def head_to(self, pan: float, tilt: float) -> Phase:
        return lambda: move_head(self.dev.head, pan, tilt)

    def reach(self, point_fn: Callable[[], np.ndarray | str], pitches=TOP_PITCHES, clamp: bool = False, name: str = "reach",
              keep_heading: bool = False) -> Phase:
        """Send the hand to a world point; ``keep_heading``: roll a hand pointing down so that what it holds
        keeps the heading (relative to the base) it had when it was taken."""
        def phase():
            point = point_fn()
            if isinstance(point, str):
                return point
            point = np.asarray(point, dtype=float)
            self.memory.tcp = point
            roll = 0.0
            if keep_heading and self.memory.grip_yaw is not None:
                roll = body.keep_heading_roll(self.memory.grip_yaw, body.arm_yaw(body.to_base(self.pose(), point)))
            return reach(self.dev.arm, self.pose(), point, pitches, clamp, name, roll)
        return phase

    def stow(self) -> Phase:
        def phase():
            if self.arm_stowed():
                return None
            self.memory.tcp = None
            return stow(self.dev.arm)
        return phase

    def arm_stowed(self) -> bool:
        try:
            return body.stowed(self.dev.arm.state().joints)
        except Exception:  # no joint state yet: stow to be sure
            return False

    def hand(self, closed: bool) -> Phase:
        return lambda: self.dev.arm.set_hand(closed)

    def wait(self, seconds: float, name: str = "settle") -> Phase:
        return lambda: Wait(seconds, name, self.dev.clock)

    def drive(self, pose_fn: Callable[[], tuple[float, float, float] | str | None], name: str = "drive") -> Phase:
        def phase():
            pose = pose_fn()
            if pose is None or isinstance(pose, str):
                return pose
            return self.go_to(pose, name)
        return phase

    def go_to(self, pose: Sequence[float], name: str = "drive") -> GoalHandle:
        return DriveGoal(self.dev.base, self.where, self.path_to(pose[:2]), pose[2], name, free=self.free_pose)

    def face(self, point_fn: Callable[[], np.ndarray | None], name: str) -> Phase:
        """Turn the base in place towards a point."""
        def phase():
            point = point_fn()
            if point is None:
                return None
            x, y, _ = self.pose()
            return DriveGoal(self.dev.base, self.where, [], math.atan2(point[1] - y, point[0] - x), name, free=self.free_pose)
        return phase

    # -------------------------------------------------------------- places
    def obstacles(self) -> list[Rect]:
        out = self.poses.map.obstacles()
        person = self.poses.person()
        if person is not None:
            out.append(person.rect)
        return out

    def path_to(self, goal: Sequence[float]) -> list[tuple[float, float]]:
        """Waypoints round the furniture and the person (a real base bumps into them).

        The planner lets a robot that starts (or ends) within its clearance of an obstacle ignore it;
        here such an obstacle is shrunk instead, so that the way still goes round it, closer in.
        """
        x, y, _ = self.pose()
        goal = (float(goal[0]), float(goal[1]))
        room = self.poses.map.room or Rect(x, y, 50.0, 50.0)
        obstacles = []
        for o in self.obstacles():
            near = min(o.distance(x, y), o.distance(*goal))
            if near < CLEARANCE + 0.01:
                k = CLEARANCE + 0.02 - near
                o = Rect(o.cx, o.cy, max(o.hx - k, 0.01), max(o.hy - k, 0.01), o.yaw)
            obstacles.append(o)
        return plan_path((x, y), goal, obstacles, room)

    def reachable(self, point, pitches, pose: Sequence[float] | None = None) -> bool:
        pose = self.pose() if pose is None else pose
        joints, _ = body.solve_reach(self.dev.arm, body.to_base(pose, point), pitches)
        return joints is not None

    def free_pose(self, x: float, y: float, yaw: float) -> bool:
        return footprint_free(x, y, yaw, self.obstacles(), self.poses.map.room)

    def pose_to_reach(self, point, pitches, max_move: float = STEP_CLOSER) -> tuple[float, float, float] | None:
        self._note_stall()
        def allowed(x: float, y: float, a: float) -> bool:
            return self.free_pose(x, y, a) and not self._stalled_at(x, y) and self.reachable(point, pitches, (x, y, a))
        return nearest_stance(point, self.pose(), allowed, max_move)

    def step_to(self, pose: Sequence[float], name: str = "step closer") -> GoalHandle:
        """Drive to a stance the hand works from; one whose drive stalls the wheels is not chosen again in this run:
        the served robot's grasp off the floor drove to the same stance ten times, its wheels stalled against the
        same thing each time, until the retries ran out (served bring seed 5, put-away seed 2)."""
        goal = self.go_to(pose, name)
        self.memory.stepping = (tuple(float(v) for v in pose), goal)
        return goal

    def _note_stall(self) -> None:
        stepping = self.memory.stepping
        if stepping is None or not stepping[1].status.done:
            return
        self.memory.stepping = None
        if stepping[1].status is GoalStatus.FAILED and "stall" in stepping[1].reason:
            self.memory.stalled.append(stepping[0])

    def _stalled_at(self, x: float, y: float) -> bool:
        return any(math.hypot(x - sx, y - sy) < STALLED_NEAR for sx, sy, _ in self.memory.stalled)

    def towards(self, point) -> np.ndarray:
        return body.towards(self.pose(), point)

    def lowest_grip(self) -> float:
        return SHOULDER[2] + self.dev.arm.limits.workspace_min_z + GRIP_CLEARANCE

    def item_extent(self, item: str, on: str | None = None) -> tuple[np.ndarray, float, float] | str:
        """An item's centre, the height of what it rests on, and its own height (from where perception puts it; over
        ``on``, where the plan believes it lies, where it was perceived there: :meth:`Poses.item`)."""
        c = self.poses.item(item, on)
        if c is None:
            return f"no pose for {item}: it is not perceived"
        under = self.poses.map.support_under(float(c[0]), float(c[1]), float(c[2]))
        bottom = under[1] if under is not None else 0.0
        return c, bottom, float(np.clip(2 * (c[2] - bottom), 0.01, 0.4))

    def grasp_point(self, item: str, front: bool, on: str | None = None) -> np.ndarray | str:
        """Where the hand closes on an item (lying on ``on``, where given): mid-height from the front, near its top
        from above (as the simulator's)."""
        ext = self.item_extent(item, on)
        if isinstance(ext, str):
            return ext
        c, bottom, h = ext
        z = bottom + min(h / 2, 0.08) if front else bottom + h - min(0.04, h / 2)
        return np.array([c[0], c[1], max(float(z), self.lowest_grip())])

    def held(self) -> str | None:
        seen = self.poses.held_by_robot()
        if seen is not False:
            return seen
        if self.memory.held is not None and self.dev.arm.state().holds_nothing:
            return None  # perception gives no atoms (vision checks): the arm's word, its fingers open or closed on nothing
        return self.memory.held

    def spots(self, item: str, surface: str, pose: Sequence[float] | None = None) -> list[tuple[float, float, float]]:
        """Where on a surface or in a container an item may go, clear of the other items: x, y, the height there."""
        lm = self.poses.landmark(surface)
        x0, y0, yaw0 = self.pose() if pose is None else pose
        if surface == "floor":
            ahead = body.to_world((x0, y0, yaw0), (SHOULDER[0] + 0.45, 0.0, 0.0))
            zones = [(Rect(float(ahead[0]), float(ahead[1]), 0.25, 0.3, yaw0), 0.0)]
        elif lm is None:
            return []
        else:
            zones = [(z.rect, z.z) for z in lm.place_zones()]
        others = self.poses.others(item)
        out = []
        for rect, z in zones:
            for u in np.linspace(-0.9, 0.9, 7):
                for v in np.linspace(-0.9, 0.9, 5):
                    x, y = rect.to_world(u * rect.hx, v * rect.hy)
                    if any(math.hypot(o[0] - x, o[1] - y) < SPOT_CLEARANCE and abs(o[2] - z) < 0.3 for o in others):
                        continue
                    out.append((x, y, z))
        return out

    def free_spot(self, item: str, surface: str, pitches, hold: float, pose=None) -> tuple[float, float, float] | None:
        """A free spot the hand reaches (from where the robot stands, or from ``pose``): straight ahead first;
        into a box, its middle."""
        lm = self.poses.landmark(surface)
        x0, y0, yaw0 = self.pose() if pose is None else pose
        c, s = math.cos(yaw0), math.sin(yaw0)
        best = None
        for x, y, z in self.spots(item, surface, pose):
            if not self.reachable(np.array([x, y, z + hold]), pitches, pose):
                continue
            lx, ly = c * (x - x0) + s * (y - y0), -s * (x - x0) + c * (y - y0)
            if lm is not None and lm.inner is not None:
                # into a box: its middle, where a thing clears the walls, a little towards the back
                cost = math.dist((x, y), lm.inner.centre) - 0.05 * lx
            else:
                cost = abs(ly) + 0.3 * abs(lx - 0.6)  # straight ahead, at a comfortable reach
            if best is None or cost < best[0]:
                best = (cost, (x, y, z))
        return None if best is None else best[1]

    def pose_to_place(self, item: str, surface: str, pitches, hold: float) -> tuple[float, float, float] | None:
        if surface == "floor":
            return None
        here, best, best_cost = self.pose(), None, math.inf
        for x, y, z in self.spots(item, surface):
            pose = self.pose_to_reach(np.array([x, y, z + hold]), pitches)
            if pose is not None and stance_cost(pose, here) < best_cost:
                best, best_cost = pose, stance_cost(pose, here)
        return best


# ------------------------------------------------------------------ starting a skill


def start_skill(robot: Robot, name: str, action: str, args: Sequence[str]) -> PhasedGoal:
    """The goal that carries out one grounded lab action (it fails at once on an unknown action or arity)."""
    sig = SIGNATURES.get(action)
    if sig is None:
        return PhasedGoal(name, [lambda: f"the lab has no action '{action}' (actions: {', '.join(SIGNATURES)})"])
    if len(args) != len(sig):
        return PhasedGoal(name, [lambda: f"{action} takes {len(sig)} arguments ({', '.join(sig)}), got {len(args)}"])
    return PhasedGoal(name, _BUILDERS[action](robot, dict(zip(sig, args))))


# ------------------------------------------------------------------ egocentric


def _approach(r: Robot, a: dict) -> list[Phase]:
    dst = a["to"]
    if not r.poses.known(dst):
        return [lambda: f"approach: no landmark '{dst}' in the map"]

    state: dict = {}

    def pose():
        if dst == "person":
            return r.poses.person_approach() or "approach: no idea where the person is"
        if dst == "floor":
            x, y, _ = r.pose()
            on_floor = [(n, r.poses.item(n)) for n in r.poses.items_on("floor")]
            on_floor = [(n, p) for n, p in on_floor if p is not None]
            if not on_floor:
                return None  # nothing on the floor: nowhere to go
            # the item the search found, else the nearest: a hammer read on the floor by the table, 0.8 m off, drew
            # the approach there while the spray bottle the search had found lay 3 m away (bring 9820)
            sought = [(n, p) for n, p in on_floor if n == r.memory.sought]
            near = state["item"] = r.memory.floor_item = min(sought or on_floor, key=lambda np_: math.dist(np_[1][:2], (x, y)))[0]
            point = r.grasp_point(near, front=False)
            if isinstance(point, str):
                return point
            return r.pose_to_reach(point, TOP_PITCHES, max_move=math.inf) or f"approach: no stance reaches {near} on the floor"
        return r.poses.landmark(dst).approach or f"approach: the map gives no place to stand at {dst}"

    def look():
        # at the floor, the item gone to (the check that follows looks for it lying within reach), else the landmark
        item = state.get("item")
        return r.poses.item(item) if item is not None else r.poses.look_point(dst)

    return [r.stow(), r.head_to(0.0, NEUTRAL_TILT), r.drive(pose, f"drive to {dst}"), r.look_at(look)]


def _turn(r: Robot, a: dict) -> list[Phase]:
    target = a["l"]
    if not r.poses.known(target):
        return [lambda: f"turn: no landmark '{target}' in the map"]

    def point():
        return r.poses.look_point(target)
    return [r.face(point, f"turn to {target}"), r.look_at(point)]


def _look_at_item(r: Robot, x: str, where: str, predicate: str) -> list[Phase]:
    def point():
        # the robot looks where the item is, if it is there; else at the surface or container
        if r.poses.holds(Atom(predicate, (x, where))) is not False:
            p = r.poses.item(x)
            if p is not None:
                return p
        return r.poses.look_point(where)
    return [r.look_at(point)]


def _look_down(r: Robot, a: dict) -> list[Phase]:
    return _look_at_item(r, a["x"], a["s"], "on")


def _look_in(r: Robot, a: dict) -> list[Phase]:
    return _look_at_item(r, a["x"], a["c"], "inside")


def _localize(r: Robot, a: dict) -> list[Phase]:
    state: dict = {}

    def where():
        x, y, _ = r.pose()
        r.poses.see_person((x, y))  # in range: where they are now; else where they were last seen
        place = r.poses.person()
        if place is None:
            return None
        state["point"] = np.array([place.pose[0], place.pose[1], 1.3])
        return state["point"]

    def known():
        return None if state.get("point") is not None else "localize: no idea where the person is"
    return [r.face(where, "face the person"), r.do(known), r.look_at(lambda: state["point"])]


def _raise_arm(r: Robot, a: dict) -> list[Phase]:
    def hand():
        return r.poses.person_hand()

    def round_to_front():
        # their hand held out not seen: the robot is behind or beside them, by the way they face where the hand
        # hanging at their side says it, else by that hand too being out of sight (it faces their back). It goes
        # round to their front, where the hand held out is. Seen from behind, the robot had raised its arm at their
        # back and searched for the hand until the task failed (bring 9822).
        x, y, _ = r.pose()
        poses = r.poses
        poses.see_person((x, y))
        place = poses.person()
        if place is None or poses.person_hand_seen():
            return None
        poses.face_away_from((x, y))
        px, py, facing = poses.person().pose
        if math.cos(math.atan2(y - py, x - px) - facing) >= IN_FRONT_COS:
            return None
        pose = poses.person_approach()
        return r.go_to(pose, "round to the person's front") if pose is not None else None

    def target():
        h = hand()
        if h is None:
            return "raise-arm: no pose for the person's hand"
        return h - 0.08 * r.towards(h)

    def closer():
        # the approach stood off from where the person was seen, and a person read 25 cm off left their hand beyond
        # the arm's reach: the clamped reach stopped short of it, ten times over. Step closer as a grasp does.
        t = target()
        if isinstance(t, str) or r.reachable(t, FRONT_PITCHES):
            return None
        pose = r.pose_to_reach(t, FRONT_PITCHES)
        return r.step_to(pose, "step closer to the hand") if pose is not None else None
    return [round_to_front, r.look_at(hand), closer, r.reach(target, FRONT_PITCHES, clamp=True, name="raise arm")]


def _lower_arm(r: Robot, a: dict) -> list[Phase]:
    return [r.stow()]


# ------------------------------------------------------------------ supply


def _pick(r: Robot, item: str, where: str) -> list[Phase]:
    """grasp and lift: reach the object where it is seen, close the hand, lift, retract, stow."""
    front = where == "shelf"  # a board above leaves no room for a grasp from the top
    pitches = FRONT_PITCHES if front else TOP_PITCHES
    state: dict = {}

    def check():
        held = r.held()
        if held:
            return f"the hand is not free: it holds {held}"
        if r.poses.holds(Atom("holding", ("person", item))):
            return f"{item} is in the person's hand"
        if r.poses.seen(item) is False:
            return f"{item} is not in view"
        grip = r.grasp_point(item, front, on=where)
        if isinstance(grip, str):
            return grip
        state["read"] = grip
        if not front:
            grip = _below_misses(r, item, grip, where)
        state["grip"] = grip
        ext = r.item_extent(item, where)
        state["hold"] = float(grip[2] - ext[1]) if not isinstance(ext, str) else 0.04
        return None

    def adjust():
        state["stance"] = r.pose()
        if r.reachable(state["grip"], pitches):
            return square() if front else None
        # off the floor it goes to the item however far, as the approach to the floor does: the floor is close
        # where the robot stands in the open, not only where the item lies within a step (a spray bottle dropped by
        # the shelf, 3 m off, was read beside the person, out of view: ten grasps failed out of reach, bring 9820)
        pose = r.pose_to_reach(state["grip"], pitches, max_move=math.inf if where == "floor" else STEP_CLOSER)
        if pose is None:
            return f"{item} is out of the arm's reach"
        state["far"] = math.dist(pose[:2], state["stance"][:2]) > STEP_CLOSER
        return r.step_to(pose)

    def step_back():
        # the domain's grasp moves no base: the plan's next step starts where this one did (a grasp off the floor
        # that stepped closer left the robot no longer by the person, or no longer facing the toolbox)
        x, y, yaw = state["stance"]
        if state.get("far"):
            return None  # the next step from the floor starts where the item was
        now = r.pose()
        if math.hypot(now[0] - x, now[1] - y) < 0.02 and abs(math.atan2(math.sin(now[2] - yaw), math.cos(now[2] - yaw))) < 0.02:
            return None
        return r.go_to((x, y, yaw), "step back")

    def square():
        # a hand from the front turns what it takes when it points down later, about its own cross axis: with the
        # arm straight ahead that axis is the base's, along the shelf, so a tool lying along it stays level
        x, y, yaw = r.pose()
        grip = state["grip"]
        for _ in range(3):
            sx, sy, _ = body.to_world((x, y, yaw), SHOULDER)
            yaw = math.atan2(grip[1] - sy, grip[0] - sx)
        turn = abs(math.atan2(math.sin(yaw - r.pose()[2]), math.cos(yaw - r.pose()[2])))
        if turn < 0.05 or not r.free_pose(x, y, yaw) or not r.reachable(grip, pitches, (x, y, yaw)):
            return None
        return DriveGoal(r.dev.base, r.where, [], yaw, "square up", free=r.free_pose)

    def pre():
        grip = state["grip"]
        return grip - 0.1 * r.towards(grip) if front else grip + np.array([0, 0, 0.1])

    def took():
        if not front and r.dev.arm.state().holds_nothing:  # the fingers met nothing where the item was read
            r.memory.missed.setdefault(item, []).append(np.array(state["grip"], dtype=float))
            if _probes_spent(r, item, state["read"], where):
                r.poses.perception.felt_empty(item, state["read"])
        else:
            r.memory.missed.pop(item, None)
            if r.memory.floor_item == item:
                r.memory.floor_item = None  # taken up: a later search for the floor is for something else
        r.memory.held, r.memory.hold_height = item, state["hold"]
        r.memory.grip_yaw = body.arm_yaw(body.to_base(r.pose(), state["grip"]))
        r.memory.grip_front = front

    def lifted():
        grip = state["grip"]
        return grip + np.array([0, 0, 0.04]) - 0.15 * r.towards(grip) if front else grip + np.array([0, 0, 0.12])

    return [r.do(check), adjust, r.hand(False), r.reach(pre, pitches, clamp=True, name="pre-grasp"),
            r.reach(lambda: state["grip"], pitches, name=f"reach {item}"), r.hand(True), r.do(took),
            r.reach(lifted, (*pitches, *TOP_PITCHES), clamp=True, name="lift"), _retract(r), r.stow(), step_back]


def _below_misses(r: Robot, item: str, grip: np.ndarray, where: str | None = None) -> np.ndarray:
    """A top grasp aimed where earlier ones at the item closed on nothing goes MISS_LOWER lower for each (never below
    the lowest grip or the item's bottom): the top of a thing seen from above reads high (a spray bottle standing
    on the floor read 4 cm tall, and its grasp, aimed 8 cm above it, closed on air ten times on the same reading).
    Once at that lowest, the miss was across, and each grasp after aims MISS_PROBE off the reading, nearer the robot
    first (MISS_PROBES): an item cut off by the picture's bottom edge shows only its far part, and a screwdriver on
    the floor read 5.5 cm beyond its middle had ten grasps close on air at the same lowest aim (put-away 9810)."""
    misses, lowest, at_lowest = _misses_at(r, item, grip, where)
    if not misses:
        return grip
    z = min(float(grip[2]), min(float(m[2]) for m in misses) - MISS_LOWER)
    if z > lowest:
        return np.array([grip[0], grip[1], z])
    if at_lowest == 0:
        return np.array([grip[0], grip[1], lowest])
    along, across = MISS_PROBES[(at_lowest - 1) % len(MISS_PROBES)]
    ahead = r.towards(grip)
    side = np.array([-ahead[1], ahead[0], 0.0])
    shift = MISS_PROBE * (along * ahead + across * side)
    return np.array([grip[0] + shift[0], grip[1] + shift[1], lowest])


def _misses_at(r: Robot, item: str, read: np.ndarray, where: str | None) -> tuple[list[np.ndarray], float, int]:
    """The top grasps at ``item`` that closed on nothing within MISS_SAME of the reading ``read``, the lowest aim
    there (the arm's lowest grip, or MISS_ABOVE_BOTTOM above the item's bottom), and how many of them aimed that low."""
    misses = [m for m in r.memory.missed.get(item, ()) if math.hypot(*(m[:2] - read[:2])) <= MISS_SAME]
    ext = r.item_extent(item, where)
    bottom = ext[1] if not isinstance(ext, str) else 0.0
    lowest = max(r.lowest_grip(), bottom + MISS_ABOVE_BOTTOM)
    return misses, lowest, sum(float(m[2]) <= lowest + 1e-3 for m in misses)


def _probes_spent(r: Robot, item: str, read: np.ndarray, where: str | None) -> bool:
    """Whether every grasp :func:`_below_misses` has for the reading ``read`` closed on nothing (at the lowest aim, and
    each of MISS_PROBES round it): the hand says the item is not there. A search that took something by the shelf
    for the screwdriver dropped by the toolbox had ten grasps close on air there, the false reading seen anew at
    every check (put-away 9839); told, the visual stream stops seeing the item there, and the search goes on."""
    return _misses_at(r, item, read, where)[2] > len(MISS_PROBES)


def _retract(r: Robot) -> Phase:
    """Pull the hand back over the robot at carrying height, so stowing sweeps nothing off a table."""
    def point():
        tcp = r.memory.tcp
        z = max(float(tcp[2]), 0.9) if tcp is not None else 0.9
        return body.to_world(r.pose(), (0.3, SHOULDER[1], z))
    return r.reach(point, TOP_PITCHES, clamp=True, name="retract")


def _grasp(r: Robot, a: dict) -> list[Phase]:
    return _pick(r, a["x"], a["s"])


def _lift(r: Robot, a: dict) -> list[Phase]:
    return _pick(r, a["x"], a["c"])


def _put(r: Robot, item: str, where: str, kind: str) -> list[Phase]:
    """place and dispose: carry the held object over a free spot, lower it, let go, retreat, stow."""
    front = where == "shelf"
    pitches = FRONT_PITCHES if front else TOP_PITCHES
    state: dict = {}

    def check():
        if r.held() != item:
            return f"the robot does not hold {item}"
        if where != "floor" and r.poses.landmark(where) is None:
            return f"no surface or container '{where}' in the map"
        state["hold"] = r.memory.hold_height
        return None

    def adjust():
        if r.free_spot(item, where, pitches, state["hold"]) is not None:
            return None
        pose = r.pose_to_place(item, where, pitches, state["hold"])
        return None if pose is None else r.step_to(pose)  # None: the spot check says why

    def choose():
        spot = r.free_spot(item, where, pitches, state["hold"])
        if spot is None:
            return f"no free spot on {where} within reach"
        x, y, z = spot
        lm = r.poses.landmark(where)
        if kind == "dispose" and lm is not None and r.poses.holds(Atom("clear", (where,))) is False:
            z = lm.height  # the lid is shut: it lands on top of it
        state["spot"] = np.array([x, y, z])
        return None

    # a thing taken from the front hangs tilted from a hand pointing down (how much, its unseen heading says):
    # it is let go higher, so that it drops in rather than being pushed into the surface
    drop = 0.01 + (TILT_DROP if r.memory.grip_front and not front else 0.0)

    def above():
        return state["spot"] + np.array([0, 0, state["hold"] + drop + 0.08])

    def low():
        return state["spot"] + np.array([0, 0, state["hold"] + drop])

    def let_go():
        r.memory.held = None

    keep = not front  # a hand pointing down turns what it holds back to the heading it was taken at: long tools fit boxes
    return [r.do(check), adjust, r.do(choose), r.reach(above, pitches, name=f"over {where}", keep_heading=keep),
            r.reach(low, pitches, name="lower", keep_heading=keep),
            r.hand(False), r.do(let_go), r.wait(r.settle_s), r.reach(above, pitches, clamp=True, name="retreat"), r.stow()]


def _place(r: Robot, a: dict) -> list[Phase]:
    return _put(r, a["x"], a["s"], "place")


def _dispose(r: Robot, a: dict) -> list[Phase]:
    return _put(r, a["x"], a["c"], "dispose")


def _hand_over(r: Robot, a: dict) -> list[Phase]:
    item = a["x"]

    def give():
        if r.held() != item:
            return f"the robot does not hold {item}"
        return None

    def let_go():
        r.memory.held = None

    def back():
        tcp = r.memory.tcp
        if tcp is None:
            return "hand-over: the hand's position is not known"
        return tcp - 0.12 * r.towards(tcp)

    return [r.do(give), r.hand(False), r.do(let_go), r.wait(r.settle_s), r.reach(back, FRONT_PITCHES, clamp=True, name="withdraw")]


def _swing(r: Robot, thing: str, opening: bool) -> list[Phase]:
    """open, close and push: the hand goes to the lid's (or door's) edge and carries it round its hinge, then stows."""
    lm = r.poses.landmark(thing)
    if lm is None or not lm.openable:
        return [lambda: f"{thing} has nothing to open or close"]
    is_door = thing == "door" or lm.inner is None
    pitches = FRONT_PITCHES if is_door else TOP_PITCHES
    full = DOOR_OPEN if is_door else LID_OPEN
    hx, hy = lm.half
    rect = lm.rect

    def edge(angle: float) -> np.ndarray:
        if is_door:  # hinge at local (-hx, 0); the handle 1.6 half-widths out, at 1 m
            lx, ly = -hx + 1.6 * hx * math.cos(angle) + 0.05 * math.sin(angle), 1.6 * hx * math.sin(angle) - 0.05 * math.cos(angle)
            x, y = rect.to_world(lx, ly)
            return np.array([x, y, 1.0])
        length = 2 * hy - 0.03  # hinge along the back edge, at the top; the handle at the front
        ly = hy - length * math.cos(angle) + 0.05 * math.sin(angle)
        z = lm.height + length * math.sin(angle) + 0.05 * math.cos(angle)
        x, y = rect.to_world(0.0, ly)
        return np.array([x, y, z])

    def check():
        held = r.held()
        return f"the hand is not free: it holds {held}" if held else None

    start, end = (0.0, full) if opening else (full, 0.0)
    want = Atom("clear", (thing,))

    def swing():
        # a lid that swung by itself while the hand held its edge (an emulated lid) needs no carrying round
        if r.poses.holds(want) is opening:
            return None
        arc = [r.reach(lambda ang=start + (end - start) * k / 4: edge(ang), pitches, clamp=True, name=f"swing the {thing}")
               for k in range(1, 5)]
        return PhasedGoal(f"swing the {thing}", arc)

    return [r.do(check), r.hand(False), r.reach(lambda: edge(start), pitches, clamp=True, name=f"hand to the {thing}"),
            r.wait(r.edge_dwell_s, f"hold the {thing}'s edge"), swing, r.stow()]


def _open(r: Robot, a: dict) -> list[Phase]:
    return _swing(r, a["c"], True)


def _close(r: Robot, a: dict) -> list[Phase]:
    return _swing(r, a["c"], False)


def _push(r: Robot, a: dict) -> list[Phase]:
    return _swing(r, a["d"], True)


_BUILDERS: dict[str, Callable[[Robot, dict], list[Phase]]] = {
    "approach": _approach, "turn": _turn, "look-down": _look_down, "look-in": _look_in, "localize": _localize,
    "raise-arm": _raise_arm, "lower-arm": _lower_arm, "grasp": _grasp, "lift": _lift, "place": _place,
    "dispose": _dispose, "hand-over": _hand_over, "open": _open, "close": _close, "push": _push,
}
