"""The simulated lab: a pybullet world of primitives, its robot drivers, ground truth and faults.

One job per module: ``shapes`` (compound primitive bodies), ``props`` (furniture, tools, the
person), ``robot`` (the robot's body and arm kinematics), ``layout`` (the seeded arrangement
from ``scenes/lab.yaml``), ``scene`` (building it in pybullet, moving things, holds),
``geometry``/``spatial``/``nav`` (floor geometry, viewpoint relations, base paths),
``render`` (the RGB-D camera), ``drivers`` (Base, Arm, PanTilt, Camera), ``truth``
(relations from the 3-D state), ``faults``, ``lab`` (what actions work with, phase
sequencing), ``actions`` (the lab actions as driver goals), ``view`` (camera views as PNG) and
``lab_map_export`` (its map for a robot that is not the simulator). The simulator knows no world,
vision or search: the world the executive talks to is :class:`vexm_bt.worlds.sim.SimWorld` (its
vision checks and searches beside it in ``vexm_bt.worlds``), the datasets are :mod:`vexm_bt.dataset`
and the lab behind the real robot's protocols is :mod:`vexm_bt.serve`.
Only ``bullet`` imports pybullet (with its banner silenced), and only what builds, steps or renders
the world imports ``bullet``: geometry, shapes, props and layout need no sim extra.
"""

import contextlib as _contextlib
import os as _os
import sys as _sys


def _flush_c_stdio() -> None:
    # C's stdio buffers hold the text until flushed: flush while the fds point at /dev/null
    try:
        import ctypes

        ctypes.CDLL(None).fflush(None)
    except (OSError, AttributeError):
        pass


@_contextlib.contextmanager
def quiet_fds():
    """Silence what pybullet's C code prints (its build time, ``argv[0]=``) on import and connect."""
    try:
        _sys.stdout.flush()
        _sys.stderr.flush()
        saved = [_os.dup(1), _os.dup(2)]
        devnull = _os.open(_os.devnull, _os.O_WRONLY)
    except (OSError, ValueError):  # no real file descriptors (an embedded interpreter): let it print
        yield
        return
    try:
        _os.dup2(devnull, 1)
        _os.dup2(devnull, 2)
        yield
        _flush_c_stdio()
    finally:
        _os.dup2(saved[0], 1)
        _os.dup2(saved[1], 2)
        for fd in (*saved, devnull):
            _os.close(fd)
