"""The simulated lab as a world: steps act through the sim drivers, checks read the ground truth."""

from __future__ import annotations

from collections.abc import Iterable, Sequence
from pathlib import Path

import numpy as np

from vexm_bt.atoms import Atom
from vexm_bt.drivers.base import Frame
from vexm_bt.drivers.goals import GoalHandle
from vexm_bt.errors import VexmError
from vexm_bt.planning.steps import Step
from vexm_bt.sim.actions import start_action
from vexm_bt.sim.drivers import SimRig
from vexm_bt.sim.faults import FaultInjector
from vexm_bt.sim.lab import Lab
from vexm_bt.sim.render import CameraModel
from vexm_bt.sim.scene import build_scene
from vexm_bt.sim.search import ScanSearch
from vexm_bt.sim.truth import Truth
from vexm_bt.worlds.base import SearchHandle, World

CHECKS = ("oracle",)
SEARCHES = ("policy", "scan")  # the learned A3C-LSTM search, the scripted sweep


class SimWorld(World):
    """The pybullet lab: the Pioneer, Jaco, PTU and Xtion acting on tools, furniture and a person.

    ``checks="oracle"`` answers checks from the simulator's ground truth (1.0 or 0.0).
    Faults follow ``faults`` (see :mod:`vexm_bt.sim.faults`), drawn from ``fault_seed``
    (the scene's seed when not given). ``search="policy"`` searches with the learned policy
    (``policy_path``, or ``models/search_policy.pt``), ``"scan"`` with the scripted sweep; left
    None it is the policy when the default model loads, else the scan, with a warning on stderr.
    """

    name = "sim"

    def __init__(self, seed: int, init_atoms: Iterable[Atom] | None = None, faults: str = "", checks: str = "oracle",
                 fault_seed: int | None = None, width: int | None = None, height: int | None = None,
                 description: dict | None = None, search: str | None = None, policy_path: str | Path | None = None):
        super().__init__()
        if checks not in CHECKS:
            raise VexmError(f"unknown checks '{checks}' for the sim world",
                            fix=f"use one of {', '.join(CHECKS)} (the visual stream does not answer sim checks yet)")
        self.agent = self._search_agent(search, policy_path, seed)  # before building: a bad model file costs no scene
        self.injector = FaultInjector(faults, seed if fault_seed is None else fault_seed)
        self.scene = build_scene(seed, init_atoms, description)
        camera = CameraModel.from_config(self.scene.layout.robot_config.get("camera"), width, height)
        self.rig = SimRig.create(self.scene, camera, seed)
        self.truth = Truth(self.scene, camera)
        rng = np.random.default_rng((seed if fault_seed is None else fault_seed) + 1)
        self.lab = Lab(self.scene, self.truth, self.rig, rng, self.faults_append)
        self.checks = checks
        self._initial = self.truth.state()

    @staticmethod
    def _search_agent(search: str | None, policy_path, seed: int):
        if search not in (None, *SEARCHES):
            raise VexmError(f"unknown search '{search}' for the sim world", fix=f"use one of {', '.join(SEARCHES)}")
        if search is None:
            # the scan is the default: in the pybullet lab the learned policy does not beat it yet
            # (it was trained on the layout-box environment; see the README's visual search section)
            search = "policy" if policy_path is not None else "scan"
        if search == "scan":
            if policy_path is not None:
                raise VexmError("a policy file applies to the learned search only", fix="drop it, or search with 'policy'")
            return None
        try:
            from vexm_bt.sim.policy_search import load_agent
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
        return start_action(self.lab, step.name, step.action, step.args, fault)

    def search(self, target: str, budget: int) -> SearchHandle:
        if self.agent is not None:
            from vexm_bt.sim.policy_search import PolicySearch

            return PolicySearch(self.lab, target, budget, self.perceive_about, self.agent)
        return ScanSearch(self.lab, target, budget, self.perceive_about)

    # ------------------------------------------------------------ looking
    def sense(self, atoms: Sequence[Atom]) -> list[float]:
        out = [1.0 if self.truth.holds(a) else 0.0 for a in atoms]
        if any(a.predicate == "found" and a.args[-1:] == ("person",) for a in atoms) and self.truth.holds(Atom("found", ("robot", "person"))):
            self.lab.see_person()
        return out

    def perceive_about(self, names: Sequence[str]) -> dict[Atom, float]:
        """The sensed atoms about ``names`` that hold in the ground truth, each with probability 1."""
        return {a: 1.0 for a in self.truth.atoms(about=names)}

    def initial_atoms(self) -> set[Atom]:
        """The atoms (sensed and bookkeeping) that held when the scene was built."""
        return set(self._initial)

    def ground_truth(self) -> set[Atom]:
        """The atoms that hold now."""
        return self.truth.state()

    def frame(self) -> Frame:
        """What the camera sees now: RGB, noisy depth, intrinsics."""
        return self.rig.camera.read()

    def close(self) -> None:
        self.scene.close()
