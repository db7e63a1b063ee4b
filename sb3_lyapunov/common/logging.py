"""Episode cost and violations in SB3 logs, for any algorithm.

SB3's ``Monitor`` records episode return and length; ``info_keywords`` would only copy the last step's cost.
:class:`EpisodeCostTracker` sums ``info["cost"]`` and ``info["violation"]`` per episode and per environment of a
VecEnv, and records ``rollout/ep_cost_mean`` and ``rollout/ep_violations_mean`` next to ``rollout/ep_rew_mean``. The
algorithms of this package use it directly; :class:`CostLoggerCallback` gives the same figures to SB3's own algorithms
(``SAC("MlpPolicy", env).learn(n, callback=CostLoggerCallback())``).
"""

from __future__ import annotations

from collections import deque
from collections.abc import Sequence
from typing import Any

import numpy as np
from stable_baselines3.common.callbacks import BaseCallback
from stable_baselines3.common.logger import Logger

from sb3_lyapunov.common.cost import get_cost, get_violation, vec_env_name


class EpisodeCostTracker:
    """
    Per-episode sums of the cost and of the violations, over the last ``stats_window_size`` episodes.

    :param n_envs: Number of environments of the VecEnv.
    :param stats_window_size: Number of finished episodes averaged in the logs (SB3's default is 100).
    :param env_name: Name of the environment, for error messages.
    """

    def __init__(self, n_envs: int, stats_window_size: int = 100, env_name: str = "the environment") -> None:
        self.env_name = env_name
        self.current_cost = np.zeros(n_envs, dtype=np.float64)
        self.current_violations = np.zeros(n_envs, dtype=np.int64)
        self.episode_costs: deque[float] = deque(maxlen=stats_window_size)
        self.episode_violations: deque[int] = deque(maxlen=stats_window_size)

    def update(self, infos: Sequence[dict[str, Any]], dones: np.ndarray) -> np.ndarray:
        """
        Add one VecEnv step.

        :param infos: The step's infos, one per environment.
        :param dones: The step's ``dones`` (terminated or truncated).
        :return: The step's costs, shape ``(n_envs,)``.
        """
        costs = np.array([get_cost(info, self.env_name) for info in infos], dtype=np.float64)
        self.current_cost += costs
        self.current_violations += [get_violation(info, cost) for info, cost in zip(infos, costs, strict=True)]
        for idx in np.flatnonzero(dones):
            self.episode_costs.append(float(self.current_cost[idx]))
            self.episode_violations.append(int(self.current_violations[idx]))
            self.current_cost[idx] = 0.0
            self.current_violations[idx] = 0
        return costs

    def record(self, logger: Logger) -> None:
        """
        Record ``rollout/ep_cost_mean`` and ``rollout/ep_violations_mean`` (when an episode has ended).

        :param logger: The SB3 logger.
        """
        if self.episode_costs:
            logger.record("rollout/ep_cost_mean", float(np.mean(self.episode_costs)))
            logger.record("rollout/ep_violations_mean", float(np.mean(self.episode_violations)))


class CostLoggerCallback(BaseCallback):
    """
    Log ``rollout/ep_cost_mean`` and ``rollout/ep_violations_mean`` for any SB3 algorithm.

    The environment must report ``info["cost"]`` on each step (a clear error otherwise).

    :param stats_window_size: Number of finished episodes averaged (``None``: the model's own window).
    :param verbose: Verbosity level.
    """

    def __init__(self, stats_window_size: int | None = None, verbose: int = 0) -> None:
        super().__init__(verbose)
        self.stats_window_size = stats_window_size
        self.tracker: EpisodeCostTracker | None = None

    def _init_callback(self) -> None:
        window = self.stats_window_size if self.stats_window_size is not None else self.model._stats_window_size
        self.tracker = EpisodeCostTracker(self.training_env.num_envs, window, vec_env_name(self.training_env))

    def _on_step(self) -> bool:
        assert self.tracker is not None
        dones = self.locals["dones"]
        self.tracker.update(self.locals["infos"], dones)
        if np.any(dones):
            # Recorded at every episode end so that the values are present whenever SB3 dumps its logs.
            self.tracker.record(self.logger)
        return True

    def _on_rollout_end(self) -> None:
        assert self.tracker is not None
        self.tracker.record(self.logger)


class CostLoggingMixin:
    """
    Mixin for SB3 algorithms (put it before the SB3 base class): episode cost and violations in the logs.

    It feeds every step's infos, as SB3 hands them to ``_update_info_buffer``, to an
    :class:`EpisodeCostTracker` and records the figures whenever SB3 dumps its logs. Because it reads
    ``info["cost"]`` on every step, an environment without a cost fails at its first step.
    """

    _cost_tracker: EpisodeCostTracker | None = None

    @property
    def cost_tracker(self) -> EpisodeCostTracker:
        """The tracker of the current environment (created on first use, anew after ``set_env``)."""
        env = self.env  # type: ignore[attr-defined]
        if self._cost_tracker is None or self._cost_tracker.current_cost.shape[0] != env.num_envs:
            self._cost_tracker = EpisodeCostTracker(env.num_envs, self._stats_window_size, vec_env_name(env))  # type: ignore[attr-defined]
        return self._cost_tracker

    def _update_info_buffer(self, infos: list[dict[str, Any]], dones: np.ndarray | None = None) -> None:
        super()._update_info_buffer(infos, dones)  # type: ignore[misc]
        if dones is not None:
            self.cost_tracker.update(infos, dones)

    def dump_logs(self, *args: Any, **kwargs: Any) -> None:
        self.cost_tracker.record(self.logger)  # type: ignore[attr-defined]
        super().dump_logs(*args, **kwargs)  # type: ignore[misc]

    def _excluded_save_params(self) -> list[str]:
        return [*super()._excluded_save_params(), "_cost_tracker"]  # type: ignore[misc]
