"""The cost-aware replay buffer and its edge buffer D_Delta, fed through add() with hand-made episodes."""

from __future__ import annotations

import gymnasium as gym
import numpy as np
import pytest
from gymnasium import spaces

from sb3_lyapunov.common.cost import MissingCostError
from sb3_lyapunov.common.replay_buffers import CostReplayBuffer

OBS_SPACE = spaces.Box(-np.inf, np.inf, shape=(1,), dtype=np.float32)
ACT_SPACE = spaces.Box(-1.0, 1.0, shape=(1,), dtype=np.float32)


def make_buffer(size: int = 32, n_envs: int = 1, eta: float = 0.0) -> CostReplayBuffer:
    return CostReplayBuffer(size, OBS_SPACE, ACT_SPACE, device="cpu", n_envs=n_envs, eta=eta, env_name="environment 'Toy'")


def add_step(buffer: CostReplayBuffer, tag: float | list[float], costs: list[float], dones: list[bool]) -> None:
    """One VecEnv step; the observation is a tag that identifies the transition."""
    n = buffer.n_envs
    tags = np.broadcast_to(np.asarray(tag, dtype=np.float32), (n,)).reshape(n, 1)
    infos = [{"cost": cost} for cost in costs]
    buffer.add(tags, tags + 0.5, np.zeros((n, 1)), np.zeros(n), np.array(dones), infos)


def add_episode(buffer: CostReplayBuffer, first_tag: int, costs: list[float]) -> None:
    """A whole episode of the single environment; steps are tagged first_tag, first_tag + 1, ..."""
    for t, cost in enumerate(costs):
        add_step(buffer, first_tag + t, [cost], [t == len(costs) - 1])


def edge_tags(buffer: CostReplayBuffer) -> list[list[float]]:
    """The tags of the edge-buffer transitions, per environment."""
    positions, envs = buffer.edge_indices()
    return [sorted(buffer.observations[positions[envs == e], e, 0].tolist()) for e in range(buffer.n_envs)]


def test_episode_without_edge_state_adds_nothing():
    buffer = make_buffer()
    add_episode(buffer, 0, [0.0, 0.0, 0.0, 0.0])
    assert buffer.edge_size == 0
    np.testing.assert_array_equal(buffer.in_edge[:4, 0], 0.0)
    np.testing.assert_array_equal(buffer.next_in_edge[:4, 0], 0.0)
    with pytest.raises(ValueError, match="empty"):
        buffer.sample(4, edge_batch_size=2)


def test_edge_part_ends_at_last_edge_state_and_flags_shift_by_one():
    buffer = make_buffer(eta=0.5)
    # Costs above eta at steps 1 and 3 (0.5 itself is not above eta): s_2 and s_4 are in Delta, N = 4, and the
    # tuples t <= 4 join D_Delta, the last one being the step that leaves Delta (s_4 -> s_5).
    add_episode(buffer, 0, [0.0, 2.0, 0.5, 3.0, 0.0, 0.1])
    assert edge_tags(buffer) == [[0.0, 1.0, 2.0, 3.0, 4.0]]
    np.testing.assert_array_equal(buffer.next_in_edge[:6, 0], [0, 1, 0, 1, 0, 0])
    # s_t in Delta is s_{t-1}'s successor in Delta; the first state's flag comes from reset (none given: 0).
    np.testing.assert_array_equal(buffer.in_edge[:6, 0], [0, 0, 1, 0, 1, 0])
    np.testing.assert_allclose(buffer.costs[:6, 0], [0.0, 2.0, 0.5, 3.0, 0.0, 0.1], rtol=1e-6)


def test_episode_in_edge_set_until_its_last_step_joins_whole():
    buffer = make_buffer()
    buffer.start_episodes(np.array([1.5]))  # reset state already in Delta
    add_episode(buffer, 0, [1.0, 1.0, 1.0, 2.0])
    assert edge_tags(buffer) == [[0.0, 1.0, 2.0, 3.0]]
    np.testing.assert_array_equal(buffer.in_edge[:4, 0], [1, 1, 1, 1])
    # The next episode starts outside Delta unless its reset says otherwise.
    add_episode(buffer, 10, [0.0, 0.0])
    assert buffer.in_edge[4, 0] == 0.0
    assert edge_tags(buffer) == [[0.0, 1.0, 2.0, 3.0]]


def test_edge_set_is_built_only_when_the_episode_ends():
    buffer = make_buffer()
    add_step(buffer, 0, [1.0], [False])
    add_step(buffer, 1, [0.0], [False])
    assert buffer.edge_size == 0
    add_step(buffer, 2, [0.0], [True])
    assert edge_tags(buffer) == [[0.0, 1.0]]  # s_1 in Delta: N = 1


def test_episode_starting_in_edge_set_and_leaving_it_at_once():
    buffer = make_buffer()
    buffer.start_episodes(np.array([2.0]))
    add_episode(buffer, 0, [0.0, 0.0, 0.0])
    assert edge_tags(buffer) == [[0.0]]  # N = 0: the recovery step from the reset state


def test_two_envs_ending_at_different_times():
    buffer = make_buffer(n_envs=2)
    buffer.start_episodes(np.array([0.0, 3.0]))
    # env 0: episode A = steps 0..2 (s_2 in Delta), then episode B = steps 3..5 (no edge state);
    # env 1: one episode of 5 steps starting in Delta, its last edge state s_4, then the start of another.
    steps = [
        ([0.0, 0.0], [False, False]),
        ([1.0, 0.0], [False, False]),
        ([0.0, 0.0], [True, False]),
        ([0.0, 2.0], [False, False]),
        ([0.0, 0.0], [False, True]),
        ([0.0, 5.0], [True, False]),
    ]
    for t, (costs, dones) in enumerate(steps):
        add_step(buffer, [t, 100 + t], costs, dones)
    assert edge_tags(buffer) == [[0.0, 1.0, 2.0], [100.0, 101.0, 102.0, 103.0, 104.0]]
    # env 1's reset cost (3.0 > eta) makes its first state an edge state; its second episode is open.
    np.testing.assert_array_equal(buffer.in_edge[:6, 1], [1, 0, 0, 0, 1, 0])
    np.testing.assert_array_equal(buffer.in_edge[:6, 0], [0, 0, 1, 0, 0, 0])
    # env 0 was reset at step 5: a reset cost above eta puts its next first state in Delta (env 1 untouched).
    buffer.start_episodes(np.array([4.0, 0.0]), mask=np.array([True, False]))
    add_step(buffer, [6, 106], [0.0, 0.0], [False, True])
    assert buffer.in_edge[6, 0] == 1.0
    assert buffer.in_edge[6, 1] == 1.0  # the previous step of env 1 went into Delta (cost 5)
    # env 1's second episode (steps 5, 6) has its last edge state at step 6 (reached by step 5): both join.
    assert edge_tags(buffer) == [[0.0, 1.0, 2.0], [100.0, 101.0, 102.0, 103.0, 104.0, 105.0, 106.0]]


def test_wrap_around_overwritten_slots_leave_the_edge_set():
    buffer = make_buffer(size=4)
    add_episode(buffer, 0, [1.0, 1.0, 1.0])  # positions 0, 1, 2: all in D_Delta
    assert edge_tags(buffer) == [[0.0, 1.0, 2.0]]
    add_episode(buffer, 10, [0.0, 0.0])  # positions 3 and 0: tag 0 is overwritten
    assert edge_tags(buffer) == [[1.0, 2.0]]
    add_episode(buffer, 20, [0.0])  # position 1
    assert edge_tags(buffer) == [[2.0]]
    add_episode(buffer, 30, [0.0, 0.0])  # positions 2 and 3
    assert buffer.edge_size == 0


def test_wrap_around_episode_longer_than_the_buffer():
    buffer = make_buffer(size=4)
    # 6 steps into a 4-slot buffer: steps 0 and 1 are overwritten before the episode ends.
    # s_2 is its only edge state (N = 2); of the tuples 0..2 only tuple 2 survived (steps 2..5 did)
    add_episode(buffer, 0, [0.0, 1.0, 0.0, 0.0, 0.0, 0.0])
    assert edge_tags(buffer) == [[2.0]]
    # N = 4 (s_1 and s_4 in Delta); surviving steps 2..5, of which 2..4 join; tag 2 was overwritten
    add_episode(buffer, 10, [1.0, 0.0, 0.0, 2.0, 0.0, 0.0])
    assert edge_tags(buffer) == [[12.0, 13.0, 14.0]]
    positions, _ = buffer.edge_indices()
    np.testing.assert_array_equal(np.sort(positions), [0, 1, 2])  # the episode started at position 2 (6 % 4)


def test_sample_draws_replay_then_edge_rows_in_one_batch():
    np.random.seed(0)  # noqa: NPY002 - the buffer samples with the global generator, as SB3
    buffer = make_buffer(size=64, n_envs=2)
    for episode in range(4):
        for t in range(5):
            costs = [float(t == 2 and episode % 2 == 0), 0.0]
            add_step(buffer, [100 * episode + t, 1000 + 100 * episode + t], costs, [t == 4, t == 4])
    # env 0: episodes 0 and 2 reach Delta at step 2 (s_3 in Delta: steps 0..3 join); env 1 never does.
    assert edge_tags(buffer) == [[0.0, 1.0, 2.0, 3.0, 200.0, 201.0, 202.0, 203.0], []]
    samples = buffer.sample(16, edge_batch_size=8)
    assert samples.observations.shape == (24, 1)
    for field in (samples.costs, samples.in_edge, samples.next_in_edge, samples.rewards, samples.dones):
        assert field.shape == (24, 1)
    edge_rows = samples.observations[16:, 0].numpy()
    assert set(edge_rows.tolist()) <= {0.0, 1.0, 2.0, 3.0, 200.0, 201.0, 202.0, 203.0}
    np.testing.assert_array_equal(samples.next_observations[16:, 0].numpy(), edge_rows + 0.5)
    # The flags and costs travel with their transition: step 2 is the one with cost 1 into Delta.
    is_step2 = np.isin(edge_rows, [2.0, 202.0])
    np.testing.assert_array_equal(samples.costs[16:, 0].numpy(), is_step2.astype(np.float32))
    np.testing.assert_array_equal(samples.next_in_edge[16:, 0].numpy(), is_step2.astype(np.float32))
    # Plain SB3-style sampling still works (no edge rows).
    assert buffer.sample(5).observations.shape == (5, 1)


def test_missing_cost_is_a_clear_error():
    buffer = make_buffer()
    with pytest.raises(MissingCostError, match=r"environment 'Toy'.*info\['cost'\]"):
        buffer.add(np.zeros((1, 1)), np.zeros((1, 1)), np.zeros((1, 1)), np.zeros(1), np.array([False]), [{}])
    assert buffer.pos == 0  # nothing half-written


def test_unsupported_configurations():
    with pytest.raises(ValueError, match="optimize_memory_usage"):
        CostReplayBuffer(8, OBS_SPACE, ACT_SPACE, optimize_memory_usage=True, handle_timeout_termination=False)
    with pytest.raises(ValueError, match="Dict"):
        CostReplayBuffer(8, spaces.Dict({"a": OBS_SPACE}), ACT_SPACE)
    with pytest.raises(ValueError, match="eta"):
        CostReplayBuffer(8, OBS_SPACE, ACT_SPACE, eta=-1.0)


class ToyCostEnv(gym.Env):
    """Episodes of a fixed length; the cost of each step and of reset are random with a known seed."""

    observation_space = OBS_SPACE
    action_space = ACT_SPACE

    def __init__(self, length: int, reset_cost_prob: float = 0.3) -> None:
        self.length = length
        self.reset_cost_prob = reset_cost_prob
        self.t = 0

    def reset(self, *, seed=None, options=None):
        super().reset(seed=seed)
        self.t = 0
        return np.zeros(1, dtype=np.float32), {"cost": float(self.np_random.random() < self.reset_cost_prob)}

    def step(self, action):
        self.t += 1
        cost = float(self.np_random.random() < 0.2) * 2.0
        return np.array([self.t], dtype=np.float32), 0.0, False, self.t >= self.length, {"cost": cost}


def test_edge_set_built_by_learning_matches_the_episodes():
    """Through LSAC's collection loop: reset costs, auto-resets of a 2-env VecEnv with different episode lengths."""
    from stable_baselines3.common.callbacks import BaseCallback
    from stable_baselines3.common.vec_env import DummyVecEnv

    from sb3_lyapunov import LSAC
    from sb3_lyapunov.common.edge import episode_edge_mask

    vec_env = DummyVecEnv([lambda: ToyCostEnv(5), lambda: ToyCostEnv(7)])
    vec_env.seed(3)

    class Record(BaseCallback):
        def __init__(self):
            super().__init__()
            self.steps = []

        def _on_step(self):
            self.steps.append(([info["cost"] for info in self.locals["infos"]], self.locals["dones"].copy()))
            return True

    recorder = Record()
    # learning_starts beyond the run: only the collection loop runs.
    model = LSAC("MlpPolicy", vec_env, buffer_size=1000, learning_starts=10_000, policy_kwargs={"net_arch": [8]}, seed=0)
    reset_flags = [[info.get("cost", 0.0) > 0 for info in vec_env.reset_infos]]
    original_step = vec_env.step_wait

    def step_wait():
        result = original_step()
        reset_flags.append([info["cost"] > 0 for info in vec_env.reset_infos])
        return result

    vec_env.step_wait = step_wait  # type: ignore[method-assign]
    model.learn(60, callback=recorder)
    buffer = model.replay_buffer
    for env_idx in range(2):
        costs = np.array([step[0][env_idx] for step in recorder.steps])
        dones = np.array([step[1][env_idx] for step in recorder.steps])
        ends = np.flatnonzero(dones)
        expected_members, expected_in_edge = [], []
        start = 0
        for end in ends:
            flags = costs[start : end + 1] > 0
            first_in_edge = reset_flags[start][env_idx]
            mask = episode_edge_mask(np.concatenate([[first_in_edge], flags[:-1]]), flags)
            expected_members += list(np.arange(start, end + 1)[mask])
            start = end + 1
        assert len(ends) >= 4 and len(expected_members) > 0  # the run did exercise several episode ends
        positions, envs = buffer.edge_indices()
        assert sorted(positions[envs == env_idx].tolist()) == expected_members
        # in_edge: the previous step's next_in_edge inside an episode, reset's cost at an episode start.
        next_flags = costs > 0
        starts = {0, *(ends + 1).tolist()}
        for t in range(len(costs)):
            expected_in_edge.append(float(next_flags[t - 1]) if t not in starts else None)
        for t, value in enumerate(expected_in_edge):
            if value is not None:
                assert buffer.in_edge[t, env_idx] == value
        # Episode starts after an auto-reset take the reset info of that reset.
        for end in ends:
            if end + 1 < len(costs):
                assert buffer.in_edge[end + 1, env_idx] == float(reset_flags[end + 1][env_idx])


def test_every_episode_start_takes_its_reset_cost_first_one_included():
    from sb3_lyapunov import LSAC

    model = LSAC(
        "MlpPolicy",
        ToyCostEnv(4, reset_cost_prob=1.0),
        buffer_size=100,
        batch_size=32,
        learning_starts=1000,
        policy_kwargs={"net_arch": [8]},
    )
    model.learn(12)
    np.testing.assert_array_equal(model.replay_buffer.in_edge[[0, 4, 8], 0], [1.0, 1.0, 1.0])
    model = LSAC(
        "MlpPolicy",
        ToyCostEnv(4, reset_cost_prob=0.0),
        buffer_size=100,
        batch_size=32,
        learning_starts=1000,
        policy_kwargs={"net_arch": [8]},
    )
    model.learn(12)
    np.testing.assert_array_equal(model.replay_buffer.in_edge[[0, 4, 8], 0], [0.0, 0.0, 0.0])
