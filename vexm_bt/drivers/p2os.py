"""Pioneer 3 DX base over the P2OS/ARIA serial protocol (pyserial).

Packets are ``0xFA 0xFB``, a byte count (payload + 2), the payload and a 2-byte checksum.
A command payload is its number, then optionally an argument type (0x3B positive int,
0x1B negative int, 0x2B string) and the argument (ints: 2 bytes, LSB first, magnitude).
The robot answers SYNC0-2 during the handshake, then streams server information packets
(SIPs, type 0x32 stopped / 0x33 moving) at 10 Hz once OPEN. A background thread reads
them, keeps the watchdog fed with PULSE and closes ``move_relative`` on odometry.
"""

from __future__ import annotations

import dataclasses
import math
import threading
import time
from typing import TYPE_CHECKING

from vexm_bt.drivers.base import Base, BaseLimits, Pose2D
from vexm_bt.drivers.goals import DoneGoal, GoalHandle, GoalStatus
from vexm_bt.errors import DriverError

if TYPE_CHECKING:
    import serial

SYNC0, SYNC1, SYNC2 = 0, 1, 2
PULSE, OPEN, CLOSE, ENABLE, VEL, RVEL, STOP = 0, 1, 2, 4, 11, 21, 29
ARG_INT, ARG_NINT, ARG_STR = 0x3B, 0x1B, 0x2B
HEADER = b"\xfa\xfb"
ANGLE_UNIT = 0.001534  # rad per THPOS unit (2 pi / 4096)
FIX = "check the Pioneer is on, the cable and the port (9600 8N1), and that no other program holds it"


@dataclasses.dataclass
class P2OSConfig:
    """Settings of a Pioneer on a serial port."""

    port: str = "/dev/ttyUSB0"
    baud: int = 9600
    limits: BaseLimits = dataclasses.field(default_factory=BaseLimits)
    move_linear: float = 0.3  # m/s cruise speed of move_relative, clipped to the limits
    move_angular: float = math.radians(45)  # rad/s cruise turn rate of move_relative
    decel_linear: float = 0.5  # m/s^2 planned braking, so the base arrives without overshoot
    decel_angular: float = math.radians(120)  # rad/s^2
    gain: float = 4.0  # 1/s: final approach speed = gain * remaining error (stable at the 10 Hz SIP rate)
    distance_tolerance: float = 0.01  # m
    angle_tolerance: float = math.radians(1.0)  # rad
    move_timeout_margin: float = 3.0  # s allowed beyond the nominal move time
    pulse_interval: float = 0.5  # s between PULSEs; the robot stops itself after ~2 s without commands
    sip_timeout: float = 2.0  # s without a SIP before the connection counts as lost
    connect_timeout: float = 3.0  # s for the handshake and the first SIP

    def __post_init__(self) -> None:
        if min(self.move_linear, self.move_angular, self.decel_linear, self.decel_angular, self.gain,
               self.pulse_interval, self.sip_timeout) <= 0:
            raise ValueError("speeds, decelerations, gain, pulse_interval and sip_timeout must be positive")


# ---------------------------------------------------------------- packet codec


def checksum(payload: bytes) -> int:
    """ARIA's checksum: sum of big-endian 16-bit words, an odd last byte XORed in, kept to 16 bits."""
    c = 0
    for i in range(0, len(payload) - 1, 2):
        c = (c + (payload[i] << 8 | payload[i + 1])) & 0xFFFF
    if len(payload) % 2:
        c ^= payload[-1]
    return c


def packet(payload: bytes) -> bytes:
    """Frame a payload: header, count (payload + checksum), payload, checksum high byte first."""
    return HEADER + bytes([len(payload) + 2]) + payload + checksum(payload).to_bytes(2, "big")


def command(number: int, arg: int | str | None = None) -> bytes:
    """A framed command packet with an optional int or string argument."""
    if arg is None:
        return packet(bytes([number]))
    if isinstance(arg, str):
        text = arg.encode("ascii")[:200]
        return packet(bytes([number, ARG_STR, len(text)]) + text)
    arg = max(-32767, min(32767, int(arg)))
    return packet(bytes([number, ARG_INT if arg >= 0 else ARG_NINT]) + abs(arg).to_bytes(2, "little"))


class PacketReader:
    """Splits a byte stream into payloads; skips garbage and bad checksums, resyncing on 0xFA 0xFB."""

    def __init__(self) -> None:
        self._buf = bytearray()
        self.garbage_bytes = 0
        self.bad_checksums = 0

    def feed(self, data: bytes) -> list[bytes]:
        self._buf += data
        out: list[bytes] = []
        buf = self._buf
        while True:
            start = buf.find(HEADER)
            if start < 0:
                keep = 1 if buf.endswith(b"\xfa") else 0  # may be the first half of a header
                self.garbage_bytes += len(buf) - keep
                del buf[:len(buf) - keep]
                break
            if start:
                self.garbage_bytes += start
                del buf[:start]
            if len(buf) < 3:
                break
            count = buf[2]
            if count < 3 or count > 249:  # no room for a payload: not a real header
                self.garbage_bytes += 2
                del buf[:2]
                continue
            if len(buf) < 3 + count:
                break
            payload, cs = bytes(buf[3:1 + count]), int.from_bytes(buf[1 + count:3 + count], "big")
            if checksum(payload) == cs:
                out.append(payload)
                del buf[:3 + count]
            else:
                self.bad_checksums += 1
                del buf[:2]  # the next header may sit inside this broken frame
        return out


@dataclasses.dataclass(frozen=True)
class SIP:
    """The standard server information packet's leading fields."""

    moving: bool
    x_raw: int  # mm, 15 bits, wraps
    y_raw: int
    th_raw: int  # angle units, 12 bits
    left_vel: int  # mm/s
    right_vel: int
    battery: float  # V
    stall_left: bool
    stall_right: bool


def parse_sip(payload: bytes) -> SIP | None:
    """The SIP in a payload, or None when it is some other packet."""
    if len(payload) < 14 or payload[0] not in (0x32, 0x33):
        return None

    def s16(i: int) -> int:
        return int.from_bytes(payload[i:i + 2], "little", signed=True)

    def u16(i: int) -> int:
        return int.from_bytes(payload[i:i + 2], "little")

    stall = u16(12)
    return SIP(moving=payload[0] == 0x33, x_raw=u16(1) & 0x7FFF, y_raw=u16(3) & 0x7FFF, th_raw=u16(5) & 0xFFF,
               left_vel=s16(7), right_vel=s16(9), battery=payload[11] / 10,
               stall_left=bool(stall & 0x0001), stall_right=bool(stall & 0x0100))


def _wrap15(delta: int) -> int:
    """A 15-bit position difference taken the short way round."""
    return (delta + 0x4000) % 0x8000 - 0x4000


def _wrap_angle(a: float) -> float:
    return math.atan2(math.sin(a), math.cos(a))


# ---------------------------------------------------------------- driver


class P2OSBase(Base):
    """A Pioneer 3 DX on a serial port: velocity commands, odometry, battery and stall from SIPs."""

    Config = P2OSConfig

    def __init__(self, config: P2OSConfig | None = None):
        self.config = config or P2OSConfig()
        self.limits = self.config.limits
        self.robot_info: tuple[str, str, str] | None = None  # name, class, subclass from SYNC2
        self.sip: SIP | None = None
        self.reader = PacketReader()
        self.other_packets = 0
        self._pose = Pose2D()
        self._last_raw: tuple[int, int] | None = None
        self._ser: serial.Serial | None = None
        self._write_lock = threading.Lock()
        self._thread: threading.Thread | None = None
        self._running = threading.Event()
        self._first_sip = threading.Event()
        self._last_sip = 0.0
        self._broken: str | None = None
        self._goal: _MoveRelative | None = None

    # ------------------------------------------------------------ Device

    def connect(self) -> None:
        import serial  # only when a Pioneer is actually used

        cfg = self.config
        try:
            self._ser = serial.Serial(cfg.port, cfg.baud, bytesize=8, parity="N", stopbits=1, timeout=0.05,
                                      write_timeout=1.0)
            self._ser.reset_input_buffer()
        except (serial.SerialException, OSError) as exc:
            self._ser = None
            raise DriverError(f"cannot open Pioneer port: {exc}", source=cfg.port, fix=FIX) from None
        self._broken = None
        try:
            self._handshake()
            self._send(command(OPEN))
            self._send(command(ENABLE, 1))
            self._last_sip = time.monotonic()
            self._running.set()
            self._thread = threading.Thread(target=self._io_loop, name="p2os-io", daemon=True)
            self._thread.start()
            if not self._first_sip.wait(cfg.connect_timeout):
                raise DriverError(f"Pioneer sent no SIP within {cfg.connect_timeout} s of OPEN",
                                  source=cfg.port, fix=FIX)
        except DriverError:
            self.disconnect()
            raise

    def disconnect(self) -> None:
        goal = self._goal
        if goal is not None:
            goal.fail("Pioneer disconnected")
        if self._ser is not None and self._broken is None:
            self._send(command(STOP))
            self._send(command(CLOSE))
        self._running.clear()
        if self._thread is not None and self._thread is not threading.current_thread():
            self._thread.join(timeout=1.0)
        self._thread = None
        if self._ser is not None:
            try:
                self._ser.close()
            except OSError:
                pass
        self._ser = None
        self._first_sip.clear()

    @property
    def is_connected(self) -> bool:
        return self._ser is not None and self._broken is None and self._running.is_set()

    def stop(self) -> None:
        """Stop the wheels now (STOP); a running move ends cancelled."""
        goal = self._goal
        if goal is not None and not goal.status.done:
            goal.cancel()  # sends STOP
        elif self.is_connected:
            self._send(command(STOP))

    # ------------------------------------------------------------ Base

    def set_velocity(self, linear: float, angular: float) -> None:
        if not self.is_connected:
            raise DriverError(f"Pioneer not connected ({self._broken or 'call connect() first'})",
                              source=self.config.port, fix=FIX)
        goal = self._goal
        if goal is not None and not goal.status.done:
            goal._finish(GoalStatus.CANCELLED, "preempted by set_velocity")
        self._command_velocity(linear, angular)

    def move_relative(self, forward: float, rotate: float) -> GoalHandle:
        name = f"p2os move_relative({forward:.3f} m, {math.degrees(rotate):.1f} deg)"
        if not self.is_connected:
            return DoneGoal(name, error=f"Pioneer not connected ({self._broken or 'call connect() first'})")
        if abs(forward) > self.limits.max_distance:
            return DoneGoal(name, error=f"refused: {abs(forward):.2f} m is beyond max_distance {self.limits.max_distance} m")
        old = self._goal
        if old is not None and not old.status.done:
            old._finish(GoalStatus.CANCELLED, "preempted by a newer move_relative")
        self._goal = goal = _MoveRelative(self, name, forward, rotate)
        if self.sip is not None:
            goal.step(self.sip)  # start now rather than on the next SIP, up to 100 ms later
        return goal

    def odometry(self) -> Pose2D:
        return dataclasses.replace(self._pose)

    @property
    def battery(self) -> float | None:
        """Battery voltage from the last SIP (V)."""
        return None if self.sip is None else self.sip.battery

    @property
    def stalled(self) -> bool:
        return self.sip is not None and (self.sip.stall_left or self.sip.stall_right)

    # ------------------------------------------------------------ plumbing

    def _command_velocity(self, linear: float, angular: float) -> None:
        linear, angular = self.clip_velocity(linear, angular)
        self._send(command(VEL, round(linear * 1000)))  # mm/s
        self._send(command(RVEL, round(math.degrees(angular))))  # deg/s

    def _halt(self) -> None:
        self._send(command(STOP))

    def _send(self, data: bytes) -> bool:
        ser = self._ser
        if ser is None or self._broken is not None:
            return False
        try:
            with self._write_lock:
                ser.write(data)
            return True
        except OSError as exc:
            self._lose(f"serial error: {exc}")
            return False

    def _read_payloads(self) -> list[bytes]:
        data = self._ser.read(self._ser.in_waiting or 1)
        return self.reader.feed(data)

    def _handshake(self) -> None:
        """SYNC0, SYNC1, SYNC2, each echoed; the SYNC2 reply names the robot."""
        deadline = time.monotonic() + self.config.connect_timeout
        step, closed_once = 0, False
        while step < 3:
            self._send(command(step))
            reply = self._await_sync(step, min(deadline, time.monotonic() + 0.5))
            if reply == "open" and not closed_once:
                # a previous session left the robot open: close it and start again
                self._send(command(CLOSE))
                time.sleep(0.2)
                self._ser.reset_input_buffer()
                step, closed_once = 0, True
            elif isinstance(reply, bytes):
                if step == 2:
                    fields = [f.decode("ascii", "replace") for f in reply[1:].split(b"\0")]
                    self.robot_info = tuple((fields + ["", "", ""])[:3])
                step += 1
            elif time.monotonic() >= deadline:
                raise DriverError(f"Pioneer did not answer SYNC{step} within {self.config.connect_timeout} s",
                                  source=self.config.port, fix=FIX)
            else:
                step = 0  # lost sync: start the handshake over

    def _await_sync(self, step: int, until: float) -> bytes | str | None:
        while time.monotonic() < until:
            try:
                payloads = self._read_payloads()
            except OSError as exc:
                raise DriverError(f"serial error during handshake: {exc}", source=self.config.port, fix=FIX) from None
            for p in payloads:
                if p and p[0] == step:
                    return p
                if parse_sip(p) is not None:
                    return "open"
        return None

    def _io_loop(self) -> None:
        next_pulse = time.monotonic()
        while self._running.is_set():
            try:
                payloads = self._read_payloads()
            except (OSError, TypeError, AttributeError) as exc:  # the port vanished or was closed under us
                if self._running.is_set():
                    self._lose(f"serial error: {exc}")
                    self._send_anyway(command(STOP))  # most likely fails too, but costs nothing to try
                return
            for p in payloads:
                self._handle(p)
            now = time.monotonic()
            if now >= next_pulse:
                self._send(command(PULSE))
                next_pulse = now + self.config.pulse_interval
            if now - self._last_sip > self.config.sip_timeout:
                self._lose(f"no SIP from the robot for over {self.config.sip_timeout} s (connection lost)")
                self._send_anyway(command(STOP))
                return

    def _handle(self, payload: bytes) -> None:
        sip = parse_sip(payload)
        if sip is None:
            self.other_packets += 1
            return
        self._last_sip = time.monotonic()
        self._update_pose(sip)
        self.sip = sip
        self._first_sip.set()
        goal = self._goal
        if goal is not None and not goal.status.done:
            goal.step(sip)

    def _update_pose(self, sip: SIP) -> None:
        if self._last_raw is None:
            x, y = _wrap15(sip.x_raw), _wrap15(sip.y_raw)  # start from the robot's own estimate
        else:
            x = self._pose.x * 1000 + _wrap15(sip.x_raw - self._last_raw[0])
            y = self._pose.y * 1000 + _wrap15(sip.y_raw - self._last_raw[1])
        self._last_raw = (sip.x_raw, sip.y_raw)
        self._pose = Pose2D(x / 1000, y / 1000, _wrap_angle(sip.th_raw * ANGLE_UNIT))

    def _lose(self, reason: str) -> None:
        if self._broken is None:
            self._broken = reason
        goal = self._goal
        if goal is not None:
            goal.fail(f"Pioneer {reason}")

    def _send_anyway(self, data: bytes) -> None:
        """Best-effort write after the link was declared lost (the robot may still listen)."""
        try:
            with self._write_lock:
                self._ser.write(data)
        except (OSError, AttributeError):
            pass


def _approach(err: float, top: float, decel: float, gain: float, least: float) -> float:
    """Speed for a remaining error: cruise, brake at ``decel``, then a proportional tail, never below ``least``."""
    return max(least, min(top, math.sqrt(2 * decel * err), gain * err))


class _MoveRelative(GoalHandle):
    """Rotate, then drive, commanding velocities on each SIP until odometry says done."""

    def __init__(self, base: P2OSBase, name: str, forward: float, rotate: float, now=time.monotonic):
        super().__init__(name)
        self.now = now  # the clock of the deadline (an in-process lab's sim time: vexm_bt.serve.loopback)
        cfg = base.config
        self.base, self.forward = base, forward
        self.v_max, self.w_max = base.clip_velocity(cfg.move_linear, cfg.move_angular)
        self.v_max, self.w_max = abs(self.v_max), abs(self.w_max)
        start = base.odometry()
        self.target_theta = _wrap_angle(start.theta + rotate)
        self.phase = "rotate" if abs(rotate) > cfg.angle_tolerance else "drive"
        self.origin = start
        nominal = abs(rotate) / self.w_max + abs(forward) / self.v_max
        self.timeout = 1.5 * nominal + cfg.move_timeout_margin  # 1.5: braking and the final approach take longer
        self.deadline = now() + self.timeout
        self._lock_step = threading.Lock()

    def step(self, sip: SIP) -> None:
        """One control step, run by the I/O thread on each SIP."""
        self.control(sip.stall_left, sip.stall_right)

    def control(self, stall_left: bool, stall_right: bool) -> None:
        """One control step on the odometry now: a velocity command, or the goal's end."""
        with self._lock_step:
            if self.status.done:
                return
            if stall_left or stall_right:
                side = " and ".join(s for s, f in (("left", stall_left), ("right", stall_right)) if f)
                return self._abort(f"Pioneer {side} wheel stalled")
            if self.now() > self.deadline:
                return self._abort(f"Pioneer move did not finish within {self.timeout:.1f} s")
            cfg, pose = self.base.config, self.base.odometry()
            if self.phase == "rotate":
                err = _wrap_angle(self.target_theta - pose.theta)
                if abs(err) > cfg.angle_tolerance:
                    w = _approach(abs(err), self.w_max, cfg.decel_angular, cfg.gain, math.radians(4))
                    return self.base._command_velocity(0.0, math.copysign(w, err))
                self.phase, self.origin = "drive", pose
            th0 = self.origin.theta
            done = (pose.x - self.origin.x) * math.cos(th0) + (pose.y - self.origin.y) * math.sin(th0)
            err = self.forward - done
            if abs(err) > cfg.distance_tolerance:
                v = _approach(abs(err), self.v_max, cfg.decel_linear, cfg.gain, 0.03)
                return self.base._command_velocity(math.copysign(v, err), 0.0)
            self.base._command_velocity(0.0, 0.0)
            self.succeed()

    def _poll(self) -> None:
        # the I/O thread drives the goal; this only catches a deadline if SIPs stopped coming
        if time.monotonic() > self.deadline + self.base.config.sip_timeout:
            self._abort(f"Pioneer move did not finish within {self.timeout:.1f} s")

    def _abort(self, reason: str) -> None:
        self.base._halt()  # stop first: once the handle reads failed, the robot has been told
        self.fail(reason)

    def _cancel(self) -> None:
        self.base._halt()
