"""The Pioneer bridge of ``vexm sim serve``: P2OS velocities drive the sim base, its pose comes back as odometry.

The P2OS emulator (:mod:`vexm_bt.emulate.p2os`) calls :meth:`BaseBridge.drive` and
:meth:`BaseBridge.odometry` from its thread; the main loop applies the velocities to the
simulated base (:class:`~vexm_bt.sim.drivers.SimBase`, integrated by the scene at each step)
and publishes the odometry. Odometry is the world pose until a base fault: then the wheels
slipped, and the odometry keeps counting from where it believes the base is.

The base bumps into things: a step that would push its footprint into furniture, a wall or the
person (when it was clear of them before) is not taken, and the wheels report a stall, as the
P3-DX's stall flags do.
"""

from __future__ import annotations

import math
import threading

from vexm_bt.serve.faults import MOTION_MIN, REST
from vexm_bt.sim.geometry import Rect, rect_overlap, wrap
from vexm_bt.sim.robot import HALF_LENGTH, HALF_WIDTH
from vexm_bt.sim.truth import CLOSE

SHORT_BY = 0.7  # m at most a base_short leaves the base behind where it meant to stop


class BaseBridge:
    """A :class:`~vexm_bt.emulate.p2os.P2OSBackend` over the simulated base."""

    def __init__(self, lab, faults):
        self.lab, self.faults = lab, faults
        self.scene, self.base = lab.scene, lab.rig.base
        self._lock = threading.Lock()
        self._command = (0.0, 0.0)
        self._stalled = False
        self.offset = (0.0, 0.0, 0.0)  # odometry = rotate(dth) * world + (dx, dy); heading + dth
        self._odometry = self._odometry_of_world()
        self.travelled = 0.0
        self.resting = 0.0
        self.motions = 0
        self.in_motion = False

    # ------------------------------------------------------------ emulator thread

    def drive(self, linear: float, angular: float) -> None:
        with self._lock:
            self._command = (linear, angular)

    def odometry(self) -> tuple[float, float, float]:
        with self._lock:
            return self._odometry

    def stalled(self) -> bool:
        with self._lock:
            return self._stalled

    # ------------------------------------------------------------ main loop

    def step(self, dt: float) -> None:
        """Before the scene advances: set the base's velocities (zero where it would bump into something)."""
        with self._lock:
            v, w = self._command
        blocked = bool(v or w) and self._bumps(v, w, dt)
        self.base.set_velocity(0.0, 0.0) if blocked else self.base.set_velocity(v, w)
        with self._lock:
            self._stalled = blocked
        if (v or w) and not blocked:
            self.in_motion, self.resting = True, 0.0
            self.travelled += abs(self.base.velocity[0]) * dt
        elif self.in_motion:
            self.resting += dt
            if self.resting >= REST:
                self._motion_ended()

    def publish(self) -> None:
        """After the scene advanced: the odometry the SIPs report."""
        odometry = self._odometry_of_world()
        with self._lock:
            self._odometry = odometry

    # ------------------------------------------------------------ plumbing

    def _odometry_of_world(self) -> tuple[float, float, float]:
        body = self.scene.robot
        dx, dy, dth = self.offset
        c, s = math.cos(dth), math.sin(dth)
        return c * body.x - s * body.y + dx, s * body.x + c * body.y + dy, wrap(body.yaw + dth)

    def _keep_odometry(self, x: float, y: float, yaw: float) -> None:
        """Move the base in the world to (x, y, yaw) without the odometry noticing (a slip)."""
        ox, oy, oth = self._odometry_of_world()
        self.scene.robot.set_pose(x, y, wrap(yaw))
        self.scene.sync()
        dth = wrap(oth - yaw)
        c, s = math.cos(dth), math.sin(dth)
        self.offset = (ox - (c * x - s * y), oy - (s * x + c * y), dth)

    def _obstacles(self) -> list[Rect]:
        return [*self.lab.obstacles(), self.scene.person.rect]

    def _hits(self, fp: Rect) -> set[int]:
        room = self.scene.layout.room_rect
        out = {i for i, o in enumerate(self._obstacles()) if rect_overlap(fp, o)}
        if not all(room.contains(x, y) for x, y in fp.corners()):
            out.add(-1)
        return out

    def _bumps(self, v: float, w: float, dt: float) -> bool:
        body = self.scene.robot
        v, w = self.base.clip_velocity(v, w)
        yaw = wrap(body.yaw + w * dt)
        ahead = Rect(body.x + v * dt * math.cos(yaw), body.y + v * dt * math.sin(yaw), HALF_LENGTH, HALF_WIDTH, yaw)
        return bool(self._hits(ahead) - self._hits(body.footprint()))  # it may always back out of a tight spot

    def _motion_ended(self) -> None:
        travelled, self.travelled, self.in_motion, self.resting = self.travelled, 0.0, False, 0.0
        self.motions += 1
        if travelled < MOTION_MIN or not self.faults.armed:
            return
        body, person = self.scene.robot, self.scene.person
        near_person = person.rect.distance(body.x, body.y) <= CLOSE
        step = f"base motion {self.motions} ({travelled:.2f} m)"
        kind = self.faults.draw("approach", ("robot", "here", "person" if near_person else "there"))
        if kind == "base_turned":
            before = self.faults.snapshot()
            turn = float(self.lab.rng.choice([-1, 1]) * self.lab.rng.uniform(math.radians(110), math.radians(150)))
            self._keep_odometry(body.x, body.y, body.yaw + turn)
            self.faults.record(kind, step, before, turn=round(turn, 3))
        elif kind == "base_short":
            before = self.faults.snapshot()
            for back in (min(SHORT_BY, 0.8 * travelled), 0.4, 0.25):
                x, y = body.x - back * math.cos(body.yaw), body.y - back * math.sin(body.yaw)
                if self.lab.free_pose(x, y, body.yaw):
                    self._keep_odometry(x, y, body.yaw)
                    self.faults.record(kind, step, before, short_by=round(back, 3))
                    return
            self.faults.record(kind, step, before, short_by=0.0)  # no room behind: it stopped where it meant to
        elif kind == "person_moved":
            self._person_walks(step)

    def _person_walks(self, step: str) -> None:
        """The person walks off at 1 m/s to another of their places, one away from the robot."""
        scene = self.scene
        before = self.faults.snapshot()
        here = (scene.person.x, scene.person.y)
        body = scene.robot
        others = [p for p in scene.layout.person_places if math.dist(p[:2], here) > 0.5]
        away = [p for p in others if math.dist(p[:2], (body.x, body.y)) > 1.8] or others
        if not away:
            self.faults.record("person_moved", step, before)
            return
        gx, gy, facing = max(away, key=lambda p: math.dist(p[:2], here))

        def walk(dt: float) -> bool:
            p = scene.person
            d = math.dist((p.x, p.y), (gx, gy))
            if d <= 1.0 * dt:
                scene.set_person(gx, gy, facing)
                self.faults.record("person_moved", step, before, to=[round(gx, 3), round(gy, 3)])
                return True
            heading = math.atan2(gy - p.y, gx - p.x)
            scene.set_person(p.x + dt * math.cos(heading), p.y + dt * math.sin(heading), heading)
            return False
        self.faults.run(walk)
