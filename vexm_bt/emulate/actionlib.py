"""actionlib's goal status codes (actionlib_msgs/GoalStatus), as the kinova-ros emulator reports them and the
in-process arm reads them: no server is needed to know them."""

ACTIVE, PREEMPTED, SUCCEEDED, ABORTED = 1, 2, 3, 4
