# The simulated lab (vexm_bt.sim): one description, varied by seed.
#
# Frame: x east, y north, z up, metres, origin on the floor at the room's centre.
# Angles in degrees. A prop's front (the side the robot approaches) is its local -y, so
# yaw 0 faces south, 90 east, -90 west, 180 north. `jitter: [dx, dy, dyaw]` is the
# uniform +- range a seed moves a thing by. A colour is an RGB triple or a list of
# triples to choose from; every colour is then jittered by `colour_jitter`.
#
# Left, right and behind are the lab's fixed relations as seen from `viewpoint` (the
# doorway, looking in); the default layout satisfies those of the lab problems there:
# (left table shelf), (left toolbox table), (behind tvmonitor table), (under chair table).

colour_jitter: 0.04

viewpoint: {pos: [-1.8, -2.35], yaw: 90}

room:
  size: [6.0, 6.0]
  wall_height: 2.5
  colours:
    floor: [[0.62, 0.57, 0.5], [0.55, 0.55, 0.57], [0.66, 0.6, 0.48]]
    walls: [[0.88, 0.87, 0.82], [0.82, 0.86, 0.88]]
    skirting: [0.35, 0.3, 0.28]

door:
  x: -1.8            # centre of the doorway in the south wall
  width: 0.9
  standoff: 0.6
  colours: {frame: [0.45, 0.38, 0.3], panel: [[0.62, 0.45, 0.3], [0.85, 0.85, 0.82]], handle: [0.75, 0.75, 0.72]}

furniture:
  table:
    pos: [-0.3, 1.0]
    yaw: 0
    jitter: [0.12, 0.08, 4]
    standoff: 0.5
    colours: {top: [[0.7, 0.55, 0.38], [0.85, 0.85, 0.82], [0.45, 0.33, 0.22]], legs: [0.3, 0.3, 0.32]}
  shelf:
    pos: [2.55, 1.3]
    yaw: -90
    jitter: [0.0, 0.15, 0]
    standoff: 0.5
    colours: {frame: [[0.55, 0.4, 0.26], [0.9, 0.9, 0.88]], back: [0.7, 0.66, 0.6], boards: [[0.62, 0.47, 0.3], [0.85, 0.85, 0.83]]}
  toolbox:
    pos: [-2.2, 0.9]
    yaw: 0
    jitter: [0.12, 0.12, 8]
    standoff: 0.35                   # close: the camera must see over the front wall to the bottom
    colours: {body: [[0.8, 0.12, 0.1], [0.15, 0.25, 0.7]], lid: [[0.85, 0.15, 0.12], [0.18, 0.3, 0.75]], handle: [0.1, 0.1, 0.1]}
  tvmonitor:
    pos: [-0.3, 2.76]
    yaw: 0
    follow: {prop: table, axes: x}   # stays behind the table as the table moves
    jitter: [0.05, 0.0, 0]
    standoff: 0.6
    colours: {cabinet: [[0.3, 0.25, 0.22], [0.9, 0.9, 0.9]], frame: [0.08, 0.08, 0.09], screen: [[0.05, 0.07, 0.12], [0.15, 0.3, 0.5]]}
  chair:
    pos: [-0.15, 1.37]
    yaw: 0
    follow: {prop: table, axes: xy}  # pushed half under the table's north side
    jitter: [0.08, 0.0, 6]
    standoff: 0.5
    approach_side: "+x"              # approached from its east side, not from under the table
    colours: {seat: [[0.2, 0.35, 0.6], [0.15, 0.15, 0.15], [0.6, 0.2, 0.15]], legs: [0.5, 0.5, 0.52]}

person:
  # yaw is the way the person faces; the robot comes up to them from the front
  places: [[1.5, -1.2, -90], [-0.7, -1.4, 90], [2.3, -0.45, -90]]
  jitter: [0.1, 0.1, 10]
  standoff: 0.69                     # robot centre 0.85 m from the person's centre
  colours:
    shirt: [[0.2, 0.4, 0.7], [0.75, 0.2, 0.2], [0.25, 0.55, 0.3], [0.9, 0.9, 0.9]]
    trousers: [[0.15, 0.18, 0.3], [0.3, 0.3, 0.3], [0.4, 0.32, 0.22]]
    shoes: [0.1, 0.08, 0.08]
    skin: [[0.96, 0.8, 0.69], [0.8, 0.6, 0.46], [0.55, 0.38, 0.26]]
    hair: [[0.15, 0.1, 0.05], [0.35, 0.25, 0.12], [0.05, 0.05, 0.05]]

robot:
  start: {pos: [-1.8, -2.3], yaw: 90, jitter: [0.12, 0.08, 12]}
  base: {max_linear: 1.2, max_angular_deg: 300, max_distance: 5.0, cruise_linear: 0.8, cruise_angular_deg: 90}
  arm: {max_joint_speed_deg: 36, reach: 0.9}
  pantilt: {speed_deg: 120}
  camera: {width: 320, height: 240, hfov: 58, vfov: 45, min_depth: 0.8, max_depth: 3.5, dropout: 0.01, edge_dropout: 0.5}
  poll_dt: 0.4                       # simulated seconds one poll of a goal advances

items:
  spraybottle: {body: [[0.1, 0.35, 0.85], [0.1, 0.6, 0.3], [0.9, 0.5, 0.1]], head: [0.95, 0.95, 0.95], nozzle: [0.12, 0.12, 0.12]}
  screwdriver: {handle: [[0.9, 0.15, 0.1], [0.95, 0.8, 0.1]], grip: [0.1, 0.1, 0.1], shaft: [0.75, 0.75, 0.78]}
  hammer: {handle: [[0.65, 0.45, 0.25], [0.9, 0.7, 0.1]], grip: [[0.1, 0.1, 0.1], [0.8, 0.1, 0.1]], head: [0.3, 0.3, 0.33]}
  cup: {body: [[0.95, 0.95, 0.92], [0.2, 0.5, 0.8], [0.85, 0.3, 0.25]], inside: [0.35, 0.22, 0.12]}
  bottle: {body: [[0.3, 0.7, 0.4], [0.55, 0.75, 0.9], [0.45, 0.25, 0.1]], label: [[0.95, 0.95, 0.9], [0.9, 0.2, 0.2]], cap: [0.1, 0.1, 0.6]}
  spanner: {metal: [0.7, 0.72, 0.75], hole: [0.2, 0.2, 0.2]}

placement:
  # where an item goes when the initial atoms do not say
  weights: {table: 0.45, shelf: 0.4, floor: 0.15}
  floor: [[-2.6, -1.2, -1.2, 0.2], [0.3, -2.6, 2.6, -0.5], [-1.0, -0.6, 0.9, 0.3]]   # open floor [x0, y0, x1, y1]

distractors:
  count: [0, 3]
  kinds: [ball, box, book, can]
  size: [0.03, 0.055]
  places: {table: 0.4, shelf: 0.3, floor: 0.3}

lighting:
  azimuth: [0, 360]
  elevation: [35, 80]
  ambient: [0.45, 0.7]
  diffuse: [0.35, 0.65]
  specular: [0.05, 0.25]
  colour_jitter: 0.08
