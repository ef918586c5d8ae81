"""Worlds the executive acts in: symbolic (ground atoms), sim (pybullet), hw (real devices)."""
