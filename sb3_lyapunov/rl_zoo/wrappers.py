"""
Episode cost and violations in RL Zoo's monitor files (``logs/<algo>/<env>_<run>/<rank>.monitor.csv``).

SB3's ``make_vec_env``, which RL Zoo uses, wraps each environment in ``Monitor`` first and applies
the zoo's ``env_wrapper`` *around* it, so an ordinary wrapper's info never reaches the monitor
file. :func:`monitor_episode_cost` is an ``env_wrapper`` that instead slips
:class:`~sb3_lyapunov.evaluation.monitor.EpisodeCostInfo` (running sums ``info["ep_cost"]`` and
``info["ep_violations"]``) *beneath* that ``Monitor``; with ``info_keywords`` set to
:data:`~sb3_lyapunov.evaluation.monitor.MONITOR_KEYWORDS`, the monitor files get the columns
``ep_cost`` and ``ep_violations`` beside ``r``, ``l`` and ``t``. In a hyperparameter file:

.. code-block:: yaml

    env_wrapper: sb3_lyapunov.rl_zoo.wrappers.monitor_episode_cost
    monitor_kwargs: dict(info_keywords=("ep_cost", "ep_violations"))

Read them back with ``stable_baselines3.common.monitor.load_results(run_folder)``.
"""

from __future__ import annotations

import gymnasium as gym
from stable_baselines3.common.monitor import Monitor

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


__all__ = ["monitor_episode_cost"]
