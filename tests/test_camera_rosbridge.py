"""Xtion driver through roslibpy against openni2_launch-style topics on the local rosbridge emulator."""

from __future__ import annotations

import contextlib
import re
import textwrap
import time
from pathlib import Path

import numpy as np
import pytest

pytest.importorskip("roslibpy")
pytest.importorskip("websockets")
cv2 = pytest.importorskip("cv2")

from tests.emulators import camera_topics as ct  # noqa: E402
from tests.emulators.rosbridge import KinovaRosbridgeEmulator  # noqa: E402
from vexm_bt.drivers.base import Intrinsics  # noqa: E402
from vexm_bt.drivers.registry import load_robot, parse_robot  # noqa: E402
from vexm_bt.drivers.xtion_rosbridge import XtionConfig, XtionRosbridge  # noqa: E402
from vexm_bt.errors import DriverError, VexmError  # noqa: E402

ROOT = Path(__file__).resolve().parents[1]
K = (570.3, 571.9, 314.5, 235.5)  # fx, fy, cx, cy: all different, so a swapped index shows
RNG = np.random.default_rng(0)


@pytest.fixture(scope="module")
def emu():
    with KinovaRosbridgeEmulator() as e:
        yield e


@contextlib.contextmanager
def camera(emu, *, compressed=False, **config):
    cam = XtionRosbridge(XtionConfig(port=emu.port, image_transport="compressed" if compressed else "raw",
                                     connect_timeout=3.0, **config))
    c = cam.config
    topics = ct.XtionTopics(emu, c.colour_topic, c.depth_topic, c.info_topic, compressed=compressed)
    cam.connect()
    try:
        assert topics.wait_subscribed(), "driver did not subscribe to the three topics"
        yield cam, topics
    finally:
        topics.close()
        cam.disconnect()


def scene(w=64, h=48):
    rgb = RNG.integers(0, 256, (h, w, 3), dtype=np.uint8)
    mm = RNG.integers(400, 8000, (h, w)).astype(np.uint16)
    mm[::7, ::5] = 0  # no reading
    return rgb, mm


def error_of(cam) -> DriverError:
    with pytest.raises(DriverError) as info:
        cam.read()
    assert "\n" not in str(info.value) and info.value.fix
    return info.value


# ------------------------------------------------------------ raw encodings


def test_rgb8_and_16uc1_full_size_round_trip_exactly(emu):
    rgb, mm = scene(640, 480)  # the Xtion's VGA: over a megabyte of base64 a message
    with camera(emu) as (cam, topics):
        topics.frame(rgb, mm, stamp=1000.25, k=K)
        frame = cam.read()
    assert frame.rgb.dtype == np.uint8 and np.array_equal(frame.rgb, rgb)
    assert frame.rgb.flags.writeable and frame.depth.flags.writeable  # callers may draw on them, as on the sim's
    assert frame.depth.dtype == np.float32 and np.array_equal(frame.depth, mm.astype(np.float32) / np.float32(1000))
    assert (frame.depth[mm == 0] == 0).all() and frame.depth[1, 1] == np.float32(mm[1, 1] / 1000)
    assert frame.stamp == pytest.approx(1000.25)
    assert frame.intrinsics == Intrinsics(640, 480, *K)


@pytest.mark.parametrize("colour, depth_encoding, bigendian, pad", [
    ("bgr8", "16UC1", False, 0),
    ("rgb8", "16UC1", True, 6),
    ("bgr8", "32FC1", False, 4),
    ("rgb8", "32FC1", True, 0),
])
def test_raw_encodings_step_and_byte_order(emu, colour, depth_encoding, bigendian, pad):
    rgb, mm = scene()
    if depth_encoding == "32FC1":
        depth = (mm / 1000).astype(np.float32)
        depth[mm == 0] = np.nan  # openni2's float depth marks no reading with NaN
        depth[0, 0] = 0.0
        expected = np.nan_to_num(depth, nan=0.0)
    else:
        depth, expected = mm, mm.astype(np.float32) / np.float32(1000)
    with camera(emu) as (cam, topics):
        t = time.time()
        topics.publish("colour", ct.image(rgb, colour, t, bigendian=bigendian, pad=pad))
        topics.publish("depth", ct.image(depth, depth_encoding, t, bigendian=bigendian, pad=pad))
        topics.publish("info", ct.camera_info(64, 48, *K, t))
        frame = cam.read()
    assert np.array_equal(frame.rgb, rgb)
    assert np.array_equal(frame.depth, expected) and not np.isnan(frame.depth).any()


# ------------------------------------------------------------ compressed


def test_compressed_jpeg_colour_and_compressed_depth_png(emu):
    rgb = np.zeros((48, 64, 3), np.uint8)
    rgb[:, :32] = (220, 30, 30)  # red left, blue right: a channel swap would show
    rgb[:, 32:] = (20, 40, 200)
    _, mm = scene()
    with camera(emu, compressed=True) as (cam, topics):
        topics.frame(rgb, mm, colour="jpeg", k=K)
        frame = cam.read()
    assert cam.feeds["colour"].name == ct.COLOUR + "/compressed"
    assert cam.feeds["depth"].name == ct.DEPTH + "/compressedDepth"
    assert np.abs(frame.rgb.astype(int) - rgb).mean() < 4  # jpeg is lossy
    assert frame.rgb[10, 5, 0] > 180 and frame.rgb[10, 60, 2] > 160
    assert np.array_equal(frame.depth, mm.astype(np.float32) / np.float32(1000))  # png is not
    assert frame.intrinsics == Intrinsics(64, 48, *K)


def test_compressed_png_colour_and_32fc1_inverse_depth(emu):
    rgb, mm = scene()
    depth = (mm / 1000).astype(np.float32)
    depth[mm == 0] = np.nan
    with camera(emu, compressed=True) as (cam, topics):
        topics.frame(rgb, depth, colour="png", depth_encoding="32FC1")
        frame = cam.read()
    assert np.array_equal(frame.rgb, rgb)
    seen = mm > 0
    assert (frame.depth[~seen] == 0).all()
    # inverse-depth quantisation: the step at z is about z^2 / (q (q + 1)) with q = 100
    assert np.abs(frame.depth[seen] - depth[seen]).max() < 0.01


# ------------------------------------------------------------ pairing, sizes, intrinsics


def test_newest_colour_pairs_with_nearest_depth_by_stamp(emu):
    rgb, mm = scene()
    t = 5000.0
    with camera(emu) as (cam, topics):
        for dt, value in ((-0.2, 1000), (0.01, 2000), (0.3, 3000)):
            topics.publish("depth", ct.image(np.full_like(mm, value), "16UC1", t + dt))
        topics.publish("colour", ct.image(rgb, "rgb8", t - 1.0))
        topics.publish("colour", ct.image(rgb[::-1].copy(), "rgb8", t))
        topics.publish("info", ct.camera_info(64, 48, *K, t))
        frame = cam.read()
    assert frame.stamp == pytest.approx(t) and np.array_equal(frame.rgb, rgb[::-1])
    assert (frame.depth == 2.0).all() and frame.meta["depth_stamp"] == pytest.approx(t + 0.01)


def test_a_colour_whose_depth_has_not_come_waits_for_it(emu):
    """The newest colour image came before its depth (the bigger message): the frame is the pair before it, not
    that colour with an older depth (the scene as it was a frame ago: the head still moving)."""
    rgb, mm = scene()
    t = 6000.0
    with camera(emu) as (cam, topics):
        topics.publish("depth", ct.image(np.full_like(mm, 1500), "16UC1", t - 0.2))
        topics.publish("colour", ct.image(rgb, "rgb8", t - 0.2))
        topics.publish("colour", ct.image(rgb[::-1].copy(), "rgb8", t))
        topics.publish("info", ct.camera_info(64, 48, *K, t))
        frame = cam.read()
        assert frame.stamp == pytest.approx(t - 0.2) and np.array_equal(frame.rgb, rgb) and (frame.depth == 1.5).all()
        topics.publish("depth", ct.image(np.full_like(mm, 2500), "16UC1", t))
        deadline = time.monotonic() + 2.0
        while cam.read().stamp != pytest.approx(t) and time.monotonic() < deadline:
            time.sleep(0.01)
        frame = cam.read()
    assert frame.stamp == pytest.approx(t) and np.array_equal(frame.rgb, rgb[::-1]) and (frame.depth == 2.5).all()


def test_streams_never_in_step_pair_as_close_as_they_come(emu):
    rgb, mm = scene()
    t = 7000.0
    with camera(emu, sync_slop=0.005) as (cam, topics):
        topics.publish("depth", ct.image(np.full_like(mm, 1000), "16UC1", t - 0.05))
        topics.publish("depth", ct.image(np.full_like(mm, 2000), "16UC1", t - 0.012))
        topics.publish("colour", ct.image(rgb, "rgb8", t))
        topics.publish("info", ct.camera_info(64, 48, *K, t))
        frame = cam.read()
    assert frame.stamp == pytest.approx(t) and (frame.depth == 2.0).all()


def test_depth_of_another_size_names_both_topics(emu):
    rgb, mm = scene()
    with camera(emu, depth_topic="/camera/depth/image_raw") as (cam, topics):
        t = time.time()
        topics.publish("colour", ct.image(rgb, "rgb8", t))
        topics.publish("depth", ct.image(mm[::2, ::2].copy(), "16UC1", t))
        topics.publish("info", ct.camera_info(64, 48, *K, t))
        err = error_of(cam)
    assert f"colour {ct.COLOUR} is 64x48 but depth /camera/depth/image_raw is 32x24" in str(err)
    assert "depth_registration:=true" in err.fix


def test_camera_info_of_another_size(emu):
    rgb, mm = scene()
    with camera(emu) as (cam, topics):
        t = time.time()
        topics.publish("colour", ct.image(rgb, "rgb8", t))
        topics.publish("depth", ct.image(mm, "16UC1", t))
        topics.publish("info", ct.camera_info(640, 480, *K, t))
        err = error_of(cam)
    assert f"camera_info {ct.INFO} is for 640x480 but colour {ct.COLOUR} is 64x48" in str(err)


# ------------------------------------------------------------ stalls and garbage


def test_stalled_depth_raises_within_its_deadline(emu):
    rgb, mm = scene()
    with camera(emu, stale_after=0.3) as (cam, topics):
        topics.frame(rgb, mm)
        topics.stream(rate_hz=30)
        time.sleep(0.4)  # longer than stale_after: the stream keeps it fresh
        assert cam.read().depth.shape == (48, 64)
        topics.stalled.add("depth")
        t0 = time.monotonic()
        while True:
            try:
                cam.read()
            except DriverError as exc:
                err, took = exc, time.monotonic() - t0
                break
            assert time.monotonic() - t0 < 1.0, "no error for a stalled depth topic"
            time.sleep(0.02)
    assert 0.25 < took < 0.3 + 0.3  # stale_after, plus the stream's period and a loaded machine's slack
    assert re.match(rf"ws://localhost:{emu.port}: {ct.DEPTH} stalled: no new valid message for 0\.\d s \(stale_after 0.3 s\)",
                    str(err)), str(err)
    assert f"rostopic hz {ct.DEPTH}" in err.fix


def test_no_messages_at_all(emu):
    with camera(emu, stale_after=0.3) as (cam, _topics):
        t0 = time.monotonic()
        err = error_of(cam)
        took = time.monotonic() - t0
    assert 0.2 < took < 0.6  # waited for the first messages, then gave up
    assert f"no message on {ct.COLOUR} in 0.3 s since connect" in str(err) and "openni2_launch" in err.fix


@pytest.mark.parametrize("compressed, key, kind, words", [
    (False, "colour", "base64", "data is not valid base64"),
    (False, "colour", "short", "1535 data bytes for 32x16 rgb8 (step*height = 1536)"),
    (False, "colour", "encoding", "colour encoding 'mono8' (expected rgb8 or bgr8)"),
    (False, "depth", "encoding", "depth encoding 'mono8' (expected 16UC1 in mm or 32FC1 in m)"),
    (False, "depth", "short", "1023 data bytes"),
    (True, "colour", "junk", "compressed colour ('rgb8; jpeg compressed bgr8') that OpenCV cannot decode"),
    (True, "depth", "junk", "not a 16-bit one-channel PNG"),
    (True, "depth", "short-header", "no room for the 12-byte compressedDepth header"),
    (True, "depth", "rvl", "rvl is not supported"),
    (False, "info", "uncalibrated", "not calibrated"),
])
def test_garbage_gives_a_clear_error_and_a_count(emu, compressed, key, kind, words):
    rgb, mm = scene(32, 16)
    with camera(emu, compressed=compressed, stale_after=0.3) as (cam, topics):
        messages = topics.messages(rgb, mm, colour="jpeg" if compressed else "rgb8")
        good = messages[key]
        for other in {"colour", "depth", "info"} - {key}:
            topics.publish(other, messages[other])
        if kind == "short-header":
            bad = {**good, "data": ct._b64(b"\x00" * 8)}
        elif kind == "rvl":
            bad = {**good, "format": "16UC1; compressedDepth rvl"}
        elif kind == "uncalibrated":
            bad = ct.camera_info(32, 16, 0.0, 0.0, 0.0, 0.0, time.time())
        else:
            bad = ct.garbage(good, kind)
        for _ in range(3):
            topics.publish(key, bad)
        assert emu.wait_for(lambda: cam.rejected[topics.topics[key]] == 3)
        err = error_of(cam)
        assert f"no valid message on {topics.topics[key]} in 0.3 s; 3 message(s) refused, last: " in str(err)
        assert words in str(err)
        t = time.monotonic()
        for k in ("colour", "depth", "info"):  # all three: the others are older than stale_after by now
            topics.publish(k, messages[k])
        assert emu.wait_for(lambda: all((f.last or 0) > t for f in cam.feeds.values()))  # the driver survived the garbage
        assert np.array_equal(cam.read().depth, mm.astype(np.float32) / np.float32(1000))


# ------------------------------------------------------------ registry, connection


def test_registry_builds_it_from_yaml(tmp_path):
    path = tmp_path / "robot.yaml"
    path.write_text(textwrap.dedent("""
        camera:
          type: xtion-rosbridge
          port: 9091
          image_transport: compressed
          depth_topic: /camera/depth/image_raw
          stale_after: 0.5
    """).lstrip())
    cam = load_robot(path)["camera"]
    assert isinstance(cam, XtionRosbridge) and not cam.is_connected
    assert cam.config.port == 9091 and cam.config.stale_after == 0.5
    assert cam.feeds["depth"].name == "/camera/depth/image_raw/compressedDepth"
    assert cam.feeds["info"].name == "/camera/rgb/camera_info"


@pytest.mark.parametrize("line2, line3, words", [
    ("  type: xtion-rosbridge", "  rgb_topic: /camera/rgb/image_raw", "unknown key 'rgb_topic' in camera (xtion-rosbridge)"),
    ("  type: xtion-rosbridge", "  stale_after: soon", "camera (xtion-rosbridge).stale_after must be a number"),
])
def test_registry_refuses_a_wrong_key_with_file_and_line(tmp_path, line2, line3, words):
    path = tmp_path / "robot.yaml"
    path.write_text(f"camera:\n{line2}\n{line3}\n")
    with pytest.raises(VexmError) as info:
        load_robot(path)
    assert str(info.value).startswith(f"{path}:3: {words}")


def test_bad_image_transport_value(tmp_path):
    path = tmp_path / "robot.yaml"
    path.write_text("camera:\n  type: xtion-rosbridge\n  image_transport: theora\n")
    with pytest.raises(VexmError, match=r":1: bad camera \(xtion-rosbridge\): image_transport must be raw or compressed"):
        load_robot(path)


def test_lab_hw_uses_the_xtion_over_the_arms_rosbridge():
    specs = parse_robot(ROOT / "robots" / "lab_hw.yaml")
    cam, arm = specs["camera"].config, specs["arm"].config
    assert specs["camera"].type == "xtion-rosbridge"
    assert (cam.host, cam.port) == (arm.host, arm.port)
    assert cam.depth_topic == "/camera/depth_registered/image_raw"


def test_disconnect_stops_the_subscriptions(emu):
    rgb, mm = scene()
    with camera(emu) as (cam, topics):
        topics.frame(rgb, mm)
        cam.read()
        cam.disconnect()
        assert emu.wait_for(lambda: not any(emu.subscribers(t) for t in topics.topics.values()))
        last = {k: f.last for k, f in cam.feeds.items()}
        topics.frame(rgb, mm)
        time.sleep(0.1)
        assert {k: f.last for k, f in cam.feeds.items()} == last  # nothing arrives any more
        assert not cam.is_connected
        err = error_of(cam)
    assert "Xtion not connected" in str(err)
    unsubscribed = {m["topic"] for m in emu.log if m["op"] == "unsubscribe"}
    assert set(topics.topics.values()) <= unsubscribed


def test_lost_connection_is_reported(emu):
    rgb, mm = scene()
    with camera(emu) as (cam, topics):
        topics.frame(rgb, mm)
        cam.read()
        emu.drop()
        try:
            assert emu.wait_for(lambda: not cam.is_connected)
            err = error_of(cam)
        finally:
            emu.accepting = True
    assert "Xtion not connected" in str(err) and "connection to rosbridge" in str(err) and "lost" in str(err)


def test_connect_without_rosbridge_raises(emu):
    emu.accepting = False
    try:
        cam = XtionRosbridge(XtionConfig(port=emu.port, connect_timeout=0.5))
        with pytest.raises(DriverError, match="cannot reach rosbridge"):
            cam.connect()
    finally:
        emu.accepting = True
