"""Planning: read PDDL, solve it, and parse the plan into monitored steps."""
