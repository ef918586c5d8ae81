"""The Xtion's topics of ``vexm sim serve``, as openni2_launch publishes them through rosbridge.

Raw ``sensor_msgs/Image`` rgb8 on ``/camera/rgb/image_raw`` and 16UC1 (mm, 0 = no reading) on
``/camera/depth_registered/image_raw``, ``sensor_msgs/CameraInfo`` on ``/camera/rgb/camera_info``
(K from the sim camera's intrinsics, no distortion), and image_transport's ``.../compressed``
(jpeg) and ``.../compressedDepth`` (``16UC1; compressedDepth png``). ``uint8[]`` travels as
base64 text, as rosbridge sends it. Frames go out at ``hz`` while anyone subscribes, rendered
only when the scene moved (:mod:`vexm_bt.serve.view`); depth noise is drawn for each frame.
"""

from __future__ import annotations

import base64
import json
import struct
import time

import numpy as np

from vexm_bt.sim.render import sensor_depth

COLOUR, DEPTH, INFO = "/camera/rgb/image_raw", "/camera/depth_registered/image_raw", "/camera/rgb/camera_info"
COLOUR_JPEG, DEPTH_PNG = COLOUR + "/compressed", DEPTH + "/compressedDepth"
TOPICS = {COLOUR: "sensor_msgs/Image", DEPTH: "sensor_msgs/Image", INFO: "sensor_msgs/CameraInfo",
          COLOUR_JPEG: "sensor_msgs/CompressedImage", DEPTH_PNG: "sensor_msgs/CompressedImage"}
FRAME_ID = "camera_rgb_optical_frame"


def header(stamp: float, seq: int) -> dict:
    return {"seq": seq, "stamp": {"secs": int(stamp), "nsecs": int((stamp % 1) * 1e9)}, "frame_id": FRAME_ID}


def _b64(data: bytes) -> str:
    return base64.b64encode(data).decode("ascii")


def camera_info(intrinsics, head: dict) -> dict:
    k = intrinsics
    return {"header": head, "height": k.height, "width": k.width, "distortion_model": "plumb_bob", "D": [0.0] * 5,
            "K": [k.fx, 0.0, k.cx, 0.0, k.fy, k.cy, 0.0, 0.0, 1.0], "R": [1.0, 0.0, 0.0, 0.0, 1.0, 0.0, 0.0, 0.0, 1.0],
            "P": [k.fx, 0.0, k.cx, 0.0, 0.0, k.fy, k.cy, 0.0, 0.0, 0.0, 1.0, 0.0], "binning_x": 0, "binning_y": 0,
            "roi": {"x_offset": 0, "y_offset": 0, "height": 0, "width": 0, "do_rectify": False}}


class CameraTopics:
    """Publishes the camera topics that have subscribers, ``hz`` frames a second."""

    def __init__(self, view, server, rng: np.random.Generator, hz: float = 5.0):
        self.view, self.server, self.rng, self.period = view, server, rng, 1.0 / hz
        self._next = 0.0
        self.seq = 0

    def step(self, now: float) -> None:
        if now < self._next:
            return
        wanted = [t for t in TOPICS if self.server.subscribers(t)]
        if not wanted:
            return
        self._next = now + self.period
        self.seq += 1
        head = header(time.time(), self.seq)
        model = self.view.model
        out: dict[str, dict] = {}
        if INFO in wanted:
            out[INFO] = camera_info(model.intrinsics, head)
        if COLOUR in wanted or COLOUR_JPEG in wanted or DEPTH in wanted or DEPTH_PNG in wanted:
            # the scene as it is now: a frame stamped now must not show the head where it was a render ago (a
            # frame stamped after a head move but rendered before its end put the walls 9 cm off in depth)
            shot = self.view.current(fresh=True)
            h, w = shot.rgb.shape[:2]
            if COLOUR in wanted:
                out[COLOUR] = {"header": head, "height": h, "width": w, "encoding": "rgb8", "is_bigendian": 0,
                               "step": w * 3, "data": _b64(np.ascontiguousarray(shot.rgb).tobytes())}
            if COLOUR_JPEG in wanted:
                import cv2

                ok, buf = cv2.imencode(".jpg", np.ascontiguousarray(shot.rgb[:, :, ::-1]), [cv2.IMWRITE_JPEG_QUALITY, 90])
                if ok:
                    out[COLOUR_JPEG] = {"header": head, "format": "rgb8; jpeg compressed bgr8", "data": _b64(buf.tobytes())}
            if DEPTH in wanted or DEPTH_PNG in wanted:
                mm = np.round(sensor_depth(shot.depth, model, self.rng) * 1000.0).astype("<u2")
                if DEPTH in wanted:
                    out[DEPTH] = {"header": head, "height": h, "width": w, "encoding": "16UC1", "is_bigendian": 0,
                                  "step": w * 2, "data": _b64(mm.tobytes())}
                if DEPTH_PNG in wanted:
                    import cv2

                    ok, buf = cv2.imencode(".png", mm)
                    if ok:  # compressed_depth_image_transport: int32 format, float32 quantisation a, b, then the PNG
                        data = struct.pack("<iff", 0, 0.0, 0.0) + buf.tobytes()
                        out[DEPTH_PNG] = {"header": head, "format": "16UC1; compressedDepth png", "data": _b64(data)}
        for topic, message in out.items():
            self.server.publish_nowait(topic, json.dumps(message))
