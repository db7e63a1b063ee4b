"""
A data-based check of the paper's Theorem 1 (uniform ultimate boundedness, UUB) for a trained policy.

:func:`certify_uub` runs the policy for a number of episodes and estimates every quantity of the theorem from
them, each with a percentile bootstrap interval over episodes, and gives a verdict. docs/evaluation.md states the
theorem, the estimators, the verdicts and how to read the intervals.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass, field

import gymnasium as gym
import numpy as np
from stable_baselines3.common import type_aliases
from stable_baselines3.common.vec_env import VecEnv

from sb3_lyapunov.common.edge import check_eta, in_edge_set
from sb3_lyapunov.evaluation.rollout import EpisodeRecord, check_n_episodes, collect_episodes

LyapunovFn = Callable[[np.ndarray], np.ndarray]

HOLDS = "holds"
DOES_NOT_HOLD = "does not hold"
NOT_ENOUGH = "not enough edge samples"


@dataclass(frozen=True)
class Interval:
    """
    A point estimate with its bootstrap confidence interval.

    :param estimate: The estimate on all episodes.
    :param low: Lower end of the interval.
    :param high: Upper end of the interval.
    """

    estimate: float
    low: float
    high: float

    def __str__(self) -> str:
        return f"{self.estimate:.4g} [{self.low:.4g}, {self.high:.4g}]"


@dataclass(frozen=True)
class UUBCertificate:
    """
    The estimates of Theorem 1's quantities, their intervals and the verdict (see docs/evaluation.md).

    :param verdict: ``"holds"``, ``"does not hold"`` or ``"not enough edge samples"``.
    :param eta: The edge threshold.
    :param alpha3: The decrease rate of condition (2).
    :param confidence: Confidence level of the intervals.
    :param n_episodes: Number of episodes sampled.
    :param horizon: Length ``H`` of the longest episode.
    :param n_edge_states: Number of sampled states in the edge set.
    :param n_episodes_ending_in_edge: Episodes whose last state is in the edge set (no exit seen).
    :param last_edge_instant: ``N``, the last instant with a state in the edge set (-1 for none).
    :param decrease_lhs: Left side of (2).
    :param decrease_rhs: Right side of (2).
    :param decrease_margin: Left minus right side of (2); negative when (2) holds.
    :param alpha1: Min of ``L/c`` over edge states (``None`` without edge states).
    :param alpha2: Max of ``L/c`` over edge states (``None`` without edge states).
    :param alpha1_all: Min of ``L/c`` over all states with ``c > 0`` (``None`` without such states).
    :param alpha2_all: Max of ``L/c`` over all states with ``c > 0`` (``None`` without such states).
    :param n_zero_cost_positive_l: Sampled states with ``c = 0`` and ``L > zero_tol`` (they break the
        upper bound of (1) taken over all states).
    :param max_l_at_zero_cost: Largest ``L`` at a state with ``c = 0`` (0 without such states).
    :param start_cost_bound: ``b``, the largest start-state cost.
    :param cost_bound: ``alpha2 * b / alpha3 + eta`` (``None`` without edge states).
    :param max_expected_cost: Max over instants of the mean over episodes of ``c(s_t)``.
    :param expected_cost: Mean over episodes of ``c(s_t)`` for ``t = 0 .. H``.
    """

    verdict: str
    eta: float
    alpha3: float
    confidence: float
    n_episodes: int
    horizon: int
    n_edge_states: int
    n_episodes_ending_in_edge: int
    last_edge_instant: Interval
    decrease_lhs: Interval
    decrease_rhs: Interval
    decrease_margin: Interval
    alpha1: Interval | None
    alpha2: Interval | None
    alpha1_all: float | None
    alpha2_all: float | None
    n_zero_cost_positive_l: int
    max_l_at_zero_cost: float
    start_cost_bound: Interval
    cost_bound: Interval | None
    max_expected_cost: Interval
    expected_cost: np.ndarray = field(repr=False)

    @property
    def holds(self) -> bool:
        """Whether the verdict is ``"holds"``."""
        return self.verdict == HOLDS

    @property
    def bound_respected(self) -> bool | None:
        """Whether the observed max expected cost is below the bound (``None`` when the bound is undefined)."""
        if self.cost_bound is None:
            return None
        return self.max_expected_cost.estimate < self.cost_bound.estimate

    def report(self) -> str:
        """
        A readable report of the certificate.

        :return: The report, several lines.
        """
        pct = f"{100 * self.confidence:g}%"
        n_hat = self.last_edge_instant.estimate
        lines = [
            f"UUB certificate (Theorem 1), eta={self.eta:g}, alpha3={self.alpha3:g}: {self.verdict.upper()}",
            f"  {self.n_episodes} episodes, horizon H={self.horizon}, {self.n_edge_states} states in the edge set "
            f"(c > eta), {self.n_episodes_ending_in_edge} episodes ending in it; intervals: {pct} bootstrap over episodes",
            f"  N (last instant in the edge set):     {self.last_edge_instant}"
            + ("  (edge set not left within the horizon)" if n_hat >= self.horizon else ""),
            f"  decrease condition (2): lhs E[L(s')1(s') - L(s)1(s)] = {self.decrease_lhs}",
            f"                          rhs -alpha3 E[c(s)1(s)]      = {self.decrease_rhs}",
            f"                          margin lhs - rhs (< 0 holds) = {self.decrease_margin}",
        ]
        if self.alpha1 is not None and self.alpha2 is not None:
            lines.append(f"  condition (1) on the edge set: alpha1 = {self.alpha1}, alpha2 = {self.alpha2}")
        else:
            lines.append("  condition (1) on the edge set: no edge state sampled")
        if self.alpha1_all is not None and self.alpha2_all is not None:
            lines.append(
                f"  condition (1) over states with c > 0: alpha1 = {self.alpha1_all:.4g}, alpha2 = {self.alpha2_all:.4g}; "
                f"{self.n_zero_cost_positive_l} states with c = 0 but L > 0 (max L there {self.max_l_at_zero_cost:.4g})"
            )
        lines.append(f"  b (max start cost) = {self.start_cost_bound}")
        if self.cost_bound is not None:
            relation = "<" if self.bound_respected else ">="
            lines.append(
                f"  bound alpha2*b/alpha3 + eta = {self.cost_bound}; observed max_t E[c(s_t)] = {self.max_expected_cost} "
                f"({relation} bound)"
            )
        else:
            lines.append(f"  observed max_t E[c(s_t)] = {self.max_expected_cost} (no bound without edge states)")
        return "\n".join(lines)

    def __str__(self) -> str:
        return self.report()


def resolve_lyapunov_fn(model: object, lyapunov_fn: LyapunovFn | None) -> LyapunovFn:
    """
    The Lyapunov function to certify with: ``lyapunov_fn`` if given, else ``model.lyapunov_value``.

    :param model: The model.
    :param lyapunov_fn: A user-supplied ``observations -> values`` function, or ``None``.
    :return: The function.
    :raises TypeError: If neither is available.
    """
    if lyapunov_fn is not None:
        if not callable(lyapunov_fn):
            raise TypeError(f"lyapunov_fn must be callable on an array of observations, got {lyapunov_fn!r}")
        return lyapunov_fn
    method = getattr(model, "lyapunov_value", None)
    if method is None or not callable(method):
        raise TypeError(
            f"{type(model).__name__} has no lyapunov_value(observations) method (LSAC and LCPO have one); "
            "pass lyapunov_fn=observations -> values to certify another model."
        )
    return method


def _lyapunov_values(fn: LyapunovFn, observations: np.ndarray) -> np.ndarray:
    values = np.asarray(fn(observations), dtype=np.float64)
    n = observations.shape[0]
    if values.shape not in ((n,), (n, 1)):
        raise ValueError(f"the Lyapunov function returned shape {values.shape} for {n} observations; expected ({n},)")
    values = values.reshape(n)
    if not np.all(np.isfinite(values)):
        raise ValueError("the Lyapunov function returned non-finite values")
    if np.any(values < 0.0):
        raise ValueError(f"the Lyapunov function must be >= 0 (Theorem 1's L: S -> R+), got min {values.min():.4g}")
    return values


def _pad(values: np.ndarray, length: int) -> np.ndarray:
    """Repeat the last value (an ended episode is absorbed in its last state)."""
    return np.concatenate([values, np.full(length - len(values), values[-1])])


def _ratio_extremes(lyap: np.ndarray, costs: np.ndarray, mask: np.ndarray) -> tuple[float, float]:
    if not np.any(mask):
        return np.nan, np.nan
    ratios = lyap[mask] / costs[mask]
    return float(ratios.min()), float(ratios.max())


def certify_uub(
    model: type_aliases.PolicyPredictor,
    env: gym.Env | VecEnv,
    n_episodes: int = 20,
    eta: float = 0.0,
    alpha3: float | None = None,
    lyapunov_fn: LyapunovFn | None = None,
    deterministic: bool = True,
    confidence: float = 0.95,
    n_bootstrap: int = 1000,
    min_edge_samples: int = 10,
    zero_tol: float = 1e-8,
    seed: int | None = None,
    progress_bar: bool = False,
) -> UUBCertificate:
    """
    Check Theorem 1 from sampled episodes of ``model`` in ``env`` (the estimators: docs/evaluation.md).

    :param model: Any SB3 model or object with ``predict``; its ``lyapunov_value(observations)`` is the
        Lyapunov function unless ``lyapunov_fn`` is given.
    :param env: A gymnasium env or an SB3 VecEnv reporting ``info["cost"]``.
    :param n_episodes: Number of episodes to sample.
    :param eta: Edge threshold: the edge set is ``{c > eta}``, the inner set ``{c <= eta}``.
    :param alpha3: Decrease rate of condition (2); ``None`` reads ``model.alpha3``.
    :param lyapunov_fn: ``observations (n, *obs_shape) -> values (n,)``, values ``>= 0``.
    :param deterministic: Whether to use deterministic actions.
    :param confidence: Confidence level of the bootstrap intervals, in (0, 1).
    :param n_bootstrap: Number of bootstrap resamples.
    :param min_edge_samples: Fewest sampled edge states for a verdict other than "not enough edge samples".
    :param zero_tol: ``L`` above this at a zero-cost state counts as positive.
    :param seed: Seed of the bootstrap's random generator.
    :param progress_bar: Whether to show a progress bar over the episodes.
    :return: The certificate (``print`` it for a report).
    """
    eta = check_eta(eta)
    n_episodes = check_n_episodes(n_episodes, "n_episodes")
    if alpha3 is None:
        alpha3 = getattr(model, "alpha3", None)
        if alpha3 is None:
            raise ValueError(f"alpha3 was not given and {type(model).__name__} has no alpha3 attribute")
    alpha3 = float(alpha3)
    if not np.isfinite(alpha3) or alpha3 <= 0.0:
        raise ValueError(f"alpha3 must be a finite number > 0, got {alpha3}")
    if not 0.0 < confidence < 1.0:
        raise ValueError(f"confidence must be in (0, 1), got {confidence}")
    if isinstance(n_bootstrap, bool) or not isinstance(n_bootstrap, int) or n_bootstrap < 1:
        raise ValueError(f"n_bootstrap must be a positive integer, got {n_bootstrap!r}")
    fn = resolve_lyapunov_fn(model, lyapunov_fn)
    episodes = collect_episodes(
        model, env, n_episodes, deterministic=deterministic, record_observations=True, progress_bar=progress_bar, warn=False
    )
    return certificate_from_episodes(episodes, fn, eta, alpha3, confidence, n_bootstrap, min_edge_samples, zero_tol, seed)


def certificate_from_episodes(
    episodes: list[EpisodeRecord],
    lyapunov_fn: LyapunovFn,
    eta: float,
    alpha3: float,
    confidence: float = 0.95,
    n_bootstrap: int = 1000,
    min_edge_samples: int = 10,
    zero_tol: float = 1e-8,
    seed: int | None = None,
) -> UUBCertificate:
    """
    The certificate from already sampled episodes (recorded with their observations).

    :param episodes: The episodes, from :func:`~sb3_lyapunov.evaluation.rollout.collect_episodes` with
        ``record_observations=True``.
    :param lyapunov_fn: ``observations -> values``.
    :param eta: Edge threshold.
    :param alpha3: Decrease rate.
    :param confidence: Confidence level of the intervals.
    :param n_bootstrap: Number of bootstrap resamples.
    :param min_edge_samples: Fewest edge states for a verdict.
    :param zero_tol: Tolerance for ``L > 0`` at zero-cost states.
    :param seed: Seed of the bootstrap.
    :return: The certificate.
    """
    if not episodes:
        raise ValueError("the certificate needs at least one episode")
    n_ep = len(episodes)
    horizon = max(ep.length for ep in episodes)
    costs = np.empty((n_ep, horizon + 1))
    lyap = np.empty((n_ep, horizon + 1))
    ratio_min = np.full(n_ep, np.nan)
    ratio_max = np.full(n_ep, np.nan)
    all_costs, all_lyap = [], []
    for e, ep in enumerate(episodes):
        if ep.observations is None:
            raise ValueError("the episodes were recorded without observations (record_observations=True is needed)")
        values = _lyapunov_values(lyapunov_fn, ep.observations)
        if len(values) != len(ep.costs):
            raise ValueError(f"episode {e} has {len(ep.costs)} costs but {len(values)} observations")
        costs[e] = _pad(ep.costs, horizon + 1)
        lyap[e] = _pad(values, horizon + 1)
        ratio_min[e], ratio_max[e] = _ratio_extremes(values, ep.costs, in_edge_set(ep.costs, eta))
        all_costs.append(ep.costs)
        all_lyap.append(values)
    flat_c, flat_l = np.concatenate(all_costs), np.concatenate(all_lyap)

    edge = in_edge_set(costs, eta)
    n_edge_states = int(sum(np.count_nonzero(in_edge_set(ep.costs, eta)) for ep in episodes))
    n_ending_in_edge = int(np.count_nonzero(edge[:, -1]))
    # Last edge instant per episode; an absorbed episode whose last state is in the edge set has H.
    last_edge = np.where(edge.any(axis=1), horizon - np.argmax(edge[:, ::-1], axis=1), -1)
    l_edge = lyap * edge
    c_edge = costs * edge
    # Cumulative sums over the window t = 0 .. K-1: index K-1 holds the sum of the first K terms.
    d_cum = np.cumsum(l_edge[:, 1:] - l_edge[:, :-1], axis=1)  # (n_ep, H)
    r_cum = np.cumsum(c_edge[:, :-1], axis=1)  # (n_ep, H)

    def statistics(weights: np.ndarray) -> np.ndarray:
        """Every estimate for episode weights of shape (B, n_ep) (counts of a resample), as (B, 9)."""
        present = weights > 0
        n_hat = np.where(present, last_edge[None, :], -1).max(axis=1)
        k = np.minimum(n_hat, horizon - 1) + 1  # window length; 0 without edge states
        col = np.maximum(k - 1, 0)
        scale = np.where(k > 0, 1.0 / np.maximum(k, 1), 0.0) / n_ep
        lhs = np.einsum("be,eb->b", weights, d_cum[:, col]) * scale
        rhs = -alpha3 * np.einsum("be,eb->b", weights, r_cum[:, col]) * scale + 0.0  # + 0.0: no "-0" in reports
        with np.errstate(invalid="ignore"):
            a1 = np.where(present, ratio_min[None, :], np.inf)
            a1 = np.where(np.isnan(a1), np.inf, a1).min(axis=1)
            a2 = np.where(present, ratio_max[None, :], -np.inf)
            a2 = np.where(np.isnan(a2), -np.inf, a2).max(axis=1)
        b = np.where(present, costs[None, :, 0], -np.inf).max(axis=1)
        with np.errstate(invalid="ignore"):  # -inf * 0 without edge states: dropped from the intervals
            bound = a2 * b / alpha3 + eta
        max_ec = (weights @ costs / n_ep).max(axis=1)
        return np.stack([n_hat, lhs, rhs, lhs - rhs, a1, a2, b, bound, max_ec], axis=1)

    point = statistics(np.ones((1, n_ep)))[0]
    rng = np.random.default_rng(seed)
    draws = rng.integers(0, n_ep, size=(n_bootstrap, n_ep))
    weights = np.zeros((n_bootstrap, n_ep))
    np.add.at(weights, (np.repeat(np.arange(n_bootstrap), n_ep), draws.ravel()), 1.0)
    boot = statistics(weights)
    q = [100 * (1 - confidence) / 2, 100 * (1 + confidence) / 2]

    def interval(column: int) -> Interval:
        values = boot[:, column]
        values = values[np.isfinite(values)]
        low, high = np.percentile(values, q) if values.size else (np.nan, np.nan)
        return Interval(float(point[column]), float(low), float(high))

    has_edge = n_edge_states > 0
    zero_cost = flat_c <= 0.0
    positive = flat_c > 0.0
    a1_all, a2_all = _ratio_extremes(flat_l, flat_c, positive)
    margin = interval(3)
    alpha1 = interval(4) if has_edge else None
    if n_edge_states < max(int(min_edge_samples), 1):
        verdict = NOT_ENOUGH
    elif margin.high < 0.0 and alpha1 is not None and alpha1.estimate > 0.0:
        verdict = HOLDS
    else:
        verdict = DOES_NOT_HOLD
    return UUBCertificate(
        verdict=verdict,
        eta=eta,
        alpha3=alpha3,
        confidence=confidence,
        n_episodes=n_ep,
        horizon=horizon,
        n_edge_states=n_edge_states,
        n_episodes_ending_in_edge=n_ending_in_edge,
        last_edge_instant=interval(0),
        decrease_lhs=interval(1),
        decrease_rhs=interval(2),
        decrease_margin=margin,
        alpha1=alpha1,
        alpha2=interval(5) if has_edge else None,
        alpha1_all=a1_all if np.any(positive) else None,
        alpha2_all=a2_all if np.any(positive) else None,
        n_zero_cost_positive_l=int(np.count_nonzero(zero_cost & (flat_l > zero_tol))),
        max_l_at_zero_cost=float(flat_l[zero_cost].max()) if np.any(zero_cost) else 0.0,
        start_cost_bound=interval(6),
        cost_bound=interval(7) if has_edge else None,
        max_expected_cost=interval(8),
        expected_cost=costs.mean(axis=0),
    )
