"""Statistics over seeds: bootstrap confidence intervals and the IQM.

Seeds are the unit of replication: every statistic here takes one number per
seed (e.g. an agent's mean return over its last episodes).  Confidence
intervals are percentile bootstrap intervals with a fixed random state, so the
same data always gives the same interval: :func:`bootstrap_ci` is scipy's
``bootstrap`` (the reference), and the summary uses its numpy equivalent,
:func:`tdlab.results.bootstrap.band` (the same resamples and percentiles),
so that a run never imports ``scipy.stats`` (a second and a half of CPU).
"""

from __future__ import annotations

import numpy as np

CONFIDENCE = 0.95
N_RESAMPLES = 2000
BOOTSTRAP_SEED = 12345


def iqm(values) -> float:
    """Interquartile mean: the mean of the middle 50% (Agarwal et al., 2021)."""
    values = np.asarray(values, dtype=float)
    values = values[np.isfinite(values)]
    if values.size == 0:
        return float("nan")
    # scipy.stats.trim_mean(values, 0.25), its steps: cut int(n/4) from each end, mean of the rest.
    cut = int(0.25 * values.size)
    kept = np.partition(values, (cut, values.size - cut - 1))[cut:values.size - cut]
    return float(np.mean(kept))


def bootstrap_ci(samples: np.ndarray, confidence: float = CONFIDENCE, n_resamples: int = N_RESAMPLES):
    """Percentile bootstrap CI of the mean over axis 0 (seeds); returns ``(low, high)`` arrays.

    ``samples`` is (seeds, …).  With one seed, or identical values, the
    interval collapses onto the mean.  NaN entries (a diverged seed) are not
    allowed: pass only the seeds that have a value.
    """
    samples = np.asarray(samples, dtype=float)
    mean = samples.mean(axis=0)
    if samples.shape[0] < 2:
        return mean.copy(), mean.copy()
    spread = np.ptp(samples, axis=0)
    from scipy import stats

    result = stats.bootstrap(
        (samples,), np.mean, axis=0, confidence_level=confidence, n_resamples=n_resamples,
        method="percentile", vectorized=True, rng=np.random.default_rng(BOOTSTRAP_SEED),
    )  # fmt: skip
    low = np.where(spread == 0, mean, result.confidence_interval.low)
    high = np.where(spread == 0, mean, result.confidence_interval.high)
    return np.asarray(low, dtype=float), np.asarray(high, dtype=float)


def summarize(values) -> dict[str, float]:
    """Mean, 95% bootstrap CI and IQM of one number per seed (NaNs ignored)."""
    values = np.asarray(values, dtype=float)
    values = values[np.isfinite(values)]
    if values.size == 0:
        return {"mean": float("nan"), "ci_low": float("nan"), "ci_high": float("nan"), "iqm": float("nan")}
    from tdlab.results.bootstrap import band

    low, high = band(values[:, None])
    return {"mean": float(values.mean()), "ci_low": float(low[0]), "ci_high": float(high[0]), "iqm": iqm(values)}
