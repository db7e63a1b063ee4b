"""Run a policy for whole episodes and keep, per episode, what the safety evaluations need.

This is the one rollout loop behind :func:`~sb3_lyapunov.evaluation.safety.evaluate_safety`,
:class:`~sb3_lyapunov.evaluation.callbacks.SafetyEvalCallback` and
:func:`~sb3_lyapunov.evaluation.certificate.certify_uub`. It follows SB3's ``evaluate_policy``:
a gym env is wrapped in a ``DummyVecEnv``, the episodes are divided statically among the
environments of a VecEnv (no bias towards short episodes), and when the env is wrapped in SB3's
``Monitor`` the return and length come from the Monitor's ``info["episode"]``.
"""

from __future__ import annotations

import warnings
from dataclasses import dataclass, field
from typing import Any

import gymnasium as gym
import numpy as np
from stable_baselines3.common import type_aliases
from stable_baselines3.common.env_util import is_wrapped
from stable_baselines3.common.monitor import Monitor
from stable_baselines3.common.vec_env import DummyVecEnv, VecEnv, VecMonitor, is_vecenv_wrapped
from tqdm import TqdmExperimentalWarning
from tqdm.rich import tqdm as rich_tqdm

from sb3_lyapunov.common.cost import COST_KEY, get_cost, get_violation, vec_env_name


def progress(total: int) -> rich_tqdm:
    """
    A rich progress bar (as SB3's ``ProgressBarCallback``), without tqdm's "experimental" warning.

    :param total: Number of items.
    :return: The tqdm bar (``update(n)``, ``close()``).
    """
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", category=TqdmExperimentalWarning)
        return rich_tqdm(total=total)


@dataclass
class EpisodeRecord:
    """
    One finished episode.

    :param episode_return: Sum of the rewards (the Monitor's ``r`` when the env has a Monitor).
    :param length: Number of steps (the Monitor's ``l`` when the env has a Monitor).
    :param costs: Shape ``(length + 1,)``: ``costs[0]`` is the cost of the start state (``reset``'s
        ``info["cost"]``, 0 when absent), ``costs[t]`` the cost reported by step ``t`` (the cost of the
        state that step reached).
    :param violations: Number of steps whose ``info["violation"]`` was set.
    :param terminated: Whether the episode ended by a true termination (not a time limit).
    :param observations: Shape ``(length + 1, *obs_shape)``, the states ``s_0 .. s_T`` (the last one is
        the VecEnv's ``terminal_observation``); only when asked for.
    :param is_success: The last step's ``info["is_success"]`` when the env reports one (as SB3's EvalCallback reads it).
    """

    episode_return: float
    length: int
    costs: np.ndarray
    violations: int
    terminated: bool
    observations: np.ndarray | None = None
    is_success: bool | None = None

    @property
    def cost_sum(self) -> float:
        """The episode's safety cost: the sum of the step costs (the start state's cost is not a step's)."""
        return float(np.sum(self.costs[1:]))


@dataclass
class _Running:
    """Accumulators of the episode in progress of one environment of the VecEnv."""

    reward: float = 0.0
    length: int = 0
    costs: list[float] = field(default_factory=list)
    violations: int = 0
    observations: list[np.ndarray] = field(default_factory=list)


def _as_vec_env(env: gym.Env | VecEnv) -> VecEnv:
    """A VecEnv of ``env``; a gymnasium env without SB3's ``Monitor`` gets one (as ``evaluate_policy`` recommends)."""
    if isinstance(env, VecEnv):
        return env
    if not isinstance(env, gym.Env):
        raise TypeError(f"env must be a gymnasium.Env or an SB3 VecEnv, got {type(env).__name__}")
    monitored = env if is_wrapped(env, Monitor) else Monitor(env)
    return DummyVecEnv([lambda: monitored])  # type: ignore[list-item, return-value]


def check_n_episodes(n_episodes: int, name: str = "n_eval_episodes") -> int:
    """
    Validate a number of episodes.

    :param n_episodes: Candidate number.
    :param name: Name of the argument, for the error message.
    :return: The number as an int.
    :raises ValueError: If it is not a positive integer.
    """
    if isinstance(n_episodes, bool) or not isinstance(n_episodes, int | np.integer) or n_episodes < 1:
        raise ValueError(f"{name} must be a positive integer, got {n_episodes!r}")
    return int(n_episodes)


def collect_episodes(
    model: type_aliases.PolicyPredictor,
    env: gym.Env | VecEnv,
    n_episodes: int,
    deterministic: bool = True,
    record_observations: bool = False,
    render: bool = False,
    progress_bar: bool = False,
    warn: bool = True,
) -> list[EpisodeRecord]:
    """
    Run ``model`` until ``n_episodes`` episodes have finished and return them.

    The environment is reset first. Every step's ``info`` must carry ``"cost"`` (read with
    :func:`~sb3_lyapunov.common.cost.get_cost`, so a missing cost raises ``MissingCostError``).

    :param model: Anything with SB3's ``predict(observation, state, episode_start, deterministic)``:
        an SB3 model or policy, or a scripted policy.
    :param env: A gymnasium env (wrapped in SB3's ``Monitor`` here when it has none) or an SB3 VecEnv.
    :param n_episodes: Number of episodes.
    :param deterministic: Whether to use deterministic actions.
    :param record_observations: Whether to keep the observations of each episode (for the certificate).
    :param render: Whether to render the environment at each step.
    :param progress_bar: Whether to show a progress bar over the episodes (tqdm + rich, as SB3).
    :param warn: Whether to warn when a VecEnv has no ``Monitor`` (as SB3's ``evaluate_policy``).
    :return: The finished episodes, in the order in which they finished.
    """
    n_episodes = check_n_episodes(n_episodes)
    vec_env = _as_vec_env(env)
    env_name = vec_env_name(vec_env)
    is_monitor_wrapped = is_vecenv_wrapped(vec_env, VecMonitor) or vec_env.env_is_wrapped(Monitor)[0]
    if not is_monitor_wrapped and warn:
        warnings.warn(
            "Evaluation environment is not wrapped with a ``Monitor`` wrapper: returns and lengths are counted as "
            "they appear in ``env.step`` calls, after any wrapper that modifies them.",
            UserWarning,
        )
    n_envs = vec_env.num_envs
    # As SB3's evaluate_policy: a fixed number of episodes per environment.
    targets = np.array([(n_episodes + i) // n_envs for i in range(n_envs)], dtype=int)
    counts = np.zeros(n_envs, dtype=int)

    observations = vec_env.reset()
    running = [_Running() for _ in range(n_envs)]
    for i in range(n_envs):
        # The innermost VecEnv's reset infos: wrappers such as VecNormalize keep an empty copy.
        running[i].costs.append(float(vec_env.unwrapped.reset_infos[i].get(COST_KEY, 0.0)))
        if record_observations:
            running[i].observations.append(_index_obs(observations, i))

    pbar = progress(n_episodes) if progress_bar else None
    episodes: list[EpisodeRecord] = []
    states = None
    episode_starts = np.ones((n_envs,), dtype=bool)
    try:
        while (counts < targets).any():
            actions, states = model.predict(
                observations,  # type: ignore[arg-type]
                state=states,
                episode_start=episode_starts,
                deterministic=deterministic,
            )
            new_observations, rewards, dones, infos = vec_env.step(actions)
            for i in range(n_envs):
                if counts[i] >= targets[i]:
                    continue
                info = infos[i]
                run = running[i]
                cost = get_cost(info, env_name)
                run.reward += float(rewards[i])
                run.length += 1
                run.costs.append(cost)
                run.violations += int(get_violation(info, cost))
                episode_starts[i] = dones[i]
                if record_observations:
                    reached = info["terminal_observation"] if dones[i] else _index_obs(new_observations, i)
                    run.observations.append(np.asarray(reached))
                if not dones[i]:
                    continue
                if is_monitor_wrapped and "episode" not in info:
                    # As evaluate_policy: a "done" without the Monitor's episode summary (e.g. a lost life
                    # in Atari) is not the end of the true episode; keep accumulating it.
                    continue
                episode_return = float(info["episode"]["r"]) if is_monitor_wrapped else run.reward
                length = int(info["episode"]["l"]) if is_monitor_wrapped else run.length
                episodes.append(
                    EpisodeRecord(
                        episode_return=episode_return,
                        length=length,
                        costs=np.asarray(run.costs, dtype=np.float64),
                        violations=run.violations,
                        terminated=not bool(info.get("TimeLimit.truncated", False)),
                        observations=np.stack(run.observations) if record_observations else None,
                        is_success=bool(info["is_success"]) if info.get("is_success") is not None else None,
                    )
                )
                counts[i] += 1
                if pbar is not None:
                    pbar.update(1)
                # The VecEnv has already reset this environment: start the next episode's records.
                running[i] = _Running()
                running[i].costs.append(float(vec_env.unwrapped.reset_infos[i].get(COST_KEY, 0.0)))
                if record_observations:
                    running[i].observations.append(_index_obs(new_observations, i))
            observations = new_observations
            if render:
                vec_env.render()
    finally:
        if pbar is not None:
            pbar.close()
    return episodes


def _index_obs(observations: Any, index: int) -> np.ndarray:
    if isinstance(observations, dict):
        raise TypeError("record_observations supports array observations only, not Dict observation spaces")
    return np.array(observations[index])
