"""An Xtion's openni2_launch topics, published through the rosbridge emulator as rosbridge would send them.

Builders make ``sensor_msgs/Image`` (rgb8, bgr8, 16UC1, 32FC1; any ``step`` padding and byte order),
``sensor_msgs/CompressedImage`` (jpeg/png colour; ``compressedDepth png`` with its 12-byte header, as
compressed_depth_image_transport writes it) and ``CameraInfo``, with ``uint8[]`` as base64 text.
:class:`XtionTopics` publishes frames once or streams them, can stall a topic and corrupts messages.
"""

from __future__ import annotations

import base64
import copy
import struct
import threading
import time

import numpy as np

COLOUR, DEPTH, INFO = "/camera/rgb/image_raw", "/camera/depth_registered/image_raw", "/camera/rgb/camera_info"
INV_DEPTH = 0  # compression_common.h: the format field every png release writes


def header(stamp: float, frame_id: str = "camera_rgb_optical_frame") -> dict:
    return {"seq": 0, "stamp": {"secs": int(stamp), "nsecs": int(round((stamp % 1) * 1e9))}, "frame_id": frame_id}


def _b64(data: bytes) -> str:
    return base64.b64encode(data).decode("ascii")


def image(array: np.ndarray, encoding: str, stamp: float, *, bigendian: bool = False, pad: int = 0) -> dict:
    """A raw image: rgb8/bgr8 from an RGB uint8 array, 16UC1 from uint16 mm, 32FC1 from float metres; ``pad`` bytes a row."""
    arr = array[..., ::-1] if encoding == "bgr8" else array
    dtype = {"rgb8": "u1", "bgr8": "u1", "16UC1": "u2", "mono16": "u2", "32FC1": "f4"}.get(encoding, array.dtype.str[1:])
    arr = np.ascontiguousarray(arr, dtype=np.dtype((">" if bigendian else "<") + dtype))
    h, w = arr.shape[:2]
    row = arr[0].nbytes
    rows = np.zeros((h, row + pad), np.uint8)
    rows[:, :row] = arr.reshape(h, -1).view(np.uint8)
    return {"header": header(stamp), "height": h, "width": w, "encoding": encoding, "is_bigendian": int(bigendian),
            "step": row + pad, "data": _b64(rows.tobytes())}


def compressed(rgb: np.ndarray, stamp: float, codec: str = "jpeg") -> dict:
    """image_transport's compressed colour: ``rgb8; jpeg compressed bgr8`` (or png)."""
    import cv2

    ok, buf = cv2.imencode(".jpg" if codec == "jpeg" else ".png", np.ascontiguousarray(rgb[..., ::-1]))
    assert ok
    return {"header": header(stamp), "format": f"rgb8; {codec} compressed bgr8", "data": _b64(buf.tobytes())}


def compressed_depth(depth: np.ndarray, encoding: str, stamp: float, *, depth_max: float = 10.0,
                     quantization: float = 100.0) -> dict:
    """compressed_depth_image_transport's png: 16UC1 mm as they are, 32FC1 metres as quantised inverse depth."""
    import cv2

    a = b = 0.0
    if encoding == "32FC1":  # codec.cpp's quantisation, in float32 like the C++
        a = np.float32(quantization) * np.float32(quantization + 1.0)
        b = np.float32(1.0) - a / np.float32(depth_max)
        d = depth.astype(np.float32)
        with np.errstate(divide="ignore", invalid="ignore"):
            inv = np.where((d > 0) & (d < depth_max), a / d + b, 0)  # NaN fails both: 0, no reading
        plane = inv.astype(np.uint16)  # truncates, as the C++ float -> unsigned short does
    else:
        plane = depth.astype(np.uint16)
    ok, buf = cv2.imencode(".png", plane)
    assert ok
    data = struct.pack("<iff", INV_DEPTH, a, b) + buf.tobytes()
    return {"header": header(stamp), "format": f"{encoding}; compressedDepth png", "data": _b64(data)}


def camera_info(width: int, height: int, fx: float, fy: float, cx: float, cy: float, stamp: float) -> dict:
    return {"header": header(stamp), "height": height, "width": width, "distortion_model": "plumb_bob",
            "D": [0.0] * 5, "K": [fx, 0.0, cx, 0.0, fy, cy, 0.0, 0.0, 1.0], "R": [1.0, 0, 0, 0, 1.0, 0, 0, 0, 1.0],
            "P": [fx, 0.0, cx, 0.0, 0.0, fy, cy, 0.0, 0.0, 0.0, 1.0, 0.0], "binning_x": 0, "binning_y": 0,
            "roi": {"x_offset": 0, "y_offset": 0, "height": 0, "width": 0, "do_rectify": False}}


def garbage(message: dict, kind: str) -> dict:
    """A broken copy of a valid message: bad ``base64``, a ``short`` data field, a wrong ``encoding`` or ``junk`` bytes."""
    bad = copy.deepcopy(message)
    if kind == "base64":
        bad["data"] = "this is %% not base64"
    elif kind == "short":
        bad["data"] = _b64(base64.b64decode(message["data"])[:-1])
    elif kind == "encoding":
        bad["encoding"] = "mono8"
    elif kind == "junk":
        bad["data"] = _b64(b"\x00" * 12 + b"not an image at all")
    else:
        raise ValueError(kind)
    return bad


class XtionTopics:
    """Publishes colour, depth and camera_info on an emulator; ``stream()`` repeats the last ones, skipping ``stalled``."""

    def __init__(self, emu, colour: str = COLOUR, depth: str = DEPTH, info: str = INFO, *, compressed: bool = False):
        self.emu = emu
        self.topics = {"colour": colour + ("/compressed" if compressed else ""),
                       "depth": depth + ("/compressedDepth" if compressed else ""), "info": info}
        self.compressed = compressed
        self.last: dict[str, dict] = {}
        self.stalled: set[str] = set()  # keys ("colour", "depth", "info") that stream() leaves out
        self._stop = threading.Event()
        self._thread: threading.Thread | None = None

    def wait_subscribed(self, timeout: float = 2.0) -> bool:
        return self.emu.wait_for(lambda: all(self.emu.subscribers(t) for t in self.topics.values()), timeout)

    def publish(self, key: str, message: dict) -> None:
        self.last[key] = message
        self.emu.publish(self.topics[key], message)

    def messages(self, rgb: np.ndarray, depth: np.ndarray, *, stamp: float | None = None, colour: str = "rgb8",
                 depth_encoding: str = "16UC1", k: tuple[float, float, float, float] = (525.0, 525.0, 319.5, 239.5)) -> dict:
        """One frame's three messages: ``colour`` is rgb8/bgr8 (raw) or jpeg/png (compressed); depth uint16 mm or float m."""
        t = time.time() if stamp is None else stamp
        if self.compressed:
            pair = compressed(rgb, t, colour), compressed_depth(depth, depth_encoding, t)
        else:
            pair = image(rgb, colour, t), image(depth, depth_encoding, t)
        return {"colour": pair[0], "depth": pair[1], "info": camera_info(rgb.shape[1], rgb.shape[0], *k, t)}

    def frame(self, rgb: np.ndarray, depth: np.ndarray, **options) -> None:
        """Publish one frame (options as for messages())."""
        for key, message in self.messages(rgb, depth, **options).items():
            self.publish(key, message)

    def stream(self, rate_hz: float = 30.0) -> XtionTopics:
        """Republish the last messages with fresh stamps at ``rate_hz`` until close()."""
        def run():
            while not self._stop.wait(1.0 / rate_hz):
                now = header(time.time())
                for key, message in list(self.last.items()):
                    if key not in self.stalled:
                        self.emu.publish(self.topics[key], {**message, "header": now})

        self._thread = threading.Thread(target=run, name="xtion-topics", daemon=True)
        self._thread.start()
        return self

    def close(self) -> None:
        self._stop.set()
        if self._thread is not None:
            self._thread.join(timeout=2)
