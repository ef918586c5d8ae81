# The lab robot in simulation: every device is the simulator's (vexm_bt.sim.drivers),
# built as load_robot("robots/lab_sim.yaml", scene=scene). Keys are the sim devices'
# constructor options; SI units (m, m/s, rad, rad/s; poll_dt in simulated seconds).
base:
  type: sim
  limits: {max_linear: 0.5, max_angular: 1.0, max_distance: 5.0}
  cruise_linear: 0.4
arm:
  type: sim
pan_tilt:
  type: sim
  speed: 2.0
camera:
  type: sim
  seed: 0
