"""Views of the lab as its tasks see it when they check: training data from where the stream is used.

Random viewpoints (:mod:`vexm_bt.dataset.views`) never show, say, the stowed hand closed round the item
it just took, or the door from the spot a task starts at; the checks of a task look at exactly those.
Here lab task runs (oracle checks, random task, object, source and faults) are recorded at every
check and search look: the view the check reads first, and a view of each thing it is about, the head
re-aimed as the vision checks re-aim (:mod:`vexm_bt.worlds.check_focus`; here at the true places, with
a little jitter). Each view is frozen with its annotations when taken.
"""

from __future__ import annotations

import itertools
import tempfile
from collections.abc import Iterator, Sequence

import numpy as np

from vexm_bt.atoms import Atom
from vexm_bt.dataset.views import FrozenView, SceneView
from vexm_bt.includes import PROJECT_TREES
from vexm_bt.run.config import RunConfig
from vexm_bt.sim.faults import KINDS
from vexm_bt.sim.render import sensor_depth
from vexm_bt.sim.truth import Truth
from vexm_bt.trees import param_choices
from vexm_bt.worlds.check_focus import LANDMARKS, focus_of

TASKS = ("bring_object", "put_away")  # trees/ files; their objects and sources are their parameters' choices
FAULTY_SHARE = 0.6  # of the runs have every fault kind armed at FAULT_P: the views after a fault are the ones that matter most
FAULT_P = 0.3
FOCI_PER_CHECK = 2  # re-aimed views per check at most (besides the view the check reads first)
AIM_JITTER = 0.06  # rad


class CheckViewRecorder:
    """Called by the sim world before it answers a check or a search look (``SimWorld.look_observers``)."""

    def __init__(self, world, rng: np.random.Generator):
        self.world = world
        self.rng = rng
        self.camera = world.rig.camera.model
        self.truth = Truth(world.scene, self.camera, viewpoint="camera")  # left/right/behind as this image shows them
        self.views: list[FrozenView] = []
        self._last_key: tuple | None = None

    def __call__(self, atoms: Sequence[Atom]) -> None:
        scene, body = self.world.scene, self.world.scene.robot
        key = (scene.version, body.head())
        if key != self._last_key:  # a check right after another in the same state shows nothing new
            self._take()
        foci = sorted({f for f in (focus_of([a]) for a in atoms) if f is not None})
        self.rng.shuffle(foci)
        saved = body.head()
        try:
            for focus in foci[:FOCI_PER_CHECK]:
                if self._aim(focus):
                    self._take()
        finally:
            body.set_head(*saved)
            scene.touch()
            self._last_key = (scene.version, body.head())

    def _point(self, focus: str) -> np.ndarray | None:
        scene, lab = self.world.scene, self.world.lab
        if focus == "robothand":
            return scene.robot.tcp()
        if focus not in LANDMARKS:
            return scene.centre(focus) if focus in scene.items else None
        return lab.look_point(focus)

    def _aim(self, focus: str) -> bool:
        point = self._point(focus)
        if point is None:
            return False
        body, lim = self.world.scene.robot, self.world.rig.head.limits
        pan, tilt = body.head_angles_to(point) + self.rng.uniform(-AIM_JITTER, AIM_JITTER, 2)
        body.set_head(float(np.clip(pan, lim.pan_min, lim.pan_max)), float(np.clip(tilt, lim.tilt_min, lim.tilt_max)))
        self.world.scene.touch()
        return True

    def _take(self) -> None:
        frame = self.truth.frame()
        depth = sensor_depth(frame.depth, self.camera, self.rng)
        self.views.append(SceneView(self.world.scene, self.truth, frame.rgb, depth, self.camera).freeze())


def _episode_config(rng: np.random.Generator, folder: str) -> RunConfig:
    tree = str(rng.choice(sorted(TASKS)))
    choices = param_choices(PROJECT_TREES / f"{tree}.yaml")
    obj = str(rng.choice(choices["object"]))
    faults = ",".join(f"{k}:{FAULT_P}" for k in KINDS) if rng.random() < FAULTY_SHARE else ""
    return RunConfig(tree=str(PROJECT_TREES / f"{tree}.yaml"), param=(f"object={obj}", f"source={rng.choice(choices['source'])}"),
                     world="sim", checks="oracle", search="scan", seed=int(rng.integers(2**31)), rate=0.0, log=folder,
                     faults=faults)


def run_views(rng: np.random.Generator) -> list[FrozenView]:
    """The views of one random lab task run drawn from ``rng`` (task, object, source, faults, scene seed)."""
    from vexm_bt.run.task import run_task

    recorders: list[CheckViewRecorder] = []

    def hook(world):
        recorders.append(CheckViewRecorder(world, rng))
        world.look_observers.append(recorders[-1])
    with tempfile.TemporaryDirectory(prefix="vexm-task-views-") as folder:
        run_task(_episode_config(rng, folder), world_hook=hook)
    return recorders[0].views


def task_views(seed: int) -> Iterator[FrozenView]:
    """Views recorded at the checks of random lab task runs drawn from ``seed``, run after run, without end."""
    rng = np.random.default_rng(seed)
    for _ in itertools.count():
        yield from run_views(rng)


def views_of_runs(seeds) -> Iterator[FrozenView]:
    """The views of one random task run per seed (held-out evaluation: ``vexm eval ... --views tasks``)."""
    for seed in seeds:
        yield from run_views(np.random.default_rng(seed))
