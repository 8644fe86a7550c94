"""The benchmark's score, the railway one: adhesion utilisation ``eta = adhesion-limited distance / distance``.

``eta = 1`` is the physical limit (brake_env.limits: every wheel at its peak adhesion all the way down); a stop
twice as long as the limit scores 0.5. An episode that *fails* scores 0: the train did not stop within the
episode's time limit, or a wheel slid (the env's definition: locked for 0.1 s above 3 m/s). The failure rate
is reported beside it. The distance over the limit, ``100 (1 / eta - 1)`` % for a clean stop, may stay beside it.

Aggregates follow rliable (Agarwal et al., NeurIPS 2021): the interquartile mean (IQM) with a 95 % stratified
bootstrap confidence interval over a score matrix whose columns are a suite's groups (its strata) and whose rows
are either a recipe's seeds (each entry the mean eta of the seed's episodes of that group) or, for one agent,
the episodes of each group (so a deterministic baseline gets a CI over its episodes, never a zero-width one);
the probability of improvement and performance profiles come from rliable too.
"""

from __future__ import annotations

import math
import warnings
from typing import Any, Callable

import numpy as np

__all__ = ["slid", "failed", "episode_eta", "eta_of_pct", "group_matrix", "iqm", "iqm_ci", "probability_of_improvement",
           "performance_profile", "BOOTSTRAP_REPS"]

BOOTSTRAP_REPS = 2000


def slid(result: Any) -> bool:
    """Whether a wheel of an episode slid (the env's definition: a lock time was recorded)."""
    return any(t is not None for t in result.lock_time_s)


def failed(result: Any) -> bool:
    """Whether an episode (an :class:`~agents.protocol.evaluation.EpisodeResult`) failed: no stop, or a wheel slid."""
    return (not result.stopped) or result.braking_distance_m is None or slid(result)


def episode_eta(result: Any) -> float:
    """The episode's adhesion utilisation eta (0 for a failed one)."""
    if failed(result):
        return 0.0
    return float(result.limit_distance_m / result.braking_distance_m)


def eta_of_pct(over_limit_pct: float | None) -> float:
    """eta of a clean stop ``over_limit_pct`` % beyond the limit; 0 for a failed one (None)."""
    if over_limit_pct is None or not math.isfinite(over_limit_pct):
        return 0.0
    return 100.0 / (100.0 + float(over_limit_pct))


def group_matrix(per_group: list[list[float]]) -> np.ndarray:
    """(episodes, groups): one agent's episodes of each group as the rows of the stratified bootstrap; every group
    must hold the same number of episodes (a suite's grid)."""
    counts = {len(eps) for eps in per_group}
    if len(counts) != 1:
        raise ValueError(f"the groups hold {sorted(counts)} episodes: a score matrix needs the same number in each")
    return np.array(per_group, dtype=np.float64).T


def iqm(matrix: np.ndarray) -> float:
    """The interquartile mean of every entry (rliable's ``aggregate_iqm``)."""
    from rliable import metrics

    return float(metrics.aggregate_iqm(np.asarray(matrix, dtype=np.float64)))


def _bootstrap(score_dict: dict[str, Any], func: Callable, reps: int, seed: int):
    from rliable import library as rly

    with warnings.catch_warnings():          # arch's notice about its future default generator
        warnings.simplefilter("ignore", FutureWarning)
        np.random.seed(seed)                 # arch draws from the global generator despite random_state
        return rly.get_interval_estimates(score_dict, func, reps=reps, random_state=np.random.RandomState(seed))


def iqm_ci(matrix: np.ndarray, reps: int = BOOTSTRAP_REPS, seed: int = 0) -> tuple[float, float, float]:
    """(IQM, low, high): the IQM of ``matrix`` (rows x groups) and its 95 % stratified bootstrap CI (rows
    resampled within each group). One row has no spread to resample: its CI is (nan, nan)."""
    from rliable import metrics

    m = np.asarray(matrix, dtype=np.float64)
    point = iqm(m)
    if m.shape[0] < 2:
        return point, math.nan, math.nan
    _, interval = _bootstrap({"x": m}, lambda x: np.array([metrics.aggregate_iqm(x)]), reps, seed)
    return point, float(interval["x"][0, 0]), float(interval["x"][1, 0])


def probability_of_improvement(x: np.ndarray, y: np.ndarray, reps: int = BOOTSTRAP_REPS,
                               seed: int = 0) -> tuple[float, float, float]:
    """P(X > Y) (rliable: the probability that a run of X beats a run of Y on a random group, ties counting half),
    with its 95 % stratified bootstrap CI; ``x`` and ``y`` are (rows, groups) over the same groups."""
    from rliable import metrics

    x, y = np.asarray(x, dtype=np.float64), np.asarray(y, dtype=np.float64)
    if x.shape[1] != y.shape[1]:
        raise ValueError(f"probability_of_improvement: {x.shape[1]} against {y.shape[1]} groups")
    point = float(metrics.probability_of_improvement(x, y))
    if min(x.shape[0], y.shape[0]) < 2:
        return point, math.nan, math.nan
    _, interval = _bootstrap({"p": (x, y)}, metrics.probability_of_improvement, reps, seed)
    lo, hi = np.ravel(interval["p"])[:2]
    return point, float(lo), float(hi)


def performance_profile(matrices: dict[str, np.ndarray], taus: np.ndarray,
                        reps: int = BOOTSTRAP_REPS, seed: int = 0) -> dict[str, dict[str, list[float]]]:
    """Per agent, the fraction of its scores above each tau (rliable's score distribution) with a 95 % CI."""
    from rliable import library as rly

    with warnings.catch_warnings():
        warnings.simplefilter("ignore", FutureWarning)
        np.random.seed(seed)
        profiles, cis = rly.create_performance_profile({k: np.asarray(v, dtype=np.float64) for k, v in matrices.items()},
                                                       np.asarray(taus, dtype=np.float64), reps=reps)
    return {k: {"tau": [float(t) for t in taus], "fraction": profiles[k].tolist(), "ci_low": cis[k][0].tolist(),
                "ci_high": cis[k][1].tolist()} for k in matrices}
