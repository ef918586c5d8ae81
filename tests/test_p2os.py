"""P2OS driver against the pty emulator: packet bytes, handshake, SIPs, moves, faults.

Checksum by hand for VEL 200 mm/s: payload 0B 3B C8 00 (VEL=11, positive int, 200 = 0x00C8
LSB first). Words 0x0B3B + 0xC800 = 0xD33B, sent high byte first: D3 3B. With the count
(payload 4 + checksum 2 = 6): FA FB 06 0B 3B C8 00 D3 3B.
"""

from __future__ import annotations

import math
import time

import pytest

from tests.emulators.p2os import P2OSEmulator
from vexm_bt.drivers.base import BaseLimits
from vexm_bt.drivers.goals import GoalStatus
from vexm_bt.drivers.p2os import P2OSBase, P2OSConfig, PacketReader, checksum, command, parse_sip
from vexm_bt.errors import DriverError

SYNC0 = bytes.fromhex("FAFB 03 00 0000")
SYNC1 = bytes.fromhex("FAFB 03 01 0001")
SYNC2 = bytes.fromhex("FAFB 03 02 0002")
OPEN = bytes.fromhex("FAFB 03 01 0001")
ENABLE_1 = bytes.fromhex("FAFB 06 04 3B 0100 053B")  # 0x043B + 0x0100 = 0x053B
STOP = bytes.fromhex("FAFB 03 1D 001D")
CLOSE = bytes.fromhex("FAFB 03 02 0002")
PULSE = bytes.fromhex("FAFB 03 00 0000")


def wait(handle, timeout=4.0):
    deadline = time.monotonic() + timeout
    while not handle.poll().done and time.monotonic() < deadline:
        time.sleep(0.01)
    return handle.status


def wait_for(predicate, timeout=2.0):
    deadline = time.monotonic() + timeout
    while not predicate() and time.monotonic() < deadline:
        time.sleep(0.01)
    return predicate()


def saw(emu, pkt: bytes, after: int = 0) -> bool:
    return pkt in emu.packets[after:]


@pytest.fixture
def emu():
    with P2OSEmulator() as e:
        yield e


def make(emu, **kw) -> P2OSBase:
    cfg = dict(port=emu.port, move_linear=0.5, move_angular=math.radians(90), move_timeout_margin=1.0,
               pulse_interval=0.2, sip_timeout=0.5, connect_timeout=1.5)
    cfg.update(kw)
    base = P2OSBase(P2OSConfig(**cfg))
    base.connect()
    return base


@pytest.fixture
def base(emu):
    b = make(emu)
    yield b
    b.disconnect()


# ------------------------------------------------------------ codec


def test_checksum_and_packets_by_hand():
    assert checksum(bytes.fromhex("0B3BC800")) == 0xD33B
    assert checksum(b"\x1d") == 0x001D  # odd length: the lone byte is XORed in
    assert command(11, 200) == bytes.fromhex("FAFB 06 0B 3B C800 D33B")
    assert command(11, -200) == bytes.fromhex("FAFB 06 0B 1B C800 D31B")  # 0x0B1B + 0xC800
    assert command(29) == STOP
    # string argument: 0x2B, length, text. Payload 2A 2B 02 68 69: 0x2A2B + 0x0268 = 0x2C93, ^ 0x69 = 0x2CFA
    assert command(42, "hi") == bytes.fromhex("FAFB 07 2A 2B 02 6869 2CFA")


def test_reader_skips_garbage_and_bad_checksums():
    r = PacketReader()
    good = command(11, 200)
    bad = good[:-1] + b"\x00"
    out = r.feed(b"\x01\x02\xfa" + bad + b"junk" + good[:4])
    assert out == [] and r.bad_checksums == 1
    assert r.feed(good[4:]) == [bytes.fromhex("0B3BC800")]
    assert r.garbage_bytes > 0


def test_parse_sip_fields():
    payload = bytes.fromhex("33" "FF7F" "0100" "0004" "F6FF" "0A00" "7D" "0101") + bytes(6)
    sip = parse_sip(payload)
    assert sip.moving and sip.x_raw == 0x7FFF and sip.y_raw == 1 and sip.th_raw == 1024
    assert (sip.left_vel, sip.right_vel) == (-10, 10)
    assert sip.battery == pytest.approx(12.5) and sip.stall_left and sip.stall_right


# ------------------------------------------------------------ against the emulator


def test_handshake_open_enable_and_pulse(emu, base):
    assert wait_for(lambda: len(emu.packets) >= 5)  # ENABLE may still be in the pty when the first SIP comes
    assert emu.packets[:5] == [SYNC0, SYNC1, SYNC2, OPEN, ENABLE_1]
    assert base.robot_info == ("emu-p3dx", "Pioneer", "p3dx-sh")
    assert wait_for(lambda: emu.packets[5:].count(PULSE) >= 2, timeout=1.0)  # watchdog fed every 0.2 s
    assert base.battery == pytest.approx(12.5)
    assert not base.stalled


def test_disconnect_stops_and_closes(emu):
    base = make(emu)
    n = len(emu.packets)
    base.disconnect()
    assert wait_for(lambda: emu.packets[n:][-2:] == [STOP, CLOSE])
    assert not base.is_connected


def test_set_velocity_exact_bytes_and_clipping(emu):
    base = make(emu, limits=BaseLimits(max_linear=0.5))
    try:
        n = len(emu.packets)
        base.set_velocity(0.2, -0.5)
        # RVEL: -0.5 rad/s = -28.6 deg/s -> -29 = 0x1D, negative: 15 1B 1D 00; 0x151B + 0x1D00 = 0x321B
        assert wait_for(lambda: saw(emu, bytes.fromhex("FAFB 06 15 1B 1D00 321B"), n))
        assert saw(emu, bytes.fromhex("FAFB 06 0B 3B C800 D33B"), n)
        n = len(emu.packets)
        base.set_velocity(2.0, 0.0)  # clipped to 0.5 m/s: 500 = 0x01F4 -> 0x0B3B + 0xF401 = 0xFF3C
        assert wait_for(lambda: saw(emu, bytes.fromhex("FAFB 06 0B 3B F401 FF3C"), n))
        assert wait_for(lambda: emu.v == 500)
    finally:
        base.disconnect()


def test_move_relative_succeeds_on_odometry(emu, base):
    h = base.move_relative(0.2, math.radians(30))
    assert h.status is GoalStatus.RUNNING
    assert wait(h) is GoalStatus.SUCCEEDED, h.reason
    pose = base.odometry()
    assert pose.theta == pytest.approx(math.radians(30), abs=math.radians(2))
    assert math.hypot(pose.x, pose.y) == pytest.approx(0.2, abs=0.02)
    assert math.hypot(emu.x, emu.y) == pytest.approx(200, abs=20)
    assert emu.th == pytest.approx(math.radians(30), abs=math.radians(2))
    assert wait_for(lambda: emu.v == 0 and emu.w == 0)


def test_odometry_handles_15_bit_wrap():
    with P2OSEmulator(x_mm=32700) as emu:  # 68 mm short of the 15-bit wrap at 32768
        base = make(emu)
        try:
            x0 = base.odometry().x
            assert wait(base.move_relative(0.2, 0.0)) is GoalStatus.SUCCEEDED
            assert base.odometry().x - x0 == pytest.approx(0.2, abs=0.02)
            assert round(emu.x) > 32768  # the robot's raw x really wrapped
        finally:
            base.disconnect()


def test_move_beyond_max_distance_refused_before_sending(emu):
    base = make(emu, limits=BaseLimits(max_distance=1.0))
    try:
        n = len(emu.packets)
        h = base.move_relative(2.0, 0.0)
        assert h.status is GoalStatus.FAILED and "max_distance" in h.reason
        time.sleep(0.1)
        assert not [p for p in emu.packets[n:] if p[3] in (11, 21)]  # no VEL, no RVEL
    finally:
        base.disconnect()


def test_stall_fails_and_stops(emu, base):
    h = base.move_relative(1.0, 0.0)
    time.sleep(0.15)
    n = len(emu.packets)
    emu.stall = True
    assert wait(h) is GoalStatus.FAILED
    assert "wheel stalled" in h.reason
    assert wait_for(lambda: saw(emu, STOP, n))
    assert base.stalled


def test_timeout_fails_and_stops(emu):
    base = make(emu, move_timeout_margin=0.3)
    try:
        emu.freeze = True  # wheels turn nowhere, no stall flag
        h = base.move_relative(0.1, 0.0)  # nominal 0.1 m / 0.5 m/s = 0.2 s; 1.5 * 0.2 + 0.3 s margin = 0.6 s
        assert wait(h) is GoalStatus.FAILED
        assert "did not finish within 0.6 s" in h.reason
        assert wait_for(lambda: saw(emu, STOP))
    finally:
        base.disconnect()


def test_cancel_stops(emu, base):
    h = base.move_relative(1.0, 0.0)
    time.sleep(0.15)
    n = len(emu.packets)
    h.cancel()
    assert h.status is GoalStatus.CANCELLED
    assert wait_for(lambda: saw(emu, STOP, n))


def test_bad_checksums_and_garbage_are_counted_and_survived(emu, base):
    emu.bad_checksums = 3
    emu.garbage = b"\x00\x13\xfa\x99noise"
    h = base.move_relative(0.1, 0.0)
    assert wait(h) is GoalStatus.SUCCEEDED, h.reason
    assert base.reader.bad_checksums == 3
    assert base.reader.garbage_bytes >= 8


def test_silence_is_a_lost_connection(emu, base):
    h = base.move_relative(1.0, 0.0)
    time.sleep(0.15)
    n = len(emu.packets)
    emu.silent = True
    assert wait(h, timeout=2.0) is GoalStatus.FAILED
    assert "no SIP" in h.reason and "connection lost" in h.reason
    assert wait_for(lambda: saw(emu, STOP, n))
    assert not base.is_connected
    assert base.move_relative(0.1, 0).status is GoalStatus.FAILED
    with pytest.raises(DriverError, match="not connected"):
        base.set_velocity(0.1, 0.0)


def test_serial_error_fails_goal(emu, base):
    h = base.move_relative(1.0, 0.0)
    time.sleep(0.15)
    emu.hang_up()
    assert wait(h, timeout=2.0) is GoalStatus.FAILED
    assert "serial error" in h.reason or "no SIP" in h.reason


def test_connect_to_silent_robot_raises(emu):
    emu.silent = True
    emu.state = "never"  # answers no SYNC either
    emu._command = lambda p: None
    with pytest.raises(DriverError, match="did not answer SYNC0"):
        make(emu, connect_timeout=0.6)
