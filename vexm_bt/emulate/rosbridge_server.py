"""A local rosbridge v2 server (asyncio ``websockets``): topics and services, and the kinova-ros driver's interfaces.

:class:`RosbridgeServer` speaks advertise/subscribe/unsubscribe/publish/call_service as
rosbridge_server does (``uint8[]`` fields are the sender's business: base64 text), in a thread
of its own. Other threads hand it messages with :meth:`RosbridgeServer.publish` (waits until
sent) or :meth:`RosbridgeServer.publish_nowait` (drops a message for a subscriber still
receiving the last one on that topic, as ``queue_length: 1`` would) and register services in
:attr:`RosbridgeServer.services`.

:class:`KinovaRosbridgeEmulator` adds the kinova-ros node ``/<robot>_driver``: the actionlib
topics (goal, cancel, status, feedback, result) of the joint-angle, tool-pose and finger actions,
``out/joint_state`` and the ``in/stop`` / ``in/start`` services. Its goals finish by themselves
after ``goal_duration`` (the driver tests) or are run by a :class:`KinovaBackend` (``vexm sim serve``).
"""

from __future__ import annotations

import asyncio
import json
import math
import threading
import time
from collections.abc import Callable
from http import HTTPStatus
from typing import Any, Protocol

from websockets.asyncio.server import ServerConnection, serve
from websockets.exceptions import ConnectionClosed

from vexm_bt.emulate.actionlib import ABORTED, ACTIVE, PREEMPTED, SUCCEEDED  # noqa: F401  (importers take them from here too)

FINGER_RAD_PER_UNIT = math.radians(80) / 6800
STATUS_KEEP = 5.0  # s a finished goal stays in the status list, as actionlib's status_list_timeout


class RosbridgeServer:
    """A rosbridge v2 WebSocket server on ``host``:``port`` (0: any free port, read :attr:`port` after start).

    Switches: ``accepting`` (False: refuse the WebSocket handshake, as a rosbridge that is down),
    :meth:`drop`. ``record``: keep every message received in :attr:`log` (tests read it).
    """

    def __init__(self, host: str = "127.0.0.1", port: int = 0, *, record: bool = True, name: str = "rosbridge-emulator"):
        self.host, self._want_port = host, port
        self.port = 0
        self.record = record
        self.log: list[dict] = []  # every message received, when recording
        self.accepting = True
        self.services: dict[str, Callable[[dict], Any]] = {}  # name -> handler(args) -> values (raise to fail)
        self._conns: dict[ServerConnection, set[str]] = {}
        self._inflight: dict[tuple[ServerConnection, str], asyncio.Future] = {}
        self._loop: asyncio.AbstractEventLoop | None = None
        self._stop: asyncio.Event | None = None
        self._ready = threading.Event()
        self._error: BaseException | None = None
        self._thread = threading.Thread(target=self._run, name=name, daemon=True)

    # ------------------------------------------------------------ control from other threads

    def start(self):
        self._thread.start()
        if not self._ready.wait(5) or self._error is not None:
            raise RuntimeError(f"rosbridge emulator did not start: {self._error or 'timed out'}")
        return self

    def close(self) -> None:
        if self._loop is not None and self._stop is not None and not self._loop.is_closed():
            try:
                self._loop.call_soon_threadsafe(self._stop.set)
            except RuntimeError:  # the loop already stopped
                pass
        self._thread.join(timeout=3)

    def drop(self, *, refuse: bool = True) -> None:
        """Cut every connection abruptly; with ``refuse``, turn away reconnects too."""
        self.accepting = not refuse
        self._loop.call_soon_threadsafe(self._abort_all)

    def connections(self) -> int:
        return len(self._conns)

    def publish(self, topic: str, message: dict) -> None:
        """Send ``message`` to the clients subscribed to ``topic``, as another ROS node publishing there would."""
        asyncio.run_coroutine_threadsafe(self._broadcast(topic, message), self._loop).result(timeout=5)

    def publish_nowait(self, topic: str, message: dict | str, *, latest_only: bool = True) -> None:
        """Queue ``message`` (a dict, or its JSON already) for ``topic``'s subscribers and return at once.

        ``latest_only``: skip a subscriber still receiving the last message on the topic (a stream
        of states, as images); False sends every message, in order (events).
        """
        if self._loop is None or not self.subscribers(topic):
            return
        text = message if isinstance(message, str) else json.dumps(message)
        raw = '{"op": "publish", "topic": ' + json.dumps(topic) + ', "msg": ' + text + "}"
        try:
            self._loop.call_soon_threadsafe(self._send_latest, topic, raw, latest_only)
        except RuntimeError:  # closing
            pass

    def subscribers(self, topic: str) -> int:
        return sum(topic in subs for subs in list(self._conns.values()))

    def wait_for(self, predicate, timeout: float = 2.0) -> bool:
        deadline = time.monotonic() + timeout
        while not predicate() and time.monotonic() < deadline:
            time.sleep(0.01)
        return predicate()

    def __enter__(self):
        return self.start()

    def __exit__(self, *exc) -> None:
        self.close()

    # ------------------------------------------------------------ hooks for subclasses (server thread)

    async def on_subscribe(self, ws: ServerConnection, topic: str) -> None:
        """A client subscribed to ``topic`` (e.g. send it the latest state now)."""

    async def on_publish(self, ws: ServerConnection, topic: str, msg: dict) -> bool:
        """A client published; True when handled here, else it goes to the topic's other subscribers."""
        return False

    async def on_service(self, ws: ServerConnection, msg: dict) -> bool:
        """A service call; True when answered here, else :attr:`services` answers it."""
        return False

    async def tick(self, ws: ServerConnection) -> None:
        """Called every :attr:`tick_period` for each connection."""

    tick_period = 0.05

    # ------------------------------------------------------------ server (its own thread)

    def _run(self) -> None:
        self._loop = asyncio.new_event_loop()
        try:
            self._loop.run_until_complete(self._main())
        except BaseException as exc:  # e.g. the port is taken: start() reports it
            self._error = exc
            self._ready.set()
        finally:
            self._loop.close()

    async def _main(self) -> None:
        self._stop = asyncio.Event()
        async with serve(self._handler, self.host, self._want_port, ping_interval=None, close_timeout=0.5,
                         process_request=self._gate, max_size=None) as server:
            self.port = server.sockets[0].getsockname()[1]
            self._ready.set()
            await self._stop.wait()
            for ws in list(self._conns):
                ws.transport.abort()

    def _gate(self, ws: ServerConnection, _request):
        """Refuse the WebSocket handshake while not accepting, as a rosbridge that is down would."""
        if not self.accepting:
            return ws.respond(HTTPStatus.SERVICE_UNAVAILABLE, "rosbridge down\n")
        return None

    def _abort_all(self) -> None:
        for ws in list(self._conns):
            ws.transport.abort()

    async def _handler(self, ws: ServerConnection) -> None:
        self._conns[ws] = set()
        ticker = asyncio.create_task(self._tick(ws))
        try:
            async for raw in ws:
                try:
                    msg = json.loads(raw)
                except ValueError:
                    continue  # rosbridge answers garbage with a status message; nothing to do here
                if self.record:
                    self.log.append(msg)
                await self._on_message(ws, msg)
        except ConnectionClosed:
            pass
        finally:
            ticker.cancel()
            self._conns.pop(ws, None)

    async def _on_message(self, ws: ServerConnection, msg: dict) -> None:
        op, topic = msg.get("op"), msg.get("topic", "")
        if op == "subscribe":
            self._conns[ws].add(topic)
            await self.on_subscribe(ws, topic)
        elif op == "unsubscribe":
            self._conns[ws].discard(topic)
        elif op == "publish":
            if not await self.on_publish(ws, topic, msg.get("msg", {})):
                await self._broadcast(topic, msg.get("msg", {}), skip=ws)
        elif op == "call_service":
            if not await self.on_service(ws, msg):
                await self._answer_service(ws, msg)

    async def _answer_service(self, ws: ServerConnection, msg: dict) -> None:
        service = msg.get("service", "")
        handler = self.services.get(service)
        if handler is None:
            values, ok = "service does not exist", False
        else:
            try:
                values, ok = handler(msg.get("args") or {}), True
            except Exception as exc:  # the service failed: rosbridge reports it as result false
                values, ok = str(exc), False
        await _send(ws, {"op": "service_response", "id": msg.get("id"), "service": service, "values": values, "result": ok})

    async def _tick(self, ws: ServerConnection) -> None:
        while True:
            await asyncio.sleep(self.tick_period)
            await self.tick(ws)

    async def _broadcast(self, topic: str, message: dict, skip: ServerConnection | None = None) -> None:
        for ws, subs in list(self._conns.items()):
            if topic in subs and ws is not skip:
                await _send(ws, {"op": "publish", "topic": topic, "msg": message})

    def _send_latest(self, topic: str, raw: str, latest_only: bool = True) -> None:
        for ws, subs in list(self._conns.items()):
            if topic not in subs:
                continue
            busy = self._inflight.get((ws, topic))
            if latest_only and busy is not None and not busy.done():
                continue  # the client is still taking the last one: it gets the next
            self._inflight[(ws, topic)] = asyncio.ensure_future(_send_raw(ws, raw))
        for key in [k for k, f in self._inflight.items() if f.done()]:
            del self._inflight[key]


class KinovaBackend(Protocol):
    """What runs the kinova-ros goals (``vexm sim serve``: the simulated arm). Called from the server thread."""

    def start_goal(self, kind: str, gid: str, goal: dict, done: Callable[[int, str, dict], None]) -> None:
        """Begin a goal (``kind``: joints, pose or fingers); call ``done(status, text, result)`` when it ends."""

    def cancel_goal(self, kind: str, gid: str) -> None:
        """Stop a goal the client cancelled (its PREEMPTED result is sent already)."""

    def call(self, name: str) -> dict:
        """The ``in/stop`` or ``in/start`` service: the response values."""

    def joint_state(self) -> tuple[list[float], list[float]]:
        """Joint angles (degrees, Jaco convention) and finger positions (encoder units) now."""

    def tool_pose(self) -> dict:
        """The hand's pose now, a geometry_msgs/Pose in the arm's base frame."""


class KinovaRosbridgeEmulator(RosbridgeServer):
    """Goals finish after ``goal_duration`` s, or as ``backend`` says. Switches: ``abort_next`` (text), ``hang``, ``drop()``."""

    def __init__(self, robot: str = "j2n6s300", goal_duration: float = 0.15, rate_hz: float = 20.0, *,
                 backend: KinovaBackend | None = None, host: str = "127.0.0.1", port: int = 0, record: bool = True):
        super().__init__(host, port, record=record)
        self.robot, self.goal_duration, self.tick_period = robot, goal_duration, 1.0 / rate_hz
        self.backend = backend
        p = f"/{robot}_driver"
        self.prefix = p
        self.servers = {f"{p}/joints_action/joint_angles": "joints", f"{p}/pose_action/tool_pose": "pose",
                        f"{p}/fingers_action/finger_positions": "fingers"}
        self.joints_deg = [180.0, 180.0, 180.0, 0.0, 0.0, 0.0]
        self.fingers = [0.0, 0.0, 0.0]
        self.pose: dict | None = None
        self.goals: list[tuple[str, dict]] = []  # (kind, goal) in arrival order
        self.cancels: list[tuple[str, str]] = []  # (kind, goal id)
        self.service_calls: list[str] = []
        self.abort_next: str | None = None
        self.hang = False
        self.joint_state_on = True  # False: a driver whose joint-state publisher is silent
        self._status: dict[str, dict[str, tuple[int, str, float]]] = {s: {} for s in self.servers}  # gid -> status, text, ended

    # ------------------------------------------------------------ server thread

    async def on_subscribe(self, ws: ServerConnection, topic: str) -> None:
        if topic.endswith("/status"):
            await self._publish_status(ws, topic[: -len("/status")])

    async def on_publish(self, ws: ServerConnection, topic: str, msg: dict) -> bool:
        server, _, leaf = topic.rpartition("/")
        if server not in self.servers or leaf not in ("goal", "cancel"):
            return False
        if leaf == "goal":
            await self._on_goal(server, msg)
        else:
            await self._on_cancel(server, msg)
        return True

    async def on_service(self, ws: ServerConnection, msg: dict) -> bool:
        service = msg.get("service", "")
        names = {f"{self.prefix}/in/stop": "stop", f"{self.prefix}/in/start": "start"}
        if service not in names:
            return False
        if self.record:
            self.service_calls.append(service)
        name = names[service]
        values = self.backend.call(name) if self.backend is not None else \
            {"stop": {"stop_result": "Arm stopped"}, "start": {"start_result": "Arm started"}}[name]
        await _send(ws, {"op": "service_response", "id": msg.get("id"), "service": service, "values": values, "result": True})
        return True

    async def _on_goal(self, server: str, msg: dict) -> None:
        gid = msg["goal_id"]["id"]
        kind = self.servers[server]
        if self.record:
            self.goals.append((kind, msg["goal"]))
        self._status[server][gid] = (ACTIVE, "", 0.0)
        await self._broadcast(f"{server}/feedback", {"header": _header(), "feedback": self._feedback(kind),
                                                      "status": {"goal_id": {"stamp": _stamp(), "id": gid}, "status": ACTIVE,
                                                                 "text": ""}})
        if self.backend is not None:
            loop = self._loop

            def done(status: int, text: str, result: dict) -> None:
                try:
                    loop.call_soon_threadsafe(lambda: asyncio.ensure_future(self._ended(server, gid, status, text, result)))
                except RuntimeError:  # the server has shut down: nobody to tell
                    pass

            self.backend.start_goal(kind, gid, msg["goal"], done)
        elif not self.hang:
            self._loop.call_later(self.goal_duration, lambda: asyncio.ensure_future(self._finish(server, gid, msg["goal"])))

    def _feedback(self, kind: str) -> dict:
        if self.backend is not None:
            joints, fingers = self.backend.joint_state()
            pose = self.backend.tool_pose()
        else:
            joints, fingers, pose = self.joints_deg, self.fingers, self.pose or {}
        return {"joints": {"angles": {f"joint{i + 1}": q for i, q in enumerate(joints)}},
                "pose": {"pose": pose},
                "fingers": {"fingers": {f"finger{i + 1}": f for i, f in enumerate(fingers)}}}[kind]

    async def _finish(self, server: str, gid: str, goal: dict) -> None:
        if self._status[server].get(gid, (0,))[0] != ACTIVE:
            return
        kind = self.servers[server]
        if self.abort_next is not None:
            status, text, self.abort_next = ABORTED, self.abort_next, None
        else:
            status, text = SUCCEEDED, ""
            if kind == "joints":
                self.joints_deg = [goal["angles"][f"joint{i}"] for i in range(1, 7)]
            elif kind == "pose":
                self.pose = goal["pose"]
            else:
                self.fingers = [goal["fingers"][f"finger{i}"] for i in range(1, 4)]
        await self._result(server, gid, status, text, goal)

    async def _ended(self, server: str, gid: str, status: int, text: str, result: dict) -> None:
        if self._status[server].get(gid, (0,))[0] == ACTIVE:
            await self._result(server, gid, status, text, result)

    async def _on_cancel(self, server: str, msg: dict) -> None:
        gid = msg.get("id", "")
        if self.record:
            self.cancels.append((self.servers[server], gid))
        if self._status[server].get(gid, (0,))[0] == ACTIVE:
            if self.backend is not None:
                self.backend.cancel_goal(self.servers[server], gid)
            await self._result(server, gid, PREEMPTED, "cancelled by client", {})

    async def _result(self, server: str, gid: str, status: int, text: str, result: dict) -> None:
        self._status[server][gid] = (status, text, time.monotonic())
        message = {"header": _header(), "status": {"goal_id": {"stamp": _stamp(), "id": gid}, "status": status, "text": text},
                   "result": result}
        await self._broadcast(f"{server}/result", message)
        for ws in list(self._conns):
            await self._publish_status(ws, server)

    async def tick(self, ws: ServerConnection) -> None:
        now = time.monotonic()
        for statuses in self._status.values():
            for gid in [g for g, (s, _, ended) in statuses.items() if s != ACTIVE and now - ended > STATUS_KEEP]:
                del statuses[gid]
        for server in self.servers:
            await self._publish_status(ws, server)
        topic = f"{self.prefix}/out/joint_state"
        if self.joint_state_on and topic in self._conns.get(ws, ()):
            joints, fingers = self.backend.joint_state() if self.backend is not None else (self.joints_deg, self.fingers)
            r = self.robot
            names = [f"{r}_joint_{i}" for i in range(1, 7)] + [f"{r}_joint_finger_{i}" for i in range(1, 4)]
            positions = [math.radians(q) for q in joints] + [f * FINGER_RAD_PER_UNIT for f in fingers]
            await _send(ws, {"op": "publish", "topic": topic, "msg": {
                "header": _header(), "name": names, "position": positions, "velocity": [0.0] * 9, "effort": [0.0] * 9}})

    async def _publish_status(self, ws: ServerConnection, server: str) -> None:
        topic = f"{server}/status"
        if topic not in self._conns.get(ws, ()):
            return
        status_list = [{"goal_id": {"stamp": _stamp(), "id": gid}, "status": s, "text": t}
                       for gid, (s, t, _) in list(self._status[server].items())]
        await _send(ws, {"op": "publish", "topic": topic, "msg": {"header": _header(), "status_list": status_list}})


async def _send(ws: ServerConnection, message: dict) -> None:
    await _send_raw(ws, json.dumps(message))


async def _send_raw(ws: ServerConnection, raw: str) -> None:
    try:
        await ws.send(raw)
    except ConnectionClosed:
        pass


def _stamp() -> dict:
    t = time.time()
    return {"secs": int(t), "nsecs": int((t % 1) * 1e9)}


def _header() -> dict:
    return {"seq": 0, "stamp": _stamp(), "frame_id": ""}
