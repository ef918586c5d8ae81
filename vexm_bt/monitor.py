"""Visual execution monitor: the eq. 5 loss and the transition update (Puja et al.).

A plan a_0..a_{n-1} has plan states s_0..s_n (s_t is the state before a_t, s_n
the goal) and one added failure state with index n + 1.  The monitor keeps
three (n + 2) x (n + 2) right-stochastic matrices:

* ``T0``, the planner's 0-1 belief built by :func:`initial_transition`;
* ``T_pre``, updated by the precondition check H(a_t) before a_t runs;
* ``T_post``, updated by the postcondition check K(a_t) after a_t ran;

and the combined ``T = kappa * (T_pre + T_post)`` with kappa = 1/2
(paper Sec. V and VI).  The reading of the printed update, and why, is in
:meth:`Monitor.update`.
"""

from __future__ import annotations

import math
import numbers
import operator
from collections.abc import Sequence

import numpy as np

__all__ = ["KAPPA", "PHASES", "Monitor", "condition_loss", "initial_transition"]

#: The paper's kappa: 1/2 makes each row of kappa * (T_pre + T_post) sum to 1.
KAPPA = 0.5

#: The phases a check can belong to; "combined" is only a view, never updated.
PHASES = ("pre", "post")
_VIEWS = ("pre", "post", "combined")


def _check_n_actions(n_actions: int) -> int:
    """Return n_actions as a plain int, or raise if it is not an int >= 0."""
    if isinstance(n_actions, bool):
        raise TypeError(f"n_actions must be an int, not bool ({n_actions!r})")
    try:
        n = operator.index(n_actions)
    except TypeError:
        raise TypeError(f"n_actions must be an int, got {type(n_actions).__name__}") from None
    if n < 0:
        raise ValueError(f"n_actions must be >= 0, got {n}")
    return n


def initial_transition(n_actions: int) -> np.ndarray:
    """Build the planner's 0-1 right-stochastic matrix T0, shape (n+2, n+2).

    Rows and columns 0..n are the plan states s_0..s_n, index n + 1 is the
    failure state.  T0[t, t+1] = 1 for t < n (a_t leads from s_t to s_{t+1}),
    T0[n, n] = 1 (the goal is absorbing) and T0[n+1, n+1] = 1 (so is failure).
    """
    n = _check_n_actions(n_actions)
    size = n + 2
    t0 = np.zeros((size, size), dtype=float)
    idx = np.arange(n)
    t0[idx, idx + 1] = 1.0
    t0[n, n] = 1.0
    t0[n + 1, n + 1] = 1.0
    return t0


def condition_loss(probabilities: Sequence[float], negated: Sequence[bool]) -> float:
    """Return the loss L = (1/r) * sum |1 - P'| of eq. 5 for one condition of r atoms.

    ``probabilities[i]`` is the visual stream's probability that atom i's
    relation holds; ``negated[i]`` is True for a negated atom (a delete effect
    or a negative precondition), whose expected probability is 1 - P, so
    P' = 1 - P for it and P' = P otherwise.  The delta factors of eq. 5 are
    taken as 1: callers pass only atoms whose objects lie in the relation's
    domain.  An empty condition (r = 0) has nothing to violate: L = 0.

    Raises ValueError if the lengths differ or a probability is not finite or
    not in [0, 1], TypeError if a probability is not a real number or a
    ``negated`` entry is not a bool; the message names the atom index.
    """
    probs = list(probabilities)
    flags = list(negated)
    if len(probs) != len(flags):
        raise ValueError(f"probabilities and negated must have the same length, got {len(probs)} and {len(flags)}")
    if not probs:
        return 0.0
    total = 0.0
    for i, (p, neg) in enumerate(zip(probs, flags)):
        if type(p) is float and type(neg) is bool and 0.0 <= p <= 1.0:  # the common case, checked cheaply
            total += p if neg else 1.0 - p
            continue
        if isinstance(p, (bool, np.bool_)) or not isinstance(p, numbers.Real):
            raise TypeError(f"atom {i}: probability must be a real number, got {p!r}")
        p = float(p)
        if not math.isfinite(p) or not 0.0 <= p <= 1.0:
            raise ValueError(f"atom {i}: probability must be finite and in [0, 1], got {p!r}")
        if not isinstance(neg, (bool, np.bool_)):
            raise TypeError(f"atom {i}: negated must be a bool, got {neg!r}")
        p_expected = 1.0 - p if neg else p
        total += abs(1.0 - p_expected)
    return total / len(probs)


class Monitor:
    """T0, T_pre, T_post of one plan, their combination T and the visual-search rule."""

    def __init__(self, n_actions: int):
        """Start from the planner's belief: T_pre = T_post = T0, no step checked yet."""
        self._n_actions = _check_n_actions(n_actions)
        self._t0 = initial_transition(self._n_actions)
        self._t0.setflags(write=False)
        self._mats = {"pre": self._t0.copy(), "post": self._t0.copy()}
        # Loss of the latest check per step and phase; None = not checked yet.
        self._losses: dict[str, list[float | None]] = {phase: [None] * self.n_states for phase in PHASES}

    # ------------------------------------------------------------------ sizes
    @property
    def n_actions(self) -> int:
        """Number of plan actions n."""
        return self._n_actions

    @property
    def n_states(self) -> int:
        """Number of plan states s_0..s_n, i.e. n_actions + 1 (failure not counted)."""
        return self._n_actions + 1

    @property
    def failure_index(self) -> int:
        """Row/column index of the added failure state (n_actions + 1)."""
        return self._n_actions + 1

    # --------------------------------------------------------------- matrices
    @property
    def T0(self) -> np.ndarray:
        """The planner's 0-1 matrix, a copy."""
        return self._t0.copy()

    @property
    def T_pre(self) -> np.ndarray:
        """The precondition matrix, a copy."""
        return self._mats["pre"].copy()

    @property
    def T_post(self) -> np.ndarray:
        """The postcondition matrix, a copy."""
        return self._mats["post"].copy()

    @property
    def T(self) -> np.ndarray:
        """The combined matrix kappa * (T_pre + T_post) with kappa = 1/2, a copy."""
        return KAPPA * (self._mats["pre"] + self._mats["post"])

    def row(self, t: int) -> np.ndarray:
        """Row t of the combined T: tau(. | s_t, a_t), a copy."""
        t = self._check_t(t)
        return KAPPA * (self._mats["pre"][t] + self._mats["post"][t])

    def loss(self, t: int, phase: str) -> float | None:
        """Loss of the latest ``phase`` check of step t, or None if it has not run."""
        t = self._check_t(t)
        return self._losses[self._check_phase(phase, PHASES)][t]

    # ----------------------------------------------------------------- update
    def update(self, t: int, phase: str, loss: float) -> np.ndarray:
        """Record a check's loss for step t and return the new combined row t of T.

        ``phase`` is "pre" (H(a_t), checked before a_t) or "post" (K(a_t),
        checked after a_t); ``loss`` is the eq. 5 loss of that check, in [0, 1].
        t ranges over the plan states 0..n (t = n checks the goal state itself).

        Reading of the paper's update.  Sec. VI prints
        T'_pre = (L T_pre) / (2 sum_s L T_pre), then T = kappa (T_pre + T_post).
        Taken literally this cannot be used: with L = 0 (every atom holds,
        the normal case) it is 0/0; for L > 0 the scalar L cancels, leaving
        T_pre / 2 whatever the evidence; and it does not say how mass reaches
        the failure state, which the text requires ("this include transition
        tau(s_failure | s_t, a_t) ... so that the sum is always one").  So this
        module reads it as:

        * the phase's row t becomes (1 - L) * T0[t] + L * e_fail: a share L of
          the probability moves from the nominal successor to the failure
          state, in proportion to how badly the condition is violated; the row
          stays stochastic and L = 0 gives T0's row back (no division at all);
        * the row is rebuilt from T0, not from the previous T_pre/T_post row,
          so a repeated check of the same step (e.g. after a visual search)
          replaces the earlier evidence instead of compounding it;
        * until a check has run its row is T0's row (no evidence = the
          planner's belief);
        * T = kappa (T_pre + T_post) with kappa = 1/2, the constant that keeps
          every row summing to 1 (the "2" in the printed denominator is that
          same 1/2).  Every row of T is right-stochastic, failure column
          included, and T = T0 when every check holds.

        Raises ValueError for t out of range, an unknown phase, or a loss that
        is not finite or not in [0, 1]; TypeError for a t that is not an int
        or a loss that is not a real number.
        """
        t = self._check_t(t)
        phase = self._check_phase(phase, PHASES)
        loss = self._check_loss(loss)
        if loss == 0.0 and not self._losses["pre"][t] and not self._losses["post"][t]:
            # every check of this step held so far: both rows are T0's, nothing to compute
            self._losses[phase][t] = loss
            return self._t0[t].copy()
        new_row = (1.0 - loss) * self._t0[t]
        new_row[self.failure_index] += loss
        self._mats[phase][t] = new_row
        self._losses[phase][t] = loss
        return self.row(t)

    def reset_step(self, t: int) -> None:
        """Forget step t's evidence: its T_pre and T_post rows go back to T0's row."""
        t = self._check_t(t)
        for phase in PHASES:
            self._mats[phase][t] = self._t0[t]
            self._losses[phase][t] = None

    # --------------------------------------------------------------- decision
    def next_index(self, t: int) -> int:
        """Index of s_t's nominal next state: t + 1, or n itself for the goal row."""
        t = self._check_t(t)
        return min(t + 1, self._n_actions)

    def search_needed(self, t: int, phase: str = "combined") -> bool:
        """True when tau(failure | s_t, a_t) > tau(s_next | s_t, a_t) (search).

        ``phase`` picks the row the rule reads: "pre" (T_pre alone, right after
        the precondition check and before a_t runs), "post" (T_post alone) or
        "combined" (T, paper Sec. VI).  The comparison is strict: a tie means
        no search.  For the goal row (t = n) the next state is s_n itself.
        """
        t = self._check_t(t)
        view = self._check_phase(phase, _VIEWS)
        if not self._losses["pre"][t] and not self._losses["post"][t]:
            return False  # no evidence against the step: its rows are T0's, which never search
        r = self.row(t) if view == "combined" else self._mats[view][t]
        return bool(r[self.failure_index] > r[self.next_index(t)])

    # ------------------------------------------------------------- validation
    def _check_t(self, t: int) -> int:
        """Return t as an int if it indexes a plan state 0..n, else raise."""
        if type(t) is int and 0 <= t <= self._n_actions:  # the common case, checked cheaply
            return t
        if isinstance(t, (bool, np.bool_)):
            raise TypeError(f"step t must be an int, not bool ({t!r})")
        try:
            ti = operator.index(t)
        except TypeError:
            raise TypeError(f"step t must be an int, got {t!r}") from None
        if not 0 <= ti <= self._n_actions:
            raise ValueError(
                f"step t={ti} out of range: plan states are 0..{self._n_actions} "
                f"(the failure state {self.failure_index} has no checks)"
            )
        return ti

    @staticmethod
    def _check_phase(phase: str, allowed: tuple[str, ...]) -> str:
        """Return phase if it is one of ``allowed``, else raise ValueError."""
        if phase not in allowed:
            raise ValueError(f"unknown phase {phase!r}: expected one of {', '.join(allowed)}")
        return phase

    @staticmethod
    def _check_loss(loss: float) -> float:
        """Return loss as a float if it is a finite real in [0, 1], else raise."""
        if type(loss) is float and 0.0 <= loss <= 1.0:  # the common case, checked cheaply
            return loss
        if isinstance(loss, (bool, np.bool_)) or not isinstance(loss, numbers.Real):
            raise TypeError(f"loss must be a real number in [0, 1], got {loss!r}")
        value = float(loss)
        if not math.isfinite(value) or not 0.0 <= value <= 1.0:
            raise ValueError(f"loss must be finite and in [0, 1], got {value!r}")
        return value
