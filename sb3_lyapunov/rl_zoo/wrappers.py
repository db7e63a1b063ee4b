"""
Episode cost and violations in RL Zoo's monitor files (``logs/<algo>/<env>_<run>/<rank>.monitor.csv``).

SB3's ``make_vec_env``, which RL Zoo uses, wraps each environment in ``Monitor`` first and applies the zoo's
``env_wrapper`` *around* it, so an ordinary wrapper's info never reaches the monitor file. :func:`monitor_episode_cost`
is an ``env_wrapper`` that instead slips :class:`~sb3_lyapunov.evaluation.monitor.EpisodeCostInfo` (running sums
``info["ep_cost"]`` and ``info["ep_violations"]``) *beneath* that ``Monitor``; with ``info_keywords`` set to
:data:`~sb3_lyapunov.evaluation.monitor.MONITOR_KEYWORDS`, the monitor files get the columns ``ep_cost`` and
``ep_violations`` beside ``r``, ``l`` and ``t`` (docs/rl_zoo.md). In a hyperparameter file:

.. code-block:: yaml

    env_wrapper: sb3_lyapunov.rl_zoo.wrappers.monitor_episode_cost
    monitor_kwargs: dict(info_keywords=("ep_cost", "ep_violations"))

Read them back with ``stable_baselines3.common.monitor.load_results(run_folder)``.
"""

from __future__ import annotations

import gymnasium as gym
import numpy as np
from stable_baselines3.common.monitor import Monitor
from stable_baselines3.common.vec_env import VecEnv, VecEnvWrapper
from stable_baselines3.common.vec_env.base_vec_env import VecEnvStepReturn

from sb3_lyapunov.common.cost import COST_KEY, get_cost, get_violation, vec_env_name
from sb3_lyapunov.evaluation.monitor import EpisodeCostInfo


def monitor_episode_cost(env: gym.Env) -> gym.Env:
    """
    RL Zoo ``env_wrapper``: put :class:`~sb3_lyapunov.evaluation.monitor.EpisodeCostInfo` beneath the env's ``Monitor``.

    :param env: The ``Monitor`` that ``make_vec_env`` put around the environment.
    :return: The same ``Monitor``, now reading the episode sums from the step infos.
    :raises TypeError: If ``env`` is not a ``Monitor`` (the function is meant for RL Zoo's ``env_wrapper``).
    """
    if not isinstance(env, Monitor):
        raise TypeError(
            "monitor_episode_cost is an RL Zoo `env_wrapper`: it expects the Monitor that make_vec_env puts around "
            f"each environment, got {type(env).__name__}. Outside the zoo, use sb3_lyapunov.evaluation.monitor.CostMonitor."
        )
    if not isinstance(env.env, EpisodeCostInfo):
        env.env = EpisodeCostInfo(env.env)
    return env


class VecEpisodeCostReport(VecEnvWrapper):
    """
    Print each finished episode's safety cost and violations, and their means on ``close()``.

    :func:`sb3_lyapunov.rl_zoo.apply_patches` wraps the VecEnv of ``python -m rl_zoo3.enjoy`` in this, so it
    also prints ``Episode Cost: ..., Violations: ...`` per episode and, after the zoo's ``Mean reward``, the
    means. Steps whose ``info`` has no ``"cost"`` are ignored: then nothing is printed.

    :param venv: The VecEnv.
    """

    def __init__(self, venv: VecEnv) -> None:
        super().__init__(venv)
        self._name = vec_env_name(venv)
        self._costs = np.zeros(self.num_envs)
        self._violations = np.zeros(self.num_envs, dtype=np.int64)
        self._seen = np.zeros(self.num_envs, dtype=bool)
        #: ``(cost, violations)`` of every finished episode.
        self.episodes: list[tuple[float, int]] = []

    def reset(self) -> np.ndarray:  # type: ignore[override]
        self._costs[:], self._violations[:], self._seen[:] = 0.0, 0, False
        return self.venv.reset()  # type: ignore[return-value]

    def step_wait(self) -> VecEnvStepReturn:
        observations, rewards, dones, infos = self.venv.step_wait()
        for i, info in enumerate(infos):
            if COST_KEY in info:
                cost = get_cost(info, self._name)
                self._costs[i] += cost
                self._violations[i] += int(get_violation(info, cost))
                self._seen[i] = True
            if dones[i]:
                if self._seen[i]:
                    self.episodes.append((float(self._costs[i]), int(self._violations[i])))
                    print(f"Episode Cost: {self._costs[i]:.3f}, Violations: {self._violations[i]}")
                self._costs[i], self._violations[i], self._seen[i] = 0.0, 0, False
        return observations, rewards, dones, infos

    def close(self) -> None:
        if self.episodes:
            costs, violations = np.array(self.episodes).T
            print(f"{len(self.episodes)} Episodes with a safety cost")
            print(f"Mean episode cost: {np.mean(costs):.3f} +/- {np.std(costs):.3f}")
            print(f"Mean violations per episode: {np.mean(violations):.2f} +/- {np.std(violations):.2f}")
            self.episodes = []
        self.venv.close()


__all__ = ["VecEpisodeCostReport", "monitor_episode_cost"]
