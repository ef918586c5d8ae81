"""The robot as a world: steps run as skills over the drivers, checks answer from what the robot perceives.

``checks="oracle"`` answers from the backend's ground truth (the truth topic of an emulated
robot); each check first waits for a percept newer than the last action (a goal: RUNNING
meanwhile). ``checks="vision"`` answers from the visual stream on the camera's frames, by the sim
world's own vision checks (:mod:`vexm_bt.worlds.sim_vision`) over this robot's drivers, arm kinematics
and map (:class:`~vexm_bt.worlds.check_rig.RobotCheckRig`); where they last saw the items, the person
and the person's hand are the poses the skills go to. The search is the scripted scan through the head
and the base (with a tour of the map's surfaces), or, with vision checks and ``search="policy"``, the learned
A3C-LSTM search on the same drivers (:mod:`vexm_bt.worlds.robot_policy`).

A vision check turns the head, reads frames and may sweep the head to find the base on the map: seconds on
a robot. It runs as a goal (:meth:`RobotWorld.look`, a :class:`~vexm_bt.drivers.goals.WorkerGoal`: a thread
of its own), so the tree ticks on meanwhile (the live view, a lost device, Ctrl-C) and a check preempted
stops its head where it is; so does each look of the search and of a repair (:meth:`RobotWorld.look_about`).
One use of the vision checks at a time.

Where the backend injects faults and tells of them (``fault_feed``, :mod:`vexm_bt.robot.faults`),
each action ends once its faults are in, and they are drained as the sim world's are; with oracle
checks what the robot sees of the lab includes where it stands (the truth's pose of the base),
so a repair also repairs the pose a slip of the wheels left wrong in the odometry.
"""

from __future__ import annotations

import dataclasses
import math
import threading
from collections.abc import Sequence

import numpy as np

from vexm_bt.atoms import Atom
from vexm_bt.drivers.goals import GoalHandle, WorkerGoal, look_outcome
from vexm_bt.errors import VexmError
from vexm_bt.planning.steps import Step
from vexm_bt.records import FaultRecord, SearchHandle
from vexm_bt.robot.faults import FaultFeed, Settled
from vexm_bt.robot.poses import Perception, Poses, TruthPerception
from vexm_bt.robot.rig import RobotRig
from vexm_bt.robot.search import SWEEP, VISITED_NEAR, FreshView, RobotScan, Visit, around, back_from, places_to_visit
from vexm_bt.robot.skills import Robot, start_skill
from vexm_bt.worlds.base import World

CHECKS = ("vision", "oracle")
SEARCHES = ("scan", "policy")  # the scripted scan with its tour of the map, the learned A3C-LSTM search (vision checks)
STATIC = (Atom("hashand", ("robot", "robothand")), Atom("hashand", ("person", "hand")))


class SeenPerception(Perception):
    """Where the vision checks last saw each thing (world points): the items' middles, the person and the person's
    hand held out (their body's place where it was not seen), that hand seen held out beyond them, the hand hanging
    at their side; no atoms (those are the checks' business)."""

    def __init__(self, checks):
        self.checks = checks

    def pose(self, name: str):
        c = self.checks
        if name in ("person", "hand"):
            return c.located.get(name, c.located.get("person"))
        if name in ("hand beyond", "hanging hand"):
            return c.located.get(name)
        return c.centres.get(name, c.seen.get(name))  # an item's middle: where a grasp aims

    def sightings(self, name: str) -> list:
        return list(self.checks.sightings.get(name, ()))

    def stamp(self) -> float | None:
        return self.checks.located_at

    def names(self) -> list[str]:
        return sorted({*self.checks.seen, *self.checks.located})

    def felt_empty(self, name: str, point) -> None:
        self.checks.felt_empty(name, point)


class RobotWorld(World):
    """A lab task on the robot ``rig`` describes (connected by the caller)."""

    name = "robot"

    def __init__(self, rig: RobotRig, poses: Poses | None = None, checks: str = "oracle", search: str | None = "scan",
                 stream=None, models_dir=None, buffer: int = 3, fault_feed: FaultFeed | None = None,
                 policy_path=None, seed: int = 0):
        super().__init__()
        if checks not in CHECKS:
            raise VexmError(f"unknown checks '{checks}' for the robot", fix=f"use one of {', '.join(CHECKS)}")
        if search not in (None, *SEARCHES):
            raise VexmError(f"search '{search}' is not available on the robot", fix=f"use {', '.join(SEARCHES)}")
        self.agent = self._search_agent(search, policy_path, checks, seed)  # before connecting more: a bad model file costs nothing
        self.rig = rig
        self.checks = checks
        self.fault_feed = fault_feed
        self._step = ""  # the step acting now: the faults drained at its end are its
        self._lost_at: dict[str, np.ndarray] = {}  # item -> where the hand last lost it (a search looks round there first)
        self._carrying: tuple[tuple[float, float, float], str] | None = None  # where the last step began, the item held then
        self._handed: set[str] = set()  # items a hand-over step let go of since they were last grasped
        self._grasping: str | None = None  # the item of the grasp acting now
        self._handing: tuple[str, object] | None = None  # the item of the hand-over acting now, where the fingers last opened before it
        self._handed_at: dict[str, np.ndarray] = {}  # item -> where the fingers opened at its last hand-over
        self.vision = None
        self._busy = threading.Lock()  # one use of the vision checks at a time (a look's thread, or a call here)
        self._looked: tuple | None = None  # ((atoms, expected), goal) of the look whose answer check() takes
        from vexm_bt.worlds.check_rig import HandRecord

        # where the fingers closed and opened (for the checks, and for a search after a hand-over let go)
        self.hand = HandRecord(rig.devices.arm, rig.localizer) if rig.devices.arm is not None else None
        devices = dataclasses.replace(rig.devices, arm=self.hand) if self.hand is not None else rig.devices
        if checks == "vision":
            if rig.devices.camera is None:
                raise VexmError("vision checks need a camera, and this robot file names none", source=rig.source or None,
                                fix="add 'camera: {type: xtion-rosbridge, ...}', or check with oracle")
            if stream is None:
                from vexm_bt.vision.stream import VisualStream

                stream = VisualStream(models_dir, buffer=buffer, threads=1)
            from vexm_bt.worlds.check_rig import RobotCheckRig
            from vexm_bt.worlds.sim_vision import VisionChecks

            # no whole looks at a search's find cut by the border here: with them the robot world on the lab lost
            # 4 of 49 put-aways and a bring (9819: the hammer found, the put-away failed; 9818: ten hand-overs missed
            # the person's hand found so), where the sim world and the lab searches gained (docs/search.md); not analysed
            self.vision = VisionChecks(RobotCheckRig(rig, self.hand, lambda name: self.poses.look_point(name)), stream,
                                       whole_looks=False)
            self.perception = SeenPerception(self.vision)
        else:
            if rig.truth is None:
                raise VexmError("oracle checks need the backend's ground truth, and this robot file names no truth topic",
                                source=rig.source or None, fix="add 'truth: {host, port, topic}' (an emulated robot), or check with vision")
            self.perception = TruthPerception(rig.truth)
        self.poses = poses or Poses(rig.map, self.perception)
        self.robot = Robot(devices, rig.localizer, self.poses)
        self.perceives_all = self.vision is None  # a camera reports what is in view: the rest is unknown (World.perceives_all)
        if rig.truth is not None:  # an emulated robot tells the truth: the goal checks record it (the run's true success)
            self.ground_truth = self._truth_atoms

    @staticmethod
    def _search_agent(search: str | None, policy_path, checks: str, seed: int):
        """The learned search's agent where it searches (``search="policy"``, or a policy file given), else None."""
        if search == "scan" or (search is None and policy_path is None):
            if policy_path is not None:
                raise VexmError("a policy file applies to the learned search only", fix="drop it, or search with 'policy'")
            return None
        if checks != "vision":
            # its observation is the visual stream's mental map of each view; a truth topic gives no boxes
            raise VexmError("the learned search on the robot reads the visual stream", fix="check with vision, or search with the scan")
        try:
            from vexm_bt.search.agent import load_agent
        except ImportError as exc:
            raise VexmError(f"the learned search needs torch and gymnasium ({exc})", fix="install them, or search with 'scan'") from None
        return load_agent(policy_path, seed)

    @property
    def search_policy(self) -> str:
        return "scan" if self.agent is None else "a3c-lstm"

    @property
    def faults_scored(self) -> bool:
        """Whether this robot's faults are known (its backend tells of those it injects)."""
        return self.fault_feed is not None

    # ------------------------------------------------------------ acting
    def start(self, step: Step) -> GoalHandle:
        if self.vision is not None:
            self.vision.new_state(step.args)
        self._note_slip()
        self._note_hand_over()
        held = self.robot.memory.held
        self._carrying = (self.robot.pose(), held) if held and self.robot.dev.arm.state().holds_something else None
        self._step = step.name
        if step.action == "hand-over":
            self._handed.add(step.args[2])
            self._handing = (step.args[2], self.hand.opened_at if self.hand is not None else None)
        elif step.action == "grasp":
            self._handed.discard(step.args[2])
            self._grasping = step.args[2]
        handle = start_skill(self.robot, step.name, step.action, step.args)
        if self.fault_feed is None:
            return handle
        return Settled(handle, self.fault_feed, self.rig.truth)

    def _note_slip(self) -> None:
        """Where the item the fingers were stopped on as the last step began went, where they now close on nothing
        without having opened: it slipped out in that step, and fell beside where the robot then stood (as the arm
        lifted it or the base set off). A cup that slipped by the shelf was searched for at the person, 3 m off,
        the tour looking at the shelf's boards and not at the floor before it (bring 9811 in the robot world)."""
        grasped, self._grasping = self._grasping, None
        if self._carrying is None and grasped is None:
            return
        arm = self.robot.dev.arm.state()
        if not (arm.hand_closed and arm.holds_nothing):
            return
        if self._carrying is not None:
            (x, y, _), item = self._carrying
            self._lost_at[item] = np.array([x, y, 0.0])
            self._carrying = None
        elif self.vision is None and self.hand is not None and self.hand.closed_at is not None:
            # it slipped out as the grasp lifted it: it lies by where the fingers closed. With oracle checks a hammer
            # that slipped off the floor a second time was not seen in 30 steps of sweeps and the tour, none round
            # there (put-away seed 19 in the robot world on the lab, grasp_slip and base_turned at 0.5). Under vision the
            # checks' own records say where the hand found nothing (felt); this was not measured there
            x, y, _ = self.hand.closed_at
            self._lost_at[grasped] = np.array([x, y, 0.0])

    def _note_hand_over(self) -> None:
        """Where the fingers opened in the hand-over that acted last, if they did: a search for its item after it
        looks from back there and round below it (as under vision, where the checks saw the fingers let go). With
        oracle checks the cup the person dropped at their feet lay in the base's blind spot, 0.3 m from its centre,
        and 30 steps of sweeps and turns where the hand-over stood never showed it (served bring seed 3; bring 5
        in the robot world on the lab)."""
        if self._handing is None or self.hand is None:
            return
        item, before = self._handing
        self._handing = None
        if self.hand.opened_at is not None and self.hand.opened_at is not before:
            self._handed_at[item] = np.array(self.hand.opened_at, dtype=float)

    def drain_faults(self) -> list[FaultRecord]:
        if self.fault_feed is not None:
            # named by the step they hit, as the sim world's (the backend's own name for the event is on its stderr)
            self.faults += [dataclasses.replace(r, step=self._step or r.step) for r in self.fault_feed.take()]
        return super().drain_faults()

    def search(self, target: str, budget: int, refocus: bool = False) -> SearchHandle:
        # the scan does not read refocus (it sweeps the head first anyway). An item may lie anywhere: the scan tours
        # the map's surfaces; the person and the landmarks it only turns for
        self._note_slip()
        self._note_hand_over()
        if target == "floor" and self.robot.memory.floor_item is not None:
            # the floor is in every view: a search for it after an approach there failed seeks what the approach went
            # to (a false hammer read under the table drew ten approaches there, each search for the floor done at
            # once, the real one never looked for: put-away 9816)
            target = self.robot.memory.floor_item
        is_item = target != "hand" and target not in self.rig.map.landmarks and target != "person"
        if target == "hand":
            visits = self._to_the_persons_front()
        else:
            visits = self._round_where_lost(target) if is_item else []
        if self.agent is not None:
            from vexm_bt.worlds.robot_policy import RobotPolicySearch, target_class  # torch and gymnasium: only where it searches

            if target_class(target) is not None:
                # where the target was lost it goes first, as the scan does (not the map's tour: the policy looks on
                # its own); a refocus (a pre-condition failed where the step acts) looks with the head first
                return RobotPolicySearch(self.robot, target, budget, self._policy_sight, self.agent,
                                         head_first=len(SWEEP) if refocus else 0, visits=visits)
        if is_item:
            visits += places_to_visit(self.rig.map, self.robot.pose(), self.robot.free_pose)
        return RobotScan(self.robot, target, budget, self._sight, visits)

    def _round_where_lost(self, item: str) -> list[Visit]:
        """For a search for an item: the stance back from the person's hand where a hand-over let go of it
        (:func:`back_from`), and those round where the hand last lost it (:func:`around`), where it did."""
        self.robot.memory.sought = item
        vision, first = self.vision, []
        if vision is not None and vision.let_go == item and vision.rig.opened_at is not None:
            if item in self._handed:  # handed over: in the person's hand, seen from where the camera can tell
                first = back_from(vision.rig.opened_at, self.robot.pose(), self.robot.free_pose)
            self._lost_at[item] = np.array(vision.rig.opened_at, dtype=float)
        elif vision is None and item in self._handed and item in self._handed_at:
            first = back_from(self._handed_at[item], self.robot.pose(), self.robot.free_pose)
            self._lost_at[item] = self._handed_at[item]
        if vision is not None and vision.felt.get(item):
            # where the hand found it not to be: seen from the far side, an item read 8 cm beyond its middle from here
            # (its far part) is read on the near side of it, outside what the hand ruled out (bring 9846)
            self._lost_at[item] = vision.felt[item][-1]
        if item not in self._lost_at:
            return first
        # let go of, or slipped, and not where it should be: it fell near there, maybe behind what it was let go
        # over (kept past a grasp on a false reading of it elsewhere, which opened and closed the fingers: 9825)
        return first + around(self._lost_at[item], self.robot.pose(), self.robot.free_pose)

    def _to_the_persons_front(self) -> list[Visit]:
        """For a search for the person's hand: where the approach to the person stands (their front, by the way they
        face), looking where their hand would be held out, unless the base stands there already. Beside or behind a
        person their hand is hidden by their body: 30 steps of sweeps where the robot stood never saw it (bring 9844
        in the robot world, after the person walked off and was found again)."""
        pose, place = self.poses.person_approach(), self.poses.person()
        if pose is None or place is None or math.dist(pose[:2], self.robot.pose()[:2]) <= VISITED_NEAR:
            return []
        hand = self.poses.person_hand()
        look = place.look if hand is None else hand  # their hand not placed: at them
        return [Visit("the person's front", tuple(pose), (tuple(float(c) for c in look[:3]),))]

    def _sight(self, target: str) -> GoalHandle:
        """One look of the search: a goal whose ``result`` is (p(target in view), what is perceived about it where
        p >= 0.5). Oracle: after a truth message newer than the last move; vision: the frames read in its thread."""
        if self.vision is None:
            return FreshView(self.perception.stamp, then=lambda: self._sighted(target))
        return self._worker(f"look for {target}", self._sighted, target)

    def _policy_sight(self, target: str) -> GoalHandle:
        """One look of the learned search: (p, what is perceived about the target where p >= 0.5, the policy's
        observation of the view where it is not), in the look's thread."""
        size = (self.agent.config.map_width, self.agent.config.map_height)

        def look(target: str):
            p, perceived = self._sighted(target)
            return p, perceived, (self.vision.policy_map(size) if p < 0.5 else None)
        return self._worker(f"look for {target}", look, target)

    def _sighted(self, target: str) -> tuple[float, dict[Atom, float]]:
        p = self._seen(target)
        if p >= 0.5 and target in ("person", "hand") and self.vision is not None:
            self.poses.see_person()  # the search found them: the approach that follows goes where they are now
        return p, (self._perceive_about([target]) if p >= 0.5 else {})

    # ------------------------------------------------------------ looking
    def _worker(self, name: str, fn, *args) -> WorkerGoal:
        """``fn(*args)`` on the vision checks, in a thread of its own (see the module's docstring)."""
        def work(stop: threading.Event):
            with self._busy:
                self.vision.rig.stop = stop
                try:
                    return fn(*args)
                finally:
                    self.vision.rig.stop = None
        return WorkerGoal(name, work, inline=self.rig.devices.clock.inline_work)

    def look(self, atoms: Sequence[Atom], expected: Sequence[bool]) -> GoalHandle | None:
        if self.vision is None:
            return FreshView(self.perception.stamp)
        goal = self._worker("look at " + ", ".join(map(str, atoms)), self._sense, atoms, expected)
        self._looked = ((tuple(atoms), tuple(expected)), goal)
        return goal

    def check(self, atoms: Sequence[Atom], expected: Sequence[bool]) -> list[float]:
        looked, self._looked = self._looked, None
        if looked is not None and looked[0] == (tuple(atoms), tuple(expected)):
            result = look_outcome(looked[1])
            if result is not None:
                return result
        return self.sense(atoms, expected)

    def sense(self, atoms: Sequence[Atom], expected: Sequence[bool] | None = None) -> list[float]:
        if self.vision is not None:
            with self._busy:
                return self._sense(atoms, expected)
        now = self.perception.atoms() or frozenset()
        if Atom("found", ("robot", "person")) in now:
            self.poses.see_person()
        return [1.0 if a in now else 0.0 for a in atoms]

    def _sense(self, atoms: Sequence[Atom], expected: Sequence[bool] | None) -> list[float]:
        out = self.vision.sense(atoms, expected)
        if any(a == Atom("found", ("robot", "person")) and p >= 0.5 for a, p in zip(atoms, out)):
            self.poses.see_person()
        return out

    def _seen(self, target: str) -> float:
        if self.vision is not None:
            return self.vision.target_probability(target)
        seen = self.poses.seen(target)
        if seen and target == "person":
            self.poses.see_person()
        return 1.0 if seen else 0.0

    def perceive_about(self, names: Sequence[str]) -> dict[Atom, float]:
        if self.vision is not None:
            with self._busy:
                return self._perceive_about(names)
        return self._perceive_about(names)

    def look_about(self, names: Sequence[str], atoms: Sequence[Atom]) -> GoalHandle | None:
        if self.vision is None:
            return None  # the truth's message is at hand
        return self._worker("look about " + ", ".join(names),
                            lambda: (self._perceive_about(names), self._sense(atoms, None)))

    def _perceive_about(self, names: Sequence[str]) -> dict[Atom, float]:
        if self.vision is not None:
            return self.vision.perceive_about(names)
        self._relocalize()
        wanted = set(names)
        return {a: 1.0 for a in (self.perception.atoms() or ()) if wanted & set(a.args)}

    def _relocalize(self) -> None:
        """Take the base's pose from the truth (called when the robot looks at rest: after a search, in a repair)."""
        snap = self.rig.truth.latest() if self.rig.truth is not None else None
        if snap is not None and snap.robot is not None:
            self.rig.localizer.calibrate(snap.robot)

    def initial_atoms(self, known=None) -> set[Atom]:
        """The task's initial state: the static facts, the arm's state and what is perceived now.

        ``known(atom)`` keeps only atoms the planning problem can state (its objects and predicates).
        """
        out = set(STATIC)
        if self.robot.arm_stowed():
            out.add(Atom("armstowed", ("robot",)))
        out |= set(self.perception.atoms() or ())
        return {a for a in out if known is None or known(a)}

    def _truth_atoms(self, atoms=None) -> set[Atom]:
        snap = self.rig.truth.latest()  # the whole state either way: a message holds it
        return set(snap.atoms) if snap is not None else set()

    def health(self) -> str | None:
        return self.rig.health()

    def close(self) -> None:
        self.rig.close()
