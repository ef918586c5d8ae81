"""The lab's actions on a robot through its drivers (``Base``, ``Arm``, ``PanTilt``, ``Camera``).

Nothing here imports the simulator: the pure geometry the simulator shares with the robot
lives here (``plane``, ``nav``, ``body``, ``stances``) and ``vexm_bt.sim`` imports it.
``lab_map`` reads the map file a robot YAML names, ``truth`` subscribes to a ground-truth
topic, ``poses`` answers where things are, ``motion`` turns driver calls into goals along
paths and at world points, ``skills`` are the fifteen lab actions, ``rig`` connects and stops
the devices, and ``world`` is the world interface the tree runs against.
"""
