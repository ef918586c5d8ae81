"""A Pioneer 3 DX (P2OS firmware) emulator on a pseudo-terminal.

It has its own packet code (not the driver's), so the tests check the driver against an
independent reading of the protocol. The wheels are a :class:`P2OSBackend`: by default the
emulator integrates the commanded velocities itself (the driver tests); ``vexm sim serve``
gives it one that drives the simulated base and reports its odometry.
"""

from __future__ import annotations

import math
import time
from typing import Protocol

from vexm_bt.emulate.serial_pty import PtyDevice

HALF_TRACK = 0.165  # m, half the P3-DX wheel track, for the wheel speeds it reports


class P2OSBackend(Protocol):
    """What moves when the Pioneer is told to: called from the emulator's thread on every tick."""

    def drive(self, linear: float, angular: float) -> None:
        """The wheels' commanded velocities now (m/s, rad/s); zero when stopped, closed or disabled."""

    def odometry(self) -> tuple[float, float, float]:
        """The pose the robot's odometry reports: x, y (m), heading (rad)."""

    def stalled(self) -> bool:
        """Whether the wheels push against something (the SIP's stall flags)."""


def checksum(data: bytes) -> int:
    total = 0
    n = len(data)
    i = 0
    while n > 1:
        total = (total + ((data[i] << 8) | data[i + 1])) & 0xFFFF
        i, n = i + 2, n - 2
    if n:
        total ^= data[i]
    return total


def frame(payload: bytes) -> bytes:
    cs = checksum(payload)
    return bytes([0xFA, 0xFB, len(payload) + 2]) + payload + bytes([cs >> 8, cs & 0xFF])


class P2OSEmulator(PtyDevice):
    """Handshake, OPEN/CLOSE, ENABLE, VEL/RVEL/STOP, PULSE; SIPs at ``sip_hz`` from the odometry.

    Switches: ``bad_checksums`` (corrupt the next N SIPs), ``garbage`` (bytes sent before the
    next SIP), ``stall`` (wheels stall: flags set, no motion), ``freeze`` (no motion, no flags),
    ``silent`` (no more SIPs; commands are still read and recorded). ``watchdog``: seconds
    without any packet after which the robot stops itself, as the firmware does (None: never).
    """

    def __init__(self, *, name: str = "emu-p3dx", sip_hz: float = 10.0, x_mm: float = 0.0, y_mm: float = 0.0,
                 theta: float = 0.0, battery_dv: int = 125, backend: P2OSBackend | None = None,
                 watchdog: float | None = None):
        super().__init__()
        self.name, self.sip_period, self.battery_dv = name, 1.0 / sip_hz, battery_dv
        self.backend, self.watchdog = backend, watchdog
        self.x, self.y, self.th = x_mm, y_mm, theta  # mm, mm, rad
        if backend is not None:
            self._read_odometry()
        self.state = "sync0"
        self.enabled = False
        self.v, self.w = 0, 0  # commanded mm/s, deg/s
        self.packets: list[bytes] = []  # every valid frame received, whole
        self.bad_frames = 0
        self.sips_sent = 0
        self.bad_checksums = 0
        self.garbage: bytes | None = None
        self.stall = self.freeze = self.silent = False
        self._inbuf = bytearray()
        self._last_tick: float | None = None
        self._last_packet: float | None = None
        self._next_sip = 0.0

    def commands(self) -> list[int]:
        return [p[3] for p in self.packets]

    # ------------------------------------------------------------ emulator thread

    def on_bytes(self, data: bytes) -> None:
        buf = self._inbuf
        buf += data
        while True:
            i = buf.find(b"\xfa\xfb")
            if i < 0 or len(buf) < i + 3 or len(buf) < i + 3 + buf[i + 2]:
                break
            del buf[:i]
            n = buf[2]
            whole = bytes(buf[:3 + n])
            del buf[:3 + n]
            payload = whole[3:-2]
            if checksum(payload) != int.from_bytes(whole[-2:], "big"):
                self.bad_frames += 1
                continue
            self.packets.append(whole)
            self._last_packet = time.monotonic()
            self._command(payload)

    def _command(self, p: bytes) -> None:
        cmd = p[0]
        arg = None
        if len(p) >= 4 and p[1] in (0x3B, 0x1B):
            arg = int.from_bytes(p[2:4], "little") * (1 if p[1] == 0x3B else -1)
        if self.state != "open":
            if cmd == 0:  # SYNC0 restarts the handshake from any state
                self.write(frame(b"\x00"))
                self.state = "sync1"
            elif self.state == "sync1" and cmd == 1:
                self.write(frame(b"\x01"))
                self.state = "sync2"
            elif self.state == "sync2" and cmd == 2:
                self.write(frame(b"\x02" + self.name.encode() + b"\0Pioneer\0p3dx-sh\0"))
                self.state = "ready"
            elif self.state == "ready" and cmd == 1:
                self.state = "open"
            else:
                self.state = "sync0"
            return
        if cmd == 2:  # CLOSE
            self.state, self.v, self.w, self.enabled = "sync0", 0, 0, False
        elif cmd == 4:
            self.enabled = arg == 1
        elif cmd == 11 and arg is not None:
            self.v = arg
        elif cmd == 21 and arg is not None:
            self.w = arg
        elif cmd == 29:
            self.v = self.w = 0

    def tick(self, now: float) -> None:
        dt = 0.0 if self._last_tick is None else now - self._last_tick
        self._last_tick = now
        if self._last_packet is None:
            self._last_packet = now
        if self.watchdog is not None and (self.v or self.w) and now - self._last_packet > self.watchdog:
            self.v = self.w = 0  # no word from the client: the firmware stops the wheels
        moving = self.state == "open" and self.enabled and not (self.stall or self.freeze)
        if self.backend is not None:
            self.backend.drive(self.v / 1000 if moving else 0.0, math.radians(self.w) if moving else 0.0)
            self._read_odometry()
        elif moving:
            self.th += math.radians(self.w) * dt
            self.x += self.v * math.cos(self.th) * dt
            self.y += self.v * math.sin(self.th) * dt
        if self.state == "open" and not self.silent and now >= self._next_sip:
            self._next_sip = now + self.sip_period
            self._send_sip(moving)

    def _read_odometry(self) -> None:
        x, y, th = self.backend.odometry()
        self.x, self.y, self.th = x * 1000, y * 1000, th

    def _send_sip(self, moving: bool) -> None:
        v, w = (self.v, self.w) if moving else (0, 0)
        left = round(v - math.radians(w) * HALF_TRACK * 1000)
        right = round(v + math.radians(w) * HALF_TRACK * 1000)
        stall = 0x0101 if self.stall or (self.backend is not None and self.backend.stalled()) else 0
        th_units = round(self.th / 0.001534) & 0xFFF
        payload = bytes([0x33 if moving and (v or w) else 0x32])
        payload += (round(self.x) & 0x7FFF).to_bytes(2, "little") + (round(self.y) & 0x7FFF).to_bytes(2, "little")
        payload += th_units.to_bytes(2, "little")
        payload += left.to_bytes(2, "little", signed=True) + right.to_bytes(2, "little", signed=True)
        payload += bytes([self.battery_dv]) + stall.to_bytes(2, "little")
        payload += b"\x00\x00" + b"\x01\x00" + b"\x00" + b"\x00"  # control, flags, compass, no sonars
        packet = frame(payload)
        if self.bad_checksums:
            self.bad_checksums -= 1
            packet = packet[:-1] + bytes([packet[-1] ^ 0x55])
        if self.garbage is not None:
            packet = self.garbage + packet
            self.garbage = None
        self.sips_sent += 1
        self.write(packet)
