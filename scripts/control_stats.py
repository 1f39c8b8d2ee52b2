"""The statistics of the control table, claims and figure: IQM, probability of improvement, and
their 95% percentile bootstrap intervals, all through ``scipy.stats`` (no hand-written bootstrap).

- IQM: ``scipy.stats.trim_mean(x, 0.25)``, the mean of the middle 50% of the seeds (rliable's IQM).
- Probability of improvement P(X > Y) (rliable's definition, Agarwal et al. 2021): the chance that a
  run of X beats a run of Y, ties counting one half; the Mann-Whitney U statistic of X against Y
  divided by n_X n_Y (``scipy.stats.mannwhitneyu``).
- Intervals: ``scipy.stats.bootstrap`` with the percentile method, 9999 resamples, a fresh numpy
  generator seeded with 0 for every interval. For P(X > Y) the two samples are resampled
  independently (``paired=False``): rliable's stratified bootstrap, with the seeds of one method on
  one task as a stratum.

Every interval needs two values per sample; below that it is (nan, nan).
"""

from __future__ import annotations

import numpy as np
from scipy import stats

BOOTSTRAP_SEED = 0
N_RESAMPLES = 9999
CONFIDENCE = 0.95
NAN = float("nan")


def iqm(x, axis=-1):
    """The interquartile mean: scipy's 25% trimmed mean."""
    return stats.trim_mean(x, 0.25, axis=axis)


def mean(x, axis=-1):
    return np.mean(x, axis=axis)


def poi(x, y, axis=-1):
    """P(X > Y) + P(X = Y) / 2 over all pairs of a run of X and a run of Y."""
    u = stats.mannwhitneyu(x, y, axis=axis, method="asymptotic", use_continuity=False).statistic
    return u / (np.shape(x)[axis] * np.shape(y)[axis])


def interval(samples: tuple, statistic) -> tuple[float, float]:
    """The 95% percentile bootstrap interval of ``statistic`` (independent resampling per sample)."""
    if any(len(s) < 2 for s in samples):
        return NAN, NAN
    ci = stats.bootstrap(
        tuple(np.asarray(s, dtype=float) for s in samples), statistic, n_resamples=N_RESAMPLES, vectorized=True,
        paired=False, confidence_level=CONFIDENCE, method="percentile", rng=np.random.default_rng(BOOTSTRAP_SEED),
    ).confidence_interval
    return float(ci.low), float(ci.high)


def iqm_ci(x) -> tuple[float, float, float]:
    """IQM of ``x`` and its interval (nan for an empty ``x``)."""
    x = np.asarray(x, dtype=float)
    if len(x) == 0:
        return NAN, NAN, NAN
    return (float(iqm(x)), *interval((x,), iqm))


def mean_ci(x) -> tuple[float, float, float]:
    x = np.asarray(x, dtype=float)
    if len(x) == 0:
        return NAN, NAN, NAN
    return (float(np.mean(x)), *interval((x,), mean))


def poi_ci(x, y) -> tuple[float, float, float]:
    """P(X > Y) and its stratified bootstrap interval."""
    x, y = np.asarray(x, dtype=float), np.asarray(y, dtype=float)
    if len(x) == 0 or len(y) == 0:
        return NAN, NAN, NAN
    return (float(poi(x, y)), *interval((x, y), poi))
