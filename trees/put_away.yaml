# Put a tool away into the toolbox (the paper's second task class).
# vexm run trees/put_away.yaml --param object=spanner
name: put-away
params:
  object: {default: screwdriver, choices: [screwdriver, hammer, spanner]}
  source: {default: table, choices: [table, shelf]}
domain: ../domains/pddl/lab/domain.pddl
problem: ../domains/pddl/lab/problems/putaway-{object}-{source}.pddl
root:
  sequence:
    name: put away the {object}
    children:
      - plan:
          task: "put the {object} away in the toolbox"
