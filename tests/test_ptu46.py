"""PTU-46 driver against the pty emulator: handshake bytes, moves, limits, errors, silence.

Step arithmetic by hand: the emulator reports 185.1428 arc-seconds per step.
60 deg/s = 216000 "/s -> 216000 / 185.1428 = 1166.7 -> 1167 steps/s.
10 deg = 36000 " -> 194.44 -> 194 steps;  -5 deg = -18000 " -> -97.22 -> -97 steps.
"""

from __future__ import annotations

import math
import time

import pytest

from tests.emulators.ptu46 import PTU46Emulator
from vexm_bt.drivers.base import PanTiltLimits
from vexm_bt.drivers.goals import GoalStatus
from vexm_bt.drivers.ptu46 import PTU46, PTU46Config, ReplyParser
from vexm_bt.errors import DriverError

HANDSHAKE = b"FT ED PR TR PN PX TN TX PS1167 TS1167 "


def wait(handle, timeout=3.0):
    """Poll like a tree tick (every 10 ms) until the goal is done; never hangs."""
    deadline = time.monotonic() + timeout
    while not handle.poll().done and time.monotonic() < deadline:
        time.sleep(0.01)
    return handle.status


def wait_for(predicate, timeout=2.0):
    deadline = time.monotonic() + timeout
    while not predicate() and time.monotonic() < deadline:
        time.sleep(0.01)
    return predicate()


@pytest.fixture
def emu():
    with PTU46Emulator() as e:
        yield e


def make(emu, **kw) -> PTU46:
    cfg = PTU46Config(port=emu.port, reply_timeout=0.3, move_timeout=2.0, **kw)
    ptu = PTU46(cfg)
    ptu.connect()
    return ptu


@pytest.fixture
def ptu(emu):
    p = make(emu)
    yield p
    p.disconnect()


def test_handshake_bytes_and_resolution(emu, ptu):
    assert bytes(emu.received) == HANDSHAKE
    assert not emu.echo and emu.terse
    assert ptu.res_pan == pytest.approx(math.radians(185.1428 / 3600))
    assert ptu.steps == {"PN": -3090, "PX": 3090, "TN": -907, "TX": 604}
    # the unit's tilt max (604 steps = 31.06 deg) is wider than the default 31 deg: the tighter wins
    assert ptu.limits.tilt_max == pytest.approx(math.radians(31))
    assert ptu.limits.tilt_min == pytest.approx(-907 * ptu.res_tilt)


def test_move_succeeds_with_exact_bytes(emu, ptu):
    start = len(emu.received)
    h = ptu.move_to(math.radians(10), math.radians(-5))
    assert h.status is GoalStatus.RUNNING
    assert wait(h) is GoalStatus.SUCCEEDED, h.reason
    sent = bytes(emu.received[start:])
    assert sent.startswith(b"PP194 TP-97 ")
    assert set(sent[len(b"PP194 TP-97 "):].split()) <= {b"PP", b"TP"}  # then only position queries
    assert emu.target == {"P": 194, "T": -97}
    st = ptu.state()  # done means within one step of the commanded steps
    assert st.pan == pytest.approx(194 * ptu.res_pan, abs=1.01 * ptu.res_pan)
    assert st.tilt == pytest.approx(-97 * ptu.res_tilt, abs=1.01 * ptu.res_tilt)


def test_poll_sends_at_most_one_command(emu, ptu):
    writes: list[str] = []
    real_write = ptu._write
    ptu._write = lambda cmd: writes.append(cmd) or real_write(cmd)
    h = ptu.move_to(math.radians(2), 0.0)
    assert writes == ["PP39 "]  # 2 deg = 7200 " / 185.1428 = 38.9 -> 39; TP waits for the '*'
    for _ in range(200):
        before = len(writes)
        if h.poll().done:
            break
        assert len(writes) - before <= 1
        time.sleep(0.01)
    assert h.status is GoalStatus.SUCCEEDED
    assert writes[1] == "TP0 "


def test_out_of_range_refused_before_sending(emu, ptu):
    start = len(emu.received)
    h = ptu.move_to(math.radians(170), 0.0)
    assert h.status is GoalStatus.FAILED
    assert "refused" in h.reason and "pan 170.0 deg" in h.reason
    h = ptu.move_to(0.0, math.radians(40))
    assert h.status is GoalStatus.FAILED and "tilt" in h.reason
    time.sleep(0.05)
    assert bytes(emu.received[start:]) == b""


def test_yaml_limits_narrow_the_range(emu):
    ptu = make(emu, limits=PanTiltLimits(pan_min=math.radians(-20), pan_max=math.radians(20)))
    try:
        assert ptu.move_to(math.radians(30), 0).status is GoalStatus.FAILED
        assert wait(ptu.move_to(math.radians(15), 0)) is GoalStatus.SUCCEEDED
    finally:
        ptu.disconnect()


def test_error_reply_fails_and_halts(emu, ptu):
    emu.error_next = "Maximum allowable Pan position exceeded"
    h = ptu.move_to(math.radians(5), 0.0)
    assert wait(h) is GoalStatus.FAILED
    assert "Maximum allowable Pan position exceeded" in h.reason and "PP97" in h.reason
    assert wait_for(lambda: "H" in emu.commands)


def test_unsolicited_limit_hit_fails_and_halts(emu, ptu):
    emu.freeze = True  # keep the goal running until the limit arrives
    h = ptu.move_to(math.radians(30), 0.0)
    h.poll()
    emu.inject_limit("P")
    assert wait(h) is GoalStatus.FAILED
    assert "pan axis hit its limit (!P)" in h.reason
    assert ptu.limit_hits == ["P"]
    assert wait_for(lambda: "H" in emu.commands)


def test_limit_hit_mid_line_is_recognised():
    events = ReplyParser().feed(b"* 1!T2\r\n")
    assert ("limit", "T") in events and ("ok", "12") in events


def test_garbage_is_skipped_and_counted(emu, ptu):
    emu.garbage_next = b"\x00\xfe#~\r\n"
    h = ptu.move_to(math.radians(3), 0.0)
    assert wait(h) is GoalStatus.SUCCEEDED, h.reason
    assert ptu.garbage_count == 1


def test_silence_times_out_and_halts(emu, ptu):
    emu.silent = True
    h = ptu.move_to(math.radians(3), 0.0)
    assert wait(h) is GoalStatus.FAILED
    assert "no reply to 'PP58'" in h.reason  # 3 deg = 10800 " / 185.1428 = 58.3 -> 58
    assert wait_for(lambda: emu.commands[-1] == "H")


def test_move_timeout_halts(emu):
    ptu = make(emu)
    ptu.config.move_timeout = 0.3
    try:
        emu.freeze = True
        h = ptu.move_to(math.radians(20), 0.0)
        assert wait(h) is GoalStatus.FAILED and "within 0.3 s" in h.reason
        assert wait_for(lambda: "H" in emu.commands)
    finally:
        ptu.disconnect()


def test_cancel_sends_halt(emu, ptu):
    emu.freeze = True
    h = ptu.move_to(math.radians(20), 0.0)
    h.poll()
    h.cancel()
    assert h.status is GoalStatus.CANCELLED
    assert wait_for(lambda: "H" in emu.commands)


def test_set_speed_clipped_to_limit(emu, ptu):
    start = len(emu.received)
    ptu.set_speed(math.radians(1000))  # above max_speed 300 deg/s: 1080000 / 185.1428 = 5833.3 -> 5833
    assert bytes(emu.received[start:]) == b"PS5833 TS5833 "


def test_connect_to_silent_unit_raises(emu):
    emu.silent = True
    with pytest.raises(DriverError, match="'FT'.*no reply"):
        make(emu)


def test_hang_up_fails_goal(emu, ptu):
    emu.freeze = True
    h = ptu.move_to(math.radians(20), 0.0)
    h.poll()
    emu.hang_up()
    assert wait(h) is GoalStatus.FAILED
    assert "PTU-46 serial error" in h.reason
    assert not ptu.is_connected
    assert ptu.move_to(0.0, 0.0).status is GoalStatus.FAILED
