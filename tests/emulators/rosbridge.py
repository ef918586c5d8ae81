"""The rosbridge emulator of kinova-ros; it lives in :mod:`vexm_bt.emulate.rosbridge_server`.

It speaks advertise/subscribe/publish/call_service and the actionlib topics
(goal, cancel, status, feedback, result) of the joint-angle, tool-pose and finger actions,
publishes ``out/joint_state`` and answers ``in/stop`` / ``in/start``. Any other topic carries what a
test hands to :meth:`KinovaRosbridgeEmulator.publish` (tests/emulators/camera_topics.py: the Xtion's).
"""

from vexm_bt.emulate.rosbridge_server import (
    ABORTED,
    ACTIVE,
    FINGER_RAD_PER_UNIT,
    PREEMPTED,
    SUCCEEDED,
    KinovaBackend,
    KinovaRosbridgeEmulator,
    RosbridgeServer,
)

__all__ = ["ABORTED", "ACTIVE", "FINGER_RAD_PER_UNIT", "PREEMPTED", "SUCCEEDED", "KinovaBackend",
           "KinovaRosbridgeEmulator", "RosbridgeServer"]
