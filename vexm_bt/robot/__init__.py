"""The lab's actions on a robot through its drivers (``Base``, ``Arm``, ``PanTilt``, ``Camera``).

Nothing here imports the simulator: the pure geometry the simulator shares with the robot
lives here (``plane``, ``nav``, ``body``, ``stances``) and ``vexm_bt.sim`` imports it.
``lab_map`` reads the map file a robot YAML names, ``truth`` subscribes to a ground-truth
topic, ``poses`` answers where things are, ``motion`` turns driver calls into goals along
paths and at world points, ``skills`` are the fifteen lab actions and ``rig`` connects and stops
the devices. The world a tree runs against over these is :class:`vexm_bt.worlds.robot.RobotWorld`;
the run itself (safe stops on every way out) is :mod:`vexm_bt.run.robot`.
"""
