"""Evaluate any SB3 model's return **and** safety: SB3's ``evaluate_policy`` plus cost and violations."""

from __future__ import annotations

from dataclasses import dataclass

import gymnasium as gym
import numpy as np
from stable_baselines3.common import type_aliases
from stable_baselines3.common.vec_env import VecEnv

from sb3_lyapunov.evaluation.rollout import EpisodeRecord, collect_episodes


@dataclass(frozen=True)
class SafetyEvalResult:
    """
    Per-episode figures of an evaluation, with their means and standard deviations.

    The standard deviations are population ones (``np.std``), as in SB3's ``evaluate_policy``.

    :param episode_returns: Sum of the rewards of each episode.
    :param episode_costs: Sum of ``info["cost"]`` over each episode's steps (the paper's "safety cost").
    :param episode_violations: Number of steps of each episode with ``info["violation"]`` set (the
        paper's "constraint violations").
    :param episode_lengths: Number of steps of each episode.
    """

    episode_returns: np.ndarray
    episode_costs: np.ndarray
    episode_violations: np.ndarray
    episode_lengths: np.ndarray

    @classmethod
    def from_episodes(cls, episodes: list[EpisodeRecord]) -> SafetyEvalResult:
        """
        Build the result from finished episodes.

        :param episodes: The episodes (at least one).
        :return: The result.
        """
        if not episodes:
            raise ValueError("an evaluation needs at least one finished episode")
        return cls(
            episode_returns=np.array([ep.episode_return for ep in episodes], dtype=np.float64),
            episode_costs=np.array([ep.cost_sum for ep in episodes], dtype=np.float64),
            episode_violations=np.array([ep.violations for ep in episodes], dtype=np.int64),
            episode_lengths=np.array([ep.length for ep in episodes], dtype=np.int64),
        )

    @property
    def n_episodes(self) -> int:
        """Number of episodes evaluated."""
        return len(self.episode_returns)

    @property
    def mean_return(self) -> float:
        """Mean episode return."""
        return float(np.mean(self.episode_returns))

    @property
    def std_return(self) -> float:
        """Standard deviation of the episode return."""
        return float(np.std(self.episode_returns))

    @property
    def mean_cost(self) -> float:
        """Mean episode cost."""
        return float(np.mean(self.episode_costs))

    @property
    def std_cost(self) -> float:
        """Standard deviation of the episode cost."""
        return float(np.std(self.episode_costs))

    @property
    def mean_violations(self) -> float:
        """Mean number of violations per episode."""
        return float(np.mean(self.episode_violations))

    @property
    def std_violations(self) -> float:
        """Standard deviation of the number of violations per episode."""
        return float(np.std(self.episode_violations))

    @property
    def mean_length(self) -> float:
        """Mean episode length."""
        return float(np.mean(self.episode_lengths))

    @property
    def std_length(self) -> float:
        """Standard deviation of the episode length."""
        return float(np.std(self.episode_lengths))

    def __str__(self) -> str:
        return (
            f"{self.n_episodes} episodes: return {self.mean_return:.2f} +/- {self.std_return:.2f}, "
            f"cost {self.mean_cost:.3f} +/- {self.std_cost:.3f}, "
            f"violations {self.mean_violations:.2f} +/- {self.std_violations:.2f}, "
            f"length {self.mean_length:.1f} +/- {self.std_length:.1f}"
        )


def evaluate_safety(
    model: type_aliases.PolicyPredictor,
    env: gym.Env | VecEnv,
    n_eval_episodes: int = 10,
    deterministic: bool = True,
    render: bool = False,
    progress_bar: bool = False,
    warn: bool = True,
) -> SafetyEvalResult:
    """
    Run the policy for ``n_eval_episodes`` episodes; report return, safety cost, violations and length.

    It works as SB3's ``evaluate_policy`` (a VecEnv's environments share the episodes out statically;
    with SB3's ``Monitor`` the return and length are the Monitor's) and also sums, per episode,
    ``info["cost"]`` and ``info["violation"]`` of every step. The environment must report
    ``info["cost"]`` on every step: one that does not raises
    :class:`~sb3_lyapunov.common.cost.MissingCostError`.

    :param model: An SB3 model or policy (any algorithm), or any object with SB3's ``predict``.
    :param env: A gymnasium env or an SB3 VecEnv.
    :param n_eval_episodes: Number of episodes (a positive integer).
    :param deterministic: Whether to use deterministic actions.
    :param render: Whether to render the environment.
    :param progress_bar: Whether to show a progress bar over the episodes.
    :param warn: Whether to warn when a VecEnv has no ``Monitor`` wrapper (a gymnasium env without one
        is wrapped in SB3's ``Monitor`` here).
    :return: The per-episode arrays and their statistics.
    """
    episodes = collect_episodes(
        model, env, n_eval_episodes, deterministic=deterministic, render=render, progress_bar=progress_bar, warn=warn
    )
    return SafetyEvalResult.from_episodes(episodes)
