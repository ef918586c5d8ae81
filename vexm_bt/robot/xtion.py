"""The Asus Xtion PRO Live's optics: image size, field of view and the depth range it reads.

One place for the numbers that the simulator's renderer (:mod:`vexm_bt.sim.render`), the search
environment's box camera (:mod:`vexm_bt.search.camera`) and the checks' reasoning about depth
holes (:mod:`vexm_bt.worlds.sim_vision`) all assume of the head's camera. A robot file may give
other values for its own camera (``camera:`` in the robot YAML); these are the defaults.
"""

from __future__ import annotations

import dataclasses


@dataclasses.dataclass(frozen=True)
class Optics:
    width: int = 320  # px, the stream's image (the sensor's QVGA mode)
    height: int = 240
    hfov: float = 58.0  # degrees (the data sheet)
    vfov: float = 45.0
    min_depth: float = 0.8  # m: the depth sensor reads nothing nearer or further
    max_depth: float = 3.5


XTION = Optics()
