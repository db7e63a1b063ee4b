"""A rollout buffer with the constraint cost: costs, edge flags, the edge set D_Delta and the cost GAE.

:class:`CostRolloutBuffer` extends SB3's :class:`~stable_baselines3.common.buffers.RolloutBuffer`.
Besides SB3's fields it stores, per step and environment:

- ``next_observations``: ``s_{t+1}`` (the ``terminal_observation`` when the episode ended there),
- ``costs``: ``c_t = info["cost"]`` of the step (raw, never bootstrapped),
- ``cost_values``: the safety critic at ``s_t`` and ``cost_bootstraps``: ``cost_gamma * critic(s_T)`` added to the
  cost of a step where a time limit truncated the episode (SB3's handling of truncation for the reward),
- ``in_edge`` (``e_t``, ``s_t`` in Delta) and ``next_in_edge`` (``e'_t = c_t > eta``, ``s_{t+1}`` in Delta),
- ``state_costs``: ``c(s_t)``, the cost of the state the step starts from (``reset``'s cost on an episode's first
  step, else the previous step's ``c_{t-1}``), and ``terminations``: 1 where the step ended its episode by a true
  termination (not a time-limit truncation),
- after :meth:`CostRolloutBuffer.compute_cost_returns_and_advantage`: ``cost_advantages`` and ``cost_returns`` (GAE
  with ``cost_gamma`` and ``cost_gae_lambda``, of the raw cost or of a per-step signal the algorithm passes),
  ``edge_mask``, the membership of D_Delta, and ``segment_starts`` / ``segment_ends``: 1 on the first / last row of
  each episode's part inside the rollout (:func:`rollout_segments`).

D_Delta of a rollout (per environment and episode, :func:`sb3_lyapunov.common.edge.episode_edge_mask`), and how an
episode cut by the rollout's boundaries is treated: docs/lcpo.md, "The constraints".
"""

from __future__ import annotations

import itertools
from collections.abc import Generator
from typing import NamedTuple

import numpy as np
import torch as th
from gymnasium import spaces
from stable_baselines3.common.buffers import RolloutBuffer
from stable_baselines3.common.vec_env import VecNormalize

from sb3_lyapunov.common.edge import episode_edge_mask


class CostRolloutBufferSamples(NamedTuple):
    """A batch of :class:`CostRolloutBuffer` (SB3's fields first, as in ``RolloutBufferSamples``)."""

    observations: th.Tensor
    actions: th.Tensor
    old_values: th.Tensor
    old_log_prob: th.Tensor
    advantages: th.Tensor
    returns: th.Tensor
    next_observations: th.Tensor
    costs: th.Tensor
    in_edge: th.Tensor
    next_in_edge: th.Tensor
    edge_mask: th.Tensor
    cost_values: th.Tensor
    cost_advantages: th.Tensor
    cost_returns: th.Tensor
    state_costs: th.Tensor
    terminations: th.Tensor
    segment_starts: th.Tensor
    segment_ends: th.Tensor


def generalized_advantage_estimate(
    rewards: np.ndarray,
    values: np.ndarray,
    episode_starts: np.ndarray,
    last_values: np.ndarray,
    dones: np.ndarray,
    gamma: float,
    gae_lambda: float,
) -> tuple[np.ndarray, np.ndarray]:
    """
    GAE(lambda) advantages and TD(lambda) returns of a rollout, as SB3 computes them for the reward.

    :param rewards: Shape ``(n_steps, n_envs)`` (bootstraps of truncated steps already added).
    :param values: Value estimates of ``s_t``, same shape.
    :param episode_starts: 1 where ``s_t`` is the first state of an episode, same shape.
    :param last_values: Value of the observation after the last step, shape ``(n_envs,)``.
    :param dones: Whether the last step ended its episode, shape ``(n_envs,)``.
    :param gamma: Discount factor.
    :param gae_lambda: GAE's lambda (1: Monte Carlo returns bootstrapped at the rollout's end).
    :return: ``(advantages, returns)``, each of the shape of ``rewards``.
    """
    n_steps = rewards.shape[0]
    advantages = np.zeros_like(rewards, dtype=np.float32)
    last_gae_lam = np.zeros(rewards.shape[1], dtype=np.float32)
    for step in reversed(range(n_steps)):
        if step == n_steps - 1:
            next_non_terminal = 1.0 - np.asarray(dones, dtype=np.float32)
            next_values = np.asarray(last_values, dtype=np.float32)
        else:
            next_non_terminal = 1.0 - episode_starts[step + 1]
            next_values = values[step + 1]
        delta = rewards[step] + gamma * next_values * next_non_terminal - values[step]
        last_gae_lam = delta + gamma * gae_lambda * next_non_terminal * last_gae_lam
        advantages[step] = last_gae_lam
    return advantages, advantages + values


def rollout_edge_mask(in_edge: np.ndarray, next_in_edge: np.ndarray, episode_starts: np.ndarray) -> np.ndarray:
    """
    Membership of D_Delta for a rollout of several environments.

    :param in_edge: ``e_t``, shape ``(n_steps, n_envs)``.
    :param next_in_edge: ``e'_t``, same shape.
    :param episode_starts: 1 where a new episode starts at step ``t``, same shape.
    :return: Boolean mask of the same shape (see the module docstring for episodes cut by the rollout).
    """
    in_edge = np.asarray(in_edge, dtype=bool)
    next_in_edge = np.asarray(next_in_edge, dtype=bool)
    starts = np.asarray(episode_starts, dtype=bool)
    if not (in_edge.shape == next_in_edge.shape == starts.shape) or next_in_edge.ndim != 2:
        raise ValueError(
            f"in_edge, next_in_edge and episode_starts must all have shape (n_steps, n_envs), got {in_edge.shape}, "
            f"{next_in_edge.shape} and {starts.shape}"
        )
    mask = np.zeros_like(next_in_edge)
    n_steps = next_in_edge.shape[0]
    for env_idx in range(next_in_edge.shape[1]):
        # One segment per episode (or part of an episode) inside the rollout
        bounds = [0, *np.flatnonzero(starts[1:, env_idx]) + 1, n_steps]
        for begin, end in itertools.pairwise(bounds):
            mask[begin:end, env_idx] = episode_edge_mask(in_edge[begin:end, env_idx], next_in_edge[begin:end, env_idx])
    return mask


def rollout_segments(episode_starts: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """
    The first and last row of each episode's part inside a rollout (its segment), per environment.

    A segment starts where an episode starts and at the rollout's first row; it ends on the row before the next start
    and at the rollout's last row, so that boundary terms of a cut episode cancel over two rollouts (docs/lcpo.md,
    "The constraint forms").

    :param episode_starts: 1 where ``s_t`` is the first state of an episode, shape ``(n_steps, n_envs)``.
    :return: ``(starts, ends)``, float arrays of that shape with 1 on each segment's first / last row.
    """
    starts = np.asarray(episode_starts, dtype=np.float32).copy()
    if starts.ndim != 2:
        raise ValueError(f"episode_starts must have shape (n_steps, n_envs), got {starts.shape}")
    starts[0] = 1.0
    ends = np.zeros_like(starts)
    ends[:-1] = starts[1:]
    ends[-1] = 1.0
    return starts, ends


class CostRolloutBuffer(RolloutBuffer):
    """
    SB3's rollout buffer plus the constraint cost, the edge flags, D_Delta and the cost GAE.

    :param buffer_size: Steps per environment (``n_steps``).
    :param observation_space: Observation space.
    :param action_space: Action space.
    :param device: PyTorch device.
    :param gae_lambda: GAE lambda of the reward.
    :param gamma: Discount of the reward.
    :param n_envs: Number of environments.
    :param cost_gamma: Discount of the cost returns.
    :param cost_gae_lambda: GAE lambda of the cost (1: discounted cost-to-go, bootstrapped at cuts).
    """

    next_observations: np.ndarray
    costs: np.ndarray
    cost_values: np.ndarray
    cost_bootstraps: np.ndarray
    cost_advantages: np.ndarray
    cost_returns: np.ndarray
    in_edge: np.ndarray
    next_in_edge: np.ndarray
    edge_mask: np.ndarray
    state_costs: np.ndarray
    terminations: np.ndarray
    segment_starts: np.ndarray
    segment_ends: np.ndarray

    _cost_tensor_names = (
        "next_observations",
        "costs",
        "in_edge",
        "next_in_edge",
        "edge_mask",
        "cost_values",
        "cost_advantages",
        "cost_returns",
        "state_costs",
        "terminations",
        "segment_starts",
        "segment_ends",
    )

    def __init__(
        self,
        buffer_size: int,
        observation_space: spaces.Space,
        action_space: spaces.Space,
        device: th.device | str = "auto",
        gae_lambda: float = 1,
        gamma: float = 0.99,
        n_envs: int = 1,
        cost_gamma: float = 0.99,
        cost_gae_lambda: float = 0.95,
    ) -> None:
        if not 0.0 <= cost_gamma <= 1.0:
            raise ValueError(f"cost_gamma must be in [0, 1], got {cost_gamma}")
        if not 0.0 <= cost_gae_lambda <= 1.0:
            raise ValueError(f"cost_gae_lambda must be in [0, 1], got {cost_gae_lambda}")
        if isinstance(observation_space, spaces.Dict):
            raise TypeError("CostRolloutBuffer does not support Dict observation spaces")
        self.cost_gamma = cost_gamma
        self.cost_gae_lambda = cost_gae_lambda
        super().__init__(buffer_size, observation_space, action_space, device, gae_lambda, gamma, n_envs)

    def reset(self) -> None:
        shape = (self.buffer_size, self.n_envs)
        self.next_observations = np.zeros((*shape, *self.obs_shape), dtype=self.observation_space.dtype)
        for name in (*self._cost_tensor_names[1:], "cost_bootstraps"):
            setattr(self, name, np.zeros(shape, dtype=np.float32))
        self._cost_flattened = False
        super().reset()

    def add(  # type: ignore[override]
        self,
        obs: np.ndarray,
        action: np.ndarray,
        reward: np.ndarray,
        episode_start: np.ndarray,
        value: th.Tensor,
        log_prob: th.Tensor,
        *,
        next_obs: np.ndarray,
        cost: np.ndarray,
        in_edge: np.ndarray,
        next_in_edge: np.ndarray,
        cost_value: th.Tensor | np.ndarray | None = None,
        cost_bootstrap: np.ndarray | None = None,
        state_cost: np.ndarray | None = None,
        termination: np.ndarray | None = None,
    ) -> None:
        """
        Add one VecEnv step.

        :param obs: Observations ``s_t``.
        :param action: Actions.
        :param reward: Rewards (with SB3's truncation bootstrap).
        :param episode_start: Whether ``s_t`` starts an episode.
        :param value: Value estimates of ``s_t``.
        :param log_prob: Log-probabilities of the actions.
        :param next_obs: ``s_{t+1}`` (the terminal observation where an episode ended).
        :param cost: Raw costs ``c_t``, shape ``(n_envs,)``.
        :param in_edge: ``e_t``, shape ``(n_envs,)``.
        :param next_in_edge: ``e'_t``, shape ``(n_envs,)``.
        :param cost_value: Safety critic at ``s_t`` (zeros when ``None``).
        :param cost_bootstrap: ``cost_gamma * critic(terminal obs)`` for truncated steps, 0 elsewhere (zeros when ``None``).
        :param state_cost: ``c(s_t)``, the cost of the state the step starts from (zeros when ``None``).
        :param termination: 1 where the step ended its episode by a true termination, not a time limit (zeros when
            ``None``).
        """
        if self.pos >= self.buffer_size:
            raise ValueError(f"the rollout buffer is full ({self.buffer_size} steps); call reset() first")
        cost = np.asarray(cost, dtype=np.float32).reshape(-1)
        if cost.shape != (self.n_envs,):
            raise ValueError(f"cost must have shape ({self.n_envs},), got {cost.shape}")
        if not (np.isfinite(cost).all() and (cost >= 0).all()):
            raise ValueError(f"costs must be finite and >= 0, got {cost}")
        pos = self.pos
        self.next_observations[pos] = np.array(next_obs).reshape((self.n_envs, *self.obs_shape))
        self.costs[pos] = cost
        self.in_edge[pos] = np.asarray(in_edge, dtype=np.float32).reshape(-1)
        self.next_in_edge[pos] = np.asarray(next_in_edge, dtype=np.float32).reshape(-1)
        if isinstance(cost_value, th.Tensor):
            cost_value = cost_value.detach().cpu().numpy()
        optional = ("cost_values", "cost_bootstraps", "state_costs", "terminations")
        for name, values in zip(optional, (cost_value, cost_bootstrap, state_cost, termination), strict=True):
            if values is not None:
                getattr(self, name)[pos] = np.asarray(values, dtype=np.float32).reshape(-1)
        super().add(obs, action, reward, episode_start, value, log_prob)

    def compute_cost_returns_and_advantage(
        self, last_cost_values: th.Tensor | np.ndarray, dones: np.ndarray, signal: np.ndarray | None = None
    ) -> None:
        """
        Cost GAE (``cost_gamma``, ``cost_gae_lambda``) against ``cost_values``, the edge set D_Delta and the segments.

        :param last_cost_values: Safety critic at the observation after the last step, shape ``(n_envs,)``.
        :param dones: Whether the last step ended its episode, shape ``(n_envs,)``.
        :param signal: The per-step cost whose GAE is computed, shape ``(n_steps, n_envs)`` (``None``: the raw cost
            ``costs``); the truncation bootstraps ``cost_bootstraps`` are added to it.
        """
        if isinstance(last_cost_values, th.Tensor):
            last_cost_values = last_cost_values.detach().cpu().numpy()
        per_step = self.costs if signal is None else np.asarray(signal, dtype=np.float32).reshape(self.costs.shape)
        self.cost_advantages, self.cost_returns = generalized_advantage_estimate(
            per_step + self.cost_bootstraps,
            self.cost_values,
            self.episode_starts,
            np.asarray(last_cost_values, dtype=np.float32).reshape(-1),
            dones,
            self.cost_gamma,
            self.cost_gae_lambda,
        )
        self.edge_mask = rollout_edge_mask(self.in_edge, self.next_in_edge, self.episode_starts).astype(np.float32)
        self.segment_starts, self.segment_ends = rollout_segments(self.episode_starts)

    def get(self, batch_size: int | None = None) -> Generator[CostRolloutBufferSamples, None, None]:  # type: ignore[override]
        """
        Batches of the whole rollout in random order (all of it when ``batch_size`` is None), as SB3's ``get``.

        :param batch_size: Minibatch size.
        :return: A generator of :class:`CostRolloutBufferSamples`.
        """
        if not self.full:
            raise ValueError(f"the rollout buffer holds {self.pos} of its {self.buffer_size} steps; fill it before get()")
        if not self._cost_flattened:
            for name in self._cost_tensor_names:
                self.__dict__[name] = self.swap_and_flatten(self.__dict__[name])
            self._cost_flattened = True
        return super().get(batch_size)  # type: ignore[return-value]

    def _get_samples(  # type: ignore[override]
        self, batch_inds: np.ndarray, env: VecNormalize | None = None
    ) -> CostRolloutBufferSamples:
        base = super()._get_samples(batch_inds, env)
        extra = (
            self.next_observations[batch_inds],
            *(self.__dict__[name][batch_inds].flatten() for name in self._cost_tensor_names[1:]),
        )
        return CostRolloutBufferSamples(*base, *(self.to_torch(arr) for arr in extra))
