"""What the lab's actions work with: the scene, its truth, the robot's devices, memory, and phase sequencing.

An action is a list of *phases*, each a function called when it is reached (so targets are
computed from the scene as it is then). A phase returns a goal handle to poll, None when
it finished at once, or a string: the reason the action fails. :class:`ActionGoal` runs
them, one driver poll per tick.
"""

from __future__ import annotations

import dataclasses
import math
from collections.abc import Callable, Iterable

import numpy as np

from vexm_bt.atoms import Atom
from vexm_bt.drivers.goals import GoalHandle, Phase, instant_phase
from vexm_bt.drivers.goals import PhasedGoal as ActionGoal  # noqa: F401  (the lab actions' name for it)
from vexm_bt.records import FaultRecord
from vexm_bt.robot.head import seen_over_walls
from vexm_bt.robot.stances import STEP_CLOSER, footprint_free, nearest_stance
from vexm_bt.sim import robot as rb
from vexm_bt.sim.drivers import TOP_PITCHES, SimRig
from vexm_bt.sim.faults import fault_record
from vexm_bt.sim.geometry import Rect, quat_yaw, rect_overlap, wrap
from vexm_bt.sim.layout import Prop
from vexm_bt.sim.nav import plan_path
from vexm_bt.sim.scene import Scene
from vexm_bt.sim.shapes import parts_extent
from vexm_bt.sim.truth import FLOOR_REACH, Truth

GRASP_REACH = 0.05  # m: closing fingers take an item whose grasp point is this near the hand's (the grasp checks it)
GRIP_SURFACE = 0.015  # m: or an item whose surface is this near the hand's grasp point, between its fingers
SIDEWAYS = (math.radians(70), math.radians(150))  # bearings off the heading where a slipped object lands
GRIP_CLEARANCE = 0.003  # m: how far above the arm's workspace floor the grasp point stays
LANDING_SLACK = 0.2  # m: what a dropped thing may tumble or roll from its spot and still be picked up


class Timed(GoalHandle):
    """A change of the world itself (a lid swinging, the person walking), a slice per poll."""

    def __init__(self, name: str, lab: Lab, step: Callable[[float], bool], max_polls: int = 60):
        super().__init__(name)
        self.lab, self.step, self.polls, self.max_polls = lab, step, 0, max_polls

    def _poll(self) -> None:
        dt = self.lab.rig.base.poll_dt
        done = self.step(dt)
        self.lab.scene.sync()
        self.lab.scene.advance(dt)
        self.polls += 1
        if done or self.polls >= self.max_polls:
            self.succeed()


@dataclasses.dataclass
class Lab:
    """The scene, its ground truth, the robot's devices and what the robot remembers."""

    scene: Scene
    truth: Truth
    rig: SimRig
    rng: np.random.Generator  # where dropped things go
    report: Callable[[FaultRecord], None]  # where fault records go (the world's list)
    person_seen: tuple[float, float, float] = (0.0, 0.0, 0.0)  # where the robot last saw the person: x, y, prop yaw

    def __post_init__(self) -> None:
        p = self.scene.person
        self.person_seen = (p.x, p.y, p.yaw)
        self.rig.arm.between_fingers = self.graspable  # closing fingers stop on it

    def graspable(self) -> str | None:
        """What closing fingers take: the free item whose grasp point (from above or the front) lies within
        GRASP_REACH of the robot's, the nearest; else the free item whose surface the hand's grasp point is within
        GRIP_SURFACE of, the deepest. The second is a long thing held off its middle: a hand closed in the head of a
        hammer lying on the floor, 13 cm from the middle of its box, took nothing (bring 9818 in the robot world,
        ten grasps)."""
        scene, tcp = self.scene, self.scene.robot.tcp()
        free = [item for item in scene.items if not scene.holder_of(item)]
        best, best_d = None, GRASP_REACH
        for item in free:
            for front in (False, True):
                d = float(np.linalg.norm(tcp - self.grasp_point(item, front)))
                if d <= best_d:
                    best, best_d = item, d
        if best is not None:
            return best
        best_d = GRIP_SURFACE
        for item in free:
            d = scene.surface_distance(item, tcp)
            if d <= best_d:
                best, best_d = item, d
        return best

    # -------------------------------------------------------------- phases
    do = staticmethod(instant_phase)

    def settle(self) -> Phase:
        return lambda: Timed("settling", self, lambda dt: not self.scene.unsettled, max_polls=12)

    def look_at(self, point_fn: Callable[[], np.ndarray | None]) -> Phase:
        def phase():
            point = point_fn()
            return None if point is None else self.rig.head.point_at(point)
        return phase

    def reach(self, point_fn: Callable[[], np.ndarray], pitches=TOP_PITCHES, clamp: bool = False, name: str = "reach") -> Phase:
        return lambda: self.rig.arm.move_world(point_fn(), pitches, clamp=clamp, name=name)

    def stow(self) -> Phase:
        return lambda: None if self.scene.robot.arm_stowed(1e-4) else self.rig.arm.stow()

    def hand(self, closed: bool) -> Phase:
        return lambda: self.rig.arm.set_hand(closed)

    def drive(self, pose_fn: Callable[[], tuple[float, float, float] | None], name: str = "drive") -> Phase:
        def phase():
            pose = pose_fn()
            if pose is None:
                return None
            x, y, yaw = pose
            return self.rig.base.go_to(self.path_to((x, y)), yaw, name)
        return phase

    # -------------------------------------------------------------- places
    def obstacles(self) -> list[Rect]:
        return [p.rect for n, p in self.scene.layout.props.items() if n not in ("floor", "door")]

    def path_to(self, goal: tuple[float, float]) -> list[tuple[float, float]]:
        r = self.scene.robot
        return plan_path((r.x, r.y), goal, self.obstacles(), self.scene.layout.room_rect)

    def remembered_person(self) -> Prop:
        x, y, yaw = self.person_seen
        return dataclasses.replace(self.scene.person, x=x, y=y, yaw=yaw)

    def target(self, name: str) -> Prop | None:
        """A landmark as the robot knows it (the person where it last saw them)."""
        if name == "person":
            return self.remembered_person()
        return self.scene.layout.props.get(name)

    def look_point(self, name: str) -> np.ndarray | None:
        prop = self.target(name)
        if name == "floor":
            return self.scene.robot.to_world((1.0, 0.0, 0.0))
        return None if prop is None else prop.look_point()

    def see_person(self) -> None:
        p = self.scene.person
        self.person_seen = (p.x, p.y, p.yaw)

    def grasp_point(self, item: str, front: bool) -> np.ndarray:
        """Where the hand closes on an item: mid-height from the front, near its top from above.

        The grasp point never goes below :meth:`lowest_grip`: a flat thing on the floor (a
        spanner is 1 cm thick) is pinched with the grasp point just above it, the fingertips,
        which reach past the grasp point, closing round it.
        """
        lo, hi = self.scene.aabb(item)
        h = hi[2] - lo[2]
        z = lo[2] + min(h / 2, 0.08) if front else hi[2] - min(0.04, h / 2)
        return np.array([(lo[0] + hi[0]) / 2, (lo[1] + hi[1]) / 2, max(float(z), self.lowest_grip())])

    def lowest_grip(self) -> float:
        """The lowest world height the arm may put its grasp point at: its workspace floor, and a little."""
        return rb.SHOULDER[2] + self.rig.arm.limits.workspace_min_z + GRIP_CLEARANCE

    def towards(self, point) -> np.ndarray:
        """Horizontal unit vector from the robot's shoulder to a point."""
        v = np.asarray(point, dtype=float) - self.scene.robot.to_world(rb.SHOULDER)
        v[2] = 0.0
        return v / max(float(np.linalg.norm(v)), 1e-9)

    def reachable(self, point, pitches, pose: tuple[float, float, float] | None = None) -> bool:
        """Whether the hand reaches a world point from the current pose (or from ``pose``)."""
        body = self.scene.robot
        if pose is None:
            local = body.to_base(point)
        else:
            c, s = math.cos(pose[2]), math.sin(pose[2])
            dx, dy = point[0] - pose[0], point[1] - pose[1]
            local = np.array([c * dx + s * dy, -s * dx + c * dy, point[2]])
        joints, _ = self.rig.arm.solve(local, pitches)
        return joints is not None

    def free_pose(self, x: float, y: float, yaw: float) -> bool:
        """Whether the robot can stand there: inside the room, clear of furniture and the person."""
        return footprint_free(x, y, yaw, [*self.obstacles(), self.scene.person.rect], self.scene.layout.room_rect)

    def pose_to_reach(self, point, pitches, max_move: float = STEP_CLOSER) -> tuple[float, float, float] | None:
        """The nearest stance, at most ``max_move`` away, from which the hand reaches ``point``, facing it
        (see :func:`vexm_bt.robot.stances.nearest_stance`)."""
        body = self.scene.robot

        def allowed(x: float, y: float, a: float) -> bool:
            return self.free_pose(x, y, a) and self.reachable(point, pitches, (x, y, a))
        return nearest_stance(point, (body.x, body.y, body.yaw), allowed, max_move)

    def can_pick_up(self, x: float, y: float, slack: float = 0.0) -> bool:
        """Whether a thing lying on the floor at (x, y) is one a grasp picks up from here (stepping closer if need be).

        ``slack`` keeps a margin for where a falling thing really comes to rest: the grasp
        must need that much less than a full step closer, and the floor must be that much
        nearer than what makes it "close" (:data:`~vexm_bt.sim.truth.FLOOR_REACH`).
        """
        body = self.scene.robot
        if math.dist((x, y), (body.x, body.y)) > FLOOR_REACH - slack:
            return False
        point = np.array([x, y, self.lowest_grip()])  # the lowest grasp point: anything resting there is as high or higher
        return self.reachable(point, TOP_PITCHES) or self.pose_to_reach(point, TOP_PITCHES, STEP_CLOSER - slack) is not None

    def floor_spot(self, around: tuple[float, float], radius: tuple[float, float], heading: float,
                   bearings: tuple[float, float], item: str) -> tuple[float, float]:
        """A random open spot on the floor near ``around``: where a dropped thing lands.

        The spot is one a robot could recover from: clear of furniture, not hidden behind
        any from where the robot stands, near enough that the floor is "close", and with
        room for the robot to stand and pick it up (with a margin for tumbling). Where no
        random spot is such, the nearest such spot on rings round the robot, any bearing;
        only where there is none at all, where the hand reaches without moving.
        """
        body = self.scene.robot
        room = self.scene.layout.room_rect.grown(-0.4)
        blocks = [*self.obstacles(), self.scene.person.rect]

        def recoverable(x: float, y: float, in_view: bool = True) -> bool:
            if not room.contains(x, y) or body.footprint().contains(x, y, 0.15):
                return False
            if any(o.contains(x, y, 0.25) or (in_view and o.intersects_segment((body.x, body.y), (x, y))) for o in blocks):
                return False
            return self.can_pick_up(x, y, LANDING_SLACK)

        for _ in range(80):
            r = self.rng.uniform(*radius)
            a = heading + self.rng.choice([-1, 1]) * self.rng.uniform(*bearings)
            x, y = around[0] + r * math.cos(a), around[1] + r * math.sin(a)
            if recoverable(x, y):
                return x, y
        mid = (bearings[0] + bearings[1]) / 2
        rings = [(r, heading + math.radians(b)) for b in range(-180, 180, 10) for r in np.linspace(*radius, 4)]
        rings.sort(key=lambda ra: min(abs(wrap(ra[1] - heading - mid)), abs(wrap(ra[1] - heading + mid))))  # the bearings asked for first
        for in_view in (True, False):
            for r, a in rings:
                x, y = around[0] + r * math.cos(a), around[1] + r * math.sin(a)
                if recoverable(x, y, in_view):
                    return x, y
        reach = body.to_world((rb.SHOULDER[0] + 0.35, rb.SHOULDER[1], 0.0))  # under the hand's reach, as it stands
        return float(reach[0]), float(reach[1])

    def free_spot(self, item: str, surface: str, pitches, hold_height: float,
                  pose: tuple[float, float, float] | None = None) -> tuple[float, float, float, float] | None:
        """A free, reachable place for ``item`` on a surface or in a container: x, y, the height there, yaw.

        Reachable from where the robot stands, or from ``pose``. In a container, a spot the camera sees over the
        walls comes first (:meth:`spot_seen`).
        """
        prop = self.scene.layout.props.get(surface)
        if prop is None:
            return None
        body = self.scene.robot
        x0, y0, yaw0 = pose if pose is not None else (body.x, body.y, body.yaw)
        c, s = math.cos(yaw0), math.sin(yaw0)
        candidates = []
        for x, y, z, yaw in self._open_spots(item, surface):
            if not self.reachable(np.array([x, y, z + hold_height]), pitches, pose):
                continue
            local = (c * (x - x0) + s * (y - y0), -s * (x - x0) + c * (y - y0))
            # straight ahead; into a box, towards its back, where the camera sees over the front wall
            depth = 0.3 * (-local[0] if prop.inner() is not None else abs(local[0] - 0.6))
            hidden = not self.spot_seen(item, surface, (x, y, z), (x0, y0, yaw0))
            candidates.append((hidden, abs(local[1]) + depth, x, y, z, yaw))
        if not candidates:
            return None
        return min(candidates)[2:]

    def spot_seen(self, item: str, surface: str, spot: tuple[float, float, float], pose: tuple[float, float, float]) -> bool:
        """Whether the camera of a robot at ``pose`` would see ``item`` put at ``spot``: on a surface always; in a
        container where the middle of its height shows over the walls. A dispose out of sight leaves its
        post-check blind (Inside read from pixels), so a drop where it can be seen is worth a step."""
        inner = self.scene.layout.props[surface].inner()
        if inner is None:
            return True
        middle = 0.5 * parts_extent(self.scene.plans[item].parts)[-1]
        return seen_over_walls(inner, pose, np.array([spot[0], spot[1], spot[2] + middle]))

    def pose_to_place(self, item: str, surface: str, pitches, hold_height: float,
                      max_move: float = STEP_CLOSER, seen: bool = False) -> tuple[float, float, float] | None:
        """The nearest stance, at most ``max_move`` away, from which :meth:`free_spot` finds a place for ``item``
        (with ``seen``, one the camera sees from there: :meth:`spot_seen`).

        A grasp may have stepped the base away from where the approach left it (to pick a
        thing up off the floor): the robot is still close to the surface, the hand may no
        longer reach it, so a place or dispose steps back in, as a grasp steps closer.
        """
        if surface == "floor":
            return None  # a spot on the floor is in front of the robot wherever it stands
        body = self.scene.robot
        best, best_cost = None, math.inf
        for x, y, z, _ in self._open_spots(item, surface):
            pose = self.pose_to_reach(np.array([x, y, z + hold_height]), pitches, max_move)
            if pose is None or (seen and not self.spot_seen(item, surface, (x, y, z), pose)):
                continue
            cost = math.hypot(pose[0] - body.x, pose[1] - body.y) + 0.2 * abs(wrap(pose[2] - body.yaw))
            if cost < best_cost:
                best, best_cost = pose, cost
        return best

    def _open_spots(self, item: str, surface: str) -> list[tuple[float, float, float, float]]:
        """Where on a surface or in a container ``item`` fits clear of other things: x, y, the height there, yaw."""
        scene = self.scene
        prop = scene.layout.props[surface]
        body = scene.robot
        if surface == "floor":
            ahead = body.to_world((rb.SHOULDER[0] + 0.45, 0.0, 0.0))
            zones = [(Rect(float(ahead[0]), float(ahead[1]), 0.25, 0.3, body.yaw), 0.0)]
        else:
            zones = [(z.rect, z.z) for z in prop.zones()]
        others = [scene.footprint(n).grown(0.02) for n in scene.items if n != item and not scene.holder_of(n)]
        plan = scene.plans[item]
        now = quat_yaw(scene.item_pose(item)[1])
        spots = []
        for rect, z in zones:
            for u in np.linspace(-0.9, 0.9, 7):
                for v in np.linspace(-0.9, 0.9, 5):
                    x, y = rect.to_world(u * rect.hx, v * rect.hy)
                    # keep the object's heading if it fits, else lay it along the zone
                    yaw = next((a for a in (now, rect.yaw, rect.yaw + math.pi / 2)
                                if rect.encloses(plan.footprint(x, y, a), 0.02)), None)
                    if yaw is None:
                        continue
                    fp = plan.footprint(x, y, yaw)
                    if any(rect_overlap(fp, o) for o in others):
                        continue
                    spots.append((x, y, z, yaw))
        return spots

    def hold_height(self, item: str, front: bool) -> float:
        """How far above the object's bottom the hand holds it, in its resting pose."""
        *_, z1 = parts_extent(self.scene.plans[item].parts)
        return min(z1 / 2, 0.08) if front else z1 - min(0.04, z1 / 2)

    # -------------------------------------------------------------- faults
    def snapshot(self) -> set[Atom]:
        return self.truth.atoms()

    def record(self, kind: str, step: str, before: Iterable[Atom]) -> None:
        self.report(fault_record(kind, step, before, self.snapshot()))

    def what_if(self, kind: str, step: str, nominal: Callable[[], Callable[[], None]]) -> Phase:
        """Record a fault against the nominal outcome: ``nominal()`` sets it up and returns an undo."""
        def phase():
            after = self.snapshot()
            undo = nominal()
            self.scene.sync()
            before = self.snapshot()
            undo()
            self.scene.sync()
            self.report(fault_record(kind, step, before, after))
        return phase

    def person_walks(self, step: str) -> list[Phase]:
        """The person_moved fault: they walk off to another of their places, one away from the robot."""
        scene, state = self.scene, {}

        def begin():
            state["before"] = self.snapshot()
            here = (scene.person.x, scene.person.y)
            body = scene.robot
            others = [p for p in scene.layout.person_places if math.dist(p[:2], here) > 0.5]
            away = [p for p in others if math.dist(p[:2], (body.x, body.y)) > 1.8] or others
            x, y, facing = max(away, key=lambda p: math.dist(p[:2], here))
            state["goal"] = (x, y, facing)

        def walk(dt: float) -> bool:
            x, y, facing = state["goal"]
            p = scene.person
            d = math.dist((p.x, p.y), (x, y))
            heading = math.atan2(y - p.y, x - p.x)
            if d <= 1.0 * dt:
                scene.set_person(x, y, facing)
                return True
            scene.set_person(p.x + dt * math.cos(heading), p.y + dt * math.sin(heading), heading)
            return False

        return [self.do(begin), lambda: Timed("person walks away", self, walk),
                self.do(lambda: self.record("person_moved", step, state["before"]))]

    def drop_near_robot(self, kind: str, step: str, item: str, bearings: tuple[float, float] = SIDEWAYS) -> list[Phase]:
        """A slip or miss: the item falls to the floor beside the robot, mostly out of view."""
        state = {}

        def begin():
            state["before"] = self.snapshot()
            body = self.scene.robot
            x, y = self.floor_spot((body.x, body.y), (0.55, 0.9), body.yaw, bearings, item)
            self.scene.drop(item, x, y, rng=self.rng)
        return [self.do(begin), self.settle(), self.do(lambda: self.record(kind, step, state["before"]))]
