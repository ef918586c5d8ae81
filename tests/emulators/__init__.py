"""Device emulators the driver tests start: PTU-46 and P2OS on pseudo-terminals, rosbridge on a WebSocket."""
