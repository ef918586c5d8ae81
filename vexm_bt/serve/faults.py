"""Faults of ``vexm sim serve``, injected at the device level: drawn at device events, applied to the scene.

The same kinds and spec as ``vexm run --world sim --faults`` (:mod:`vexm_bt.sim.faults`), each
drawn from one seeded generator, at most one per event, at these events of the served robot:

* a base motion ends (the base rests for :data:`REST` s after driving at least
  :data:`MOTION_MIN` m; it counts as an approach to the person when it ends close to them):
  ``base_short`` (it ends up to 0.7 m back along its heading), ``base_turned`` (it ends turned
  110-150 degrees), ``person_moved`` (the person walks to another of their places). The
  wheels slipped: the odometry does not see the error;
* the hand closes on an item (``grasp_slip``: the item falls to the floor beside the robot
  once it is lifted 5 cm or the base moves), the hand opens on it by the person's hand
  (``grasp_slip``: the person drops it) or elsewhere (``place_miss``: it lands on the floor
  beside the robot instead of where the hand let go);
* the hand toggles a lid or door (``lid_stuck``: it does not move).

Each injection, once its effect has settled, is one JSON line on stderr and one message on
:data:`TOPIC`: ``{"fault", "step", "changed", "effective", "seq", "stamp", "sim_time", ...}``, where
``changed`` lists the atoms that differ from the nominal outcome, as in the sim world's records,
and ``seq`` counts the records from 1. :meth:`ServedFaults.status` goes into every truth message,
so that a robot run knows when every fault of its last action has come out (``vexm_bt.robot.faults``).
"""

from __future__ import annotations

import json
import sys
import time
from collections.abc import Callable, Iterable

from vexm_bt.atoms import Atom
from vexm_bt.sim.faults import FaultInjector, fault_record

TOPIC = "/vexm/faults"
TYPE = "std_msgs/String"
REST = 1.0  # s the base stands still before a motion counts as ended: longer than the pause between two legs of
# one drive (a tick or two, more on a busy machine), so that a base fault hits the end of an approach, as in the sim world
MOTION_MIN = 0.5  # m a motion must drive to count as an approach
SETTLE_TIMEOUT = 6.0  # s of sim time a record waits for dropped things to come to rest


class ServedFaults:
    """Draws faults at device events, runs their timed effects and records them."""

    def __init__(self, spec: str, seed: int, lab, truth, publish: Callable[[str, dict], None], stream=None):
        self.injector = FaultInjector(spec, seed)
        self.spec = spec
        self.lab, self.truth, self.publish = lab, truth, publish
        self.stream = stream if stream is not None else sys.stderr
        self.records: list[dict] = []
        self._effects: list[Callable[[float], bool]] = []  # each returns True when done

    @property
    def armed(self) -> bool:
        return bool(self.injector.probabilities)

    def status(self, motion_pending: bool = False) -> dict:
        """What a robot run needs to wait for its faults: the topic, the records so far and whether one
        may still come of what just happened (an effect settling, or a base motion not yet ended)."""
        # an effect under way counts whatever is still armed: an experiment disarms each kind as it fires, and a person
        # walking off after the last one was taken for nothing pending (its record came an action late)
        pending = bool(self._effects) or (self.armed and motion_pending)
        return {"topic": TOPIC, "spec": self.spec, "published": len(self.records), "pending": pending}

    def draw(self, action: str, args: tuple[str, ...]) -> str | None:
        return self.injector.draw(action, args) if self.armed else None

    def snapshot(self) -> set[Atom]:
        return self.truth.atoms_now(fresh=True)

    def record(self, kind: str, step: str, before: Iterable[Atom], after: Iterable[Atom] | None = None, **detail) -> dict:
        rec = fault_record(kind, step, before, self.snapshot() if after is None else after)
        out = {"fault": kind, "step": step, "changed": rec.changed, "effective": rec.effective, "seq": len(self.records) + 1,
               "stamp": round(time.time(), 3), "sim_time": round(self.lab.scene.time, 3), **detail}
        self.records.append(out)
        print(json.dumps(out), file=self.stream, flush=True)
        self.publish(TOPIC, {"data": json.dumps(out)})
        return out

    def when_settled(self, kind: str, step: str, before: set[Atom], **detail) -> None:
        """Record once every dropped thing has come to rest."""
        waited = [0.0]

        def effect(dt: float) -> bool:
            waited[0] += dt
            if self.lab.scene.unsettled and waited[0] < SETTLE_TIMEOUT:
                return False
            self.record(kind, step, before, **detail)
            return True
        self._effects.append(effect)

    def run(self, effect: Callable[[float], bool]) -> None:
        """Run an effect a slice per sim step until it says it is done."""
        self._effects.append(effect)

    def step(self, dt: float) -> None:
        current, self._effects = self._effects, []
        running = [e for e in current if not e(dt)]
        self._effects = running + self._effects  # with those the effects just started

    # ------------------------------------------------------------ effects shared by the bridges

    def _landing(self, item: str) -> set[Atom]:
        """Where ``item``, let go now, would have come to rest but for the fault: in the container whose inside lies
        under the hand, else on the highest support under it; as the sim world's records, whose fault moves the
        item from where the action put it (a miss over the toolbox changed Inside there; here it did not, and the
        dispose's post-check failing on Inside counted as not localised: put-away, 14 of 14 misses)."""
        tcp, best = self.lab.scene.robot.tcp(), None
        for name, prop in self.lab.scene.layout.props.items():
            inner = prop.inner()
            if inner is not None and inner[0].contains(float(tcp[0]), float(tcp[1])) and tcp[2] >= inner[1]:
                return {Atom("inside", (item, name))}
            for sup in prop.supports():
                if sup.rect.contains(float(tcp[0]), float(tcp[1])) and sup.z <= tcp[2] and (best is None or sup.z > best[1]):
                    best = (name, sup.z)
        return {Atom("on", (item, best[0]))} if best is not None else set()

    def drop_beside_robot(self, kind: str, step: str, item: str, bearings, let_go: bool = False) -> None:
        """The item falls to the floor beside the robot, mostly out of view (as the sim world's slips and misses).

        ``let_go``: the hand was opening anyway, so the nominal outcome has the hand free.
        """
        lab = self.lab
        before = self.snapshot()
        if let_go:
            before -= {Atom("holding", ("robot", item))}
            before |= {Atom("free", ("robot", "robothand"))} | self._landing(item)
        body = lab.scene.robot
        x, y = lab.floor_spot((body.x, body.y), (0.55, 0.9), body.yaw, bearings, item)
        lab.scene.drop(item, x, y, rng=lab.rng)
        self.when_settled(kind, step, before, item=item)
