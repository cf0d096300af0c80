"""Interval estimates and paired tests for comparing planners on shared episodes.

Everything here is a thin, validated wrapper over :mod:`scipy.stats`, chosen so that the
harness's tables state exactly which procedure produced each number:

* :func:`wilson_interval` - Wilson score interval for a binomial proportion (Wilson 1927;
  Brown, Cai & DasGupta 2001 recommend it over the Wald interval for small n or p near 0/1).
  ``scipy.stats.binomtest(k, n).proportion_ci(method="wilson")``.
* :func:`bootstrap_mean_ci` - bootstrap confidence interval of a mean, BCa by default
  (Efron 1987) or percentile, with a seeded generator. ``scipy.stats.bootstrap``.
* :func:`mcnemar_exact` - McNemar's exact test for paired binary outcomes: under H0 the
  discordant pairs split Binomial(b + c, 1/2) (McNemar 1947; the exact form as in
  statsmodels' ``mcnemar(exact=True)``). ``scipy.stats.binomtest`` on the discordant counts;
  scipy has no McNemar function of its own.
* :func:`paired_bootstrap` - bootstrap CI of the mean paired difference (resampling pairs),
  with an approximate two-sided p-value read off the bootstrap distribution.
* :func:`wilcoxon_signed_rank` - Wilcoxon signed-rank test on paired differences
  (``scipy.stats.wilcoxon``).

Hand-written parts and why: the degenerate cases (no data, one value, all values equal, all
differences zero) are handled here explicitly, because scipy either raises, warns
(``DegenerateDataWarning``) or returns NaN for them, and a table needs a defined answer; the
paired-bootstrap p-value is a few lines on top of ``scipy.stats.bootstrap``'s distribution,
which scipy does not report as a test.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass
from typing import Literal

import numpy as np
from numpy.typing import ArrayLike
from scipy import stats

from navkit.config import NavkitError

BootstrapMethod = Literal["BCa", "percentile"]


class StatsError(NavkitError, ValueError):
    """Invalid input to a statistical procedure (the message names the argument)."""


@dataclass(frozen=True)
class Interval:
    """A point estimate with a two-sided confidence interval and the sample size."""

    estimate: float
    low: float
    high: float
    n: int

    def contains(self, value: float) -> bool:
        return self.low <= value <= self.high


@dataclass(frozen=True)
class PairedTest:
    """Result of a paired comparison of a (reference) against b.

    ``estimate`` is the mean of ``a - b`` for continuous metrics or the difference of
    success proportions for McNemar; ``low``/``high`` its CI where the test gives one.
    """

    test: str
    n: int
    """Number of pairs used (for McNemar: all pairs; the discordant ones are b + c)."""
    estimate: float
    p_value: float
    low: float = math.nan
    high: float = math.nan
    statistic: float = math.nan


def _check_confidence(confidence: float) -> None:
    if not (0.0 < confidence < 1.0):
        raise StatsError(f"confidence: must be in (0, 1), got {confidence}")


def _as_1d(values: ArrayLike, name: str) -> np.ndarray:
    x = np.asarray(values, dtype=float)
    if x.ndim != 1:
        raise StatsError(f"{name}: expected a 1-D sequence, got shape {x.shape}")
    if not np.isfinite(x).all():
        raise StatsError(f"{name}: contains NaN or infinite values")
    return x


def wilson_interval(successes: int, n: int, confidence: float = 0.95) -> Interval:
    """Wilson score interval for a proportion ``successes / n``.

    With ``z`` the normal quantile, the bounds are
    ``(p + z^2/2n -+ z sqrt(p(1-p)/n + z^2/4n^2)) / (1 + z^2/n)``. For ``n == 0`` the
    proportion is undefined and the interval is ``(nan, nan)``.
    """
    _check_confidence(confidence)
    if isinstance(successes, bool) or isinstance(n, bool):
        raise StatsError("successes/n: expected integers, got bool")
    if int(successes) != successes or int(n) != n:
        raise StatsError(f"successes/n: expected integers, got {successes}/{n}")
    k, n = int(successes), int(n)
    if n < 0 or k < 0 or k > n:
        raise StatsError(f"successes/n: need 0 <= successes <= n, got {k}/{n}")
    if n == 0:
        return Interval(math.nan, math.nan, math.nan, 0)
    ci = stats.binomtest(k, n).proportion_ci(confidence_level=confidence, method="wilson")
    return Interval(k / n, float(ci.low), float(ci.high), n)


def bootstrap_mean_ci(
    values: ArrayLike,
    confidence: float = 0.95,
    *,
    n_resamples: int = 2000,
    seed: int = 0,
    method: BootstrapMethod = "BCa",
) -> Interval:
    """Bootstrap CI of the mean of ``values`` (``scipy.stats.bootstrap``, seeded).

    BCa (bias-corrected and accelerated, Efron 1987) by default; ``"percentile"`` for the
    plain percentile interval. No values: ``(nan, nan)``; all values equal (including a
    single value): the degenerate interval ``(v, v)``, since every resample has mean ``v``.
    """
    _check_confidence(confidence)
    if n_resamples < 100:
        raise StatsError(f"n_resamples: need at least 100, got {n_resamples}")
    if method not in ("BCa", "percentile"):
        raise StatsError(f"method: {method!r} is not one of ['BCa', 'percentile']")
    x = _as_1d(values, "values")
    if len(x) == 0:
        return Interval(math.nan, math.nan, math.nan, 0)
    mean = float(np.mean(x))
    if np.ptp(x) == 0.0:
        return Interval(mean, mean, mean, len(x))
    res = stats.bootstrap(
        (x,),
        np.mean,
        n_resamples=n_resamples,
        confidence_level=confidence,
        method=method,
        rng=np.random.default_rng(seed),
        batch=max(1, 2_000_000 // max(len(x), 1)),
        vectorized=True,
    )
    low, high = float(res.confidence_interval.low), float(res.confidence_interval.high)
    if not (math.isfinite(low) and math.isfinite(high)):
        # BCa can fail when the bootstrap distribution is (nearly) degenerate, e.g. one
        # distinct outlier in a tiny sample; fall back to the percentile interval.
        res = stats.bootstrap(
            (x,),
            np.mean,
            n_resamples=n_resamples,
            confidence_level=confidence,
            method="percentile",
            rng=np.random.default_rng(seed),
            vectorized=True,
        )
        low, high = float(res.confidence_interval.low), float(res.confidence_interval.high)
    return Interval(mean, low, high, len(x))


def _paired(a: ArrayLike, b: ArrayLike) -> tuple[np.ndarray, np.ndarray]:
    x, y = _as_1d(a, "a"), _as_1d(b, "b")
    if x.shape != y.shape:
        raise StatsError(f"a/b: paired samples need equal lengths, got {len(x)} and {len(y)}")
    return x, y


def mcnemar_exact(
    a_success: Sequence[bool] | ArrayLike, b_success: Sequence[bool] | ArrayLike
) -> PairedTest:
    """McNemar's exact test for paired successes of planners a and b on the same episodes.

    ``b`` = pairs where only a succeeded, ``c`` = pairs where only b succeeded; the two-sided
    p-value is the exact binomial test of ``b`` out of ``b + c`` at 1/2 (1.0 if no pair is
    discordant). ``estimate`` is ``SUCC_a - SUCC_b``; ``statistic`` is ``b``.
    """
    x = np.asarray(a_success)
    y = np.asarray(b_success)
    if x.shape != y.shape or x.ndim != 1:
        raise StatsError(f"a/b: need two 1-D sequences of equal length, got {x.shape}, {y.shape}")
    for name, arr in (("a", x), ("b", y)):
        if arr.size and not np.isin(arr, (0, 1)).all():
            raise StatsError(f"{name}: success flags must be 0/1 or bool")
    x, y = x.astype(bool), y.astype(bool)
    n = len(x)
    b = int(np.sum(x & ~y))
    c = int(np.sum(~x & y))
    p = 1.0 if b + c == 0 else float(stats.binomtest(b, b + c, 0.5).pvalue)
    est = (b - c) / n if n else math.nan
    return PairedTest("mcnemar-exact", n, est, min(p, 1.0), statistic=float(b))


def paired_bootstrap(
    a: ArrayLike,
    b: ArrayLike,
    confidence: float = 0.95,
    *,
    n_resamples: int = 2000,
    seed: int = 0,
    method: BootstrapMethod = "BCa",
) -> PairedTest:
    """Bootstrap CI of the mean paired difference ``mean(a - b)``, resampling pairs.

    The p-value is the two-sided bootstrap p ``2 min(P*(d <= 0), P*(d >= 0))`` of the
    resampled mean differences (the smallest level at which the percentile interval
    excludes 0), an approximation; :func:`wilcoxon_signed_rank` is the exact-size test.
    """
    x, y = _paired(a, b)
    d = x - y
    ci = bootstrap_mean_ci(d, confidence, n_resamples=n_resamples, seed=seed, method=method)
    if len(d) == 0:
        return PairedTest("paired-bootstrap", 0, math.nan, math.nan)
    if np.ptp(d) == 0.0:
        p = 1.0 if d[0] == 0.0 else 0.0
        return PairedTest("paired-bootstrap", len(d), ci.estimate, p, ci.low, ci.high)
    rng = np.random.default_rng(seed)
    idx = rng.integers(0, len(d), size=(n_resamples, len(d)))
    means = d[idx].mean(axis=1)
    p = min(1.0, 2.0 * min(float(np.mean(means <= 0.0)), float(np.mean(means >= 0.0))))
    return PairedTest("paired-bootstrap", len(d), ci.estimate, p, ci.low, ci.high)


def wilcoxon_signed_rank(a: ArrayLike, b: ArrayLike) -> PairedTest:
    """Two-sided Wilcoxon signed-rank test of ``a - b`` (``scipy.stats.wilcoxon``).

    Zero differences are dropped (Wilcoxon's convention, scipy's default); with all
    differences zero the p-value is 1.0, with no pairs it is NaN. ``estimate`` is the mean
    difference, ``statistic`` scipy's W.
    """
    x, y = _paired(a, b)
    d = x - y
    if len(d) == 0:
        return PairedTest("wilcoxon", 0, math.nan, math.nan)
    est = float(np.mean(d))
    if not np.any(d != 0.0):
        return PairedTest("wilcoxon", len(d), est, 1.0, statistic=0.0)
    res = stats.wilcoxon(d)
    return PairedTest("wilcoxon", len(d), est, float(res.pvalue), statistic=float(res.statistic))
