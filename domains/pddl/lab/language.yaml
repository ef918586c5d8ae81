# The robot language of the lab domain (paper, Table I).
#
# predicates: `sensed` ones are checked by looking (their effects are never
# assumed); `internal` ones are the executive's bookkeeping, applied as effects.
# actions: `kind` is supply (changes the world, the one action of a plan that
# can fail) or egocentric (changes the robot); `primal` names the parameter
# whose object the action is about (the target of a visual search); `fault`
# is what a flip fault does after the action's effects (the object slips, the
# place misses), as PDDL literals over the action's parameters and constants.
predicates:
  closeto: sensed
  found: sensed
  free: sensed
  holding: sensed
  inside: sensed
  "on": sensed
  infront: sensed
  left: sensed
  right: sensed
  under: sensed
  behind: sensed
  clear: sensed
  empty: sensed
  hashand: internal
  armstowed: internal

actions:
  approach:  {kind: egocentric, primal: "?to"}
  turn:      {kind: egocentric, primal: "?l"}
  look-down: {kind: egocentric, primal: "?x"}
  look-in:   {kind: egocentric, primal: "?x"}
  localize:  {kind: egocentric, primal: "?p"}
  raise-arm: {kind: egocentric, primal: "?ph"}
  lower-arm: {kind: egocentric, primal: "?h"}
  grasp:
    kind: supply
    primal: "?x"
    fault: ["(not (holding ?r ?x))", "(free ?r ?h)", "(on ?x floor)", "(not (found ?r ?x))"]
  lift:
    kind: supply
    primal: "?x"
    fault: ["(not (holding ?r ?x))", "(free ?r ?h)", "(on ?x floor)", "(not (found ?r ?x))"]
  place:
    kind: supply
    primal: "?x"
    fault: ["(not (on ?x ?s))", "(on ?x floor)", "(not (found ?r ?x))"]
  dispose:
    kind: supply
    primal: "?x"
    fault: ["(not (inside ?x ?c))", "(on ?x floor)", "(not (found ?r ?x))"]
  hand-over:
    kind: supply
    primal: "?x"
    fault: ["(not (holding ?p ?x))", "(free ?p ?ph)", "(on ?x floor)", "(not (found ?r ?x))"]
  open:
    kind: supply
    primal: "?c"
    fault: ["(not (clear ?c))"]
  close:
    kind: supply
    primal: "?c"
    fault: ["(clear ?c)"]
  push:
    kind: supply
    primal: "?d"
    fault: ["(not (clear ?d))"]

# objects: the lab's things by their domain type, each with the phrases that name it in a task
# sentence. Every list the code keeps of the lab's objects is read from here: the task
# classifier's names, the detector's classes (their order is its class order for training; a
# trained model keeps its own in its manifest and is checked against these at load), the
# relations' roles, the simulator's truth and datasets, the search scene. The order within a type
# matters only for new training runs.
# openable: the landmarks that open and close (a lid, a doorway): what (clear ?l) is about.
objects:
  item:
    spraybottle: spray bottle, spraybottle, sprayer, spray, spray can, squirt bottle, atomizer
    screwdriver: screwdriver, screw driver
    hammer: hammer
    cup: cup, mug, coffee cup, coffee mug, teacup, tea cup
    bottle: bottle, water bottle, flask
    spanner: spanner, wrench, monkey wrench
  surface:
    table: table, desk, work table, worktable, workbench, bench
    shelf: shelf, shelves, shelving, bookcase, bookshelf, book shelf, rack
    chair: chair, seat, stool
    floor: floor, ground
  container:
    toolbox: toolbox, tool box, box, tool chest, toolkit, tool kit, tool case
  fixture:
    door: door, doorway
    tvmonitor: tvmonitor, tv monitor, tv, television, monitor, screen
  agent:
    robot: robot
    person: person, me, her, him, them, us, user, visitor, guest, man, woman, lady, gentleman, guy, operator, colleague, customer, human, someone, somebody, worker
openable: [toolbox, door]
