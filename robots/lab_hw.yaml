# The real lab robot: Pioneer 3 DX, Kinova Jaco 2 (via kinova-ros + rosbridge), PTU-46 head,
# Asus Xtion on the head (via openni2_launch + the same rosbridge; docs/camera.md).
# SI units throughout (m, m/s, rad, rad/s).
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
  type: xtion-rosbridge
  host: localhost         # the arm's rosbridge
  port: 9090
  image_transport: raw    # or compressed: <colour_topic>/compressed (jpeg) and <depth_topic>/compressedDepth (png)
  colour_topic: /camera/rgb/image_raw
  depth_topic: /camera/depth_registered/image_raw   # openni2_launch depth_registration:=true
  info_topic: /camera/rgb/camera_info
  stale_after: 1.0        # s without a new colour or depth image before read() fails
# the lab's map (landmarks, where to stand and look) and how odometry relates to it (vexm run --robot)
map: lab_hw.map.yaml
odometry: start          # the Pioneer's odometry starts at zero at the map's robot_start
