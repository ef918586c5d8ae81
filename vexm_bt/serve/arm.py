"""The Jaco bridge of ``vexm sim serve``: kinova-ros goals run on the simulated arm and hand.

The rosbridge emulator (:class:`~vexm_bt.emulate.rosbridge_server.KinovaRosbridgeEmulator`)
hands goals to :class:`ArmBridge` from its thread; the main loop runs them, a slice per step:

* joint angles (degrees, Jaco's convention) through :meth:`SimArm.move_joints
  <vexm_bt.sim.drivers.SimArm.move_joints>` (its limits; joints interpolated together at the
  arm's top joint speed); a new joint or pose goal preempts the one running;
* a tool pose (metres in the arm's base frame, the shoulder; the hand's pointing direction from
  the orientation sets the first pitch tried) through :meth:`SimArm.solve`;
* finger positions (encoder units, 6000 = the sim hand closed) at the hand's speed.

The hand acts as the sim world's grasp does: closing within :data:`vexm_bt.sim.lab.GRASP_REACH` of an item's
grasp point (mid-height from the front, near the top from above, :meth:`Lab.grasp_point
<vexm_bt.sim.lab.Lab.grasp_point>`) attaches the item, and the fingers stop on it. Opening lets
go: into the person's hand when it is within reach and free, else the item falls where it is.
An open hand resting :data:`LID_DWELL` s at the edge of a lid or door (where the sim world's
open, close and push put it) swings it the other way. ``in/stop`` halts the arm until
``in/start``; goals sent meanwhile abort.
"""

from __future__ import annotations

import math
import threading
from collections.abc import Callable

import numpy as np

from vexm_bt.atoms import Atom
from vexm_bt.drivers.goals import GoalStatus
from vexm_bt.emulate.actionlib import ABORTED, PREEMPTED, SUCCEEDED
from vexm_bt.sim import robot as rb
from vexm_bt.sim.actions import _link_frame
from vexm_bt.sim.drivers import FRONT_PITCHES, TOP_PITCHES, to_jaco
from vexm_bt.sim.lab import SIDEWAYS
from vexm_bt.sim.truth import HANDS_CLOSE

UNITS_PER_RAD = 6000.0 / rb.FINGER_CLOSED  # kinova finger encoder units per sim finger radian
MAX_UNITS = 6800.0
HOLD = rb.FINGER_HOLD  # where the fingers stop on a held item (as SimArm.set_hand)
HAND_OVER_REACH = 1.6 * HANDS_CLOSE  # m from the person's hand, as the sim world's hand-over
LID_REACH, LID_DWELL, LID_RATE = 0.06, 0.3, 1.0  # m, s, share of the full swing per second
SLIP_LIFT = 0.05  # m a slipping item is lifted (or the base moves) before it falls
MISS_BEARINGS = (math.radians(15), math.radians(60))


class _Goal:
    def __init__(self, kind: str, gid: str, done: Callable[[int, str, dict], None], handle=None, target: float = 0.0):
        self.kind, self.gid, self.done, self.handle, self.target = kind, gid, done, handle, target


def _deg(goal: dict, key: str, n: int) -> list[float]:
    values = goal[key]
    return [float(values[f"{key[:-1] if key != 'angles' else 'joint'}{i}"]) for i in range(1, n + 1)]


def _pitch(orientation: dict | None) -> float | None:
    """The hand's pitch from straight up for a tool orientation quaternion (its z axis is the hand's)."""
    if not orientation:
        return None
    x, y, z, w = (float(orientation.get(k, 0.0)) for k in "xyzw")
    n = math.sqrt(x * x + y * y + z * z + w * w)
    if n < 1e-9:
        return None
    x, y, z, w = x / n, y / n, z / n, w / n
    zz = 1 - 2 * (x * x + y * y)  # the world z component of the rotated z axis
    return math.acos(max(-1.0, min(1.0, zz)))


class ArmBridge:
    """A :class:`~vexm_bt.emulate.rosbridge_server.KinovaBackend` over the simulated arm and hand."""

    def __init__(self, lab, faults):
        self.lab, self.faults = lab, faults
        self.scene, self.arm = lab.scene, lab.rig.arm
        self._lock = threading.Lock()
        self._inbox: list[tuple] = []
        self.stopped = False
        self.motion: _Goal | None = None
        self.hand: _Goal | None = None
        self.swing: tuple[str, float] | None = None  # (lid or door, target opening)
        self.slip: dict | None = None  # a grasp_slip waiting for the lift
        self._dwell: dict[str, float] = {}
        self._armed: dict[str, bool] = {}
        self._state = self._read_state()
        self._published = self.scene.version
        self._edges: tuple[int, dict[str, float]] = (-1, {})  # scene version, hand to each lid's edge

    # ------------------------------------------------------------ server thread (KinovaBackend)

    def start_goal(self, kind: str, gid: str, goal: dict, done) -> None:
        with self._lock:
            self._inbox.append(("goal", kind, gid, goal, done))

    def cancel_goal(self, kind: str, gid: str) -> None:
        with self._lock:
            self._inbox.append(("cancel", kind, gid))

    def call(self, name: str) -> dict:
        with self._lock:
            self._inbox.append((name,))
        return {"stop": {"stop_result": "Arm stopped"}, "start": {"start_result": "Arm started"}}.get(name, {})

    def joint_state(self) -> tuple[list[float], list[float]]:
        with self._lock:
            joints, fingers, _ = self._state
        return list(joints), list(fingers)

    def tool_pose(self) -> dict:
        with self._lock:
            return self._state[2]

    # ------------------------------------------------------------ main loop

    def step(self, dt: float) -> None:
        with self._lock:
            inbox, self._inbox = self._inbox, []
        for message in inbox:
            self._take(message)
        moved = False
        if self.motion is not None:
            finished = self.motion.handle.step(dt)
            moved = True
            if finished:
                goal, self.motion = self.motion, None
                joints, _, pose = self._read_state()
                result = {"angles": {f"joint{i + 1}": q for i, q in enumerate(joints)}} if goal.kind == "joints" else \
                    {"pose": {"header": {"seq": 0, "stamp": {"secs": 0, "nsecs": 0}, "frame_id": ""}, "pose": pose}}
                goal.done(SUCCEEDED, "", result)
        moved |= self._fingers(dt)
        if moved:
            self.scene.sync()
        self._slip_check()
        self._lids(dt)

    def publish(self) -> None:
        if self._published == self.scene.version:
            return  # nothing moved since
        self._published = self.scene.version
        state = self._read_state()
        with self._lock:
            self._state = state

    # ------------------------------------------------------------ goals

    def _take(self, message: tuple) -> None:
        what = message[0]
        if what == "stop":
            self.stopped = True
            for goal in (self.motion, self.hand):
                if goal is not None:
                    goal.done(PREEMPTED, "arm stopped (in/stop)", {})
            self.motion = self.hand = None
        elif what == "start":
            self.stopped = False
        elif what == "cancel":
            _, kind, gid = message
            if self.motion is not None and self.motion.gid == gid:
                self.motion = None
            if self.hand is not None and self.hand.gid == gid:
                self.hand = None
        else:
            _, kind, gid, goal, done = message
            if self.stopped:
                done(ABORTED, "the arm is stopped: call in/start first", {})
                return
            try:
                self._begin(kind, gid, goal, done)
            except (KeyError, TypeError, ValueError) as exc:
                done(ABORTED, f"bad {kind} goal: {exc!r}", {})

    def _begin(self, kind: str, gid: str, goal: dict, done) -> None:
        if kind == "fingers":
            units = np.clip(_deg(goal, "fingers", 3), 0.0, MAX_UNITS)
            if self.hand is not None:
                self.hand.done(PREEMPTED, "preempted by a newer finger goal", {})
            self.hand = _Goal(kind, gid, done, target=float(np.mean(units)) / UNITS_PER_RAD)
            return
        if kind == "joints":
            handle = self.arm.move_joints(tuple(math.radians(q) for q in _deg(goal, "angles", 6)))
        else:
            pose = goal["pose"]["pose"]
            p = pose["position"]
            target = np.array([float(p["x"]), float(p["y"]), float(p["z"])]) + np.array(rb.SHOULDER)
            want = _pitch(pose.get("orientation"))
            pitches = sorted(set(TOP_PITCHES + FRONT_PITCHES), key=lambda a: abs(a - want)) if want is not None else TOP_PITCHES
            joints, why = self.arm.solve(target, pitches)
            if joints is None:
                done(ABORTED, why, {})
                return
            handle = self.arm.move_joints(to_jaco(joints))
        if handle.status is GoalStatus.FAILED:
            done(ABORTED, handle.reason, {})
            return
        if self.motion is not None:
            self.motion.done(PREEMPTED, "preempted by a newer arm goal", {})
        self.motion = _Goal(kind, gid, done, handle)

    def _fingers(self, dt: float) -> bool:
        """Move the fingers a slice towards the goal; grasp and let go. True when they moved."""
        if self.hand is None:
            return False
        body = self.scene.robot
        now, target = body.fingers(), self.hand.target
        held = self.scene.held_by("robot")
        goal = min(target, HOLD) if held and target >= HOLD else target
        step = self.arm.hand_speed * dt
        new = goal if abs(goal - now) <= step else now + math.copysign(step, goal - now)
        if new > now and held is None and new >= HOLD > now - 1e-9:  # the fingers meet what is between them
            item = self.lab.graspable()
            if item is not None:
                self._grasp(item)
                new = goal = min(target, HOLD)
        if new < now and held is not None and new < HOLD - 0.02:
            self._let_go(held)
        body.set_fingers(new)
        self.scene.touch()
        if abs(new - goal) < 1e-9:
            hand, self.hand = self.hand, None
            units = new * UNITS_PER_RAD
            hand.done(SUCCEEDED, "", {"fingers": {f"finger{i}": units for i in (1, 2, 3)}})
        return True

    # ------------------------------------------------------------ the hand on things

    def _grasp(self, item: str) -> None:
        self.scene.attach(item, "robot")
        kind = self.faults.draw("grasp", ("robot", "robothand", item, "here"))
        if kind == "grasp_slip":
            body = self.scene.robot
            self.slip = {"item": item, "z": float(body.tcp()[2]), "at": (body.x, body.y)}

    def _slip_check(self) -> None:
        slip = self.slip
        if slip is None:
            return
        item, body = slip["item"], self.scene.robot
        if self.scene.holder_of(item) != "robot":
            self.slip = None  # let go before it slipped
            return
        if body.tcp()[2] - slip["z"] >= SLIP_LIFT or math.dist(slip["at"], (body.x, body.y)) >= SLIP_LIFT:
            self.slip = None
            self.faults.drop_beside_robot("grasp_slip", f"lift {item}", item, SIDEWAYS)  # the fingers close on nothing

    def _let_go(self, item: str) -> None:
        scene = self.scene
        hand = scene.person_hand()
        if scene.held_by("person") is None and float(np.linalg.norm(scene.robot.tcp() - hand)) <= HAND_OVER_REACH:
            scene.put_in_hand(item, "person")
            if self.faults.draw("hand-over", ("robot", "robothand", item, "person", "hand")) == "grasp_slip":
                self._person_drops(item)
            return
        if self.faults.draw("place", ("robot", "robothand", item, "here")) == "place_miss":
            self.faults.drop_beside_robot("place_miss", f"place {item}", item, MISS_BEARINGS, let_go=True)
            return
        scene.release(item)

    def _person_drops(self, item: str) -> None:
        lab, waited = self.lab, [0.0]
        before: set[Atom] = set()

        def effect(dt: float) -> bool:
            waited[0] += dt
            if waited[0] < 0.5:
                return False
            if lab.scene.holder_of(item) != "person":
                return True  # taken back already
            before.update(self.faults.snapshot())
            hand = lab.scene.person_hand()
            x, y = hand[0] + lab.rng.uniform(-0.1, 0.1), hand[1] + lab.rng.uniform(-0.1, 0.1)
            lab.scene.drop(item, float(x), float(y), height=0.3, rng=lab.rng)
            self.faults.when_settled("grasp_slip", f"hand-over {item}", before, item=item)
            return True
        self.faults.run(effect)

    def _lids(self, dt: float) -> None:
        scene = self.scene
        if self.swing is not None:
            name, target = self.swing
            now = scene.opening(name)
            nxt = now + math.copysign(min(abs(target - now), LID_RATE * dt), target - now)
            scene.set_opening(name, nxt)
            if abs(nxt - target) < 1e-6:
                self.swing = None
            return
        if scene.held_by("robot") or scene.robot.fingers() > 0.3 * rb.FINGER_CLOSED:
            self._dwell.clear()
            return
        if self._edges[0] != scene.version:
            tcp = scene.robot.tcp()
            self._edges = (scene.version, {name: (float(np.linalg.norm(tcp - self._edge(name))), self._off_the_swing(name, tcp))
                                           for name, prop in scene.layout.props.items() if prop.spec.joint is not None})
        for name, (d, off) in self._edges[1].items():
            if off:
                self._armed[name] = True
            if d > LID_REACH or not self._armed.get(name, True):
                self._dwell[name] = 0.0
                continue
            self._dwell[name] = self._dwell.get(name, 0.0) + dt
            if self._dwell[name] >= LID_DWELL:
                self._dwell[name], self._armed[name] = 0.0, False
                self._toggle(name)

    def _off_the_swing(self, name: str, tcp: np.ndarray) -> bool:
        """Whether the hand has left the circle the lid's (or door's) edge swings on, by LID_REACH + 0.1 m: only then may
        it take the edge again. A hand carrying the lid round its hinge (as on a real robot) stays on that circle and
        came to rest at the edge it had just swung open, which toggled it shut again."""
        prop = self.scene.layout.props[name]
        hinge, _ = _link_frame(self.scene, prop.body, prop.spec.joint)
        radius = float(np.linalg.norm(self._edge(name) - hinge))
        return float(np.linalg.norm(tcp - hinge)) > radius + LID_REACH + 0.1

    def _edge(self, name: str) -> np.ndarray:
        """Where the hand takes a lid or door: as the sim world's open, close and push do."""
        prop = self.scene.layout.props[name]
        pos, rot = _link_frame(self.scene, prop.body, prop.spec.joint)
        if name == "door":
            return pos + rot @ np.array([prop.spec.half[0] * 1.6, -0.05, 1.0])
        return pos + rot @ np.array([0.0, -2 * prop.spec.half[1] + 0.03, 0.05])

    def _toggle(self, name: str) -> None:
        scene = self.scene
        target = 0.0 if scene.opening(name) > 0.5 else 1.0
        action = ("push" if name == "door" else "open") if target else "close"
        if self.faults.draw(action, ("robot", "robothand", name)) == "lid_stuck":
            was = scene.opening(name)
            scene.set_opening(name, target)
            before = self.faults.snapshot()  # what the nominal swing would have left
            scene.set_opening(name, was)
            self.faults.record("lid_stuck", f"{action} {name}", before)
            return
        self.swing = (name, target)

    # ------------------------------------------------------------ state for the topics

    def _read_state(self) -> tuple[list[float], list[float], dict]:
        body = self.scene.robot
        joints = [math.degrees(q) for q in to_jaco(body.arm())]
        fingers = [body.fingers() * UNITS_PER_RAD] * 3
        pos, orn = self.scene.pb.getLinkState(body.body, rb.HAND, computeForwardKinematics=True)[4:6]
        tcp = body.to_base(body.tcp()) - np.array(rb.SHOULDER)
        base_inv = self.scene.pb.invertTransform((0, 0, 0), (0.0, 0.0, math.sin(body.yaw / 2), math.cos(body.yaw / 2)))
        _, rel = self.scene.pb.multiplyTransforms(*base_inv, pos, orn)
        pose = {"position": {"x": float(tcp[0]), "y": float(tcp[1]), "z": float(tcp[2])},
                "orientation": dict(zip("xyzw", map(float, rel)))}
        return joints, fingers, pose

