"""Device emulators speaking the real robot's protocols, for the driver tests and ``vexm sim serve``.

``serial_pty`` (a pseudo-terminal served by a thread), ``p2os`` (the Pioneer's P2OS packets),
``ptu46`` (the PTU-46's ASCII commands) and ``rosbridge_server`` (a rosbridge v2 WebSocket
server: topics and services, and the kinova-ros interfaces of the Jaco). Each protocol emulator
models its device itself by default (what the driver tests check against) or hands the motion to
a *backend*: ``vexm sim serve`` plugs in backends that drive the simulated lab
(:mod:`vexm_bt.serve`).
"""
