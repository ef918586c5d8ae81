"""The ground-truth topic of ``vexm sim serve``: the sensed atoms that hold now and where things are.

``/vexm/truth`` (std_msgs/String) carries JSON ``{"stamp", "sim_time", "atoms", "poses", "boxes", "robot", "faults"}``
at about 10 Hz while someone subscribes (docs/robot-map.md). Relations among things (left,
right, behind, under, on, inside) are recomputed only for atoms whose objects moved since;
``found`` is read from the shared camera render (:mod:`vexm_bt.serve.view`).
"""

from __future__ import annotations

import json
import time
from collections.abc import Callable

from vexm_bt.atoms import Atom
from vexm_bt.sim.truth import Truth

TOPIC = "/vexm/truth"
TYPE = "std_msgs/String"
BY_PLACE = ("left", "right", "behind", "under", "on", "inside")  # depend only on where their objects are


class ServedTruth(Truth):
    """:class:`~vexm_bt.sim.truth.Truth` over the shared view, with relations cached per object state."""

    def __init__(self, scene, view, min_pixels: int | None = None):
        super().__init__(scene, view.model, min_pixels)
        self.view = view
        self._fresh = False
        self._counts: dict[str, int] | None = None
        self._cache: dict[Atom, tuple[tuple, bool]] = {}

    def frame(self):
        shot = self.view.current(fresh=self._fresh)
        if shot is not self._frame:
            self._frame, self._labels, self._counts = shot, None, None
        return shot

    def pixel_counts(self) -> dict[str, int]:
        self.frame()
        if self._counts is None:  # once a render, not once an atom
            self._counts = super().pixel_counts()
        return self._counts

    def _place(self, name: str) -> tuple:
        s = self.scene
        if name in s.items:
            lo, hi = s.aabb(name)
            return (*(round(float(v), 3) for v in (*lo, *hi)), s.holder_of(name))
        if name == "person":
            p = s.person
            return round(p.x, 3), round(p.y, 3), round(p.yaw, 3)
        return (name,)  # furniture stands still

    def atoms_now(self, fresh: bool = False) -> set[Atom]:
        """The sensed atoms that hold now; ``fresh``: from a render of this very moment."""
        self._fresh = fresh
        try:
            places: dict[str, tuple] = {}
            out = set()
            for atom in self.candidates():
                if atom.predicate in BY_PLACE:
                    for a in atom.args:
                        if a not in places:
                            places[a] = self._place(a)
                    key = tuple(places[a] for a in atom.args)
                    hit = self._cache.get(atom)
                    if hit is None or hit[0] != key:
                        hit = (key, self.holds(atom))
                        self._cache[atom] = hit
                    value = hit[1]
                else:
                    value = self.holds(atom)
                if value:
                    out.add(atom)
            return out
        finally:
            self._fresh = False

    def poses(self) -> dict[str, list[float]]:
        s = self.scene
        out = {name: [round(float(v), 4) for v in s.centre(name)] for name in self.items}
        out["person"] = [round(float(v), 4) for v in s.centre("person")]
        out["hand"] = [round(float(v), 4) for v in s.person_hand()]
        out["robothand"] = [round(float(v), 4) for v in s.robot.tcp()]
        return out

    def boxes(self) -> dict[str, list[float]]:
        """World bounding boxes of the items: x0, y0, z0, x1, y1, z1."""
        return {name: [round(float(v), 4) for v in (*lo, *hi)] for name in self.items for lo, hi in [self.scene.aabb(name)]}


class TruthPublisher:
    """Publishes :data:`TOPIC` at ``hz`` while it has subscribers; recomputes only after the scene moved."""

    def __init__(self, truth: ServedTruth, server, hz: float = 10.0, faults: Callable[[], dict] | None = None):
        self.truth, self.server, self.period = truth, server, 1.0 / hz
        self.faults = faults  # the fault status of each message (ServedFaults.status), read when it is sent
        self._next = 0.0
        self._version = -1
        self._view_version = -1
        self._body: dict | None = None

    def message(self) -> dict:
        s = self.truth.scene
        if self._body is None or self._version != s.version or self._view_version != self.truth.view.version:
            atoms = self.truth.atoms_now()
            r = s.robot
            self._body = {"atoms": sorted(map(str, atoms)), "poses": self.truth.poses(), "boxes": self.truth.boxes(),
                          "robot": [round(r.x, 4), round(r.y, 4), round(r.yaw, 4)]}
            self._version, self._view_version = s.version, self.truth.view.version
        out = {"stamp": round(time.time(), 3), "sim_time": round(s.time, 3), **self._body}
        if self.faults is not None:
            out["faults"] = self.faults()
        return out

    def step(self, now: float) -> None:
        if now < self._next or not self.server.subscribers(TOPIC):
            return
        self._next = now + self.period
        self.server.publish_nowait(TOPIC, {"data": json.dumps(self.message())})
