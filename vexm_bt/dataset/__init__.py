"""Training and evaluation views from the simulated lab: random scenes (``views``: the frames, their
exact boxes, masks and ground-truth atoms, and the dataset files ``vexm sim dataset`` writes) and the
views lab tasks take at their checks (``task_views``). The vision package is handed these frames; it
imports no simulator.
"""
