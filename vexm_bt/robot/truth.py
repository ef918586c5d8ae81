"""Ground truth from a backend that knows it (the emulated robot): a std_msgs/String topic over rosbridge.

Each message's ``data`` is JSON::

    {"stamp": 12.3,                                  # the backend's clock, seconds
     "atoms": ["(on cup table)", "(closeto robot door)", ...],   # the sensed atoms that hold
     "poses": {"cup": [x, y, z], "person": [x, y, z], "hand": [x, y, z], ...},  # world-frame centres
     "robot": [x, y, yaw],                            # optional: the base's true pose
     "faults": {"topic", "spec", "published", "pending"}}  # optional: the backend injects faults

at about 10 Hz. :class:`TruthTopic` keeps the latest one; ``oracle`` checks answer from it and
the skills take item and person poses from it. ``faults`` says where the backend publishes the
faults it injects and whether one may still come (:mod:`vexm_bt.robot.faults`). The real robot
has no such topic.
"""

from __future__ import annotations

import dataclasses
import json
import threading
import time
from typing import Any

import numpy as np

from vexm_bt.atoms import Atom, parse_atom
from vexm_bt.errors import DriverError

TOPIC = "/vexm/truth"
HAND_KEYS = ("hand", "person_hand")  # the person's hand, under the language's name or the emulator's


@dataclasses.dataclass(frozen=True)
class TruthConfig:
    host: str = "localhost"
    port: int = 9090
    topic: str = TOPIC
    connect_timeout: float = 5.0  # s to reach rosbridge and get the first message
    stale_after: float = 2.0  # s without a message before the topic counts as lost

    @property
    def url(self) -> str:
        return f"ws://{self.host}:{self.port}{self.topic}"


@dataclasses.dataclass(frozen=True)
class FaultStatus:
    """A backend's fault injection as its truth message states it."""

    topic: str  # where each injected fault is published
    spec: str  # what it injects (``kind:p,...``)
    published: int  # records published so far
    pending: bool  # a fault may still come of what just happened


@dataclasses.dataclass(frozen=True)
class TruthSnapshot:
    stamp: float  # the backend's clock
    received: float  # time.monotonic() here when it arrived
    atoms: frozenset[Atom]
    poses: dict[str, np.ndarray]
    robot: tuple[float, float, float] | None = None  # the base's true pose, where the backend gives it
    faults: FaultStatus | None = None  # None: the backend injects no faults it tells of

    def pose(self, name: str) -> np.ndarray | None:
        if name == "hand":
            for key in HAND_KEYS:
                if key in self.poses:
                    return self.poses[key]
            return None
        return self.poses.get(name)


def parse_truth(data: str, received: float | None = None) -> TruthSnapshot:
    """One message's ``data`` -> a snapshot; ValueError naming what is wrong."""
    try:
        doc = json.loads(data)
    except (TypeError, json.JSONDecodeError) as exc:
        raise ValueError(f"not JSON ({exc})") from None
    if not isinstance(doc, dict):
        raise ValueError("not a JSON object")
    atoms = doc.get("atoms", [])
    poses = doc.get("poses", {})
    if not isinstance(atoms, list) or not isinstance(poses, dict):
        raise ValueError("'atoms' must be a list and 'poses' an object")
    parsed = frozenset(parse_atom(a) for a in atoms if isinstance(a, str))
    out: dict[str, np.ndarray] = {}
    for name, value in poses.items():
        if isinstance(value, list | tuple) and len(value) >= 3 and all(isinstance(v, int | float) for v in value[:3]):
            out[str(name)] = np.array(value[:3], dtype=float)
    stamp = doc.get("stamp", 0.0)
    return TruthSnapshot(float(stamp) if isinstance(stamp, int | float) else 0.0,
                         time.monotonic() if received is None else received, parsed, out,
                         _robot_pose(doc.get("robot")), _fault_status(doc.get("faults")))


def _robot_pose(value: Any) -> tuple[float, float, float] | None:
    if isinstance(value, list) and len(value) == 3 and all(isinstance(v, int | float) and not isinstance(v, bool) for v in value):
        return float(value[0]), float(value[1]), float(value[2])
    return None


def _fault_status(value: Any) -> FaultStatus | None:
    if value is None:
        return None
    if not isinstance(value, dict):
        raise ValueError("'faults' must be an object")
    topic, spec, published, pending = (value.get(k) for k in ("topic", "spec", "published", "pending"))
    if not isinstance(topic, str) or not topic or not isinstance(published, int) or isinstance(published, bool) \
            or published < 0 or not isinstance(pending, bool):
        raise ValueError("'faults' needs a topic, a count 'published' and a boolean 'pending'")
    return FaultStatus(topic, spec if isinstance(spec, str) else "", published, pending)


class TruthFeed:
    """Where ground truth comes from; :class:`TruthTopic` over rosbridge, or a test's own."""

    def latest(self) -> TruthSnapshot | None:
        raise NotImplementedError

    def connect(self) -> None: ...

    def disconnect(self) -> None: ...

    @property
    def is_connected(self) -> bool:
        return True

    @property
    def lost_reason(self) -> str | None:
        return None

    def stop(self) -> None:
        """Nothing moves: a topic reader has nothing to stop."""

    def subscribe(self, topic: str, callback) -> bool:
        """Also deliver each message of another String topic of the backend (its ``data``) to ``callback``;
        False where this feed cannot (a test's own)."""
        return False


class StaticTruth(TruthFeed):
    """Truth set by hand (tests): ``set(atoms, poses)`` makes a new snapshot (``extra``: its other fields)."""

    def __init__(self, atoms=(), poses: dict | None = None):
        self._snap: TruthSnapshot | None = None
        self.set(atoms, poses or {})

    def set(self, atoms, poses: dict | None = None, **extra) -> None:
        stamp = (self._snap.stamp + 0.1) if self._snap else 0.0
        atoms = frozenset(parse_atom(a) if isinstance(a, str) else a for a in atoms)
        poses = {k: np.asarray(v, dtype=float) for k, v in (poses if poses is not None else self._snap.poses).items()}
        self._snap = TruthSnapshot(stamp, time.monotonic(), atoms, poses, **extra)

    def latest(self) -> TruthSnapshot | None:
        return self._snap


class TruthTopic(TruthFeed):
    """Subscribes to the truth topic with roslibpy; ``latest()`` is the newest parsed message."""

    def __init__(self, config: TruthConfig | None = None):
        self.config = config or TruthConfig()
        self._ros: Any = None
        self._topic: Any = None
        self._snap: TruthSnapshot | None = None
        self._first = threading.Event()
        self._lost: str | None = None
        self.bad_messages = 0
        self.last_error = ""

    def connect(self) -> None:
        import roslibpy

        cfg = self.config
        try:
            ros = roslibpy.Ros(cfg.host, cfg.port, transport="asyncio")
        except TypeError:
            ros = roslibpy.Ros(cfg.host, cfg.port)
        fix = "start the backend that publishes it (vexm sim serve), or run with --checks vision"
        try:
            ros.run(timeout=cfg.connect_timeout)
        except Exception:
            _stop_reconnecting(ros)
            raise DriverError(f"cannot reach rosbridge at ws://{cfg.host}:{cfg.port} for the truth topic", source=cfg.url,
                              fix=fix) from None
        self._ros, self._lost = ros, None
        ros.on("close", self._on_close)
        self._topic = roslibpy.Topic(ros, cfg.topic, "std_msgs/String")
        self._topic.subscribe(self._on_message)
        if not self._first.wait(cfg.connect_timeout):
            self.disconnect()
            what = f"only unreadable ones ({self.last_error})" if self.bad_messages else "none"
            raise DriverError(f"no truth message on {cfg.topic} within {cfg.connect_timeout} s ({what})", source=cfg.url, fix=fix)

    def disconnect(self) -> None:
        ros, self._ros = self._ros, None
        if ros is None:
            return
        try:
            ros.off("close", self._on_close)
            if self._topic is not None:
                self._topic.unsubscribe()
            ros.close(timeout=1.0)
        except Exception:  # already gone
            pass
        _stop_reconnecting(ros)

    @property
    def is_connected(self) -> bool:
        return self._ros is not None and self.lost_reason is None

    @property
    def lost_reason(self) -> str | None:
        if self._lost:
            return self._lost
        snap = self._snap
        if snap is not None and time.monotonic() - snap.received > self.config.stale_after:
            return f"no truth message on {self.config.topic} for over {self.config.stale_after} s"
        return None

    def latest(self) -> TruthSnapshot | None:
        return self._snap

    def subscribe(self, topic: str, callback) -> bool:
        import roslibpy

        if self._ros is None:
            return False
        extra = roslibpy.Topic(self._ros, topic, "std_msgs/String")  # closed with the connection
        extra.subscribe(lambda message: callback(message.get("data", "")))
        return True

    def _on_message(self, message: dict) -> None:
        try:
            self._snap = parse_truth(message.get("data", ""))
        except ValueError as exc:
            self.bad_messages += 1
            self.last_error = str(exc)
            return
        self._first.set()

    def _on_close(self, *_args) -> None:
        self._lost = f"connection to rosbridge at ws://{self.config.host}:{self.config.port} lost"


def _stop_reconnecting(ros: Any) -> None:
    factory = getattr(ros, "factory", None)
    if factory is None:
        return
    if hasattr(factory, "stopTrying"):
        factory.stopTrying()
    factory._stop = True
