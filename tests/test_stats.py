"""Statistics of the evaluation harness against known and hand-computed values."""

from __future__ import annotations

import math

import numpy as np
import pytest
from navkit.evaluation.stats import (
    StatsError,
    bootstrap_mean_ci,
    mcnemar_exact,
    paired_bootstrap,
    wilcoxon_signed_rank,
    wilson_interval,
)
from scipy.stats import norm

from navkit.config import NavkitError


def wilson_by_hand(k: int, n: int, conf: float) -> tuple[float, float]:
    z = norm.ppf(0.5 + conf / 2)
    p = k / n
    centre = (p + z * z / (2 * n)) / (1 + z * z / n)
    half = z * math.sqrt(p * (1 - p) / n + z * z / (4 * n * n)) / (1 + z * z / n)
    return centre - half, centre + half


class TestWilson:
    def test_8_of_10_matches_statsmodels(self) -> None:
        # statsmodels.stats.proportion.proportion_confint(8, 10, method="wilson")
        ci = wilson_interval(8, 10)
        assert ci.estimate == pytest.approx(0.8)
        assert ci.low == pytest.approx(0.4901624715, abs=1e-9)
        assert ci.high == pytest.approx(0.9433178485, abs=1e-9)
        assert ci.n == 10

    def test_zero_and_all_successes_closed_form(self) -> None:
        z2 = norm.ppf(0.975) ** 2
        lo0, hi0 = wilson_interval(0, 10).low, wilson_interval(0, 10).high
        assert lo0 == pytest.approx(0.0, abs=1e-12)
        assert hi0 == pytest.approx(z2 / (10 + z2), abs=1e-9)  # 0.27753
        assert hi0 == pytest.approx(0.27753, abs=1e-5)
        full = wilson_interval(10, 10)
        assert full.low == pytest.approx(10 / (10 + z2), abs=1e-9)
        assert full.high == pytest.approx(1.0)

    @pytest.mark.parametrize(("k", "n", "conf"), [(50, 100, 0.90), (979, 1000, 0.95), (3, 7, 0.99)])
    def test_matches_formula(self, k: int, n: int, conf: float) -> None:
        ci = wilson_interval(k, n, conf)
        lo, hi = wilson_by_hand(k, n, conf)
        assert ci.low == pytest.approx(lo, abs=1e-9)
        assert ci.high == pytest.approx(hi, abs=1e-9)
        assert ci.low < k / n < ci.high

    def test_empty_is_undefined(self) -> None:
        ci = wilson_interval(0, 0)
        assert ci.n == 0 and math.isnan(ci.low) and math.isnan(ci.high)

    @pytest.mark.parametrize(("k", "n"), [(11, 10), (-1, 10), (1, -1)])
    def test_bad_counts_raise(self, k: int, n: int) -> None:
        with pytest.raises(StatsError, match="successes"):
            wilson_interval(k, n)

    def test_bad_confidence_raises_navkit_error(self) -> None:
        with pytest.raises(NavkitError, match="confidence"):
            wilson_interval(1, 2, confidence=1.5)


class TestBootstrap:
    def test_coverage_on_normal_samples(self) -> None:
        """95% intervals from 300 N(3, 2^2) samples of size 40 cover the true mean about
        95% of the time (binomial sd of the coverage at 300 trials: 1.3 points)."""
        rng = np.random.default_rng(12345)
        for method in ("BCa", "percentile"):
            covered = 0
            for i in range(300):
                x = rng.normal(3.0, 2.0, size=40)
                ci = bootstrap_mean_ci(x, n_resamples=1000, seed=i, method=method)
                covered += ci.contains(3.0)
            assert 0.90 <= covered / 300 <= 0.98, (method, covered)

    def test_large_sample_matches_normal_theory(self) -> None:
        x = np.random.default_rng(1).exponential(2.0, size=2000)
        ci = bootstrap_mean_ci(x, seed=3)
        half = 1.959964 * x.std(ddof=1) / math.sqrt(len(x))
        assert ci.estimate == pytest.approx(x.mean())
        assert (ci.high - ci.low) == pytest.approx(2 * half, rel=0.08)
        assert ci.low < x.mean() < ci.high

    def test_seeded_determinism(self) -> None:
        x = np.random.default_rng(7).normal(size=25)
        a = bootstrap_mean_ci(x, seed=11)
        b = bootstrap_mean_ci(x, seed=11)
        c = bootstrap_mean_ci(x, seed=12)
        assert (a.low, a.high) == (b.low, b.high)
        assert (a.low, a.high) != (c.low, c.high)

    def test_degenerate_inputs(self) -> None:
        empty = bootstrap_mean_ci([])
        assert empty.n == 0 and math.isnan(empty.estimate) and math.isnan(empty.low)
        one = bootstrap_mean_ci([2.5])
        assert (one.estimate, one.low, one.high, one.n) == (2.5, 2.5, 2.5, 1)
        same = bootstrap_mean_ci([1.0] * 5)
        assert (same.low, same.high) == (1.0, 1.0)

    def test_rejects_non_finite_and_bad_method(self) -> None:
        with pytest.raises(StatsError, match="NaN"):
            bootstrap_mean_ci([1.0, math.nan])
        with pytest.raises(StatsError, match="method"):
            bootstrap_mean_ci([1.0, 2.0], method="basic")


class TestMcNemar:
    def test_b1_c9(self) -> None:
        a = [True] * 1 + [False] * 9 + [True] * 20 + [False] * 5
        b = [False] * 1 + [True] * 9 + [True] * 20 + [False] * 5
        r = mcnemar_exact(a, b)
        # 2 * P(X <= 1), X ~ Bin(10, 1/2) = 2 * 11 / 1024
        assert r.p_value == pytest.approx(22 / 1024, abs=1e-12)
        assert r.p_value == pytest.approx(0.0215, abs=1e-4)
        assert r.statistic == 1.0
        assert r.n == 35
        assert r.estimate == pytest.approx((1 - 9) / 35)

    def test_symmetric_and_no_discordance(self) -> None:
        a = [1, 0] * 5 + [1] * 4
        b = [0, 1] * 5 + [1] * 4
        assert mcnemar_exact(a, b).p_value == pytest.approx(1.0)
        same = mcnemar_exact([1, 0, 1], [1, 0, 1])
        assert same.p_value == 1.0 and same.estimate == 0.0

    def test_zero_vs_six(self) -> None:
        r = mcnemar_exact([0] * 6, [1] * 6)
        assert r.p_value == pytest.approx(2 / 64)

    def test_rejects_unpaired_or_non_binary(self) -> None:
        with pytest.raises(StatsError):
            mcnemar_exact([1, 0], [1])
        with pytest.raises(StatsError, match="0/1"):
            mcnemar_exact([2, 0], [1, 0])


class TestPairedContinuous:
    def test_wilcoxon_all_positive_exact(self) -> None:
        # n = 5, all differences positive: exact two-sided p = 2 / 2^5
        r = wilcoxon_signed_rank([2, 3, 4, 5, 6], [1, 1, 1, 1, 1])
        assert r.p_value == pytest.approx(2 / 32)
        assert r.estimate == pytest.approx(3.0)

    def test_wilcoxon_matches_normal_approximation_for_large_n(self) -> None:
        rng = np.random.default_rng(5)
        d = rng.normal(0.3, 1.0, size=400)
        r = wilcoxon_signed_rank(d, np.zeros_like(d))
        ranks = np.argsort(np.argsort(np.abs(d))) + 1
        w_plus = ranks[d > 0].sum()
        n = len(d)
        z = (w_plus - n * (n + 1) / 4) / math.sqrt(n * (n + 1) * (2 * n + 1) / 24)
        assert r.p_value == pytest.approx(2 * norm.sf(abs(z)), rel=1e-6)

    def test_wilcoxon_degenerate(self) -> None:
        assert wilcoxon_signed_rank([1.0, 2.0], [1.0, 2.0]).p_value == 1.0
        assert math.isnan(wilcoxon_signed_rank([], []).p_value)

    def test_paired_bootstrap_detects_shift_and_not_noise(self) -> None:
        rng = np.random.default_rng(9)
        base = rng.normal(5.0, 3.0, size=200)  # large between-episode spread
        shifted = base + 0.5 + rng.normal(0, 0.1, size=200)
        r = paired_bootstrap(shifted, base, seed=1)
        assert r.low < 0.5 < r.high
        assert r.p_value < 0.001
        noise = base + rng.normal(0, 0.1, size=200)
        r0 = paired_bootstrap(noise, base, seed=1)
        assert r0.low < 0.0 < r0.high
        assert r0.p_value > 0.05

    def test_paired_constant_difference(self) -> None:
        r = paired_bootstrap([2.0, 3.0, 4.0], [1.0, 2.0, 3.0])
        assert (r.estimate, r.low, r.high, r.p_value) == (1.0, 1.0, 1.0, 0.0)

    def test_paired_needs_equal_lengths(self) -> None:
        with pytest.raises(StatsError, match="equal lengths"):
            wilcoxon_signed_rank([1, 2], [1])
