# The real lab robot: Pioneer 3 DX, Kinova Jaco 2 (via kinova-ros + rosbridge), PTU-46 head.
# SI units throughout (m, m/s, rad, rad/s). The camera still comes from the simulator
# until an Xtion driver exists.
base:
  type: p2os
  port: /dev/ttyUSB0
  baud: 9600
  limits: {max_linear: 0.5, max_angular: 1.0, max_distance: 3.0}
  move_linear: 0.3        # m/s cruise speed of move_relative
  move_angular: 0.6       # rad/s
arm:
  type: jaco-rosbridge
  host: localhost
  port: 9090
  robot_name: j2n6s300
  goal_timeout: 30.0      # s
  finger_closed: 6000.0   # encoder units; kinova-ros fully closed is about 6800
pan_tilt:
  type: ptu46
  port: /dev/ttyUSB1
  speed: 1.0              # rad/s, set on connect
  limits: {tilt_min: -0.7, tilt_max: 0.5}
camera:
  type: sim
