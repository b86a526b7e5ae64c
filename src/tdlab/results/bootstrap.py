"""The percentile bootstrap interval of the mean over seeds, computed with numpy alone.

It is :func:`tdlab.results.stats.bootstrap_ci`'s interval (scipy's
``bootstrap``, percentile method), which stays the reference.  The summary
table asks for it once per configuration and column, and importing
``scipy.stats`` costs a second and a half of CPU, more than the rest of a
run's start-up; a figure asks for it at hundreds of points per line, for
dozens of lines.  scipy's
``bootstrap`` gathers every resample (2,000 × seeds × points values) and
costs about a second per figure of a 36-configuration study, and importing
``scipy.stats`` costs another second of every ``tdlab plot``.  The same
resamples (the same generator, seed and draws as ``bootstrap_ci``) give the
same interval as a product of two small matrices: each resample's mean is its counts of each
seed times the seeds' values, divided by the number of seeds; the percentiles
are numpy's linear quantiles, as scipy's.  The bounds equal
``bootstrap_ci``'s up to floating-point rounding (tests/test_figure_layout.py
compares them), so ``summary.csv``, the run's summary line and every band of
a figure are one computation.
"""

from __future__ import annotations

import numpy as np

from tdlab.results.stats import BOOTSTRAP_SEED, CONFIDENCE, N_RESAMPLES

#: Up to this many seeds the resample means are an einsum (one thread); beyond, a BLAS product.
SMALL_PRODUCT_SEEDS = 64
#: Largest counts matrix (resamples × seeds) built at once; more seeds go through scipy in chunks.
MAX_COUNTS = N_RESAMPLES * 4096


def resample_counts(n_seeds: int, n_resamples: int = N_RESAMPLES) -> np.ndarray:
    """How often each seed is drawn in each resample (resamples × seeds), from ``bootstrap_ci``'s draws."""
    draws = np.random.default_rng(BOOTSTRAP_SEED).integers(0, n_seeds, (n_resamples, n_seeds), dtype=np.int64)
    rows = np.arange(n_resamples, dtype=np.int64)[:, None] * n_seeds
    return np.bincount((draws + rows).ravel(), minlength=n_resamples * n_seeds).reshape(n_resamples, n_seeds)


def band(samples: np.ndarray, confidence: float = CONFIDENCE) -> tuple[np.ndarray, np.ndarray]:
    """(low, high): the percentile bootstrap CI of the mean over axis 0 (seeds) of ``samples`` (seeds × points).

    With one seed, or identical values at a point, the interval collapses onto
    the mean, as in :func:`~tdlab.results.stats.bootstrap_ci`.
    """
    samples = np.asarray(samples, dtype=float)
    if samples.ndim == 1:
        samples = samples[:, None]
    n_seeds = samples.shape[0]
    mean = samples.mean(axis=0)
    if n_seeds < 2:
        return mean.copy(), mean.copy()
    if N_RESAMPLES * n_seeds > MAX_COUNTS:
        return chunked_bootstrap_ci(samples)
    counts = resample_counts(n_seeds).astype(float)
    if n_seeds <= SMALL_PRODUCT_SEEDS:  # einsum, not @: BLAS's threads would spin on a busy machine for so little
        # Both operands row-major in the order of the result's axes: einsum then writes the result row-major
        # (points × resamples), the layout the selection below reads fastest, with no copy in between.
        means = np.einsum("ps,sr->pr", np.ascontiguousarray(samples.T), np.ascontiguousarray(counts.T))
        means /= n_seeds
    else:
        means = samples.T @ counts.T / n_seeds
    alpha = (1 - confidence) / 2
    low, high = linear_quantiles(means, (alpha, 1 - alpha), overwrite=True)  # ``means`` is this call's own
    flat = np.ptp(samples, axis=0) == 0
    return np.where(flat, mean, low), np.where(flat, mean, high)


def linear_quantiles(values: np.ndarray, quantiles: tuple[float, ...], overwrite: bool = False) -> list[np.ndarray]:
    """``np.quantile(values, q, axis=-1)`` (its default, linear method) for each q, by selection, not sorting.

    Each quantile lies between two neighbouring order statistics: one is found
    by partitioning the rows at it, the other is the largest value left of it
    (or the smallest right of it), so no row is sorted.  The interpolation is
    numpy's own (``_lerp``), so the values are ``np.quantile``'s.

    The rows are partitioned in place, at one index per quantile, in one
    row-major array: ``values`` itself when ``overwrite`` (its rows are then
    reordered, their values kept), else a copy.  Measured for 300 points ×
    2,000 resamples, numpy's partition at two indices at once, into a new
    array each time, or of column-major rows costs about twice as much, and
    the selection is most of a band's cost.  A partition only reorders a row,
    so the next partition finds the same order statistics.
    """
    n = values.shape[-1]
    work = values if overwrite and values.flags.c_contiguous else np.array(values, dtype=float, order="C")
    out = []
    for q in quantiles:
        h = (n - 1) * q
        below = min(int(np.floor(h)), n - 1)
        kth = below + 1 if below + 1 < n and below < n / 2 else below   # the order statistic found directly
        work.partition(kth, axis=-1)
        if kth == below:
            a = work[..., below].copy()  # copies: the next partition reorders ``work``
            c = work[..., below + 1:].min(axis=-1) if below + 1 < n else a
        else:
            a, c = work[..., :kth].max(axis=-1), work[..., kth].copy()
        t = h - below
        diff = c - a
        out.append(c - diff * (1 - t) if t >= 0.5 else a + diff * t)
    return out


#: Largest resample array one call of scipy's bootstrap may build (resamples × seeds × columns × 8 bytes).
BOOTSTRAP_BYTES = 256 * 2**20


def chunked_bootstrap_ci(samples: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """:func:`~tdlab.results.stats.bootstrap_ci` over the columns of ``samples`` (seeds × points), in chunks.

    For more seeds than :data:`MAX_COUNTS` allows.  scipy builds every resample
    at once (2,000 × seeds × points), which for 10,000 seeds × 300 points is
    45 GiB; columns are independent, so the intervals are computed a chunk of
    columns at a time.  Small inputs are one call.
    """
    from tdlab.results.stats import bootstrap_ci

    per_column = N_RESAMPLES * samples.shape[0] * 8
    step = max(1, BOOTSTRAP_BYTES // max(1, per_column))
    if step >= samples.shape[1]:
        return bootstrap_ci(samples)
    parts = [bootstrap_ci(samples[:, k:k + step]) for k in range(0, samples.shape[1], step)]
    return np.concatenate([p[0] for p in parts]), np.concatenate([p[1] for p in parts])
