"""The lab built in pybullet from a layout: bodies, who holds what, and moving things about.

Furniture, the person and the robot are static bodies moved kinematically; items are
dynamic. Physics only runs while a released or dropped item settles (``settle``), and
items at rest are pinned to their rest pose after each physics burst, so the scene never
creeps. An item in a hand is attached with a fixed constraint to the hand link and is also
re-posed whenever its holder moves.
"""

from __future__ import annotations

import dataclasses
import math
from collections.abc import Iterable

import numpy as np

from vexm_bt.atoms import Atom
from vexm_bt.sim import props, quiet_fds
from vexm_bt.sim.bullet import bullet_client
from vexm_bt.sim.bullet import pybullet as p
from vexm_bt.sim.geometry import Rect, quat_yaw, yaw_quat
from vexm_bt.sim.layout import Layout, Prop, make_layout, person_yaw
from vexm_bt.sim.robot import CAMERA, FINGER_CLOSED, FINGER_HOLD, FINGERS, HAND, SHOULDER, RobotBody, solve_arm
from vexm_bt.sim.shapes import box, build_articulated, build_body

TIME_STEP = 1.0 / 240.0
SETTLE_SPEED = 0.02  # m/s and rad/s under which an item counts as at rest
MAX_SETTLE_TIME = 3.0  # s: something still rolling after this is pinned where it is
LINK_SHIFT = 24  # pybullet's segmentation packs (link + 1) above bit 24
FLOOR_SINK = 0.06  # m: an item's box this far under the floor has fallen into it (settle lifts it out; a fall sinks 1-3 cm)
REACH_QUERY = 0.3  # m: beyond this an item's surface counts as out of reach (surface_distance)


@dataclasses.dataclass
class Hold:
    """An item in a hand: the holder, its hand link, the item's pose in the hand's frame."""

    holder: str  # "robot" | "person"
    body: int
    link: int
    rel_pos: tuple
    rel_orn: tuple
    constraint: int


def connect():
    """A headless pybullet client of its own (several scenes can live side by side)."""
    with quiet_fds():
        pb = bullet_client.BulletClient(connection_mode=p.DIRECT)
    pb.setGravity(0, 0, -9.81)
    pb.setTimeStep(TIME_STEP)
    return pb


class Scene:
    """A built lab: bodies by name, holds, the sim clock and a version that changes when anything moves."""

    def __init__(self, layout: Layout):
        self.layout = layout
        self.pb = connect()
        self.version = 0
        self.time = 0.0
        self.holds: dict[str, Hold] = {}
        self._probe: int | None = None  # a point-sized collision shape for surface_distance
        self.unsettled: set[str] = set()
        self.rest: dict[str, tuple] = {}
        self._released_at: dict[str, float] = {}
        self._segments: dict[tuple[int, int | None], str] = {}
        self.tickers: list = []  # called with dt on every advance: devices that integrate velocities
        self._build()

    # -------------------------------------------------------------- building
    def _name(self, name: str, body: int, links: Iterable[int | None] = (None,)) -> None:
        for link in links:
            self._segments[(body, link)] = name

    def _build(self) -> None:
        pb, lay = self.pb, self.layout
        w, d = lay.room["size"]
        h, c = lay.room["wall_height"], lay.room["colours"]
        self.floor = build_body(pb, [box((w / 2 + 0.1, d / 2 + 0.1, 0.01), (0, 0, -0.01), c["floor"])], (0, 0, 0))
        pb.changeDynamics(self.floor, -1, lateralFriction=0.9, rollingFriction=0.002, spinningFriction=0.002)
        lay.props["floor"].body = self.floor
        self._name("floor", self.floor)
        door = lay.props["door"]
        dw = door.spec.half[0]
        left, right = door.x - dw - 0.05, door.x + dw + 0.05
        t = 0.05
        walls = [box((w / 2 + t, t, h / 2), (0, d / 2 + t, h / 2), c["walls"]),
                 box((t, d / 2 + t, h / 2), (w / 2 + t, 0, h / 2), c["walls"]),
                 box((t, d / 2 + t, h / 2), (-w / 2 - t, 0, h / 2), c["walls"]),
                 box(((left + w / 2) / 2, t, h / 2), ((left - w / 2) / 2, -d / 2 - t, h / 2), c["walls"]),
                 box(((w / 2 - right) / 2, t, h / 2), ((right + w / 2) / 2, -d / 2 - t, h / 2), c["walls"]),
                 box(((right - left) / 2, t, (h - 2.1) / 2), (door.x, -d / 2 - t, 2.1 + (h - 2.1) / 2), c["walls"])]
        self.walls = build_body(pb, walls, (0, 0, 0))
        self._name("wall", self.walls)

        for name, prop in lay.props.items():
            if name == "floor":
                continue
            pos, orn = (prop.x, prop.y, 0.0), yaw_quat(prop.yaw)
            if prop.spec.links:
                prop.body = build_articulated(pb, prop.spec.base, prop.spec.links, pos, orn)
            else:
                prop.body = build_body(pb, prop.spec.base, pos, orn)
            pb.changeDynamics(prop.body, -1, lateralFriction=0.9)
            if name == "person":
                for link in range(-1, len(prop.spec.links)):
                    pb.setCollisionFilterGroupMask(prop.body, link, 0, 0)  # a ghost, like the robot
                others = [k for k in range(len(prop.spec.links)) if k not in (props.PERSON_HAND_LINK, props.PERSON_LEFT_HAND_LINK)]
                self._name("person", prop.body, [-1, *others])
                self._name("hand", prop.body, [props.PERSON_HAND_LINK])
                self._name("lefthand", prop.body, [props.PERSON_LEFT_HAND_LINK])
                self._pose_person_arms()
            else:
                self._name(name, prop.body)
        for name in lay.open:
            self.set_opening(name, 1.0)

        self.items: dict[str, int] = {}
        self.classes: dict[str, str] = {}
        self.plans = {plan.name: plan for plan in [*lay.items.values(), *lay.distractors]}
        for plan in self.plans.values():
            body = build_body(pb, plan.parts, (plan.x, plan.y, plan.z), yaw_quat(plan.yaw), mass=plan.mass)
            pb.changeDynamics(body, -1, lateralFriction=0.9, rollingFriction=0.003, spinningFriction=0.003,
                              linearDamping=0.2, angularDamping=0.5)
            self.items[plan.name] = body
            self.classes[plan.name] = plan.cls
            self._name(plan.name, body)
            self.rest[plan.name] = ((plan.x, plan.y, plan.z), yaw_quat(plan.yaw))

        self.robot = RobotBody(pb, *lay.robot)
        hand_links = (HAND, *FINGERS)
        self._name("robot", self.robot.body, [-1, *[k for k in range(CAMERA + 1) if k not in hand_links]])
        self._name("robothand", self.robot.body, hand_links)

        for plan in lay.items.values():
            if plan.where in ("robot", "person"):
                self.put_in_hand(plan.name, plan.where)
        if lay.arm_to_hand:
            self.reach_person_hand()
        if lay.look_at:
            pts = [self.centre(n) for n in lay.look_at if self.centre(n) is not None]
            if pts:
                self.robot.set_head(*self.robot.head_angles_to(np.mean(pts, axis=0)))
        self.sync()

    def _pose_person_arms(self) -> None:
        body = self.layout.props["person"].body
        for side, first in (("l", 0), ("r", 3)):
            shoulder, elbow = props.PERSON_ARMS[side]
            self.pb.resetJointState(body, first, shoulder)
            self.pb.resetJointState(body, first + 1, elbow)

    def put_in_hand(self, item: str, holder: str) -> None:
        """Move an item into the robot's or the person's hand (its centre at the grip) and attach it."""
        lo, hi = self.aabb(item)
        pos, orn = self.pb.getBasePositionAndOrientation(self.items[item])
        grip = self.robot.tcp() if holder == "robot" else self.person_hand()
        self.detach(item)
        self.pb.resetBasePositionAndOrientation(self.items[item], (np.array(pos) + grip - (lo + hi) / 2).tolist(), orn)
        if holder == "robot":
            self.robot.set_fingers(FINGER_HOLD)
        self.attach(item, holder)

    def reach_person_hand(self, short: float = 0.08) -> float:
        """Put the robot's hand just short of the person's hand; returns the distance left."""
        target = self.person_hand()
        away = self.robot.to_world(SHOULDER) - target
        away[2] = 0.0
        away /= max(float(np.linalg.norm(away)), 1e-9)
        sol = solve_arm(self.robot.to_base(target + short * away), math.pi / 2, clamp=True)
        self.robot.set_arm(sol.joints)
        self.sync()
        return float(np.linalg.norm(self.robot.tcp() - target))

    # -------------------------------------------------------------- queries
    def prop(self, name: str) -> Prop | None:
        return self.layout.props.get(name)

    @property
    def person(self) -> Prop:
        return self.layout.props["person"]

    def name_at(self, body: int, link: int) -> str | None:
        """The language name of a segmentation hit (None for things the language has no name for)."""
        return self._segments.get((body, link), self._segments.get((body, None)))

    def decode(self, seg: np.ndarray) -> np.ndarray:
        """Body and link arrays from pybullet's packed segmentation buffer."""
        seg = seg.astype(np.int64)
        valid = seg >= 0
        body = np.where(valid, seg & ((1 << LINK_SHIFT) - 1), -1)
        link = np.where(valid, (seg >> LINK_SHIFT) - 1, -2)
        return np.stack([body, link])

    def names(self) -> list[str]:
        return sorted(set(self._segments.values()))

    def surface_distance(self, item: str, point) -> float:
        """How far a world point lies from an item's surface (negative inside it), up to REACH_QUERY."""
        if self._probe is None:
            self._probe = self.pb.createCollisionShape(p.GEOM_SPHERE, radius=1e-3)
        hits = self.pb.getClosestPoints(bodyA=self.items[item], bodyB=-1, distance=REACH_QUERY, collisionShapeB=self._probe,
                                        collisionShapePositionB=tuple(float(v) for v in point))
        return min((float(h[8]) + 1e-3 for h in hits), default=math.inf)

    def aabb(self, name: str) -> tuple[np.ndarray, np.ndarray]:
        """World bounding box of an item, prop or effector."""
        if name in self.items:
            lo, hi = self.pb.getAABB(self.items[name])
            return np.array(lo), np.array(hi)
        keys = [k for k, v in self._segments.items() if v == name]
        if not keys:
            raise KeyError(name)
        los, his = [], []
        for body, link in keys:
            links = [link] if link is not None else range(-1, self.pb.getNumJoints(body))
            for k in links:
                lo, hi = self.pb.getAABB(body, k)
                los.append(lo)
                his.append(hi)
        return np.min(los, axis=0), np.max(his, axis=0)

    def centre(self, name: str) -> np.ndarray | None:
        if name == "robot":
            return np.array([self.robot.x, self.robot.y, 0.6])
        if name == "robothand":
            return self.robot.tcp()
        if name == "hand":
            return self.person_hand()
        if name in self.items or name in self.layout.props:
            if name == "floor":
                return None
            lo, hi = self.aabb(name)
            return (lo + hi) / 2
        return None

    def footprint(self, name: str) -> Rect:
        """The floor footprint of anything: a prop's rectangle, an item's bounding box."""
        if name in self.layout.props and name != "person":
            return self.layout.props[name].rect
        if name == "person":
            return self.person.rect
        if name == "robot":
            return self.robot.footprint()
        lo, hi = self.aabb(name)
        return Rect((lo[0] + hi[0]) / 2, (lo[1] + hi[1]) / 2, (hi[0] - lo[0]) / 2, (hi[1] - lo[1]) / 2, 0.0)

    def item_pose(self, name: str) -> tuple[np.ndarray, tuple]:
        pos, orn = self.pb.getBasePositionAndOrientation(self.items[name])
        return np.array(pos), orn

    def person_hand(self) -> np.ndarray:
        """Centre of the person's right hand."""
        state = self.pb.getLinkState(self.person.body, props.PERSON_HAND_LINK, computeForwardKinematics=True)
        rot = np.array(self.pb.getMatrixFromQuaternion(state[5])).reshape(3, 3)
        return np.array(state[4]) + rot @ np.array([0.0, 0.0, -0.05])

    def holder_of(self, item: str) -> str | None:
        hold = self.holds.get(item)
        return hold.holder if hold else None

    def held_by(self, holder: str) -> str | None:
        return next((k for k, v in self.holds.items() if v.holder == holder), None)

    def opening(self, name: str) -> float:
        """How far a lid or door is open: 0 closed, 1 fully open."""
        prop = self.layout.props[name]
        angle = self.pb.getJointState(prop.body, prop.spec.joint)[0]
        return angle / prop.spec.open_angle

    # -------------------------------------------------------------- changes
    def touch(self) -> None:
        """Note that something moved: cached frames and truths are stale."""
        self.version += 1

    def set_opening(self, name: str, fraction: float) -> None:
        prop = self.layout.props[name]
        self.pb.resetJointState(prop.body, prop.spec.joint, float(np.clip(fraction, 0, 1)) * prop.spec.open_angle)
        self.touch()

    def set_person(self, x: float, y: float, facing: float) -> None:
        person = self.person
        person.x, person.y, person.yaw = x, y, person_yaw(facing)
        self.pb.resetBasePositionAndOrientation(person.body, (x, y, 0.0), yaw_quat(person.yaw))
        self.sync()

    def _hand_of(self, holder: str) -> tuple[int, int]:
        if holder == "robot":
            return self.robot.body, HAND
        return self.person.body, props.PERSON_HAND_LINK

    def attach(self, item: str, holder: str) -> None:
        """Fix an item to a hand where it is now."""
        self.detach(item)
        body, link = self._hand_of(holder)
        state = self.pb.getLinkState(body, link, computeForwardKinematics=True)
        ipos, iorn = self.pb.getBasePositionAndOrientation(self.items[item])
        inv_pos, inv_orn = self.pb.invertTransform(state[4], state[5])
        rel_pos, rel_orn = self.pb.multiplyTransforms(inv_pos, inv_orn, ipos, iorn)
        cid = self.pb.createConstraint(body, link, self.items[item], -1, p.JOINT_FIXED, (0, 0, 0), rel_pos, (0, 0, 0), rel_orn)
        self.pb.changeConstraint(cid, maxForce=200)
        self.holds[item] = Hold(holder, body, link, rel_pos, rel_orn, cid)
        self.unsettled.discard(item)
        self.rest.pop(item, None)
        self.touch()

    def detach(self, item: str) -> None:
        hold = self.holds.pop(item, None)
        if hold:
            self.pb.removeConstraint(hold.constraint)
            self.touch()

    def sync(self) -> None:
        """Carry held items along with their hands after a kinematic move."""
        for item, hold in self.holds.items():
            state = self.pb.getLinkState(hold.body, hold.link, computeForwardKinematics=True)
            pos, orn = self.pb.multiplyTransforms(state[4], state[5], hold.rel_pos, hold.rel_orn)
            self.pb.resetBasePositionAndOrientation(self.items[item], pos, orn)
            self.pb.resetBaseVelocity(self.items[item], (0, 0, 0), (0, 0, 0))
        self.touch()

    def release(self, item: str) -> None:
        """Let go of an item where it is; physics takes it from there."""
        self.detach(item)
        self.pb.resetBaseVelocity(self.items[item], (0, 0, 0), (0, 0, 0))
        self.unsettled.add(item)
        self._released_at[item] = self.time
        self.rest.pop(item, None)

    def put(self, item: str, x: float, y: float, z: float, yaw: float | None = None) -> None:
        """Set an item down upright at (x, y) with its bottom at height z, then let it settle."""
        self.detach(item)
        body = self.items[item]
        _, orn = self.pb.getBasePositionAndOrientation(body)
        yaw = quat_yaw(orn) if yaw is None else yaw
        # an item's origin is the bottom of its resting pose
        self.pb.resetBasePositionAndOrientation(body, (x, y, z + 0.002), yaw_quat(yaw))
        self.release(item)

    def drop(self, item: str, x: float, y: float, height: float = 0.12, rng: np.random.Generator | None = None) -> None:
        """Let an item fall from a little above (x, y), tumbling: where it lands is physics' business. Where it
        slips from the robot's closed hand, the fingers close the rest of the way (the Jaco's keep their grip
        current on, and nothing stops them now)."""
        if self.held_by("robot") == item and self.robot.fingers() > FINGER_CLOSED / 2:
            self.robot.set_fingers(FINGER_CLOSED)
        self.detach(item)
        body = self.items[item]
        rng = rng or np.random.default_rng(0)
        tilt = p.getQuaternionFromEuler((rng.uniform(-1.2, 1.2), rng.uniform(-1.2, 1.2), rng.uniform(-math.pi, math.pi)))
        self.pb.resetBasePositionAndOrientation(body, (x, y, height), tilt)
        lo, _ = self.pb.getAABB(body)
        self.pb.resetBasePositionAndOrientation(body, (x, y, height + max(0.0, 0.01 - lo[2])), tilt)
        self.release(item)

    def advance(self, dt: float) -> None:
        """Let ``dt`` seconds of simulated time pass: velocity-driven devices move, dropped items settle."""
        for tick in self.tickers:
            tick(dt)
        ran = self.settle(int(round(dt / TIME_STEP))) if self.unsettled else 0
        self.time += max(0.0, dt - ran * TIME_STEP)

    def settle(self, max_steps: int = 96) -> int:
        """Run physics while items are settling, at most ``max_steps``; returns the steps run."""
        if not self.unsettled:
            return 0
        quiet: dict[str, int] = {}
        ran = 0
        while ran < max_steps and self.unsettled:
            self.pb.stepSimulation()
            ran += 1
            self.time += TIME_STEP
            for item in list(self.unsettled):
                body = self.items[item]
                lin, ang = self.pb.getBaseVelocity(body)
                self._out_of_the_floor(body, *self.pb.getBasePositionAndOrientation(body))
                resting = max(map(abs, lin)) < SETTLE_SPEED and max(map(abs, ang)) < SETTLE_SPEED * 5
                if resting or self.time - self._released_at.get(item, self.time) > MAX_SETTLE_TIME:
                    quiet[item] = quiet.get(item, 0) + 1
                    if quiet[item] >= 12 or not resting:
                        self.unsettled.discard(item)
                        self.rest[item] = self.pb.getBasePositionAndOrientation(body)
                else:
                    quiet[item] = 0
        self._pin()
        self.touch()
        return ran

    def _out_of_the_floor(self, body: int, pos, orn) -> None:
        """An item falling through the floor is put back on it: one through it whole upright over where it went
        through; one partly under it lifted out. A hammer held off its middle, let go over the toolbox with its far
        end swung down through the toolbox's bottom and the floor, came to rest standing in them, 11 cm under the
        floor, where no camera saw it (put-away 9846 in the robot world)."""
        lo, hi = self.pb.getAABB(body)
        if hi[2] < 0.0:
            self.pb.resetBasePositionAndOrientation(body, (pos[0], pos[1], 0.05), (0, 0, 0, 1))
        elif lo[2] < -FLOOR_SINK:
            self.pb.resetBasePositionAndOrientation(body, (pos[0], pos[1], pos[2] - lo[2] + 0.005), orn)
        else:
            return
        self.pb.resetBaseVelocity(body, (0, 0, 0), (0, 0, 0))

    def _pin(self) -> None:
        # what rests stays put: physics bursts for one item must not nudge the others
        for item, (pos, orn) in self.rest.items():
            if item not in self.holds and item not in self.unsettled:
                self.pb.resetBasePositionAndOrientation(self.items[item], pos, orn)
                self.pb.resetBaseVelocity(self.items[item], (0, 0, 0), (0, 0, 0))

    def close(self) -> None:
        try:
            self.pb.disconnect()
        except p.error:
            pass


def build_scene(seed: int, init_atoms: Iterable[Atom] | None = None, description: dict | None = None) -> Scene:
    """The lab for ``seed``, arranged to match a problem's initial atoms when they are given."""
    return Scene(make_layout(seed, init_atoms, description))
