"""A local rosbridge v2 server (asyncio ``websockets``) emulating the kinova-ros driver's interfaces.

It speaks advertise/subscribe/publish/call_service and the actionlib topics
(goal, cancel, status, feedback, result) of the joint-angle, tool-pose and finger actions,
publishes ``out/joint_state`` and answers ``in/stop`` / ``in/start``.
"""

from __future__ import annotations

import asyncio
import json
import math
import threading
import time
from http import HTTPStatus

from websockets.asyncio.server import ServerConnection, serve
from websockets.exceptions import ConnectionClosed

ACTIVE, PREEMPTED, SUCCEEDED, ABORTED = 1, 2, 3, 4
FINGER_RAD_PER_UNIT = math.radians(80) / 6800


class KinovaRosbridgeEmulator:
    """Goals finish after ``goal_duration`` s. Switches: ``abort_next`` (text), ``hang``, ``drop()``."""

    def __init__(self, robot: str = "j2n6s300", goal_duration: float = 0.15, rate_hz: float = 20.0):
        self.robot, self.goal_duration, self.period = robot, goal_duration, 1.0 / rate_hz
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
        self.log: list[dict] = []  # every message received
        self.abort_next: str | None = None
        self.hang = False
        self.accepting = True
        self.port = 0
        self._status: dict[str, dict[str, tuple[int, str]]] = {s: {} for s in self.servers}
        self._conns: dict[ServerConnection, set[str]] = {}
        self._loop: asyncio.AbstractEventLoop | None = None
        self._stop: asyncio.Event | None = None
        self._ready = threading.Event()
        self._thread = threading.Thread(target=self._run, name="rosbridge-emulator", daemon=True)

    # ------------------------------------------------------------ control from the test thread

    def start(self):
        self._thread.start()
        if not self._ready.wait(5):
            raise RuntimeError("rosbridge emulator did not start")
        return self

    def close(self) -> None:
        if self._loop is not None and self._stop is not None:
            self._loop.call_soon_threadsafe(self._stop.set)
        self._thread.join(timeout=3)

    def drop(self, *, refuse: bool = True) -> None:
        """Cut every connection abruptly; with ``refuse``, turn away reconnects too."""
        self.accepting = not refuse
        self._loop.call_soon_threadsafe(self._abort_all)

    def connections(self) -> int:
        return len(self._conns)

    def wait_for(self, predicate, timeout: float = 2.0) -> bool:
        deadline = time.monotonic() + timeout
        while not predicate() and time.monotonic() < deadline:
            time.sleep(0.01)
        return predicate()

    def __enter__(self):
        return self.start()

    def __exit__(self, *exc) -> None:
        self.close()

    # ------------------------------------------------------------ server (emulator thread)

    def _run(self) -> None:
        self._loop = asyncio.new_event_loop()
        try:
            self._loop.run_until_complete(self._main())
        finally:
            self._loop.close()

    async def _main(self) -> None:
        self._stop = asyncio.Event()
        async with serve(self._handler, "127.0.0.1", 0, ping_interval=None, close_timeout=0.5,
                         process_request=self._gate) as server:
            self.port = server.sockets[0].getsockname()[1]
            self._ready.set()
            await self._stop.wait()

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
                msg = json.loads(raw)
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
            if topic.endswith("/status"):
                await self._publish_status(ws, topic[: -len("/status")])
        elif op == "unsubscribe":
            self._conns[ws].discard(topic)
        elif op == "publish" and topic.endswith("/goal") and topic[: -len("/goal")] in self.servers:
            await self._on_goal(topic[: -len("/goal")], msg["msg"])
        elif op == "publish" and topic.endswith("/cancel") and topic[: -len("/cancel")] in self.servers:
            await self._on_cancel(topic[: -len("/cancel")], msg["msg"])
        elif op == "call_service":
            await self._on_service(ws, msg)

    async def _on_goal(self, server: str, msg: dict) -> None:
        gid = msg["goal_id"]["id"]
        self.goals.append((self.servers[server], msg["goal"]))
        self._status[server][gid] = (ACTIVE, "")
        state = {"joints": {"angles": {f"joint{i + 1}": q for i, q in enumerate(self.joints_deg)}},
                 "pose": {"pose": self.pose or {}},
                 "fingers": {"fingers": {f"finger{i + 1}": f for i, f in enumerate(self.fingers)}}}[self.servers[server]]
        await self._broadcast(f"{server}/feedback", {"header": _header(), "feedback": state,
                                                      "status": {"goal_id": {"stamp": _stamp(), "id": gid}, "status": ACTIVE,
                                                                 "text": ""}})
        if not self.hang:
            self._loop.call_later(self.goal_duration, lambda: asyncio.ensure_future(self._finish(server, gid, msg["goal"])))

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

    async def _on_cancel(self, server: str, msg: dict) -> None:
        gid = msg.get("id", "")
        self.cancels.append((self.servers[server], gid))
        if self._status[server].get(gid, (0,))[0] == ACTIVE:
            await self._result(server, gid, PREEMPTED, "cancelled by client", {})

    async def _result(self, server: str, gid: str, status: int, text: str, result: dict) -> None:
        self._status[server][gid] = (status, text)
        message = {"header": _header(), "status": {"goal_id": {"stamp": _stamp(), "id": gid}, "status": status, "text": text},
                   "result": result}
        await self._broadcast(f"{server}/result", message)
        for ws in list(self._conns):
            await self._publish_status(ws, server)

    async def _on_service(self, ws: ServerConnection, msg: dict) -> None:
        service = msg["service"]
        self.service_calls.append(service)
        known = {f"{self.prefix}/in/stop": {"stop_result": "Arm stopped"},
                 f"{self.prefix}/in/start": {"start_result": "Arm started"}}
        reply = {"op": "service_response", "id": msg.get("id"), "service": service,
                 "values": known.get(service, "service does not exist"), "result": service in known}
        await _send(ws, reply)

    async def _tick(self, ws: ServerConnection) -> None:
        while True:
            await asyncio.sleep(self.period)
            for server in self.servers:
                await self._publish_status(ws, server)
            topic = f"{self.prefix}/out/joint_state"
            if topic in self._conns.get(ws, ()):
                r = self.robot
                names = [f"{r}_joint_{i}" for i in range(1, 7)] + [f"{r}_joint_finger_{i}" for i in range(1, 4)]
                positions = [math.radians(q) for q in self.joints_deg] + [f * FINGER_RAD_PER_UNIT for f in self.fingers]
                await _send(ws, {"op": "publish", "topic": topic, "msg": {
                    "header": _header(), "name": names, "position": positions, "velocity": [0.0] * 9, "effort": [0.0] * 9}})

    async def _publish_status(self, ws: ServerConnection, server: str) -> None:
        topic = f"{server}/status"
        if topic not in self._conns.get(ws, ()):
            return
        status_list = [{"goal_id": {"stamp": _stamp(), "id": gid}, "status": s, "text": t}
                       for gid, (s, t) in self._status[server].items()]
        await _send(ws, {"op": "publish", "topic": topic, "msg": {"header": _header(), "status_list": status_list}})

    async def _broadcast(self, topic: str, message: dict) -> None:
        for ws, subs in list(self._conns.items()):
            if topic in subs:
                await _send(ws, {"op": "publish", "topic": topic, "msg": message})


async def _send(ws: ServerConnection, message: dict) -> None:
    try:
        await ws.send(json.dumps(message))
    except ConnectionClosed:
        pass


def _stamp() -> dict:
    t = time.time()
    return {"secs": int(t), "nsecs": int((t % 1) * 1e9)}


def _header() -> dict:
    return {"seq": 0, "stamp": _stamp(), "frame_id": ""}
