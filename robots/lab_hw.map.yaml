# The real lab's map for robots/lab_hw.yaml (format: vexm_bt/robot/lab_map.py).
# These are the simulated lab's nominal places (scenes/lab.yaml without seed jitter): measure your lab and
# correct them. World frame: x east, y north, metres, radians, origin at the room's centre; the Pioneer's
# odometry starts at zero where robot_start is (lab_hw.yaml says `odometry: start`), so start it there.
robot_start: [-1.8, -2.3, 1.5708]
landmarks:
  floor:
    pose: [0.0, 0.0, 0.0]
    half: [3.0, 3.0]
    height: 0.0
    approach: null
    look: [0.0, 0.0, 0.0]
    supports: [{centre: [0.0, 0.0], half: [3.0, 3.0], yaw: 0.0, z: 0.0}]
  table:
    pose: [-0.3, 1.0, 0.0]
    half: [0.6, 0.35]
    height: 0.75
    approach: [-0.3, 0.15, 1.5708]
    look: [-0.3, 0.85, 0.75]
    supports: [{centre: [-0.3, 1.0], half: [0.59, 0.34], yaw: 0.0, z: 0.75}]
    zones: [{centre: [-0.3, 0.875], half: [0.45, 0.175], yaw: 0.0, z: 0.75}]
  shelf:
    pose: [2.55, 1.3, -1.5708]
    half: [0.45, 0.2]
    height: 1.6
    approach: [1.85, 1.3, 0.0]
    look: [2.45, 1.3, 0.68]
    supports:
      - {centre: [2.54, 1.3], half: [0.42, 0.18], yaw: -1.5708, z: 0.465}
      - {centre: [2.54, 1.3], half: [0.42, 0.18], yaw: -1.5708, z: 0.865}
    zones:
      - {centre: [2.52, 1.3], half: [0.37, 0.13], yaw: -1.5708, z: 0.465}
      - {centre: [2.52, 1.3], half: [0.37, 0.13], yaw: -1.5708, z: 0.865}
  toolbox:
    pose: [-2.2, 0.9, 0.0]
    half: [0.25, 0.15]
    height: 0.22
    approach: [-2.2, 0.4, 1.5708]
    look: [-2.2, 0.9, 0.08]
    zones: [{centre: [-2.2, 0.9], half: [0.21, 0.11], yaw: 0.0, z: 0.02}]
    inner: {centre: [-2.2, 0.9], half: [0.23, 0.13], yaw: 0.0, z0: 0.02, z1: 0.22}
    openable: true
  chair:
    pose: [-0.15, 1.37, 0.0]
    half: [0.22, 0.22]
    height: 0.87
    approach: [0.57, 1.37, 3.1416]
    look: [-0.15, 1.37, 0.45]
    supports: [{centre: [-0.15, 1.35], half: [0.18, 0.16], yaw: 0.0, z: 0.47}]
  tvmonitor:
    pose: [-0.3, 2.76, 0.0]
    half: [0.5, 0.2]
    height: 1.2
    approach: [-0.3, 1.96, 1.5708]
    look: [-0.3, 2.76, 0.9]
  door:
    pose: [-1.8, -3.0, 3.1416]
    half: [0.45, 0.05]
    height: 2.0
    approach: [-1.8, -2.35, -1.5708]
    look: [-1.8, -3.0, 1.0]
    openable: true
person: {pose: [1.5, -1.2, -1.5708], look: [1.5, -1.2, 1.2]}  # facing south, towards the room's middle
