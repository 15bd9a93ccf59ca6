"""Issue 20 (3): statistics that do not mislead with few seeds, checked against hand-computed values."""

from __future__ import annotations

import numpy as np
import pytest

from teachbot.stats import band, compare, interval, iqm, probability_of_improvement, welch


def test_interval_n1_has_no_interval_and_n0_is_empty():
    iv = interval([0.5])
    assert iv.n == 1 and iv.estimate == 0.5 and np.isnan(iv.low) and np.isnan(iv.high)
    assert iv.fmt() == "0.5 (n=1)" and "±" not in iv.fmt()
    assert interval([np.nan]).fmt() == "–"


def test_interval_n2_is_the_range_of_the_two_values():
    # resampling 2 values gives means a, (a+b)/2, b with prob 1/4, 1/2, 1/4: the 2.5/97.5 %
    # percentiles are a and b
    iv = interval([0.0, 0.2])
    assert (iv.low, iv.estimate, iv.high) == pytest.approx((0.0, 0.1, 0.2))


def test_interval_n3_hand_computed_and_inside_the_metric_range():
    # values (0, 0, 1): the resampled mean is k/3, k ~ Binomial(3, 1/3):
    # P(0) = 8/27 = 0.296 > 2.5 %, P(k <= 2) = 26/27 = 0.963 < 97.5 %  ->  interval [0, 1]
    iv = interval([0.0, 0.0, 1.0])
    assert (iv.low, iv.high) == (0.0, 1.0)
    # the Student-t interval it replaces: 1/3 +- 4.303 * 0.577 / sqrt(3) = [-1.10, 1.77], outside [0, 1]
    for vals in ([0.0, 1.0], [0.0, 0.0, 0.0, 1.0], [0.1, 0.9, 0.95]):
        iv = interval(vals)
        assert min(vals) <= iv.low <= iv.high <= max(vals)


def test_interval_matches_the_normal_approximation_for_many_seeds():
    x = np.random.default_rng(0).normal(3.0, 2.0, 400)
    iv = interval(x)
    half = 1.96 * x.std(ddof=1) / np.sqrt(len(x))  # 0.196
    assert iv.low == pytest.approx(x.mean() - half, abs=0.03)
    assert iv.high == pytest.approx(x.mean() + half, abs=0.03)


def test_iqm_and_probability_of_improvement_hand_computed():
    # IQM of 8 values: sorted (-50, 1, 2, 3, 4, 5, 6, 100), drop 2 at each end: mean(2, 3, 4, 5)
    assert float(iqm(np.array([100.0, 1, 2, 3, 4, 5, 6, -50]))) == pytest.approx(3.5)
    # 16 pairs: a=0 loses all 4; a=1 ties three 1s (1.5) and beats 0.5 (1): 2.5/16
    assert probability_of_improvement(np.array([0, 0, 0, 1.0]), np.array([1, 1, 1, 0.5])) == 0.15625


def test_no_t_test_below_three_seeds_and_no_inf_for_constant_groups():
    # the case: 0 vs 0.2 at n = 2 used to print t = -inf, p = 0
    c = compare([0.0, 0.0], [0.2, 0.2])
    assert np.isnan(c.t) and np.isnan(c.p) and "n too small" in c.fmt_test()
    assert c.p_improve == 0.0 and c.diff.estimate == pytest.approx(-0.2)
    w = welch(np.zeros(4), np.full(4, 0.2))
    assert np.isnan(w.t) and np.isnan(w.p) and "no spread" in w.note
    # defined case: the textbook Welch example stays what scipy/R give (tests/foundation/test_units.py)
    c = compare([1.0, 2.0, 3.0], [2.0, 3.0, 4.0, 5.0])
    assert c.t == pytest.approx(-1.7320508) and c.p == pytest.approx(0.14429, abs=1e-4) and c.note == ""
    assert c.diff.estimate == pytest.approx(-1.5) and c.diff.low < -1.5 < c.diff.high


def test_band_per_point_and_no_band_for_one_seed():
    ys = np.array([[0.0, 1.0, 2.0], [1.0, 1.0, np.nan]])
    m, lo, hi = band(ys)
    np.testing.assert_allclose(m, [0.5, 1.0, 2.0])
    assert (lo[0], hi[0]) == (0.0, 1.0) and (lo[1], hi[1]) == (1.0, 1.0)
    assert np.isnan(lo[2]) and np.isnan(hi[2])  # one seed there: no band


def test_holm_adjusts_step_down_by_hand():
    from teachbot.stats import holm

    # sorted 0.01, 0.02, 0.03, 0.04 (n = 4): x4, x3, x2, x1 = 0.04, 0.06, 0.06, 0.04 -> monotone
    # 0.04, 0.06, 0.06, 0.06; given in another order, the adjusted values follow their inputs
    np.testing.assert_allclose(holm([0.03, 0.01, 0.04, 0.02]), [0.06, 0.04, 0.06, 0.06])
    assert holm([0.5, 0.9]) == [1.0, 1.0]  # capped at 1
    assert holm([0.2]) == [0.2]


def test_paired_test_uses_the_pairs_and_refuses_mismatched_arrays():
    from scipy.stats import wilcoxon

    from teachbot.stats import paired_test

    a = np.array([3.0, 5.0, 2.0, 8.0, 7.0, 4.0, 6.0, 9.0])
    b = a + np.array([1.0, 2.0, 1.5, 3.0, 0.5, 2.5, 1.0, 2.0])  # b always worse by 0.5-3
    r = paired_test(a, b)
    assert r["mean_diff"] == -1.6875 and r["n"] == 8
    assert r["p"] == wilcoxon(a, b).pvalue and r["p"] < 0.01  # all 8 signs agree: exact p = 2/256
    # the same values shuffled across seeds lose the pairing: no longer significant
    assert paired_test(a, np.roll(b, 3))["p"] > 0.05
    assert paired_test(a, a)["p"] == 1.0
    with pytest.raises(ValueError, match=r"\(8,\) and \(7,\)"):
        paired_test(a, b[:7])


def test_logrank_treats_never_learned_as_censored():
    from teachbot.stats import logrank_censored

    fast = np.array([2.0, 3, 3, 4, 5, 5, 6, 7, 8, 9])
    slow = np.array([10.0, 12, 15, 18, 20, 25, 40, 40, 40, 40])
    learned_slow = slow < 40  # four seeds never learned within the 40-episode budget
    p = logrank_censored(fast, np.ones(10, bool), slow, learned_slow)
    assert p < 1e-3
    # identical groups: no evidence of a difference
    assert logrank_censored(fast, np.ones(10, bool), fast, np.ones(10, bool)) > 0.99
