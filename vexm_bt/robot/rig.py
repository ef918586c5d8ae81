"""The robot a robot YAML file describes: its devices through their drivers, its map, its truth topic.

``RobotRig.from_file(path)`` builds everything without connecting; ``connect()`` connects the
devices one by one (and, on a failure, stops and disconnects those already up before it
raises); ``stop_all()`` brings every device to rest, each on its own so that one dead link
does not keep the others moving; ``health()`` names the first device whose link was lost.
"""

from __future__ import annotations

import dataclasses
from pathlib import Path
from typing import Any

from vexm_bt.drivers.base import Device
from vexm_bt.errors import DriverError, VexmError
from vexm_bt.robot.lab_map import LabMap, load_map
from vexm_bt.robot.motion import WALL, Devices, Localizer
from vexm_bt.robot.truth import TruthConfig, TruthFeed, TruthTopic

NEEDED = ("base", "arm", "pan_tilt")
ORDER = ("base", "pan_tilt", "arm", "camera")  # connect the base first: it is what must stop first


@dataclasses.dataclass
class Backend:
    """What serves one device, for the run log."""

    role: str
    type: str
    driver: str
    at: str

    def to_json(self) -> dict:
        return dataclasses.asdict(self)


def _where(config: Any) -> str:
    if config is None:
        return ""
    if hasattr(config, "host") and hasattr(config, "port"):
        return f"ws://{config.host}:{config.port}"
    return str(getattr(config, "port", "") or "")


def _lost_reason(device: Any) -> str:
    for attr in ("_broken", "_lost_reason", "lost_reason"):
        value = getattr(device, attr, None)
        if isinstance(value, str) and value:
            return value
    return "not connected"


class RobotRig:
    """Devices by role, the localizer over the base, the map, the truth feed (None where there is none)."""

    def __init__(self, devices: dict[str, Device], lab_map: LabMap, truth: TruthFeed | None = None,
                 backends: dict[str, Backend] | None = None, odometry: str = "world", source: str = "", clock=None):
        missing = [r for r in NEEDED if r not in devices]
        if missing:
            raise VexmError(f"the robot has no {missing[0]}", source=source or None,
                            fix=f"name a device for each of {', '.join(NEEDED)} in the robot file")
        self.by_role = devices
        self.devices = Devices(devices["base"], devices["arm"], devices["pan_tilt"], devices.get("camera"), clock or WALL)
        self.map = lab_map
        self.truth = truth
        self.backends = backends or {r: Backend(r, type(d).__name__, f"{type(d).__module__}:{type(d).__name__}", "")
                                     for r, d in devices.items()}
        if truth is not None and "truth" not in self.backends:
            cfg = getattr(truth, "config", None)
            self.backends["truth"] = Backend("truth", "rosbridge-topic", f"{type(truth).__module__}:{type(truth).__name__}",
                                             getattr(cfg, "url", ""))
        self.odometry = odometry
        self.source = source
        self.localizer = Localizer(self.devices.base)
        self._connected: list[str] = []
        self.stop_problems: list[str] = []

    @classmethod
    def from_file(cls, path: str | Path) -> RobotRig:
        from vexm_bt.drivers.registry import load_robot, parse_robot, parse_robot_extras

        src = str(path)
        specs = parse_robot(path)
        extras = parse_robot_extras(path)
        if extras.map is None:
            raise VexmError("the robot file names no map", source=src, fix="add 'map: FILE' (the lab's map, relative to the robot file)")
        try:
            lab_map = load_map(extras.map)
        except VexmError as exc:
            if exc.source is None:
                exc.source, exc.line = src, extras.map_line
            raise
        sim = [r for r, s in specs.items() if s.type == "sim"]
        if sim:
            raise VexmError(f"{sim[0]} is a simulator device: vexm run --robot drives real protocols only", source=src,
                            line=specs[sim[0]].line, fix="run a simulated robot with --world sim, or name a hardware driver")
        devices = load_robot(path)
        backends = {r: Backend(r, s.type, s.target, _where(s.config)) for r, s in specs.items()}
        truth = None
        if extras.truth is not None:
            t = extras.truth
            truth = TruthTopic(TruthConfig(t.host, t.port, t.topic))
            backends["truth"] = Backend("truth", "rosbridge-topic", "vexm_bt.robot.truth:TruthTopic", truth.config.url)
        return cls(devices, lab_map, truth, backends, extras.odometry, src)

    # ------------------------------------------------------------ connecting
    def _items(self) -> list[tuple[str, Any]]:
        out = [(r, self.by_role[r]) for r in ORDER if r in self.by_role]
        if self.truth is not None:
            out.append(("truth", self.truth))
        return out

    def connect(self, skip: tuple[str, ...] = ()) -> None:
        """Connect every device but those in ``skip`` (oracle checks need no camera: it would only stream)."""
        for role, device in self._items():
            if role in skip:
                if role in self.backends:
                    self.backends[role].at += " (not connected: not needed)"
                continue
            try:
                device.connect()
            except VexmError:
                self.close()
                raise
            except Exception as exc:  # a driver bug or an odd library error: still one line, still everything stopped
                self.close()
                raise DriverError(f"{role} failed to connect: {exc}", source=self.backends.get(role, Backend(role, '', '', '')).at or None,
                                  fix="check the device and its driver") from None
            self._connected.append(role)
        if self.odometry == "start":
            self.localizer.calibrate(self.map.robot_start)

    def stop_all(self) -> list[str]:
        """Every device to rest: the base at zero velocity, the arm and the head halted. Returns what failed."""
        problems = []
        base = self.devices.base
        for what, fn in (("base", lambda: base.set_velocity(0.0, 0.0) if base.is_connected else None),
                         ("base", base.stop), ("arm", self.devices.arm.stop), ("pan_tilt", self.devices.head.stop)):
            try:
                fn()
            except Exception as exc:  # keep going: the others must stop whatever this one did
                problems.append(f"{what}: {exc}")
        self.stop_problems += problems
        return problems

    def close(self) -> None:
        """Stop everything, then disconnect everything (each attempted whatever the others did)."""
        self.stop_all()
        for role, device in reversed(self._items()):
            if role not in self._connected:
                continue
            try:
                device.disconnect()
            except Exception as exc:
                self.stop_problems.append(f"{role} disconnect: {exc}")
        self._connected.clear()

    def health(self) -> str | None:
        """The first lost link, as one line; None while every connected device is up."""
        for role, device in self._items():
            if role in self._connected and not device.is_connected:
                b = self.backends.get(role)
                where = f" ({b.type} at {b.at})" if b is not None and b.at else ""
                return f"{role}{where} lost: {_lost_reason(device)}"
        return None

    def backends_json(self) -> dict[str, dict]:
        return {r: b.to_json() for r, b in self.backends.items()}
