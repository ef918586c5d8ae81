"""Directed Perception PTU-46 pan-tilt unit over its ASCII serial protocol (pyserial).

Protocol (PTU-D46 user's manual, section 4): a command is letters, an optional number and
a delimiter (space); the unit answers ``*`` (ok, ``* <value>`` for a query) or
``! <message>`` (failure), ended by CR. ``!P`` / ``!T`` arrive unasked when an axis hits
a limit. Positions are integer steps; ``PR``/``TR`` give seconds of arc per step and
``PN``/``PX``/``TN``/``TX`` the step limits. The unit needs command synchrony (no flow
control), so one command is in flight at a time and the rest wait in a queue.
"""

from __future__ import annotations

import collections
import dataclasses
import math
import re
import threading
import time
from typing import TYPE_CHECKING

from vexm_bt.drivers.base import PanTilt, PanTiltLimits, PanTiltState
from vexm_bt.drivers.goals import DoneGoal, GoalHandle, GoalStatus
from vexm_bt.errors import DriverError

if TYPE_CHECKING:
    import serial

FIX = "check the PTU-46 power, cable, port and baud rate (9600 8N1)"


@dataclasses.dataclass
class PTU46Config:
    """Settings of a PTU-46 on a serial port."""

    port: str = "/dev/ttyUSB1"
    baud: int = 9600
    limits: PanTiltLimits = dataclasses.field(default_factory=PanTiltLimits)
    speed: float = math.radians(60)  # rad/s set on connect, clipped to limits.max_speed
    reply_timeout: float = 1.0  # s to wait for '*' or '!' after a command
    move_timeout: float = 10.0  # s a move_to may take
    read_timeout: float = 0.02  # s one poll waits for bytes

    def __post_init__(self) -> None:
        if self.baud <= 0 or self.reply_timeout <= 0 or self.move_timeout <= 0 or self.read_timeout < 0:
            raise ValueError("baud and timeouts must be positive")


# ---------------------------------------------------------------- reply parsing

_LIMIT_HIT = re.compile(r"!([PT])")  # '!' then a letter; command errors have '! ' (a space)


class ReplyParser:
    """Turns the unit's byte stream into ``(kind, text)`` events: ok, error, limit, garbage."""

    def __init__(self) -> None:
        self._buf = ""

    def feed(self, data: bytes) -> list[tuple[str, str]]:
        self._buf += data.decode("ascii", errors="replace")
        events: list[tuple[str, str]] = []
        # limit hits are asynchronous: they may land mid-line, so cut them out first
        while (m := _LIMIT_HIT.search(self._buf)) is not None:
            events.append(("limit", m.group(1)))
            self._buf = self._buf[:m.start()] + self._buf[m.end():]
        *lines, self._buf = re.split(r"[\r\n]", self._buf)
        for line in lines:
            events.extend(_parse_line(line))
        return events


def _parse_line(line: str) -> list[tuple[str, str]]:
    text = line.strip()
    if not text:
        return []
    starts = [i for i in (text.find("*"), text.find("!")) if i >= 0]
    if not starts:
        return [("garbage", text)]
    i = min(starts)
    # a prefix is either echo of our command (before 'ED' takes effect) or line noise
    events = [("garbage", text[:i])] if i and not text[:i].strip().isalnum() else []
    kind = "ok" if text[i] == "*" else "error"
    return [*events, (kind, text[i + 1:].strip())]


@dataclasses.dataclass
class _Request:
    cmd: str
    sent_at: float | None = None
    reply: str | None = None
    error: str | None = None

    @property
    def done(self) -> bool:
        return self.reply is not None or self.error is not None


# ---------------------------------------------------------------- driver


class PTU46(PanTilt):
    """A PTU-46-17.5 head on a serial port; angles in radians."""

    Config = PTU46Config

    def __init__(self, config: PTU46Config | None = None):
        self.config = config or PTU46Config()
        self.limits = dataclasses.replace(self.config.limits)
        self.res_pan = self.res_tilt = self.limits.resolution
        self.steps: dict[str, int] = {}  # PN, PX, TN, TX as the unit reports them
        self.garbage_count = 0
        self.limit_hits: list[str] = []
        self._ser: serial.Serial | None = None
        self._parser = ReplyParser()
        self._lock = threading.RLock()
        self._queue: collections.deque[_Request] = collections.deque()
        self._sent: collections.deque[_Request] = collections.deque()
        self._goal: _Move | None = None
        self._broken: str | None = None

    # ------------------------------------------------------------ Device

    def connect(self) -> None:
        import serial  # only when a PTU is actually used

        cfg = self.config
        try:
            self._ser = serial.Serial(cfg.port, cfg.baud, bytesize=8, parity="N", stopbits=1,
                                      timeout=cfg.read_timeout, write_timeout=1.0)
            self._ser.reset_input_buffer()
        except (serial.SerialException, OSError) as exc:
            self._ser = None
            raise DriverError(f"cannot open PTU-46 port: {exc}", source=cfg.port, fix=FIX) from None
        self._broken = None
        try:
            self.transact("FT ")  # terse replies: '* <value>'
            self.transact("ED ")  # no echo of our commands
            self.res_pan = math.radians(self._number("PR ") / 3600)
            self.res_tilt = math.radians(self._number("TR ") / 3600)
            self.steps = {q: int(self._number(f"{q} ")) for q in ("PN", "PX", "TN", "TX")}
            self._apply_unit_limits()
            self.set_speed(cfg.speed)
        except DriverError:
            self.disconnect()
            raise

    def disconnect(self) -> None:
        with self._lock:
            if self._goal is not None:
                self._goal.fail("PTU-46 disconnected")
                self._goal = None
            if self._ser is not None:
                try:
                    self._ser.close()
                except OSError:
                    pass
            self._ser = None
            self._queue.clear()
            self._sent.clear()

    @property
    def is_connected(self) -> bool:
        return self._ser is not None and self._broken is None

    def stop(self) -> None:
        """Halt both axes now (``H``); a running move ends cancelled."""
        goal = self._goal
        if goal is not None and not goal.status.done:
            goal.cancel()  # sends H
        elif self.is_connected:
            self.halt()

    # ------------------------------------------------------------ PanTilt

    def move_to(self, pan: float, tilt: float) -> GoalHandle:
        name = f"ptu46 move_to({math.degrees(pan):.1f}, {math.degrees(tilt):.1f}) deg"
        if not self.is_connected:
            return DoneGoal(name, error=f"PTU-46 not connected ({self._broken or 'call connect() first'})")
        reason = self.check_angles(pan, tilt)
        if reason:
            return DoneGoal(name, error=f"refused, not sent: {reason}")
        s = self.steps
        pan_pos = min(max(round(pan / self.res_pan), s["PN"]), s["PX"])  # rounding must not cross a limit
        tilt_pos = min(max(round(tilt / self.res_tilt), s["TN"]), s["TX"])
        with self._lock:
            old = self._goal
            if old is not None and not old.status.done:
                # the unit takes new targets on the fly, so no halt: just retire the old handle
                old._finish(GoalStatus.CANCELLED, "preempted by a newer move_to")
            self._goal = _Move(self, name, pan_pos, tilt_pos)
            return self._goal

    def set_speed(self, speed: float) -> None:
        """Set both axes' speed (rad/s), clipped to [one step/s, limits.max_speed]."""
        speed = min(abs(speed), self.limits.max_speed)
        self.transact(f"PS{max(1, round(speed / self.res_pan))} ")
        self.transact(f"TS{max(1, round(speed / self.res_tilt))} ")

    def state(self) -> PanTiltState:
        pan = int(self._number("PP ")) * self.res_pan
        tilt = int(self._number("TP ")) * self.res_tilt
        goal = self._goal
        return PanTiltState(pan, tilt, moving=goal is not None and not goal.status.done)

    # ------------------------------------------------------------ protocol plumbing

    def transact(self, cmd: str) -> str:
        """Send one command, wait for its reply and return the value text; DriverError otherwise."""
        with self._lock:
            req = self.submit(cmd)
            deadline = time.monotonic() + self.config.reply_timeout + 0.5
            while not req.done and time.monotonic() < deadline:
                self.send_next()
                self.pump()
            if not req.done:
                req.error = f"no reply within {self.config.reply_timeout} s"
        if req.error:
            raise DriverError(f"PTU-46 failed '{cmd.strip()}': {req.error}", source=self.config.port, fix=FIX)
        return req.reply or ""

    def _number(self, cmd: str) -> float:
        reply = self.transact(cmd)
        try:
            return float(reply.split()[-1])
        except (ValueError, IndexError):
            raise DriverError(f"PTU-46 answered '{cmd.strip()}' with {reply!r}, not a number",
                              source=self.config.port, fix=FIX) from None

    def submit(self, cmd: str) -> _Request:
        """Queue a command; it goes out when the unit has answered the one before."""
        req = _Request(cmd)
        if not self.is_connected:
            req.error = f"not connected ({self._broken or 'no port'})"
            return req
        with self._lock:
            self._queue.append(req)
        return req

    def send_next(self) -> None:
        """Write the next queued command if none is awaiting its reply."""
        with self._lock:
            if self._sent or not self._queue:
                return
            req = self._queue.popleft()
            if self._write(req.cmd):
                req.sent_at = time.monotonic()
                self._sent.append(req)
            else:
                req.error = self._broken

    def halt(self) -> None:
        """Send ``H`` at once, ahead of anything queued: stopping beats command synchrony."""
        with self._lock:
            for req in self._queue:
                req.error = "dropped by halt"
            self._queue.clear()
            req = _Request("H ")
            if self._write(req.cmd):
                req.sent_at = time.monotonic()
                self._sent.append(req)

    def pump(self) -> None:
        """Read what has arrived (waiting at most read_timeout) and dispatch it; sends nothing."""
        with self._lock:
            if self._ser is None:
                return
            try:
                data = self._ser.read(self._ser.in_waiting or 1)
            except OSError as exc:  # pyserial's SerialException is an OSError
                self._lose(f"serial error: {exc}")
                return
            for kind, text in self._parser.feed(data):
                self._dispatch(kind, text)
            if self._sent and time.monotonic() - self._sent[0].sent_at > self.config.reply_timeout:
                req = self._sent.popleft()
                req.error = f"no reply to '{req.cmd.strip()}' within {self.config.reply_timeout} s"

    def _dispatch(self, kind: str, text: str) -> None:
        if kind == "garbage":
            self.garbage_count += 1
        elif kind == "limit":
            axis = "pan" if text == "P" else "tilt"
            self.limit_hits.append(text)
            goal = self._goal
            if goal is not None and not goal.status.done:
                self.halt()
                goal.fail(f"PTU-46 {axis} axis hit its limit (!{text})")
        elif self._sent:
            req = self._sent.popleft()
            if kind == "ok":
                req.reply = text
            else:
                req.error = text or "error"
        else:
            self.garbage_count += 1  # a reply nobody asked for

    def _write(self, cmd: str) -> bool:
        if self._ser is None or self._broken:
            return False
        try:
            self._ser.write(cmd.encode("ascii"))
            return True
        except OSError as exc:
            self._lose(f"serial error: {exc}")
            return False

    def _lose(self, reason: str) -> None:
        self._broken = reason
        for req in (*self._sent, *self._queue):
            req.error = reason
        self._sent.clear()
        self._queue.clear()
        goal = self._goal
        if goal is not None:
            goal.fail(f"PTU-46 {reason}")

    def _apply_unit_limits(self) -> None:
        """Narrow the configured limits to the unit's own range."""
        s, lim = self.steps, self.limits
        self.limits = dataclasses.replace(
            lim,
            pan_min=max(lim.pan_min, s["PN"] * self.res_pan), pan_max=min(lim.pan_max, s["PX"] * self.res_pan),
            tilt_min=max(lim.tilt_min, s["TN"] * self.res_tilt), tilt_max=min(lim.tilt_max, s["TX"] * self.res_tilt),
            resolution=self.res_pan)


class _Move(GoalHandle):
    """A move_to in flight: polls PP/TP until both axes are within one step of the goal."""

    def __init__(self, ptu: PTU46, name: str, pan_pos: int, tilt_pos: int):
        super().__init__(name)
        self.ptu, self.target = ptu, {"PP": pan_pos, "TP": tilt_pos}
        self.deadline = time.monotonic() + ptu.config.move_timeout
        self.commands = [ptu.submit(f"PP{pan_pos} "), ptu.submit(f"TP{tilt_pos} ")]
        self.position: dict[str, int] = {}
        self._query: _Request | None = None
        self._next_axis = "PP"
        ptu.send_next()

    def _poll(self) -> None:
        ptu = self.ptu
        ptu.pump()
        if self.status.done:
            return
        for req in self.commands:
            if req.error:
                return self._abort(f"PTU-46 refused '{req.cmd.strip()}': {req.error}")
        q = self._query
        if q is not None and q.done:
            self._query = None
            if q.error:
                return self._abort(f"PTU-46 failed '{q.cmd.strip()}': {q.error}")
            try:
                self.position[q.cmd.strip()] = int(q.reply.split()[-1])
            except (ValueError, IndexError):
                return self._abort(f"PTU-46 answered '{q.cmd.strip()}' with {q.reply!r}")
        acked = all(req.done for req in self.commands)
        if acked and len(self.position) == 2 and all(abs(self.position[a] - t) <= 1 for a, t in self.target.items()):
            return self.succeed()
        if time.monotonic() > self.deadline:
            return self._abort(f"PTU-46 did not reach the goal within {ptu.config.move_timeout} s")
        if acked and self._query is None:
            self._query = ptu.submit(f"{self._next_axis} ")
            self._next_axis = "TP" if self._next_axis == "PP" else "PP"
        ptu.send_next()

    def _abort(self, reason: str) -> None:
        self.ptu.halt()  # halt first: once the handle reads failed, the unit has been told
        self.fail(reason)

    def _cancel(self) -> None:
        self.ptu.halt()
