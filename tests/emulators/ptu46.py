"""The PTU-46 emulator; it lives in :mod:`vexm_bt.emulate.ptu46` (``vexm sim serve`` turns the sim head with it)."""

from vexm_bt.emulate.ptu46 import PTU46Backend, PTU46Emulator

__all__ = ["PTU46Backend", "PTU46Emulator"]
