"""``vexm sim serve``: the simulated lab's robot behind the real robot's protocols (see :mod:`.loop`).

One module per device bridge (``base``, ``head``, ``arm``, ``camera``), the ground truth
(``truth``, over the shared render of ``view``), device-level faults (``faults``), all of them together
without the protocols (``core``), the main loop behind the protocols (``loop``) and the same core in-process
and in lockstep (``loopback``: ``vexm run --world sim-robot``). :func:`serve` is the command: it prints ``ready FILE`` once every device
accepts connections and returns 0 after SIGINT or SIGTERM, everything closed.
"""

from __future__ import annotations

import signal
import sys
import threading
from typing import TYPE_CHECKING

if TYPE_CHECKING:
    from vexm_bt.serve.loop import ServeOptions

__all__ = ["serve"]


def serve(opts: ServeOptions, out=None) -> int:
    """Run the served lab until SIGINT or SIGTERM; 0 when it stopped cleanly."""
    from vexm_bt.serve.loop import LabServer  # the protocol emulators: the hw extra (the in-process lab needs none)

    out = out if out is not None else sys.stdout
    stop = threading.Event()
    previous = {sig: signal.signal(sig, lambda *_: stop.set()) for sig in (signal.SIGINT, signal.SIGTERM)}
    server = None
    try:
        server = LabServer(opts)
        server.start()
        print(f"ready {opts.robot_file}", file=out, flush=True)
        server.run(stop)
    finally:
        if server is not None:
            server.close()
        for sig, handler in previous.items():
            signal.signal(sig, handler)
    return 0
