"""The compiler: parsed plans become py_trees subtrees of monitored actions."""
