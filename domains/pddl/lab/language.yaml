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
