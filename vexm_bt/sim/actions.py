"""The lab's actions as driver goals: what each grounded step physically does in the simulator.

Each action acts on the scene as it really is, not on what the plan believes: a grasp
closes on the object only where the camera sees it, a hand-over puts the object in the
person's hand only if the hands are close. Faults are applied after the nominal motion
(a slip, a miss) or instead of part of it (a short or turned base, a stuck lid), and each
records what it changed against the nominal outcome.
"""

from __future__ import annotations

import math
from collections.abc import Callable, Sequence

import numpy as np

from vexm_bt.atoms import Atom
from vexm_bt.robot.body import NEUTRAL_TILT
from vexm_bt.robot.skills import SIGNATURES  # the lab domain's parameter lists, shared with the robot's skills
from vexm_bt.sim import robot as rb
from vexm_bt.sim.drivers import FRONT_PITCHES, TOP_PITCHES
from vexm_bt.sim.geometry import wrap
from vexm_bt.sim.lab import GRASP_REACH, ActionGoal, Lab, Phase, Timed
from vexm_bt.sim.truth import CLOSE, HANDS_CLOSE

LOCALIZE_RANGE = 3.0  # m: the person detector's range


def start_action(lab: Lab, name: str, action: str, args: Sequence[str], fault: str | None = None) -> ActionGoal:
    """The goal that carries out one grounded lab action (it fails at once on an unknown action or arity)."""
    sig = SIGNATURES.get(action)
    if sig is None:
        return ActionGoal(name, [lambda: f"the lab has no action '{action}' (actions: {', '.join(SIGNATURES)})"])
    if len(args) != len(sig):
        return ActionGoal(name, [lambda: f"{action} takes {len(sig)} arguments ({', '.join(sig)}), got {len(args)}"])
    return ActionGoal(name, _BUILDERS[action](lab, name, dict(zip(sig, args)), fault))


# ------------------------------------------------------------------ egocentric


def _approach(lab: Lab, step: str, a: dict, fault: str | None) -> list[Phase]:
    dst = a["to"]
    if lab.target(dst) is None:
        return [lambda: f"approach: unknown landmark '{dst}'"]
    state: dict = {}

    def nominal_pose():
        if dst == "floor":
            body = lab.scene.robot
            on_floor = [n for n in lab.truth.items if lab.truth.holds(Atom("on", (n, "floor")))]
            if not on_floor:
                return None  # already on the floor: nowhere to go
            near = min(on_floor, key=lambda n: math.dist(lab.scene.centre(n)[:2], (body.x, body.y)))
            point = lab.grasp_point(near, front=False)
            return lab.pose_to_reach(point, TOP_PITCHES, max_move=math.inf)  # not just a step closer: it goes there
        return lab.target(dst).approach_pose()

    def pose():
        nominal = nominal_pose()
        state["nominal"] = nominal
        if nominal is None or fault not in ("base_short", "base_turned"):
            return nominal
        x, y, yaw = nominal
        if fault == "base_turned":
            turn = float(lab.rng.choice([-1, 1]) * lab.rng.uniform(math.radians(110), math.radians(150)))
            return x, y, wrap(yaw + turn)
        # stop short along the way in: far enough that the target is no longer close
        fp = lab.scene.footprint(dst)
        back = max(0.6, CLOSE + 0.2 - fp.distance(x, y))
        room = lab.scene.layout.room_rect.grown(-0.3)
        sx, sy = x - back * math.cos(yaw), y - back * math.sin(yaw)
        if not room.contains(sx, sy):
            sx, sy = float(np.clip(sx, -room.hx, room.hx)), float(np.clip(sy, -room.hy, room.hy))
        return sx, sy, yaw

    phases: list[Phase] = [lab.stow(), lambda: lab.rig.head.move_to(0.0, NEUTRAL_TILT), lab.drive(pose, f"drive to {dst}")]
    if fault != "base_turned":
        phases.append(lab.look_at(lambda: lab.look_point(dst)))
    if fault in ("base_short", "base_turned"):
        def nominal():
            body, head = lab.scene.robot, lab.scene.robot.head()
            saved = (body.x, body.y, body.yaw)
            if state["nominal"] is not None:
                body.set_pose(*state["nominal"])
                point = lab.look_point(dst)
                if point is not None:
                    body.set_head(*_clip_head(lab, body.head_angles_to(point)))

            def undo():
                body.set_pose(*saved)
                body.set_head(*head)
            return undo
        phases.append(lab.what_if(fault, step, nominal))
    if fault == "person_moved":
        phases += lab.person_walks(step)
    return phases


def _clip_head(lab: Lab, angles: tuple[float, float]) -> tuple[float, float]:
    lim = lab.rig.head.limits
    return float(np.clip(angles[0], lim.pan_min, lim.pan_max)), float(np.clip(angles[1], lim.tilt_min, lim.tilt_max))


def _face(lab: Lab, point_fn: Callable[[], np.ndarray | None], name: str) -> Phase:
    """Turn the base in place towards a point."""
    def phase():
        point = point_fn()
        if point is None:
            return None
        body = lab.scene.robot
        return lab.rig.base.go_to([], math.atan2(point[1] - body.y, point[0] - body.x), name)
    return phase


def _turn(lab: Lab, step: str, a: dict, fault: str | None) -> list[Phase]:
    target = a["l"]
    if lab.target(target) is None:
        return [lambda: f"turn: unknown landmark '{target}'"]
    def point():
        return lab.look_point(target)
    return [_face(lab, point, f"turn to {target}"), lab.look_at(point)]


def _look_down(lab: Lab, step: str, a: dict, fault: str | None) -> list[Phase]:
    x, s = a["x"], a["s"]

    def point():
        # the robot looks where it put or last saw x; if x is not there it sees the surface only
        if x in lab.scene.items and lab.truth.holds(Atom("on", (x, s))):
            return lab.scene.centre(x)
        return lab.look_point(s)
    return [lab.look_at(point)]


def _look_in(lab: Lab, step: str, a: dict, fault: str | None) -> list[Phase]:
    x, c = a["x"], a["c"]

    def point():
        if x in lab.scene.items and lab.truth.holds(Atom("inside", (x, c))):
            return lab.scene.centre(x)
        return lab.look_point(c)
    return [lab.look_at(point)]


def _localize(lab: Lab, step: str, a: dict, fault: str | None) -> list[Phase]:
    phases: list[Phase] = lab.person_walks(step) if fault == "person_moved" else []
    state: dict = {}

    def where():
        scene, body = lab.scene, lab.scene.robot
        p = scene.person
        if math.dist((p.x, p.y), (body.x, body.y)) <= LOCALIZE_RANGE:
            lab.see_person()
            state["point"] = np.array([p.x, p.y, 1.3])
        else:  # not around: look where they were
            seen = lab.remembered_person()
            state["point"] = np.array([seen.x, seen.y, 1.3])
        return state["point"]
    return [*phases, _face(lab, where, "face the person"), lab.look_at(lambda: state["point"])]


def _raise_arm(lab: Lab, step: str, a: dict, fault: str | None) -> list[Phase]:
    def target():
        hand = lab.scene.person_hand()
        return hand - 0.08 * lab.towards(hand)
    return [lab.look_at(lab.scene.person_hand), lab.reach(target, FRONT_PITCHES, clamp=True, name="raise arm")]


def _lower_arm(lab: Lab, step: str, a: dict, fault: str | None) -> list[Phase]:
    return [lab.stow()]


# ------------------------------------------------------------------ supply


def _pick(lab: Lab, step: str, item: str, where: str, fault: str | None) -> list[Phase]:
    """grasp and lift: reach the object where it is seen, close the hand, lift, stow."""
    scene = lab.scene
    if item not in scene.items:
        return [lambda: f"no object '{item}' in the lab"]
    front = where == "shelf"  # a board above leaves no room for a grasp from the top
    pitches = FRONT_PITCHES if front else TOP_PITCHES
    state: dict = {}

    def check():
        if scene.held_by("robot"):
            return f"the hand is not free: it holds {scene.held_by('robot')}"
        if scene.holder_of(item):
            return f"{item} is in the {scene.holder_of(item)}'s hand"
        if not lab.truth.holds(Atom("found", ("robot", item))):
            return f"{item} is not in view"
        state["grip"] = lab.grasp_point(item, front)
        return None

    def stance():
        if lab.reachable(state["grip"], pitches):
            return None
        return lab.pose_to_reach(state["grip"], pitches) or "unreachable"

    def adjust():
        pose = stance()
        if pose is None:
            return None
        if pose == "unreachable":
            return f"{item} is out of the arm's reach"
        body = scene.robot
        state["stance"] = (body.x, body.y, body.yaw)
        return lab.rig.base.go_to(lab.path_to(pose[:2]), pose[2], "step closer")

    def step_back():
        # the domain's grasp moves no base: the plan's next step starts where this one did (a grasp off the floor
        # that stepped closer left the robot no longer by the person, or no longer facing the toolbox, and the next
        # step's pre-check failed on it)
        if "stance" not in state:
            return None
        x, y, yaw = state["stance"]
        return lab.rig.base.go_to(lab.path_to((x, y)), yaw, "step back")

    def pre():
        grip = lab.grasp_point(item, front)
        state["grip"] = grip
        return grip - 0.1 * lab.towards(grip) if front else grip + np.array([0, 0, 0.1])

    def attach():
        if float(np.linalg.norm(scene.robot.tcp() - state["grip"])) > GRASP_REACH:
            return f"the hand did not get to {item}"
        scene.attach(item, "robot")
        return None

    def lifted():
        grip = state["grip"]
        return grip + np.array([0, 0, 0.04]) - 0.15 * lab.towards(grip) if front else grip + np.array([0, 0, 0.12])

    phases = [lab.do(check), adjust, lab.hand(False), lab.reach(pre, pitches, clamp=True, name="pre-grasp"),
              lab.reach(lambda: state["grip"], pitches, name=f"reach {item}"), lab.hand(True), lab.do(attach),
              lab.reach(lifted, (*pitches, *TOP_PITCHES), clamp=True, name="lift"), _retract(lab), lab.stow(), step_back]
    if fault == "grasp_slip":
        phases += lab.drop_near_robot("grasp_slip", step, item)
    return phases


def _retract(lab: Lab) -> Phase:
    """Pull the hand back over the robot at carrying height, so stowing sweeps nothing off a table."""
    def point():
        tcp = lab.scene.robot.tcp()
        return lab.scene.robot.to_world((0.3, rb.SHOULDER[1], max(float(tcp[2]), 0.9)))
    return lab.reach(point, TOP_PITCHES, clamp=True, name="retract")


def _grasp(lab: Lab, step: str, a: dict, fault: str | None) -> list[Phase]:
    return _pick(lab, step, a["x"], a["s"], fault)


def _lift(lab: Lab, step: str, a: dict, fault: str | None) -> list[Phase]:
    return _pick(lab, step, a["x"], a["c"], fault)


def _put(lab: Lab, step: str, item: str, where: str, fault: str | None, kind: str) -> list[Phase]:
    """place and dispose: carry the held object over a free spot, lower it, let go, stow."""
    scene = lab.scene
    front = where == "shelf"
    pitches = FRONT_PITCHES if front else TOP_PITCHES
    state: dict = {}

    def check():
        if scene.holder_of(item) != "robot":
            return f"the robot does not hold {item}"
        if scene.layout.props.get(where) is None:
            return f"no surface or container '{where}' in the lab"
        state["hold"] = lab.hold_height(item, front)
        return None

    def adjust():
        # close to it but out of the arm's reach (a grasp off the floor stepped away): step back in; into a
        # container, also where no spot within reach shows over its walls (its post-check must see the item)
        body = scene.robot
        spot = lab.free_spot(item, where, pitches, state["hold"])
        if spot is not None and lab.spot_seen(item, where, spot[:3], (body.x, body.y, body.yaw)):
            return None
        pose = lab.pose_to_place(item, where, pitches, state["hold"], seen=True)
        if pose is None and spot is None:
            pose = lab.pose_to_place(item, where, pitches, state["hold"])  # one it cannot see beats none
        if pose is None:
            return None  # the spot check says why, or the spot within reach is the best there is
        return lab.rig.base.go_to(lab.path_to(pose[:2]), pose[2], "step closer")

    def choose():
        spot = lab.free_spot(item, where, pitches, state["hold"])
        if spot is None:
            return f"no free spot on {where} within reach"
        x, y, z, state["yaw"] = spot
        if kind == "dispose" and not lab.truth.holds(Atom("clear", (where,))):
            z = scene.aabb(where)[1][2]  # the lid is shut: it lands on top of it
        state["spot"] = np.array([x, y, z])
        return None

    def above():
        return state["spot"] + np.array([0, 0, state["hold"] + 0.08])

    def low():
        return state["spot"] + np.array([0, 0, state["hold"] + 0.01])

    def release():
        x, y, z = state["spot"]
        scene.put(item, float(x), float(y), float(z), state["yaw"])

    phases = [lab.do(check), adjust, lab.do(choose), lab.reach(above, pitches, name=f"over {where}"), lab.reach(low, pitches, name="lower"),
              lab.hand(False), lab.do(release), lab.settle(), lab.reach(above, pitches, clamp=True, name="retreat"), lab.stow()]
    if fault == "place_miss":
        phases += lab.drop_near_robot("place_miss", step, item, bearings=(math.radians(15), math.radians(60)))
    return phases


def _place(lab: Lab, step: str, a: dict, fault: str | None) -> list[Phase]:
    return _put(lab, step, a["x"], a["s"], fault, "place")


def _dispose(lab: Lab, step: str, a: dict, fault: str | None) -> list[Phase]:
    return _put(lab, step, a["x"], a["c"], fault, "dispose")


def _hand_over(lab: Lab, step: str, a: dict, fault: str | None) -> list[Phase]:
    scene, item = lab.scene, a["x"]
    state: dict = {}

    def give():
        if scene.holder_of(item) != "robot":
            return f"the robot does not hold {item}"
        hand = scene.person_hand()
        if scene.held_by("person") or float(np.linalg.norm(scene.robot.tcp() - hand)) > 1.6 * HANDS_CLOSE:
            state["dropped"] = True
            scene.release(item)  # let go with no one to take it: it falls
            return None
        scene.put_in_hand(item, "person")
        return None

    def back():
        tcp = scene.robot.tcp()
        return tcp - 0.12 * lab.towards(tcp)

    phases = [lab.do(give), lab.hand(False), lab.settle(),
              lambda: f"the person's hand was out of reach or full: {item} fell" if state.get("dropped") else None,
              lab.reach(back, FRONT_PITCHES, clamp=True, name="withdraw")]
    if fault == "grasp_slip":
        phases += [lab.do(lambda: state.update(before=lab.snapshot())),
                   lab.do(lambda: _drop_from_person(lab, item)), lab.settle(),
                   lab.do(lambda: lab.record("grasp_slip", step, state["before"]))]
    return phases


def _drop_from_person(lab: Lab, item: str) -> None:
    hand = lab.scene.person_hand()
    x, y = hand[0] + lab.rng.uniform(-0.1, 0.1), hand[1] + lab.rng.uniform(-0.1, 0.1)
    lab.scene.drop(item, float(x), float(y), height=0.3, rng=lab.rng)


def _swing(lab: Lab, step: str, thing: str, opening: float, fault: str | None) -> list[Phase]:
    """open, close and push: the hand goes to the lid's (or door's) edge, the lid swings, the arm stows."""
    scene = lab.scene
    prop = scene.layout.props.get(thing)
    if prop is None or prop.spec.joint is None:
        return [lambda: f"{thing} has nothing to open or close"]
    is_door = thing == "door"
    pitches = FRONT_PITCHES if is_door else TOP_PITCHES

    def check():
        if scene.held_by("robot"):
            return f"the hand is not free: it holds {scene.held_by('robot')}"
        return None

    def edge():
        pos, rot = _link_frame(scene, prop.body, prop.spec.joint)
        if is_door:
            return pos + rot @ np.array([prop.spec.half[0] * 1.6, -0.05, 1.0])
        return pos + rot @ np.array([0.0, -2 * prop.spec.half[1] + 0.03, 0.05])

    def swing(dt: float) -> bool:
        now = scene.opening(thing)
        rate = 1.0  # of the full swing per second
        nxt = now + math.copysign(min(abs(opening - now), rate * dt), opening - now)
        scene.set_opening(thing, nxt)
        return abs(nxt - opening) < 1e-6

    phases = [lab.do(check), lab.hand(False), lab.reach(edge, pitches, clamp=True, name=f"hand to the {thing}")]
    if fault == "lid_stuck":
        def nominal():
            was = scene.opening(thing)
            scene.set_opening(thing, opening)
            return lambda: scene.set_opening(thing, was)
        phases += [lambda: Timed("pulling", lab, lambda dt: True), lab.stow(), lab.what_if("lid_stuck", step, nominal)]
    else:
        phases += [lambda: Timed(f"{thing} swings", lab, swing), lab.stow()]
    return phases


def _link_frame(scene, body: int, link: int) -> tuple[np.ndarray, np.ndarray]:
    state = scene.pb.getLinkState(body, link, computeForwardKinematics=True)
    return np.array(state[4]), np.array(scene.pb.getMatrixFromQuaternion(state[5])).reshape(3, 3)


def _open(lab: Lab, step: str, a: dict, fault: str | None) -> list[Phase]:
    return _swing(lab, step, a["c"], 1.0, fault)


def _close(lab: Lab, step: str, a: dict, fault: str | None) -> list[Phase]:
    return _swing(lab, step, a["c"], 0.0, fault)


def _push(lab: Lab, step: str, a: dict, fault: str | None) -> list[Phase]:
    return _swing(lab, step, a["d"], 1.0, fault)


_BUILDERS: dict[str, Callable[[Lab, str, dict, str | None], list[Phase]]] = {
    "approach": _approach, "turn": _turn, "look-down": _look_down, "look-in": _look_in, "localize": _localize,
    "raise-arm": _raise_arm, "lower-arm": _lower_arm, "grasp": _grasp, "lift": _lift, "place": _place,
    "dispose": _dispose, "hand-over": _hand_over, "open": _open, "close": _close, "push": _push,
}
