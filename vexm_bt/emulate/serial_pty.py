"""A pseudo-terminal whose slave end a driver opens as its serial port, served by a thread.

The driver opens :attr:`PtyDevice.port` (``/dev/pts/N``) as it would the real serial port; the
emulator keeps its own slave descriptor open, so drivers may come and go.
"""

from __future__ import annotations

import os
import select
import threading
import time
import tty


class PtyDevice:
    """Base of the serial emulators: owns the pty and a thread calling ``on_bytes`` and ``tick``."""

    tick_period = 0.01  # s between ticks (motion integration, periodic output)

    def __init__(self) -> None:
        self._master, self._slave = os.openpty()
        tty.setraw(self._slave)  # binary-clean: no CR/LF translation, no echo by the tty itself
        self.port = os.ttyname(self._slave)
        self.received = bytearray()
        self._out = bytearray()
        self._lock = threading.Lock()
        self._stop = threading.Event()
        self._thread = threading.Thread(target=self._run, name=type(self).__name__, daemon=True)
        self.hung_up = False

    # subclass hooks
    def on_bytes(self, data: bytes) -> None: ...

    def tick(self, now: float) -> None: ...

    def write(self, data: bytes) -> None:
        """Queue bytes for the driver (sent from the emulator thread)."""
        with self._lock:
            self._out += data

    def start(self):
        self._thread.start()
        return self

    def close(self) -> None:
        self._stop.set()
        if self._thread.is_alive():
            self._thread.join(timeout=2)
        for fd in (self._master, self._slave):
            try:
                os.close(fd)
            except OSError:
                pass

    def hang_up(self) -> None:
        """Pull the cable: close the master so the driver's reads and writes fail."""
        self.hung_up = True
        self._stop.set()
        if self._thread.is_alive():
            self._thread.join(timeout=2)
        try:
            os.close(self._master)
        except OSError:
            pass

    def __enter__(self):
        return self.start()

    def __exit__(self, *exc) -> None:
        self.close()

    def _run(self) -> None:
        while not self._stop.is_set():
            try:
                readable, _, _ = select.select([self._master], [], [], self.tick_period)
                if readable:
                    data = os.read(self._master, 4096)
                    with self._lock:
                        self.received += data
                    self.on_bytes(data)
                self.tick(time.monotonic())
                with self._lock:
                    out, self._out = bytes(self._out), bytearray()
                if out:
                    os.write(self._master, out)
            except OSError:
                return
