"""Kinova Jaco 2 through the kinova-ros driver, reached over rosbridge with roslibpy.

The kinova-ros node ``/<robot>_driver`` offers three actionlib servers (joint angles in
degrees, tool pose as a PoseStamped, finger positions in encoder units), publishes
``out/joint_state`` (radians) and has ``in/stop`` / ``in/start`` services: after ``stop``
the driver ignores commands until ``start``, so the next motion command calls it first.
Goals are checked against the limits before anything is sent. ``max_joint_speed`` cannot
be passed through the joint-angle action; set the kinova driver's own speed parameters
to match it.
"""

from __future__ import annotations

import dataclasses
import math
import threading
import time
from typing import Any

from vexm_bt.drivers.base import Arm, ArmLimits, ArmState
from vexm_bt.drivers.goals import DoneGoal, GoalHandle
from vexm_bt.errors import DriverError

FINGER_RAD_PER_UNIT = math.radians(80) / 6800  # how kinova-ros reports finger encoder units in joint_state
FIX = "start rosbridge (roslaunch rosbridge_server rosbridge_websocket.launch) and kinova_bringup for this robot_name"

# actionlib_msgs/GoalStatus values
PREEMPTED, SUCCEEDED, ABORTED, REJECTED, RECALLED, LOST = 2, 3, 4, 5, 8, 9
TERMINAL = {PREEMPTED, SUCCEEDED, ABORTED, REJECTED, RECALLED, LOST}


@dataclasses.dataclass
class JacoConfig:
    """Settings of a Jaco 2 behind rosbridge."""

    host: str = "localhost"
    port: int = 9090
    robot_name: str = "j2n6s300"
    limits: ArmLimits = dataclasses.field(default_factory=ArmLimits)
    transport: str = "asyncio"  # roslibpy transport: asyncio or twisted
    connect_timeout: float = 5.0  # s to reach rosbridge
    goal_timeout: float = 30.0  # s before a goal is cancelled and failed
    service_timeout: float = 2.0  # s for in/stop
    finger_open: float = 0.0  # finger encoder units (kinova-ros: 0 open .. about 6800 closed)
    finger_closed: float = 6000.0
    tool_orientation: tuple[float, float, float, float] = (1.0, 0.0, 0.0, 0.0)  # x y z w: hand pointing down

    def __post_init__(self) -> None:
        if self.transport not in ("asyncio", "twisted"):
            raise ValueError("transport must be asyncio or twisted")
        if min(self.connect_timeout, self.goal_timeout, self.service_timeout) <= 0:
            raise ValueError("timeouts must be positive")


def _action_client_class():
    """roslibpy's ROS 1 ActionClient, made to pass on the final status that a result carries."""
    try:
        from roslibpy.ros1.actionlib import ActionClient
    except ImportError:  # roslibpy < 2
        from roslibpy.actionlib import ActionClient

    class ResultStatusClient(ActionClient):
        def _on_result_message(self, message):
            goal = self.goals.get(message["status"]["goal_id"]["id"])
            if goal is not None:
                goal.emit("status", message["status"])  # roslibpy drops it; we need it to tell success from abort
            super()._on_result_message(message)

    return ResultStatusClient


class JacoRosbridge(Arm):
    """A Jaco 2 arm driven through kinova-ros action servers over rosbridge."""

    Config = JacoConfig

    def __init__(self, config: JacoConfig | None = None):
        self.config = config or JacoConfig()
        self.limits = self.config.limits
        self.prefix = f"/{self.config.robot_name}_driver"
        self.url = f"ws://{self.config.host}:{self.config.port}"
        self._ros: Any = None
        self._clients: dict[str, Any] = {}
        self._services: dict[str, Any] = {}
        self._joint_state: dict | None = None
        self._hand_closed = False
        self._link_up = False
        self._lost_reason: str | None = None
        self._needs_start = False
        self._goals: list[_ActionGoal] = []
        self._lock = threading.Lock()

    # ------------------------------------------------------------ Device

    def connect(self) -> None:
        import roslibpy  # only when a Jaco is actually used

        cfg = self.config
        ros = connect_rosbridge(roslibpy, cfg, self.url, FIX)
        self._ros, self._link_up, self._lost_reason = ros, True, None
        ros.on("close", self._on_close)
        ros.on("ready", self._on_ready)
        client_cls = _action_client_class()
        p = self.prefix
        try:
            for key, server, action in (
                ("joints", f"{p}/joints_action/joint_angles", "kinova_msgs/ArmJointAnglesAction"),
                ("pose", f"{p}/pose_action/tool_pose", "kinova_msgs/ArmPoseAction"),
                ("fingers", f"{p}/fingers_action/finger_positions", "kinova_msgs/SetFingersPositionAction"),
            ):
                self._clients[key] = client_cls(ros, server, action)  # waits for the server's first status
        except Exception:
            self.disconnect()
            raise DriverError(f"no kinova action server answers under {p} on {self.url}", source=self.url,
                              fix=f"start kinova_bringup with kinova_robotName:={cfg.robot_name}") from None
        self._state_topic = roslibpy.Topic(ros, f"{p}/out/joint_state", "sensor_msgs/JointState")
        self._state_topic.subscribe(self._on_joint_state)
        self._services = {name: roslibpy.Service(ros, f"{p}/in/{name}", f"kinova_msgs/{name.title()}")
                          for name in ("stop", "start")}
        # state() must answer once connect() returns: wait for kinova_driver's first joint state
        deadline = time.monotonic() + cfg.connect_timeout
        while self._joint_state is None and time.monotonic() < deadline:
            time.sleep(0.01)
        if self._joint_state is None:
            self.disconnect()
            raise DriverError(f"no joint state on {p}/out/joint_state within {cfg.connect_timeout} s", source=self.url,
                              fix=f"check that kinova_bringup runs with kinova_robotName:={cfg.robot_name}")

    def disconnect(self) -> None:
        ros, self._ros = self._ros, None
        self._fail_all("Jaco disconnected")
        self._link_up = False
        if ros is None:
            return
        close_rosbridge(ros, self._on_close)
        self._clients.clear()

    @property
    def is_connected(self) -> bool:
        return self._ros is not None and self._link_up

    def stop(self) -> None:
        """Cancel running goals and call ``in/stop``; the next motion command calls ``in/start``."""
        for goal in self._running():
            goal.cancel()
        if not self.is_connected:
            return  # nothing can reach the arm; running goals already failed with the reason
        import roslibpy

        self._needs_start = True
        try:
            self._services["stop"].call(roslibpy.ServiceRequest(), timeout=self.config.service_timeout)
        except Exception as exc:
            raise DriverError(f"Jaco {self.prefix}/in/stop failed: {exc or 'no answer'}", source=self.url, fix=FIX) from None

    # ------------------------------------------------------------ Arm

    def move_joints(self, joints: tuple[float, ...]) -> GoalHandle:
        name = f"jaco move_joints({', '.join(f'{math.degrees(q):.1f}' for q in joints)}) deg"
        reason = self.check_joints(tuple(joints))
        if reason:
            return DoneGoal(name, error=f"refused, not sent: {reason}")
        angles = {f"joint{i + 1}": math.degrees(q) for i, q in enumerate(joints)}
        angles.setdefault("joint7", 0.0)  # the message has 7 fields; a 6-DoF arm ignores the last
        return self._send("joints", name, {"angles": angles})

    def move_cartesian(self, xyz: tuple[float, float, float]) -> GoalHandle:
        name = f"jaco move_cartesian({', '.join(f'{v:.3f}' for v in xyz)}) m"
        reason = self.check_cartesian(tuple(xyz))
        if reason:
            return DoneGoal(name, error=f"refused, not sent: {reason}")
        return self._send("pose", name, pose_goal(self.config, xyz))

    def set_hand(self, closed: bool) -> GoalHandle:
        value = self.config.finger_closed if closed else self.config.finger_open
        handle = self._send("fingers", f"jaco set_hand({'closed' if closed else 'open'})",
                            {"fingers": {"finger1": value, "finger2": value, "finger3": value}})
        handle.on_success = lambda: setattr(self, "_hand_closed", closed)
        return handle

    def state(self) -> ArmState:
        js = self._joint_state
        if js is None:
            raise DriverError(f"no joint state yet on {self.prefix}/out/joint_state", source=self.url, fix=FIX)
        by_name = dict(zip(js.get("name", []), js.get("position", [])))
        r = self.config.robot_name
        n = len(self.limits.joint_lower)
        if all(f"{r}_joint_{i}" in by_name for i in range(1, n + 1)):
            joints = tuple(by_name[f"{r}_joint_{i}"] for i in range(1, n + 1))
        else:
            joints = tuple(js.get("position", [])[:n])
        fingers = [by_name[k] / FINGER_RAD_PER_UNIT for k in by_name if k.startswith(f"{r}_joint_finger")]
        middle = (self.config.finger_open + self.config.finger_closed) / 2
        closed = sum(fingers) / len(fingers) > middle if fingers else self._hand_closed
        closure = sum(fingers) / len(fingers) / self.config.finger_closed if fingers and self.config.finger_closed > 0 else None
        return ArmState(joints=joints, hand_closed=closed, closure=closure)

    # ------------------------------------------------------------ plumbing

    def _send(self, key: str, name: str, message: dict) -> GoalHandle:
        if not self.is_connected:
            return DoneGoal(name, error=f"Jaco not connected to {self.url} ({self._lost_reason or 'call connect() first'})")
        handle = _ActionGoal(self, name, self._clients[key], message)
        with self._lock:
            self._goals = [g for g in self._goals if not g.status.done] + [handle]
        if self._needs_start:
            import roslibpy

            def started(_response):
                self._needs_start = False
                handle.send()

            self._services["start"].call(roslibpy.ServiceRequest(), started,
                                         lambda err: handle.fail(f"Jaco {self.prefix}/in/start failed: {err}"))
        else:
            handle.send()
        return handle

    def _running(self) -> list[_ActionGoal]:
        with self._lock:
            return [g for g in self._goals if not g.status.done]

    def _fail_all(self, reason: str) -> None:
        for goal in self._running():
            goal.fail(reason)

    def _on_joint_state(self, message: dict) -> None:
        self._joint_state = message

    def _on_close(self, *_args) -> None:
        self._link_up = False
        self._lost_reason = f"connection to rosbridge at {self.url} lost"
        self._fail_all(f"Jaco {self._lost_reason}; the arm may still be finishing the goal")

    def _on_ready(self, *_args) -> None:
        self._link_up = True  # roslibpy reconnected and resubscribes by itself


def pose_goal(config: JacoConfig, xyz) -> dict:
    """The kinova-ros ``arm_pose`` goal for the tool at ``xyz`` (m, the arm's base frame), pointing as configured."""
    qx, qy, qz, qw = config.tool_orientation
    return {"pose": {"header": {"seq": 0, "stamp": {"secs": 0, "nsecs": 0}, "frame_id": f"{config.robot_name}_link_base"},
                     "pose": {"position": dict(zip("xyz", map(float, xyz))), "orientation": {"x": qx, "y": qy, "z": qz, "w": qw}}}}


def connect_rosbridge(roslibpy: Any, cfg: Any, url: str, fix: str) -> Any:
    """A connected ``roslibpy.Ros`` to ``cfg.host``:``cfg.port`` (``cfg.transport``, ``cfg.connect_timeout``), or
    a DriverError naming ``url``; shared by the rosbridge drivers."""
    try:
        ros = roslibpy.Ros(cfg.host, cfg.port, transport=cfg.transport)
    except TypeError:  # roslibpy < 2.1 has only the twisted transport
        ros = roslibpy.Ros(cfg.host, cfg.port)
    try:
        ros.run(timeout=cfg.connect_timeout)
    except Exception:  # RosTimeoutError, or a socket error from the transport
        _stop_reconnecting(ros)
        raise DriverError(f"cannot reach rosbridge at {url} within {cfg.connect_timeout} s", source=url, fix=fix) from None
    return ros


def close_rosbridge(ros: Any, on_close: Any) -> None:
    """Close a link from :func:`connect_rosbridge` for good: no close callback, no reconnecting."""
    try:
        ros.off("close", on_close)
        ros.close(timeout=1.0)
    except Exception:  # already gone: nothing left to close
        pass
    _stop_reconnecting(ros)


def _stop_reconnecting(ros: Any) -> None:
    """Tell the transport not to dial again (both roslibpy transports retry forever by default)."""
    factory = ros.factory
    if hasattr(factory, "stopTrying"):  # twisted ReconnectingClientFactory
        factory.stopTrying()
    factory._stop = True  # asyncio factory's flag; harmless on twisted


class _ActionGoal(GoalHandle):
    """One actionlib goal: finished by the result (with its status) or by timeout or a lost link."""

    def __init__(self, arm: JacoRosbridge, name: str, client: Any, message: dict):
        super().__init__(name)
        self.arm, self.client, self.message = arm, client, message
        self.deadline = time.monotonic() + arm.config.goal_timeout
        self.goal: Any = None
        self.on_success = lambda: None

    def send(self) -> None:
        from roslibpy import Message

        try:
            from roslibpy.ros1.actionlib import Goal
        except ImportError:  # roslibpy < 2
            from roslibpy.actionlib import Goal

        if self.status.done:
            return
        self.goal = Goal(self.client, Message(self.message))
        self.goal.on("status", self._on_status)
        self.goal.send()

    def _on_status(self, status: dict) -> None:
        code, text = status.get("status"), status.get("text") or ""
        if code not in TERMINAL or self.status.done:
            return
        if code == SUCCEEDED:
            self.succeed()
            self.on_success()
        elif code in (PREEMPTED, RECALLED):
            self.fail(f"{self.client.server_name} goal preempted by the kinova driver {text}".strip())
        else:
            what = {ABORTED: "aborted", REJECTED: "rejected", LOST: "lost"}[code]
            self.fail(f"{self.client.server_name} goal {what} by the kinova driver{': ' + text if text else ''}")

    def _poll(self) -> None:
        if time.monotonic() > self.deadline:
            # fail first: the driver's "preempted" reply to the cancel comes on another thread
            # and must find the goal already finished with the timeout as its reason
            self.fail(f"{self.client.server_name} goal timed out after {self.arm.config.goal_timeout} s (cancelled)")
            if self.goal is not None:
                self.goal.cancel()

    def _cancel(self) -> None:
        # a goal still waiting for in/start has no roslibpy goal: send() sees the cancel and skips
        if self.goal is not None:
            self.goal.cancel()
