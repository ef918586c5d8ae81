"""``vexm sim serve``: the simulated lab in real time, its devices behind the real robot's protocols.

One main loop owns the pybullet scene and advances it at a fixed step (``rate`` steps a second
of wall time, each ``1 / rate`` s of sim time). The device emulators run in threads of their
own and only exchange commands and state with the bridges:

* the Pioneer: P2OS on a pseudo-terminal (:mod:`vexm_bt.emulate.p2os`, :mod:`.base`);
* the PTU-46: its ASCII protocol on another pseudo-terminal (:mod:`vexm_bt.emulate.ptu46`, :mod:`.head`);
* the Jaco: kinova-ros on a local rosbridge server (:mod:`vexm_bt.emulate.rosbridge_server`, :mod:`.arm`);
* the Xtion: openni2_launch's image topics on the same server (:mod:`.camera`);
* the ground truth on ``/vexm/truth`` and injected faults on ``/vexm/faults`` (:mod:`.truth`, :mod:`.faults`).

It writes a robot file naming these devices (the format of ``robots/lab_hw.yaml`` plus ``map``
and ``truth``) and the lab's map beside it (docs/robot-map.md).
"""

from __future__ import annotations

import dataclasses
import os
import threading
import time
from collections.abc import Iterable
from pathlib import Path

import numpy as np
import yaml

from vexm_bt.atoms import Atom
from vexm_bt.emulate.p2os import P2OSEmulator
from vexm_bt.emulate.ptu46 import PTU46Emulator
from vexm_bt.emulate.rosbridge_server import KinovaRosbridgeEmulator
from vexm_bt.errors import VexmError
from vexm_bt.serve.camera import CameraTopics
from vexm_bt.serve.core import LabCore
from vexm_bt.serve.truth import TOPIC as TRUTH_TOPIC
from vexm_bt.serve.truth import TruthPublisher
from vexm_bt.sim.lab_map_export import write_lab_map

ROBOT_NAME = "j2n6s300"
MAX_LAG = 0.5  # s the loop may fall behind wall time before it gives up catching up


@dataclasses.dataclass
class ServeOptions:
    seed: int
    robot_file: Path
    faults: str = ""
    rate: float = 50.0  # sim steps a second
    host: str = "127.0.0.1"
    port: int = 0  # rosbridge port; 0: any free one
    init_atoms: Iterable[Atom] | None = None  # arrange the lab as a problem's :init says
    camera_hz: float = 5.0
    truth_hz: float = 10.0


def map_path(robot_file: Path) -> Path:
    """Where the map goes: beside the robot file, its stem + ``.map.yaml``."""
    return robot_file.with_name(robot_file.stem + ".map.yaml")


class LabServer:
    """The served lab: the core (scene, bridges, faults, truth), the emulators and the main loop."""

    def __init__(self, opts: ServeOptions):
        self.opts = opts
        self.ros = KinovaRosbridgeEmulator(ROBOT_NAME, host=opts.host, port=opts.port, record=False)
        self.core = core = LabCore(opts.seed, opts.faults, lambda topic, msg: self.ros.publish_nowait(topic, msg, latest_only=False),
                                   opts.init_atoms, opts.camera_hz)
        self.world, self.scene, self.view, self.truth = core.world, core.scene, core.view, core.truth
        self.faults, self.base, self.head, self.arm = core.faults, core.base, core.head, core.arm
        self.ros.backend = self.arm
        self.camera = CameraTopics(self.view, self.ros, np.random.default_rng(opts.seed + 2), opts.camera_hz)
        self.truth_topic = TruthPublisher(self.truth, self.ros, opts.truth_hz, faults=core.fault_status)
        self.p2os = P2OSEmulator(name="sim-p3dx", backend=self.base, watchdog=2.0)
        pan, tilt = self.head.start()
        self.ptu = PTU46Emulator(backend=self.head, pan=pan, tilt=tilt)
        self.lagged = 0.0

    # ------------------------------------------------------------ life cycle

    def start(self) -> None:
        try:
            self.ros.start()
        except RuntimeError as exc:
            raise VexmError(f"cannot serve rosbridge on {self.opts.host}:{self.opts.port}: {exc}",
                            fix="pick another --port, or 0 for any free one") from None
        self.p2os.start()
        self.ptu.start()
        self.truth_topic.message()  # the first truth computes every relation: not while a client waits
        self.write_files()

    def close(self) -> None:
        for device in (self.p2os, self.ptu):
            device.close()
        self.ros.close()
        self.core.close()

    def write_files(self) -> None:
        path = Path(self.opts.robot_file)
        host, port = self.opts.host, self.ros.port
        robot = {
            "base": {"type": "p2os", "port": self.p2os.port, "baud": 9600,
                     "limits": {"max_linear": 0.5, "max_angular": 1.0, "max_distance": 5.0},
                     "move_linear": 0.5, "move_angular": 1.0},
            "arm": {"type": "jaco-rosbridge", "host": host, "port": port, "robot_name": ROBOT_NAME, "goal_timeout": 30.0,
                    "finger_closed": 6000.0, "limits": {"reach": 0.9, "workspace_min_z": -0.7}},
            "pan_tilt": {"type": "ptu46", "port": self.ptu.port, "speed": 2.0},
            "camera": {"type": "xtion-rosbridge", "host": host, "port": port},
            "map": map_path(path).name,
            "odometry": "world",
            "truth": {"host": host, "port": port, "topic": TRUTH_TOPIC},
        }
        header = (f"Written by `vexm sim serve --seed {self.opts.seed}"
                  + (f" --faults {self.opts.faults}" if self.opts.faults else "") + f"` (pid {os.getpid()}):\n"
                  "the simulated lab's robot behind the real protocols; valid while that process runs.")
        write_lab_map(self.scene.layout, map_path(path), header)
        text = "".join(f"# {line}\n" for line in header.splitlines())
        text += "# SI units (m, m/s, rad, rad/s); the map's world frame is the base's odometry frame.\n"
        text += yaml.safe_dump(robot, sort_keys=False, default_flow_style=None, width=140)
        tmp = path.with_name(path.name + ".tmp")
        tmp.write_text(text, encoding="utf-8")
        os.replace(tmp, path)  # a reader never sees half a file

    # ------------------------------------------------------------ the loop

    @property
    def steps(self) -> int:
        return self.core.steps

    def step(self, dt: float) -> None:
        self.core.step(dt)

    def run(self, stop: threading.Event) -> None:
        """Advance the scene in real time until ``stop`` is set."""
        dt = 1.0 / self.opts.rate
        due = time.monotonic()
        while not stop.is_set():
            now = time.monotonic()
            if now < due:
                stop.wait(min(due - now, 0.05))
                continue
            if now - due > MAX_LAG:  # a long render or a busy machine: let sim time fall behind, do not race
                self.lagged += now - due
                due = now
            self.step(dt)
            due += dt
            now = time.monotonic()
            self.truth_topic.step(now)
            self.camera.step(now)
