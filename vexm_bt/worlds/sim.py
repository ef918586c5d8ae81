"""The simulated lab as a world: steps act through the sim drivers, checks read the ground truth."""

from __future__ import annotations

import dataclasses
from collections.abc import Callable, Iterable, Sequence
from pathlib import Path

import numpy as np

from vexm_bt.atoms import Atom
from vexm_bt.drivers.base import Frame
from vexm_bt.drivers.goals import GoalHandle
from vexm_bt.errors import VexmError
from vexm_bt.planning.steps import Step
from vexm_bt.records import SearchHandle
from vexm_bt.robot.search import SWEEP
from vexm_bt.sim.actions import start_action
from vexm_bt.sim.drivers import SimRig
from vexm_bt.sim.faults import FaultInjector
from vexm_bt.sim.lab import Lab
from vexm_bt.sim.render import CameraModel
from vexm_bt.sim.scene import build_scene
from vexm_bt.sim.truth import Truth
from vexm_bt.worlds.base import World
from vexm_bt.worlds.sim_scan import ScanSearch

CHECKS = ("vision", "oracle")  # the visual stream on rendered frames, the simulator's ground truth
SEARCHES = ("policy", "scan")  # the learned A3C-LSTM search, the scripted sweep


@dataclasses.dataclass(frozen=True)
class SimConfig:
    """How to build the simulated lab's world.

    ``checks="vision"`` (the default) answers checks with the visual stream on the camera's
    rendered frames (models from ``models_dir``, L = ``buffer`` frames per channel);
    ``checks="oracle"`` from the simulator's ground truth (1.0 or 0.0).
    Faults follow ``faults`` (see :mod:`vexm_bt.sim.faults`), drawn from ``fault_seed``
    (the scene's seed when not given). ``search="policy"`` searches with the learned policy
    (``policy_path``, or ``models/search_policy.pt``), ``"scan"`` with the scripted sweep; left
    None it is the policy where ``policy_path`` is given, else the scan.
    """

    seed: int = 0
    faults: str = ""
    checks: str = "vision"
    fault_seed: int | None = None
    width: int | None = None  # the camera's image size (None: the robot file's)
    height: int | None = None
    description: dict | None = None  # the lab's description (None: scenes/lab.yaml)
    search: str | None = None
    policy_path: str | Path | None = None
    models_dir: str | Path | None = None
    buffer: int = 3

    @classmethod
    def from_run(cls, run) -> SimConfig:
        """The sim world of a :class:`~vexm_bt.run.config.RunConfig` (``vexm run --world sim``)."""
        return cls(seed=run.seed, faults=run.faults, checks=run.checks or "vision", search=run.search, policy_path=run.policy,
                   models_dir=run.models, buffer=run.frames)


class SimWorld(World):
    """The pybullet lab: the Pioneer, Jaco, PTU and Xtion acting on tools, furniture and a person, as its
    :class:`SimConfig` says, arranged as ``init_atoms`` say (a problem's initial state; None: the scene's own)."""

    name = "sim"

    def __init__(self, config: SimConfig, init_atoms: Iterable[Atom] | None = None):
        seed, checks, buffer = config.seed, config.checks, config.buffer
        super().__init__()
        if checks not in CHECKS:
            raise VexmError(f"unknown checks '{checks}' for the sim world",
                            fix=f"use one of {', '.join(CHECKS)}")
        if buffer < 1:
            raise VexmError(f"the frame buffer needs at least one frame, got {buffer}", fix="e.g. --buffer 3")
        self.config = config
        self.agent = self._search_agent(config.search, config.policy_path, seed)  # before building: a bad model file costs no scene
        vision = None
        if checks == "vision":
            from vexm_bt.vision.stream import VisualStream

            vision = VisualStream(Path(config.models_dir) if config.models_dir else None, buffer=buffer)
        fault_seed = seed if config.fault_seed is None else config.fault_seed
        self.injector = FaultInjector(config.faults, fault_seed)
        self.scene = build_scene(seed, init_atoms, config.description)
        camera = CameraModel.from_config(self.scene.layout.robot_config.get("camera"), config.width, config.height)
        self.rig = SimRig.create(self.scene, camera, seed)
        self.truth = Truth(self.scene, camera)
        rng = np.random.default_rng(fault_seed + 1)
        self.lab = Lab(self.scene, self.truth, self.rig, rng, self.faults_append)
        self.checks = checks
        self.vision = None
        if vision is not None:
            from vexm_bt.worlds.check_rig import SimCheckRig
            from vexm_bt.worlds.sim_vision import VisionChecks

            self.vision = VisionChecks(SimCheckRig(self.lab), vision)
        self._initial = self.truth.state()
        self.perceives_all = self.vision is None  # the stream reports what is in view: the rest is unknown
        # called with the atoms of each check or search look before it is answered (the task-view dataset records there)
        self.look_observers: list[Callable[[Sequence[Atom]], None]] = []

    @staticmethod
    def _search_agent(search: str | None, policy_path, seed: int):
        if search not in (None, *SEARCHES):
            raise VexmError(f"unknown search '{search}' for the sim world", fix=f"use one of {', '.join(SEARCHES)}")
        if search is None:
            # the scan is the default: the policy wins the lab's fault-started searches and, under vision, 98 of 100
            # faulted tasks against 96, but loses two regression cases the scan passes (the Quickstart's cup, bring
            # spray bottle seed 0: found from afar, no plan from what was seen); see docs/search.md
            search = "policy" if policy_path is not None else "scan"
        if search == "scan":
            if policy_path is not None:
                raise VexmError("a policy file applies to the learned search only", fix="drop it, or search with 'policy'")
            return None
        try:
            from vexm_bt.search.agent import load_agent
        except ImportError as exc:
            raise VexmError(f"the learned search needs torch and gymnasium ({exc})", fix="install them, or search with 'scan'") from None
        return load_agent(policy_path, seed)

    @property
    def search_policy(self) -> str:
        """Which search ``search()`` runs: "a3c-lstm" or "scan"."""
        return "scan" if self.agent is None else "a3c-lstm"

    def faults_append(self, record) -> None:
        self.faults.append(record)  # looked up each time: drain_faults swaps the list

    # ------------------------------------------------------------ acting
    def start(self, step: Step) -> GoalHandle:
        fault = self.injector.draw(step.action, step.args)
        if self.vision is not None:
            self.vision.new_state(step.args)
        return start_action(self.lab, step.name, step.action, step.args, fault)

    def search(self, target: str, budget: int, refocus: bool = False) -> SearchHandle:
        seen = self.vision.target_probability if self.vision is not None else None
        if self.agent is not None:
            from vexm_bt.worlds.sim_policy import PolicySearch

            maps = self.vision.policy_map if self.vision is not None else None
            # a refocus looks with the head first for as many steps as the scan's sweep, which always does
            return PolicySearch(self.lab, target, budget, self.perceive_about, self.agent, seen, map_source=maps,
                                head_first=len(SWEEP) if refocus else 0)
        return ScanSearch(self.lab, target, budget, self.perceive_about, seen)

    # ------------------------------------------------------------ looking
    def check(self, atoms: Sequence[Atom], expected: Sequence[bool]) -> list[float]:
        return self.sense(atoms, expected)

    def sense(self, atoms: Sequence[Atom], expected: Sequence[bool] | None = None) -> list[float]:
        for observe in self.look_observers:
            observe(atoms)
        found_person = Atom("found", ("robot", "person"))
        if self.vision is not None:
            out = self.vision.sense(atoms, expected)
            person_seen = any(a == found_person and p >= 0.5 for a, p in zip(atoms, out))
        else:
            out = [1.0 if self.truth.holds(a) else 0.0 for a in atoms]
            person_seen = found_person in atoms and self.truth.holds(found_person)
        if person_seen:
            self.lab.see_person()
        return out

    def perceive_about(self, names: Sequence[str]) -> dict[Atom, float]:
        """What the robot sees about ``names``: the stream's probabilities (vision) or the true atoms with 1 (oracle)."""
        for observe in self.look_observers:
            observe([Atom("found", ("robot", n)) for n in names])
        if self.vision is not None:
            return self.vision.perceive_about(names)
        return {a: 1.0 for a in self.truth.atoms(about=names)}

    def initial_atoms(self) -> set[Atom]:
        """The atoms (sensed and bookkeeping) that held when the scene was built."""
        return set(self._initial)

    def ground_truth(self, atoms: Iterable[Atom] | None = None) -> set[Atom]:
        """The atoms that hold now; of ``atoms`` only, where given (a check's: the whole state renders the room)."""
        return self.truth.state() if atoms is None else {a for a in atoms if self.truth.holds(a)}

    def frame(self) -> Frame:
        """What the camera sees now: RGB, noisy depth, intrinsics."""
        return self.rig.camera.read()

    def close(self) -> None:
        self.scene.close()
