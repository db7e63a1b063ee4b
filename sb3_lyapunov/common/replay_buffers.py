"""A cost-aware replay buffer with the paper's edge buffer D_Delta as an index set over it.

:class:`CostReplayBuffer` extends SB3's :class:`~stable_baselines3.common.buffers.ReplayBuffer` with, per transition
``(s_t, a_t, r_t, c_t, s_{t+1})``, the cost ``c_t = info["cost"]`` (read with
:func:`sb3_lyapunov.common.cost.get_cost` in :meth:`CostReplayBuffer.add`, so a missing cost is a
:class:`~sb3_lyapunov.common.cost.MissingCostError` naming the environment) and the two edge flags ``in_edge``
(``s_t`` in Delta) and ``next_in_edge`` (``s_{t+1}`` in Delta, ``c_t > eta``).

The edge buffer D_Delta is kept as a set of slots of the replay buffer (no copy of the data). When an episode of one
environment of the VecEnv ends, its transitions ``t <= N`` (``N`` the largest instant whose state is in Delta, as
:func:`sb3_lyapunov.common.edge.episode_edge_mask` defines them) join the set; a slot leaves the set when the circular
buffer overwrites it, and steps of an episode that were already overwritten when it ends never join.
"""

from __future__ import annotations

from typing import Any, NamedTuple, cast

import numpy as np
import torch as th
from gymnasium import spaces
from stable_baselines3.common.buffers import ReplayBuffer
from stable_baselines3.common.vec_env import VecNormalize

from sb3_lyapunov.common.cost import get_cost
from sb3_lyapunov.common.edge import check_eta, episode_edge_mask, in_edge_set


class CostReplayBufferSamples(NamedTuple):
    """
    A minibatch of a :class:`CostReplayBuffer`: SB3's replay fields plus the cost and the edge flags.

    When drawn with ``edge_batch_size > 0``, the first ``batch_size`` rows come from the whole replay
    buffer and the last ``edge_batch_size`` rows from the edge buffer D_Delta. All tensors have shape
    ``(rows, ...)``, with ``(rows, 1)`` for the scalar fields.
    """

    observations: th.Tensor
    actions: th.Tensor
    next_observations: th.Tensor
    dones: th.Tensor
    rewards: th.Tensor
    costs: th.Tensor
    in_edge: th.Tensor
    next_in_edge: th.Tensor
    # For compatibility with SB3's ReplayBufferSamples (n-step returns are not supported)
    discounts: th.Tensor | None = None


class CostReplayBuffer(ReplayBuffer):
    """
    Replay buffer that stores the cost of every transition, its edge flags, and the edge buffer D_Delta.

    The first step of an episode is in Delta when ``reset``'s cost is above ``eta``: the algorithm tells
    the buffer with :meth:`start_episodes` (``0`` when it does not, i.e. the start is outside Delta).

    :param buffer_size: Max number of transitions in the buffer (over all environments).
    :param observation_space: Observation space.
    :param action_space: Action space.
    :param device: PyTorch device of the sampled tensors.
    :param n_envs: Number of parallel environments.
    :param optimize_memory_usage: Not supported (must be ``False``).
    :param handle_timeout_termination: Handle timeouts as SB3 does (truncation does not stop bootstrapping).
    :param eta: Edge-set threshold: a state is in Delta when its cost is ``> eta``.
    :param env_name: Name of the environment, for error messages.
    """

    costs: np.ndarray
    in_edge: np.ndarray
    next_in_edge: np.ndarray

    def __init__(
        self,
        buffer_size: int,
        observation_space: spaces.Space,
        action_space: spaces.Space,
        device: th.device | str = "auto",
        n_envs: int = 1,
        optimize_memory_usage: bool = False,
        handle_timeout_termination: bool = True,
        eta: float = 0.0,
        env_name: str = "the environment",
    ) -> None:
        if optimize_memory_usage:
            raise ValueError(
                "CostReplayBuffer does not support optimize_memory_usage=True: the edge buffer needs each "
                "transition's next observation stored in its own slot."
            )
        if isinstance(observation_space, spaces.Dict):
            raise ValueError("CostReplayBuffer does not support Dict observation spaces (use a Box observation space).")
        super().__init__(
            buffer_size,
            observation_space,
            action_space,
            device=device,
            n_envs=n_envs,
            optimize_memory_usage=False,
            handle_timeout_termination=handle_timeout_termination,
        )
        self.eta = check_eta(eta)
        self.env_name = env_name
        self.costs = np.zeros((self.buffer_size, self.n_envs), dtype=np.float32)
        self.in_edge = np.zeros((self.buffer_size, self.n_envs), dtype=np.float32)
        self.next_in_edge = np.zeros((self.buffer_size, self.n_envs), dtype=np.float32)
        # D_Delta as a set of flat slots ``pos * n_envs + env``: the members are
        # ``_edge_members[:_edge_count]`` and ``_edge_slot[flat]`` is a member's place in that array (-1: not a member).
        n_slots = self.buffer_size * self.n_envs
        self._edge_members = np.zeros(n_slots, dtype=np.int64)
        self._edge_slot = np.full(n_slots, -1, dtype=np.int64)
        self._edge_count = 0
        # The episode in progress in each environment.
        self._episode_start = np.zeros(self.n_envs, dtype=np.int64)  # buffer position of its first step
        self._episode_length = np.zeros(self.n_envs, dtype=np.int64)  # steps added so far
        self._current_in_edge = np.zeros(self.n_envs, dtype=bool)  # in_edge of the next step to be added

    @property
    def edge_size(self) -> int:
        """Number of transitions in the edge buffer D_Delta."""
        return self._edge_count

    def edge_indices(self) -> tuple[np.ndarray, np.ndarray]:
        """
        The transitions of the edge buffer D_Delta.

        :return: ``(positions, env_indices)``, sorted, each of shape ``(edge_size,)``.
        """
        flat = np.sort(self._edge_members[: self._edge_count])
        return flat // self.n_envs, flat % self.n_envs

    def start_episodes(self, reset_costs: np.ndarray, mask: np.ndarray | None = None) -> None:
        """
        Set whether the first state of the next episode of some environments is in Delta.

        Call it after each reset with ``reset``'s cost (see :func:`sb3_lyapunov.common.cost.reset_costs`).

        :param reset_costs: Shape ``(n_envs,)``, the cost of each environment's reset state.
        :param mask: Shape ``(n_envs,)``, which environments were reset (``None``: all).
        """
        costs = np.asarray(reset_costs, dtype=np.float64).reshape(self.n_envs)
        if mask is None:
            mask = np.ones(self.n_envs, dtype=bool)
        mask = np.asarray(mask, dtype=bool).reshape(self.n_envs)
        self._current_in_edge[mask] = in_edge_set(costs[mask], self.eta)

    def end_episodes(self, mask: np.ndarray | None = None) -> None:
        """
        End the episodes in progress of some environments (as a truncation): their edge part joins D_Delta.

        :meth:`add` calls it for the environments whose ``done`` is set; the algorithm calls it when it
        resets the environments itself (for instance at the start of a ``learn()`` that resets them).

        :param mask: Shape ``(n_envs,)``, which environments (``None``: all).
        """
        if mask is None:
            mask = np.ones(self.n_envs, dtype=bool)
        for env_idx in np.flatnonzero(mask):
            # Steps that the circular buffer already overwrote are gone: only the last buffer_size survive.
            length = int(self._episode_length[env_idx])
            surviving = np.arange(max(0, length - self.buffer_size), length)
            positions = (self._episode_start[env_idx] + surviving) % self.buffer_size
            in_edge_buffer = episode_edge_mask(
                self.in_edge[positions, env_idx] > 0.5, self.next_in_edge[positions, env_idx] > 0.5
            )
            self._add_edge_members(positions[in_edge_buffer] * self.n_envs + env_idx)
            self._episode_start[env_idx] = self.pos
            self._episode_length[env_idx] = 0
            self._current_in_edge[env_idx] = False

    def _add_edge_members(self, flat: np.ndarray) -> None:
        count = self._edge_count
        self._edge_members[count : count + len(flat)] = flat
        self._edge_slot[flat] = np.arange(count, count + len(flat))
        self._edge_count = count + len(flat)

    def _remove_edge_members(self, flat: np.ndarray) -> None:
        for member in flat[self._edge_slot[flat] >= 0]:
            slot = self._edge_slot[member]
            last = self._edge_members[self._edge_count - 1]
            self._edge_members[slot] = last
            self._edge_slot[last] = slot
            self._edge_slot[member] = -1
            self._edge_count -= 1

    def add(
        self,
        obs: np.ndarray,
        next_obs: np.ndarray,
        action: np.ndarray,
        reward: np.ndarray,
        done: np.ndarray,
        infos: list[dict[str, Any]],
    ) -> None:
        """
        Add one VecEnv step; ``infos[i]["cost"]`` is required.

        :param obs: Observations, shape ``(n_envs, *obs_shape)``.
        :param next_obs: Next observations (the terminal observation where an episode ended).
        :param action: Actions (scaled to [-1, 1] as SB3 stores them).
        :param reward: Rewards, shape ``(n_envs,)``.
        :param done: Episode ends (terminated or truncated), shape ``(n_envs,)``.
        :param infos: The step's infos, one per environment.
        :raises MissingCostError: If an info has no ``"cost"``.
        """
        costs = np.array([get_cost(info, self.env_name) for info in infos], dtype=np.float32)
        if costs.shape != (self.n_envs,):
            raise ValueError(f"CostReplayBuffer.add() got {len(infos)} infos for {self.n_envs} environments.")
        pos = self.pos
        # The slots about to be overwritten leave D_Delta.
        self._remove_edge_members(pos * self.n_envs + np.arange(self.n_envs))
        next_flags = in_edge_set(costs, self.eta)
        self.costs[pos] = costs
        self.in_edge[pos] = self._current_in_edge
        self.next_in_edge[pos] = next_flags
        self._episode_length += 1
        self._current_in_edge = next_flags.copy()
        super().add(obs, next_obs, action, reward, done, infos)
        done_mask = np.asarray(done, dtype=bool).reshape(self.n_envs)
        if done_mask.any():
            self.end_episodes(done_mask)

    def sample(  # type: ignore[override]
        self, batch_size: int, env: VecNormalize | None = None, edge_batch_size: int = 0
    ) -> CostReplayBufferSamples:
        """
        Draw ``batch_size`` transitions uniformly from the buffer and ``edge_batch_size`` from D_Delta.

        Both minibatches are gathered in one indexing pass; the replay rows come first.

        :param batch_size: Number of transitions from the whole replay buffer.
        :param env: VecNormalize wrapper to normalize observations and rewards, if any.
        :param edge_batch_size: Number of transitions from the edge buffer (``0``: none).
        :return: The samples.
        :raises ValueError: If ``edge_batch_size > 0`` and D_Delta is empty.
        """
        # NumPy's global generator, as SB3's buffers: ``set_random_seed`` seeds it.
        upper_bound = self.buffer_size if self.full else self.pos
        replay_pos = np.random.randint(0, upper_bound, size=batch_size)  # noqa: NPY002
        replay_env = np.random.randint(0, high=self.n_envs, size=batch_size)  # noqa: NPY002
        if edge_batch_size <= 0:
            return self._get_cost_samples(replay_pos, replay_env, env)
        if self._edge_count == 0:
            raise ValueError("Cannot sample from the edge buffer D_Delta: it is empty.")
        flat = self._edge_members[np.random.randint(0, self._edge_count, size=edge_batch_size)]  # noqa: NPY002
        positions = np.concatenate([replay_pos, flat // self.n_envs])
        env_indices = np.concatenate([replay_env, flat % self.n_envs])
        return self._get_cost_samples(positions, env_indices, env)

    def _get_cost_samples(
        self, batch_inds: np.ndarray, env_indices: np.ndarray, env: VecNormalize | None = None
    ) -> CostReplayBufferSamples:
        data = (
            self._normalize_obs(self.observations[batch_inds, env_indices, :], env),
            self.actions[batch_inds, env_indices, :],
            self._normalize_obs(self.next_observations[batch_inds, env_indices, :], env),
            (self.dones[batch_inds, env_indices] * (1 - self.timeouts[batch_inds, env_indices])).reshape(-1, 1),
            self._normalize_reward(self.rewards[batch_inds, env_indices].reshape(-1, 1), env),
            self.costs[batch_inds, env_indices].reshape(-1, 1),
            self.in_edge[batch_inds, env_indices].reshape(-1, 1),
            self.next_in_edge[batch_inds, env_indices].reshape(-1, 1),
        )
        # Box observations only (the algorithms reject Dict spaces): every field is an array
        return CostReplayBufferSamples(*(self.to_torch(cast(np.ndarray, array)) for array in data))

    def _get_samples(self, batch_inds: np.ndarray, env: VecNormalize | None = None) -> CostReplayBufferSamples:  # type: ignore[override]
        env_indices = np.random.randint(0, high=self.n_envs, size=(len(batch_inds),))  # noqa: NPY002
        return self._get_cost_samples(batch_inds, env_indices, env)
