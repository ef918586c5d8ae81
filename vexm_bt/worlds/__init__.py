"""Worlds the executive acts in (the World interface in ``base``): symbolic (ground atoms), sim (pybullet, with its
vision checks and searches: ``sim_vision``, ``sim_scan``, ``sim_policy``, ``check_focus``) and robot (skills over the drivers)."""
