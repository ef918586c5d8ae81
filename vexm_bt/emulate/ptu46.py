"""A PTU-46 emulator on a pseudo-terminal, answering the ASCII protocol as the manual describes.

The axes move at their set speeds towards their targets, in steps. A :class:`PTU46Backend`
is told where they are after each tick that moved them (``vexm sim serve`` turns the
simulated head there); without one the emulator is the whole device (the driver tests).
"""

from __future__ import annotations

import math
import re
from typing import Protocol

from vexm_bt.emulate.serial_pty import PtyDevice

_COMMAND = re.compile(r"([A-Z]+)(-?\d+)?$")


class PTU46Backend(Protocol):
    """Where the axes are: called from the emulator's thread whenever they moved."""

    def moved(self, pan: float, tilt: float) -> None:
        """Pan and tilt now, in radians."""


class PTU46Emulator(PtyDevice):
    """Answers FT/FV, EE/ED, PR/TR, PN/PX/TN/TX, PP/TP, PS/TS and H; starts verbose with echo on.

    Switches: ``error_next`` (reply ``! <text>`` to the next command instead of running it),
    ``garbage_next`` (bytes sent before the next reply), ``silent`` (read, never answer),
    ``inject_limit('P'|'T')`` (an unsolicited limit hit), ``freeze`` (axes do not move).
    """

    def __init__(self, *, resolution: float = 185.1428, pan_steps=(-3090, 3090), tilt_steps=(-907, 604),
                 backend: PTU46Backend | None = None, pan: float = 0.0, tilt: float = 0.0):
        super().__init__()
        self.resolution = resolution  # seconds of arc per step, both axes
        self.pan_steps, self.tilt_steps = pan_steps, tilt_steps
        self.backend = backend
        self.commands: list[str] = []
        self.echo, self.terse = True, False  # factory defaults
        start = {"P": pan / self.radians_per_step, "T": tilt / self.radians_per_step}  # where the axes are at power-on
        self.pos = {a: float(min(max(round(v), lo), hi)) for (a, v), (lo, hi) in zip(start.items(), (pan_steps, tilt_steps))}
        self.target = {a: round(p) for a, p in self.pos.items()}
        self.speed = {"P": 1000, "T": 1000}  # steps/s
        self.error_next: str | None = None
        self.garbage_next: bytes | None = None
        self.silent = False
        self.freeze = False
        self._pending = ""
        self._last_tick: float | None = None
        self._told: dict[str, float] | None = None

    @property
    def radians_per_step(self) -> float:
        return math.radians(self.resolution / 3600)

    def inject_limit(self, axis: str) -> None:
        self.write(f"!{axis}".encode())

    # ------------------------------------------------------------ emulator thread

    def on_bytes(self, data: bytes) -> None:
        text = data.decode("ascii", errors="replace")
        if self.echo:
            self.write(data)
        for ch in text:
            if ch in " \r\n":
                if self._pending:
                    self._execute(self._pending.upper())
                self._pending = ""
            else:
                self._pending += ch

    def tick(self, now: float) -> None:
        dt = 0.0 if self._last_tick is None else now - self._last_tick
        self._last_tick = now
        if not self.freeze:
            for axis in "PT":
                step = self.speed[axis] * dt
                error = self.target[axis] - self.pos[axis]
                self.pos[axis] = self.target[axis] if abs(error) <= step else self.pos[axis] + step * (1 if error > 0 else -1)
        if self.backend is not None and self._told != self.pos:
            self._told = dict(self.pos)
            self.backend.moved(self.pos["P"] * self.radians_per_step, self.pos["T"] * self.radians_per_step)

    def _execute(self, cmd: str) -> None:
        self.commands.append(cmd)
        if self.silent:
            return
        if self.error_next is not None:
            message, self.error_next = self.error_next, None
            return self._reply(f"! {message}")
        m = _COMMAND.match(cmd)
        if not m:
            return self._reply("! Illegal command")
        name, arg = m.group(1), m.group(2)
        value = None if arg is None else int(arg)
        if name in ("FT", "FV"):
            self.terse = name == "FT"
            return self._reply("*")
        if name in ("EE", "ED"):
            self.echo = name == "EE"
            return self._reply("*")
        if name in ("PR", "TR"):
            return self._reply(f"* {self.resolution}")
        limits = {"PN": self.pan_steps[0], "PX": self.pan_steps[1], "TN": self.tilt_steps[0], "TX": self.tilt_steps[1]}
        if name in limits:
            return self._reply(f"* {limits[name]}")
        if name in ("PP", "TP"):
            return self._position(name[0], value)
        if name in ("PS", "TS"):
            if value is None:
                return self._reply(f"* {self.speed[name[0]]}")
            self.speed[name[0]] = value
            return self._reply("*")
        if name == "H":
            self.target = {a: round(p) for a, p in self.pos.items()}
            return self._reply("*")
        return self._reply("! Illegal command")

    def _position(self, axis: str, value: int | None) -> None:
        word = "Pan" if axis == "P" else "Tilt"
        if value is None:
            now = round(self.pos[axis])
            return self._reply(f"* {now}" if self.terse else f"* Current {word} position is {now}")
        lo, hi = self.pan_steps if axis == "P" else self.tilt_steps
        if value > hi:
            return self._reply(f"! Maximum allowable {word} position exceeded")
        if value < lo:
            return self._reply(f"! Minimum allowable {word} position exceeded")
        self.target[axis] = value
        self._reply("*")

    def _reply(self, text: str) -> None:
        if self.garbage_next is not None:
            self.write(self.garbage_next)
            self.garbage_next = None
        self.write(text.encode() + b"\r\n")
