"""The P2OS emulator; it lives in :mod:`vexm_bt.emulate.p2os` (``vexm sim serve`` drives the sim base with it)."""

from vexm_bt.emulate.p2os import HALF_TRACK, P2OSBackend, P2OSEmulator, checksum, frame

__all__ = ["HALF_TRACK", "P2OSBackend", "P2OSEmulator", "checksum", "frame"]
