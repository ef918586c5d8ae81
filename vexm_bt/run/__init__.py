"""One run of a tree: its typed configuration (``config``), the run in a world (``task``: what
``vexm run`` and the experiments call) and the run on a robot over its drivers (``robot``)."""
