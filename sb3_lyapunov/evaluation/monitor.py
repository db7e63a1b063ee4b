"""Episode cost and violations in SB3's monitor files (``*.monitor.csv``).

SB3's ``Monitor(env, info_keywords=("cost",))`` would copy only the **last** step's cost into the CSV.
:class:`EpisodeCostInfo` keeps running sums of ``info["cost"]`` and ``info["violation"]`` in ``info["ep_cost"]`` and
``info["ep_violations"]`` on every step, so the value Monitor copies at the episode's end is the episode's total.
:class:`CostMonitor` is SB3's ``Monitor`` with both in place: its CSV has the columns ``r, l, t, ep_cost,
ep_violations``, which ``python -m sb3_lyapunov.plot learning`` reads.

.. code-block:: python

    env = CostMonitor(gym.make("CartPoleSafe-v0"), "logs/sac/CartPoleSafe-v0_1/0")
    # or, with make_vec_env:
    make_vec_env(lambda: EpisodeCostInfo(gym.make("CartPoleSafe-v0")), n_envs=4, monitor_dir=run_dir,
                 monitor_kwargs=dict(info_keywords=MONITOR_KEYWORDS))
"""

from __future__ import annotations

import glob
import gzip
import os
import shutil
import tempfile
from typing import Any, SupportsFloat

import gymnasium as gym
import pandas as pd
from stable_baselines3.common.monitor import Monitor, load_results

from sb3_lyapunov.common.cost import get_cost, get_violation, vec_env_name

#: Keys (and monitor-file columns) of the episode sums.
EP_COST_KEY = "ep_cost"
EP_VIOLATIONS_KEY = "ep_violations"
MONITOR_KEYWORDS = (EP_COST_KEY, EP_VIOLATIONS_KEY)


def load_monitor_results(path: str) -> pd.DataFrame:
    """
    SB3's :func:`~stable_baselines3.common.monitor.load_results`, which also reads gzip-compressed monitor files
    (``*.monitor.csv.gz``, as ``experiments/results/archive`` keeps them).

    :param path: Folder holding the monitor file(s).
    :return: The episodes of all files, in order of time.
    :raises LoadMonitorResultsError: When the folder holds no monitor file.
    """
    compressed = sorted(glob.glob(os.path.join(path, "*" + Monitor.EXT + ".gz")))
    if not compressed:
        return load_results(path)
    with tempfile.TemporaryDirectory() as folder:
        for name in glob.glob(os.path.join(path, "*" + Monitor.EXT)):
            shutil.copy(name, folder)
        for name in compressed:
            with gzip.open(name, "rb") as source, open(os.path.join(folder, os.path.basename(name)[:-3]), "wb") as target:
                shutil.copyfileobj(source, target)
        return load_results(folder)


class EpisodeCostInfo(gym.Wrapper):
    """
    Put the running sums of the episode's cost and violations in every step's ``info``.

    ``info["ep_cost"]`` is the sum of ``info["cost"]`` over the episode's steps so far and
    ``info["ep_violations"]`` the number of its steps with ``info["violation"]`` set. A step without
    ``info["cost"]`` raises :class:`~sb3_lyapunov.common.cost.MissingCostError`.

    :param env: The environment to wrap.
    """

    def __init__(self, env: gym.Env) -> None:
        super().__init__(env)
        self._ep_cost = 0.0
        self._ep_violations = 0

    def reset(self, **kwargs: Any) -> tuple[Any, dict[str, Any]]:
        """
        Reset the episode sums and the environment.

        :param kwargs: Keywords of the environment's ``reset``.
        :return: The environment's observation and info.
        """
        self._ep_cost = 0.0
        self._ep_violations = 0
        return self.env.reset(**kwargs)

    def step(self, action: Any) -> tuple[Any, SupportsFloat, bool, bool, dict[str, Any]]:
        """
        Step the environment and add the running sums to its info.

        :param action: The action.
        :return: The environment's step, with ``info["ep_cost"]`` and ``info["ep_violations"]``.
        """
        obs, reward, terminated, truncated, info = self.env.step(action)
        cost = get_cost(info, vec_env_name(self.env))
        self._ep_cost += cost
        self._ep_violations += int(get_violation(info, cost))
        info[EP_COST_KEY] = self._ep_cost
        info[EP_VIOLATIONS_KEY] = self._ep_violations
        return obs, reward, terminated, truncated, info


class CostMonitor(Monitor):
    """
    SB3's ``Monitor`` whose file and ``info["episode"]`` also hold the episode's cost and violations.

    :param env: The environment (it must report ``info["cost"]`` on every step).
    :param filename: Path of the monitor file (``.monitor.csv`` is appended), or ``None`` for none.
    :param allow_early_resets: As SB3's ``Monitor``.
    :param reset_keywords: As SB3's ``Monitor``.
    :param info_keywords: Further info keys to record; ``ep_cost`` and ``ep_violations`` are always added.
    :param override_existing: As SB3's ``Monitor``.
    """

    def __init__(
        self,
        env: gym.Env,
        filename: str | None = None,
        allow_early_resets: bool = True,
        reset_keywords: tuple[str, ...] = (),
        info_keywords: tuple[str, ...] = (),
        override_existing: bool = True,
    ) -> None:
        keywords = tuple(key for key in info_keywords if key not in MONITOR_KEYWORDS) + MONITOR_KEYWORDS
        super().__init__(
            EpisodeCostInfo(env),
            filename=filename,
            allow_early_resets=allow_early_resets,
            reset_keywords=reset_keywords,
            info_keywords=keywords,
            override_existing=override_existing,
        )
