"""Asus Xtion through openni2_launch's ROS topics, reached over rosbridge with roslibpy.

The robot PC already runs rosbridge for kinova-ros, so the camera needs nothing new there:
this driver subscribes to the colour image, the depth image and the colour camera_info,
raw (``sensor_msgs/Image``) or through image_transport's ``compressed`` / ``compressedDepth``
topics (``sensor_msgs/CompressedImage``). rosbridge sends ``uint8[]`` as base64 strings.
Messages are decoded as they arrive (roslibpy's thread); :meth:`XtionRosbridge.read` pairs
the newest colour image with the depth image nearest to it in header time. numpy decodes the
raw images, OpenCV (imported only for ``image_transport: compressed``) the compressed ones.
See docs/camera.md.
"""

from __future__ import annotations

import base64
import binascii
import collections
import dataclasses
import functools
import struct
import threading
import time
from typing import Any

import numpy as np

from vexm_bt.drivers.base import Camera, Frame, Intrinsics
from vexm_bt.drivers.jaco_rosbridge import close_rosbridge, connect_rosbridge
from vexm_bt.errors import DriverError

START = "roslaunch openni2_launch openni2.launch depth_registration:=true"
FIX = f"start rosbridge (roslaunch rosbridge_server rosbridge_websocket.launch) and the camera ({START})"

COLOUR = {"rgb8": False, "bgr8": True}  # encoding -> channels reversed
DEPTH = {"16UC1": ("u2", 1000), "mono16": ("u2", 1000), "32FC1": ("f4", 1)}  # dtype, units per metre
DEPTH_KEEP = 8  # depth images kept for pairing: about 0.27 s at the Xtion's 30 Hz
COLOUR_KEEP = 4  # colour images kept: the newest may come before its depth (a bigger message)


@dataclasses.dataclass
class XtionConfig:
    """Settings of an Xtion published by openni2_launch, behind rosbridge."""

    host: str = "localhost"
    port: int = 9090
    image_transport: str = "raw"  # raw, or compressed: <colour_topic>/compressed and <depth_topic>/compressedDepth
    colour_topic: str = "/camera/rgb/image_raw"
    depth_topic: str = "/camera/depth_registered/image_raw"  # /camera/depth/image_raw is not aligned to colour
    info_topic: str = "/camera/rgb/camera_info"
    stale_after: float = 1.0  # s without a new colour or depth message before read() fails
    throttle_ms: int = 0  # rosbridge throttle_rate: least ms between messages of a topic (0: every message)
    transport: str = "asyncio"  # roslibpy transport: asyncio or twisted
    connect_timeout: float = 5.0  # s to reach rosbridge
    sync_slop: float = 0.02  # s: a colour and a depth image this close in stamp are one capture

    def __post_init__(self) -> None:
        if self.image_transport not in ("raw", "compressed"):
            raise ValueError("image_transport must be raw or compressed")
        if self.transport not in ("asyncio", "twisted"):
            raise ValueError("transport must be asyncio or twisted")
        if min(self.stale_after, self.connect_timeout) <= 0:
            raise ValueError("stale_after and connect_timeout must be positive")
        if self.throttle_ms < 0:
            raise ValueError("throttle_ms must be 0 or more")
        if self.sync_slop < 0:
            raise ValueError("sync_slop must be 0 or more")
        topics = (self.colour_topic, self.depth_topic, self.info_topic)
        if len(set(topics)) < 3 or not all(t.startswith("/") for t in topics):
            raise ValueError("colour_topic, depth_topic and info_topic must be three different absolute topic names")


class _Garbage(Exception):
    """A message that cannot be used; its text says why, for read()'s error."""


class _Feed:
    """One subscription: the newest valid messages, when the last arrived, and what was refused."""

    def __init__(self, name: str, msg_type: str, decode, keep: int = 1):
        self.name, self.type, self.decode = name, msg_type, decode
        self.items: collections.deque = collections.deque(maxlen=keep)  # (header stamp s, decoded)
        self.last: float | None = None  # monotonic arrival of the newest valid message
        self.rejected = 0
        self.rejected_since_valid = 0
        self.reason = ""
        self.topic: Any = None

    def refused(self) -> str:
        """The note on refused messages that read()'s errors end with."""
        n = self.rejected_since_valid
        return f"; {n} message(s) refused, last: {self.reason}" if n else ""


class XtionRosbridge(Camera):
    """An Asus Xtion RGB-D camera read from openni2_launch topics over rosbridge."""

    Config = XtionConfig

    def __init__(self, config: XtionConfig | None = None):
        self.config = cfg = config or XtionConfig()
        self.url = f"ws://{cfg.host}:{cfg.port}"
        packed = cfg.image_transport == "compressed"
        image = "sensor_msgs/CompressedImage" if packed else "sensor_msgs/Image"
        self.feeds = {
            "colour": _Feed(cfg.colour_topic + ("/compressed" if packed else ""), image,
                            _compressed_colour if packed else _raw_colour, keep=COLOUR_KEEP),
            "depth": _Feed(cfg.depth_topic + ("/compressedDepth" if packed else ""), image,
                           _compressed_depth if packed else _raw_depth, keep=DEPTH_KEEP),
            "info": _Feed(cfg.info_topic, "sensor_msgs/CameraInfo", _camera_info),
        }
        self._ros: Any = None
        self._link_up = False
        self._lost_reason: str | None = None
        self._connected_at = 0.0
        self._lock = threading.Lock()

    # ------------------------------------------------------------ Device

    def connect(self) -> None:
        import roslibpy  # only when an Xtion is actually used

        cfg = self.config
        if cfg.image_transport == "compressed":
            _cv2()  # fail now, not on the first message, if OpenCV is missing
        ros = connect_rosbridge(roslibpy, cfg, self.url, FIX)
        with self._lock:
            self._ros, self._link_up, self._lost_reason = ros, True, None
            self._connected_at = time.monotonic()
            for feed in self.feeds.values():
                feed.items.clear()
                feed.last, feed.rejected, feed.rejected_since_valid, feed.reason = None, 0, 0, ""
        ros.on("close", self._on_close)
        ros.on("ready", self._on_ready)
        for feed in self.feeds.values():
            # queue_length 1: a slow link gets the newest image, not a growing backlog
            feed.topic = roslibpy.Topic(ros, feed.name, feed.type, throttle_rate=cfg.throttle_ms, queue_length=1)
            feed.topic.subscribe(functools.partial(self._on_message, feed))

    def disconnect(self) -> None:
        ros, self._ros = self._ros, None
        self._link_up = False
        if ros is None:
            return
        for feed in self.feeds.values():
            try:
                feed.topic.unsubscribe()
            except Exception:  # the link is already gone: nothing to unsubscribe from
                pass
            feed.topic = None
        close_rosbridge(ros, self._on_close)

    @property
    def is_connected(self) -> bool:
        return self._ros is not None and self._link_up

    @property
    def rejected(self) -> dict[str, int]:
        """Messages refused since connect, by topic."""
        return {f.name: f.rejected for f in self.feeds.values()}

    # ------------------------------------------------------------ Camera

    def read(self) -> Frame:
        """The newest colour image whose depth image has come (one within ``sync_slop`` in stamp: one capture), with
        that depth; where none has, the closest pair in stamp. Waits at most ``stale_after`` for the first ones."""
        while True:
            with self._lock:
                problem, wait = self._problem()
                if problem is None:
                    colour, depths, info = (list(self.feeds[k].items) for k in ("colour", "depth", "info"))
            if problem is None:
                break
            if not wait:
                raise DriverError(problem[0], source=self.url, fix=problem[1])
            time.sleep(0.01)
        (stamp, rgb), (depth_stamp, depth) = _pair(colour, depths, self.config.sync_slop)
        w, h, fx, fy, cx, cy = info[-1][1]
        c, d = self.feeds["colour"].name, self.feeds["depth"].name
        if depth.shape != rgb.shape[:2]:
            raise DriverError(f"colour {c} is {_size(rgb)} but depth {d} is {_size(depth)}", source=self.url,
                              fix="use the registered depth (depth_registration:=true, /camera/depth_registered/...) "
                                  "or give both streams the same resolution")
        if (w, h) != (rgb.shape[1], rgb.shape[0]):
            raise DriverError(f"camera_info {self.feeds['info'].name} is for {w}x{h} but colour {c} is {_size(rgb)}",
                              source=self.url, fix="set info_topic to the colour stream's camera_info")
        meta = {"depth_stamp": depth_stamp, "topics": {k: f.name for k, f in self.feeds.items()}}
        return Frame(rgb, depth, Intrinsics(w, h, fx, fy, cx, cy), stamp, meta)

    # ------------------------------------------------------------ plumbing

    def _problem(self) -> tuple[tuple[str, str] | None, bool]:
        """What keeps read() from answering now, with its fix, and whether waiting may cure it."""
        if not self.is_connected:
            why = self._lost_reason or "call connect() first"
            return (f"Xtion not connected to {self.url} ({why})", FIX), False
        now, stale = time.monotonic(), self.config.stale_after
        # a topic that never gave a valid message is the cause to name first (a wrong encoding or topic), before
        # another that has gone quiet since: by the time it is found out, the others may be stale too
        for key, feed in self.feeds.items():
            if feed.last is None:
                if now - self._connected_at < stale:
                    return ("", ""), True  # just connected: the first messages may be on their way
                if feed.rejected:
                    return (f"no valid message on {feed.name} in {stale} s{feed.refused()}",
                            f"publish {_expects(self.config, key)} there, or correct {key}_topic / image_transport"), False
                return (f"no message on {feed.name} in {stale} s since connect",
                        f"check `rostopic hz {feed.name}`; {START}"), False
        for key, feed in self.feeds.items():
            if key != "info" and now - feed.last > stale:  # camera_info is only needed once
                return (f"{feed.name} stalled: no new valid message for {now - feed.last:.1f} s "
                        f"(stale_after {stale} s){feed.refused()}",
                        f"check `rostopic hz {feed.name}` and the camera's USB link; restart openni2_launch"), False
        return None, False

    def _on_message(self, feed: _Feed, message: dict) -> None:
        try:
            item = (_stamp(message), feed.decode(message))
        except Exception as exc:  # garbage must not kill roslibpy's thread; read() reports it
            with self._lock:
                feed.rejected += 1
                feed.rejected_since_valid += 1
                feed.reason = str(exc) if isinstance(exc, _Garbage) else f"undecodable ({type(exc).__name__}: {exc})"
            return
        with self._lock:
            feed.items.append(item)
            feed.last, feed.rejected_since_valid = time.monotonic(), 0

    def _on_close(self, *_args) -> None:
        self._link_up = False
        self._lost_reason = f"connection to rosbridge at {self.url} lost"

    def _on_ready(self, *_args) -> None:
        self._link_up = True  # roslibpy reconnected and resubscribes by itself


# ---------------------------------------------------------------- decoding (each raises _Garbage)


def _raw_colour(msg: dict) -> np.ndarray:
    if msg.get("encoding") not in COLOUR:
        raise _Garbage(f"colour encoding {msg.get('encoding')!r} (expected rgb8 or bgr8)")
    img = _pixels(msg, np.dtype("u1"), 3)
    return np.ascontiguousarray(img[..., ::-1] if COLOUR[msg["encoding"]] else img)


def _raw_depth(msg: dict) -> np.ndarray:
    if msg.get("encoding") not in DEPTH:
        raise _Garbage(f"depth encoding {msg.get('encoding')!r} (expected 16UC1 in mm or 32FC1 in m)")
    dtype, per_metre = DEPTH[msg["encoding"]]
    order = ">" if msg.get("is_bigendian") else "<"
    return _metres(_pixels(msg, np.dtype(order + dtype), 1)[..., 0], per_metre)


def _pixels(msg: dict, dtype: np.dtype, channels: int) -> np.ndarray:
    """The HxWxC array of a sensor_msgs/Image, honouring ``step`` (row padding) and the byte order in ``dtype``."""
    try:
        h, w, step = int(msg["height"]), int(msg["width"]), int(msg["step"])
    except (KeyError, TypeError, ValueError):
        raise _Garbage("image without integer height, width and step") from None
    row = w * channels * dtype.itemsize
    if h <= 0 or w <= 0 or step < row:
        raise _Garbage(f"image size {w}x{h} with step {step} < {row} bytes a row")
    data = _bytes(msg)
    if len(data) != step * h:
        raise _Garbage(f"{len(data)} data bytes for {w}x{h} {msg['encoding']} (step*height = {step * h})")
    rows = np.frombuffer(data, np.uint8).reshape(h, step)[:, :row]
    return rows.copy().view(dtype).reshape(h, w, channels)  # a copy: frombuffer's view of the bytes is read-only


def _compressed_colour(msg: dict) -> np.ndarray:
    cv2 = _cv2()
    if "compressedDepth" in str(msg.get("format", "")):
        raise _Garbage(f"format {msg.get('format')!r} on the colour topic (expected jpeg or png)")
    bgr = _imdecode(_bytes(msg), cv2.IMREAD_COLOR)
    if bgr is None or bgr.ndim != 3:
        raise _Garbage(f"compressed colour ({msg.get('format')!r}) that OpenCV cannot decode")
    return np.ascontiguousarray(bgr[..., ::-1])


def _compressed_depth(msg: dict) -> np.ndarray:
    """compressed_depth_image_transport: a 12-byte header (int32 format, float32 quantisation a, b), then a PNG."""
    cv2 = _cv2()
    fmt = str(msg.get("format", ""))
    encoding, _, codec = (s.strip() for s in fmt.partition(";"))
    if codec not in ("compressedDepth", "compressedDepth png"):  # the first is what releases before png/rvl wrote
        raise _Garbage(f"format {fmt!r} (expected '16UC1; compressedDepth png'; rvl is not supported)")
    if encoding not in ("16UC1", "32FC1"):
        raise _Garbage(f"compressedDepth of {encoding!r} (expected 16UC1 or 32FC1)")
    data = _bytes(msg)
    if len(data) <= 12:
        raise _Garbage(f"{len(data)} bytes: no room for the 12-byte compressedDepth header and a PNG")
    _, quant_a, quant_b = struct.unpack("<iff", data[:12])
    img = _imdecode(data[12:], cv2.IMREAD_UNCHANGED)
    if img is None or img.dtype != np.uint16 or img.ndim != 2:
        raise _Garbage("compressedDepth data that is not a 16-bit one-channel PNG")
    if encoding == "16UC1":
        return _metres(img, 1000)
    inv = img.astype(np.float32)  # 32FC1 travels as quantised inverse depth; 0 means no reading
    with np.errstate(divide="ignore", invalid="ignore"):
        depth = np.where(img > 0, np.float32(quant_a) / (inv - np.float32(quant_b)), np.float32(0))
    return _metres(depth, 1)


def _metres(depth: np.ndarray, per_metre: int) -> np.ndarray:
    """float32 metres with 0 where the sensor read nothing (NaN, inf or <= 0), as Frame wants."""
    out = depth.astype(np.float32)
    if per_metre != 1:
        out /= np.float32(per_metre)  # divide, not multiply by 0.001: 1234 mm gives exactly float32(1.234)
    out[~np.isfinite(out) | (out < 0)] = 0.0
    return out


def _camera_info(msg: dict) -> tuple[int, int, float, float, float, float]:
    k = msg.get("K", msg.get("k"))  # ROS 1 K, ROS 2 k
    try:
        w, h = int(msg["width"]), int(msg["height"])
        fx, fy, cx, cy = (float(k[i]) for i in (0, 4, 2, 5))
    except (KeyError, TypeError, ValueError, IndexError):
        raise _Garbage("camera_info without width, height and a 9-number K") from None
    if not (fx > 0 and fy > 0):
        raise _Garbage(f"camera_info K has fx={fx}, fy={fy}: the camera is not calibrated")
    return w, h, fx, fy, cx, cy


def _pair(colours: list, depths: list, slop: float) -> tuple:
    """(colour, depth) items, each (stamp, image): the newest colour with a depth within ``slop`` of it (a colour
    paired with an older depth would show the scene where the depth does not: the head still moving), else the
    closest pair of all. Ties go to the newest."""
    best = None
    for colour in reversed(colours):
        depth = min(reversed(depths), key=lambda d: abs(d[0] - colour[0]))
        gap = abs(depth[0] - colour[0])
        if gap <= slop:
            return colour, depth
        if best is None or gap < best[0]:
            best = (gap, colour, depth)
    return best[1], best[2]


def _stamp(msg: dict) -> float:
    stamp = msg.get("header", {}).get("stamp", {})
    return float(stamp.get("secs", stamp.get("sec", 0))) + float(stamp.get("nsecs", stamp.get("nanosec", 0))) * 1e-9


def _bytes(msg: dict) -> bytes:
    data = msg.get("data")
    if isinstance(data, str):
        try:
            return base64.b64decode(data, validate=True)
        except (binascii.Error, ValueError):
            raise _Garbage("data is not valid base64") from None
    if isinstance(data, list):  # some rosbridge settings send uint8[] as a list of numbers
        try:
            return bytes(data)
        except (TypeError, ValueError):
            raise _Garbage("data list is not bytes 0..255") from None
    raise _Garbage(f"data is {type(data).__name__}, not a base64 string")


def _imdecode(data: bytes, flags: int) -> np.ndarray | None:
    cv2 = _cv2()
    try:
        return cv2.imdecode(np.frombuffer(data, np.uint8), flags) if data else None
    except cv2.error:
        return None


def _cv2():
    try:
        import cv2
    except ImportError:
        raise DriverError("image_transport: compressed needs OpenCV", fix="pip install opencv-python-headless, "
                          "or set image_transport: raw") from None
    return cv2


def _expects(cfg: XtionConfig, key: str) -> str:
    if key == "info":
        return "sensor_msgs/CameraInfo with a calibrated K"
    if cfg.image_transport == "compressed":
        return "jpeg or png sensor_msgs/CompressedImage" if key == "colour" else "'16UC1; compressedDepth png'"
    return "rgb8 or bgr8 sensor_msgs/Image" if key == "colour" else "16UC1 (mm) or 32FC1 (m) sensor_msgs/Image"


def _size(img: np.ndarray) -> str:
    return f"{img.shape[1]}x{img.shape[0]}"
