"""Statistics across seeds: the interquartile mean and stratified percentile-bootstrap
intervals (Agarwal et al. 2021, "Deep RL at the edge of the statistical precipice"),
written here with numpy.

- `iqm(x)`: the mean after dropping the floor(n/4) smallest and the floor(n/4) largest values
  (a 25% trimmed mean, as scipy.stats.trim_mean(x, 0.25) and rliable compute it, and as
  `cargo xtask aggregate` does). With n < 4 nothing is dropped: it is the mean.
- `stratified_bootstrap_ci(strata, stat)`: resample each stratum (a task) with replacement on
  its own, pool, apply `stat`; the 2.5% and 97.5% percentiles of B such resamples. For one
  task (one stratum) this is the ordinary percentile bootstrap over seeds.
"""

from __future__ import annotations

import numpy as np

#: The seed of the bootstrap's generator: the table is a function of the runs alone.
BOOTSTRAP_SEED = 2021


def iqm(x) -> float:
    a = np.sort(np.asarray(x, dtype=float).ravel())
    n = a.size
    if n == 0:
        raise ValueError("iqm of no values")
    k = n // 4
    return float(a[k : n - k].mean())


def _resample(rng: np.random.Generator, s: np.ndarray) -> np.ndarray:
    """One bootstrap resample of a stratum: its size, drawn with replacement."""
    return s[rng.integers(0, s.size, s.size)]


def bootstrap_distribution(strata, stat=iqm, resamples: int = 2000, seed: int = BOOTSTRAP_SEED) -> np.ndarray:
    """`stat` of `resamples` stratified resamples: each stratum resampled on its own, then
    pooled."""
    strata = [np.asarray(s, dtype=float).ravel() for s in strata]
    if not strata or any(s.size == 0 for s in strata):
        raise ValueError("every stratum needs at least one value")
    if resamples < 1:
        raise ValueError("resamples must be at least 1")
    rng = np.random.Generator(np.random.PCG64(seed))
    values = np.empty(resamples)
    for b in range(resamples):
        values[b] = stat(np.concatenate([_resample(rng, s) for s in strata]))
    return values


def stratified_bootstrap_ci(strata, stat=iqm, resamples: int = 2000, confidence: float = 0.95, seed: int = BOOTSTRAP_SEED):
    """(point, lo, hi): `stat` over the pooled strata and the percentile interval of its
    stratified bootstrap distribution."""
    values = bootstrap_distribution(strata, stat, resamples, seed)
    point = stat(np.concatenate([np.asarray(s, dtype=float).ravel() for s in strata]))
    alpha = (1.0 - confidence) / 2.0
    lo, hi = np.percentile(values, [100 * alpha, 100 * (1 - alpha)])
    return float(point), float(lo), float(hi)
