"""vexm_bt: a behaviour-tree robot executive with visual execution monitoring."""

__version__ = "0.1.0"
