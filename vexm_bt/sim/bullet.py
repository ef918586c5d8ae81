"""pybullet, imported once with its C banner silenced: the simulator's modules that need it take it from here.

Only what builds, steps or renders the pybullet world imports this; the lab's geometry, layout and
shapes do not, so the search environment and the robot's skills run without the sim extra.
"""

from vexm_bt.sim import quiet_fds

with quiet_fds():
    import pybullet
    from pybullet_utils import bullet_client

__all__ = ["bullet_client", "pybullet"]
