"""Tests for vexm_bt.monitor: T0, the eq. 5 loss, the transition update and the search rule.

Expected values are worked out by hand in the comments, not computed by the code under test.
"""

from __future__ import annotations

import math

import numpy as np
import pytest

from vexm_bt.monitor import Monitor, condition_loss, initial_transition

ABS = 1e-12


# --------------------------------------------------------------------------- T0


def test_initial_transition_n0():
    # n = 0: states s_0 (= goal) and failure (index 1); both absorbing.
    t0 = initial_transition(0)
    assert t0.shape == (2, 2)
    np.testing.assert_array_equal(t0, [[1, 0], [0, 1]])


def test_initial_transition_n1():
    # n = 1: s_0 -> s_1, s_1 goal absorbing, failure (index 2) absorbing.
    t0 = initial_transition(1)
    assert t0.shape == (3, 3)
    np.testing.assert_array_equal(t0, [[0, 1, 0], [0, 1, 0], [0, 0, 1]])


def test_initial_transition_n3():
    # n = 3: s_0->s_1, s_1->s_2, s_2->s_3, s_3 goal absorbing, failure index 4 absorbing.
    t0 = initial_transition(3)
    assert t0.shape == (5, 5)
    expected = [
        [0, 1, 0, 0, 0],
        [0, 0, 1, 0, 0],
        [0, 0, 0, 1, 0],
        [0, 0, 0, 1, 0],
        [0, 0, 0, 0, 1],
    ]
    np.testing.assert_array_equal(t0, expected)
    np.testing.assert_array_equal(t0.sum(axis=1), np.ones(5))
    assert set(np.unique(t0)) <= {0.0, 1.0}


@pytest.mark.parametrize("bad", [-1, -5])
def test_initial_transition_negative_raises(bad):
    with pytest.raises(ValueError, match="n_actions"):
        initial_transition(bad)


def test_initial_transition_non_int_raises():
    with pytest.raises(TypeError):
        initial_transition(2.0)
    with pytest.raises(TypeError):
        initial_transition(True)


# ------------------------------------------------------------------------- loss


def test_loss_mixed_positive_and_negated():
    # P = [0.9, 0.2, 1.0], negated = [F, T, F]:
    # |1-0.9| = 0.1, negated -> P' = 1-0.2 = 0.8 -> |1-0.8| = 0.2, |1-1.0| = 0
    # L = (0.1 + 0.2 + 0) / 3 = 0.1
    assert condition_loss([0.9, 0.2, 1.0], [False, True, False]) == pytest.approx(
        0.1, abs=ABS
    )


def test_loss_all_hold_is_zero():
    # positive atoms at P = 1 and negated atoms at P = 0: every term is 0.
    assert condition_loss([1.0, 0.0, 1.0], [False, True, False]) == 0.0


def test_loss_all_violated_is_one():
    # positive at P = 0 -> 1, negated at P = 1 -> P' = 0 -> 1; L = 2/2 = 1.
    assert condition_loss([0.0, 1.0], [False, True]) == 1.0


def test_loss_single_negated():
    # negated atom with P = 0.35: P' = 0.65, |1 - 0.65| = 0.35, r = 1.
    assert condition_loss([0.35], [True]) == pytest.approx(0.35, abs=ABS)


def test_loss_accepts_numpy_inputs():
    # same as the mixed case, as numpy arrays: L = 0.1.
    got = condition_loss(np.array([0.9, 0.2, 1.0]), np.array([False, True, False]))
    assert got == pytest.approx(0.1, abs=ABS)


def test_loss_empty_condition_is_zero():
    assert condition_loss([], []) == 0.0


@pytest.mark.parametrize(
    ("probs", "index"),
    [
        ([0.5, 1.2], 1),
        ([-0.1, 0.5], 0),
        ([0.5, 0.5, math.nan], 2),
        ([math.inf], 0),
        ([0.2, 0.4, -math.inf], 2),
    ],
)
def test_loss_invalid_probability_raises_with_index(probs, index):
    with pytest.raises(ValueError, match=rf"atom {index}\b"):
        condition_loss(probs, [False] * len(probs))


@pytest.mark.parametrize(
    ("probs", "index"), [([0.5, "0.3"], 1), ([None], 0), ([0.5, True], 1)]
)
def test_loss_non_number_probability_raises_type_error(probs, index):
    with pytest.raises(TypeError, match=rf"atom {index}\b"):
        condition_loss(probs, [False] * len(probs))


def test_loss_length_mismatch_raises():
    with pytest.raises(ValueError, match="same length"):
        condition_loss([0.5, 0.5], [False])


def test_loss_non_bool_negated_raises():
    with pytest.raises(TypeError, match="atom 0"):
        condition_loss([0.5], ["False"])


# ------------------------------------------------------------------ monitor basics


def test_monitor_sizes_and_initial_state():
    m = Monitor(2)
    assert m.n_states == 3  # s_0, s_1, s_2
    assert m.failure_index == 3
    np.testing.assert_array_equal(m.T, initial_transition(2))
    np.testing.assert_array_equal(m.T_pre, initial_transition(2))
    np.testing.assert_array_equal(m.T_post, initial_transition(2))
    assert m.loss(0, "pre") is None
    assert m.loss(0, "post") is None
    for t in range(3):
        assert not m.search_needed(t)


def test_T_is_a_copy():
    m = Monitor(2)
    t = m.T
    t[0, 0] = 42.0
    r = m.row(0)
    r[0] = 42.0
    np.testing.assert_array_equal(m.T, initial_transition(2))


def test_update_pre_then_post_exact_rows():
    m = Monitor(2)  # states 0, 1, 2 (goal), failure 3
    # L_pre = 0.4: T_pre row 0 = 0.6 * [0,1,0,0] + 0.4 * [0,0,0,1] = [0, 0.6, 0, 0.4]
    # T_post row 0 untouched = [0, 1, 0, 0]
    # combined = 0.5 * ([0,0.6,0,0.4] + [0,1,0,0]) = [0, 0.8, 0, 0.2]
    row = m.update(0, "pre", 0.4)
    np.testing.assert_allclose(m.T_pre[0], [0, 0.6, 0, 0.4], rtol=0, atol=ABS)
    np.testing.assert_array_equal(m.T_post[0], [0, 1, 0, 0])
    np.testing.assert_allclose(row, [0, 0.8, 0, 0.2], rtol=0, atol=ABS)
    np.testing.assert_allclose(m.row(0), [0, 0.8, 0, 0.2], rtol=0, atol=ABS)
    np.testing.assert_allclose(m.T[0], [0, 0.8, 0, 0.2], rtol=0, atol=ABS)
    assert m.loss(0, "pre") == 0.4
    # fail 0.2 < next 0.8 -> no search (combined), and none on T_pre alone (0.4 < 0.6)
    assert not m.search_needed(0)
    assert not m.search_needed(0, phase="pre")
    # other rows untouched
    np.testing.assert_array_equal(m.T[1:], initial_transition(2)[1:])

    # L_post = 1.0: T_post row 0 = 0 * [0,1,0,0] + 1 * [0,0,0,1] = [0, 0, 0, 1]
    # combined = 0.5 * ([0,0.6,0,0.4] + [0,0,0,1]) = [0, 0.3, 0, 0.7]
    row = m.update(0, "post", 1.0)
    np.testing.assert_array_equal(m.T_post[0], [0, 0, 0, 1])
    np.testing.assert_allclose(row, [0, 0.3, 0, 0.7], rtol=0, atol=ABS)
    # fail 0.7 > next 0.3 -> search
    assert m.search_needed(0)
    assert m.search_needed(0, phase="post")
    assert not m.search_needed(0, phase="pre")


def test_update_middle_step_and_goal_row():
    m = Monitor(2)
    # step 1, L_post = 0.3: T_post row 1 = [0, 0, 0.7, 0.3]; T_pre row 1 = [0, 0, 1, 0]
    # combined = [0, 0, 0.85, 0.15]
    np.testing.assert_allclose(
        m.update(1, "post", 0.3), [0, 0, 0.85, 0.15], rtol=0, atol=ABS
    )
    # goal row t = 2 (next = s_2 itself), L_pre = 0.8: T_pre row 2 = [0, 0, 0.2, 0.8]
    # combined = 0.5 * ([0,0,0.2,0.8] + [0,0,1,0]) = [0, 0, 0.6, 0.4] -> no search (0.4 < 0.6)
    np.testing.assert_allclose(
        m.update(2, "pre", 0.8), [0, 0, 0.6, 0.4], rtol=0, atol=ABS
    )
    assert not m.search_needed(2)
    # but T_pre alone: fail 0.8 > goal 0.2 -> search
    assert m.search_needed(2, phase="pre")
    # failure row never changes
    np.testing.assert_array_equal(m.T[3], [0, 0, 0, 1])


def test_repeated_check_replaces_evidence():
    m = Monitor(1)
    m.update(0, "pre", 0.9)
    # re-check after a visual search with L = 0.1: row rebuilt from T0 -> [0, 0.9, 0.1]
    m.update(0, "pre", 0.1)
    np.testing.assert_allclose(m.T_pre[0], [0, 0.9, 0.1], rtol=0, atol=ABS)
    assert m.loss(0, "pre") == 0.1


def test_all_checks_hold_gives_T0_exactly():
    n = 3
    m = Monitor(n)
    for t in range(n + 1):
        m.update(t, "pre", 0.0)
        m.update(t, "post", 0.0)
    np.testing.assert_array_equal(m.T, initial_transition(n))
    # also after evidence was seen and replaced by holding checks
    m.update(1, "pre", 0.7)
    m.update(1, "post", 0.2)
    m.update(1, "pre", 0.0)
    m.update(1, "post", 0.0)
    np.testing.assert_array_equal(m.T, initial_transition(n))


def test_rows_stay_stochastic_under_random_updates():
    rng = np.random.default_rng(12345)
    for n in (0, 1, 4, 9):
        m = Monitor(n)
        t0 = initial_transition(n)
        for _ in range(2000):
            t = int(rng.integers(0, n + 1))
            if rng.random() < 0.05:
                m.reset_step(t)
                continue
            phase = "pre" if rng.random() < 0.5 else "post"
            # mix exact ends with interior values
            u = rng.random()
            loss = 0.0 if u < 0.1 else 1.0 if u < 0.2 else float(rng.random())
            m.update(t, phase, loss)
            T = m.T
            np.testing.assert_allclose(T.sum(axis=1), np.ones(n + 2), rtol=0, atol=ABS)
            assert (T >= 0).all() and (T <= 1).all()
            for mat in (m.T_pre, m.T_post):
                np.testing.assert_allclose(
                    mat.sum(axis=1), np.ones(n + 2), rtol=0, atol=ABS
                )
        # mass only ever sits on the nominal successor or the failure column
        support = (t0 > 0).copy()
        support[:, n + 1] = True
        assert (m.T[~support] == 0).all()
        np.testing.assert_array_equal(m.T[n + 1], t0[n + 1])


# ----------------------------------------------------------------- decision rule


def test_decision_boundary_pre_phase():
    m = Monitor(1)
    # L_pre = 0.5: T_pre row 0 = [0, 0.5, 0.5] -> tau_fail == tau_next -> no search
    m.update(0, "pre", 0.5)
    assert not m.search_needed(0, phase="pre")
    # one ulp above 0.5: tau_fail = 0.5 + 2**-53, tau_next = 0.5 - 2**-53 (exact) -> search
    m.update(0, "pre", float(np.nextafter(0.5, 1.0)))
    assert m.search_needed(0, phase="pre")


def test_decision_boundary_combined():
    m = Monitor(1)
    # L_pre = 0.25, L_post = 0.75:
    # combined fail = 0.5 * (0.25 + 0.75) = 0.5, next = 0.5 * (0.75 + 0.25) = 0.5 -> tie -> no search
    m.update(0, "pre", 0.25)
    m.update(0, "post", 0.75)
    r = m.row(0)
    assert r[2] == r[1] == 0.5
    assert not m.search_needed(0)
    # L_post = 0.8: fail = 0.5 * (0.25 + 0.8) = 0.525 > next = 0.475 -> search
    m.update(0, "post", 0.8)
    assert m.search_needed(0)


def test_pre_phase_decision_ignores_T_post():
    m = Monitor(2)
    # T_post row 0 fully failed, T_pre row 0 untouched: combined [0, 0.5, 0, 0.5] (tie),
    # "post" says search, "pre" reads only T_pre = [0, 1, 0, 0] -> no search.
    m.update(0, "post", 1.0)
    assert m.search_needed(0, phase="post")
    assert not m.search_needed(0, phase="pre")
    assert not m.search_needed(0)
    # now T_pre says fail (L = 0.6 -> [0, 0.4, 0, 0.6]) while T_post is reset to T0
    m.reset_step(0)
    m.update(0, "pre", 0.6)
    assert m.search_needed(0, phase="pre")
    assert not m.search_needed(0, phase="post")
    # combined = 0.5 * ([0,0.4,0,0.6] + [0,1,0,0]) = [0, 0.7, 0, 0.3] -> no search
    assert not m.search_needed(0)


def test_goal_row_compares_with_itself():
    m = Monitor(1)  # goal s_1, failure 2
    # post-check of the goal row with L = 1: T_post row 1 = [0, 0, 1];
    # combined = [0, 0.5, 0.5] -> tie with tau(s_1 | s_1) -> no search
    m.update(1, "post", 1.0)
    assert not m.search_needed(1)
    m.update(1, "pre", 0.1)  # combined fail = 0.5 * (0.1 + 1) = 0.55 > 0.45 -> search
    assert m.search_needed(1)


def test_n0_plan_goal_only():
    m = Monitor(0)  # s_0 is the goal, failure index 1
    assert m.n_states == 1 and m.failure_index == 1
    # L_pre = 0.4: T_pre row 0 = [0.6, 0.4]; combined = 0.5 * ([0.6,0.4] + [1,0]) = [0.8, 0.2]
    np.testing.assert_allclose(m.update(0, "pre", 0.4), [0.8, 0.2], rtol=0, atol=ABS)
    assert not m.search_needed(0)


# -------------------------------------------------------------------- reset_step


def test_reset_step_restores_T0_row():
    m = Monitor(2)
    m.update(1, "pre", 0.9)
    m.update(1, "post", 0.6)
    m.update(0, "pre", 0.3)
    assert m.search_needed(1)
    m.reset_step(1)
    t0 = initial_transition(2)
    np.testing.assert_array_equal(m.T_pre[1], t0[1])
    np.testing.assert_array_equal(m.T_post[1], t0[1])
    np.testing.assert_array_equal(m.row(1), t0[1])
    assert m.loss(1, "pre") is None and m.loss(1, "post") is None
    assert not m.search_needed(1)
    # step 0's evidence is kept: T_pre row 0 = [0, 0.7, 0, 0.3]
    np.testing.assert_allclose(m.T_pre[0], [0, 0.7, 0, 0.3], rtol=0, atol=ABS)


# ------------------------------------------------------------------------ errors


@pytest.mark.parametrize("t", [-1, 3, 4, 100])
def test_bad_t_raises(t):
    m = Monitor(2)  # valid t: 0, 1, 2
    with pytest.raises(ValueError, match="out of range"):
        m.update(t, "pre", 0.1)
    with pytest.raises(ValueError, match="out of range"):
        m.row(t)
    with pytest.raises(ValueError, match="out of range"):
        m.search_needed(t)
    with pytest.raises(ValueError, match="out of range"):
        m.reset_step(t)


@pytest.mark.parametrize("t", [1.0, "0", None, True])
def test_non_int_t_raises(t):
    m = Monitor(2)
    with pytest.raises(TypeError, match="step t"):
        m.update(t, "pre", 0.1)


def test_bad_phase_raises():
    m = Monitor(2)
    with pytest.raises(ValueError, match="unknown phase"):
        m.update(0, "combined", 0.1)  # combined is a view, not an update phase
    with pytest.raises(ValueError, match="unknown phase"):
        m.update(0, "PRE", 0.1)
    with pytest.raises(ValueError, match="unknown phase"):
        m.search_needed(0, phase="during")
    with pytest.raises(ValueError, match="unknown phase"):
        m.loss(0, "combined")


@pytest.mark.parametrize(
    ("loss", "error"),
    [
        (-0.01, ValueError),
        (1.01, ValueError),
        (math.nan, ValueError),
        (math.inf, ValueError),
        (-math.inf, ValueError),
        ("0.5", TypeError),
        (None, TypeError),
        (True, TypeError),
    ],
)
def test_bad_loss_raises(loss, error):
    m = Monitor(2)
    with pytest.raises(error, match="loss"):
        m.update(0, "pre", loss)
    # a rejected update leaves the matrices and the recorded losses untouched
    np.testing.assert_array_equal(m.T, initial_transition(2))
    assert m.loss(0, "pre") is None


def test_numpy_scalars_accepted():
    m = Monitor(np.int64(2))
    # L = 0.5 at step np.int64(1): T_pre row 1 = [0, 0, 0.5, 0.5]; combined [0, 0, 0.75, 0.25]
    np.testing.assert_allclose(
        m.update(np.int64(1), "pre", np.float64(0.5)),
        [0, 0, 0.75, 0.25],
        rtol=0,
        atol=ABS,
    )


def test_loss_feeds_update():
    # end to end: eq. 5 loss 0.1 (mixed case) on step 0 of a 1-action plan:
    # T_pre row 0 = [0, 0.9, 0.1]; combined = [0, 0.95, 0.05]
    m = Monitor(1)
    loss = condition_loss([0.9, 0.2, 1.0], [False, True, False])
    np.testing.assert_allclose(
        m.update(0, "pre", loss), [0, 0.95, 0.05], rtol=0, atol=ABS
    )
