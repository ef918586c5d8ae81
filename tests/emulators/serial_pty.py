"""The pty emulator base; it lives in :mod:`vexm_bt.emulate.serial_pty` (``vexm sim serve`` uses it too)."""

from vexm_bt.emulate.serial_pty import PtyDevice

__all__ = ["PtyDevice"]
