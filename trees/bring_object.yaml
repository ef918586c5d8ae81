# Bring an object from the table or the shelf to the person (the paper's first task class).
# vexm run trees/bring_object.yaml --param object=hammer --param source=shelf
name: bring-object
params:
  object: {default: spraybottle, choices: [spraybottle, screwdriver, hammer, cup]}
  source: {default: table, choices: [table, shelf]}
domain: ../domains/pddl/lab/domain.pddl
problem: ../domains/pddl/lab/problems/bring-{object}-{source}.pddl
root:
  sequence:
    name: bring {object} from the {source}
    children:
      - plan:
          task: "take the {object} from the {source} and hand it to the person"
