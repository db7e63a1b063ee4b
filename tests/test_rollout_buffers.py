"""The cost rollout buffer: cost GAE by hand, the edge set of a two-env rollout, and what collect_rollouts stores."""

import gymnasium as gym
import numpy as np
import pytest
import torch as th
from gymnasium import spaces
from gymnasium.wrappers import TimeLimit

from sb3_lyapunov.common.cost import MissingCostError
from sb3_lyapunov.common.rollout_buffers import (
    CostRolloutBuffer,
    generalized_advantage_estimate,
    rollout_edge_mask,
    rollout_segments,
)
from sb3_lyapunov.lcpo import LCPO

OBS = spaces.Box(-10.0, 10.0, (1,), dtype=np.float32)
ACT = spaces.Box(-1.0, 1.0, (1,), dtype=np.float32)


def _fill(buffer, costs, cost_values, starts, bootstraps=None, next_in_edge=None, in_edge=None):
    n_steps, n_envs = np.shape(costs)
    for t in range(n_steps):
        buffer.add(
            np.full((n_envs, 1), t, dtype=np.float32),
            np.zeros((n_envs, 1), dtype=np.float32),
            np.zeros(n_envs, dtype=np.float32),
            np.asarray(starts[t], dtype=np.float32),
            th.zeros(n_envs),
            th.zeros(n_envs),
            next_obs=np.full((n_envs, 1), t + 1, dtype=np.float32),
            cost=np.asarray(costs[t]),
            in_edge=np.zeros(n_envs) if in_edge is None else np.asarray(in_edge[t]),
            next_in_edge=np.zeros(n_envs) if next_in_edge is None else np.asarray(next_in_edge[t]),
            cost_value=th.as_tensor(np.asarray(cost_values[t], dtype=np.float32)),
            cost_bootstrap=None if bootstraps is None else np.asarray(bootstraps[t]),
        )


def test_cost_gae_by_hand():
    buffer = CostRolloutBuffer(3, OBS, ACT, device="cpu", cost_gamma=0.5, cost_gae_lambda=0.5)
    _fill(buffer, [[1.0], [0.0], [2.0]], [[0.5], [0.2], [0.1]], [[1], [0], [0]])
    buffer.compute_cost_returns_and_advantage(np.array([0.3]), dones=np.array([False]))
    # delta_2 = 2 + 0.5 * 0.3 - 0.1 = 2.05;   A_2 = 2.05
    # delta_1 = 0 + 0.5 * 0.1 - 0.2 = -0.15;  A_1 = -0.15 + 0.25 * 2.05 = 0.3625
    # delta_0 = 1 + 0.5 * 0.2 - 0.5 = 0.6;    A_0 = 0.6 + 0.25 * 0.3625 = 0.690625
    assert np.allclose(buffer.cost_advantages[:, 0], [0.690625, 0.3625, 2.05])
    assert np.allclose(buffer.cost_returns[:, 0], [1.190625, 0.5625, 2.15])


def test_cost_gae_stops_at_episode_ends_and_uses_the_truncation_bootstrap():
    buffer = CostRolloutBuffer(3, OBS, ACT, device="cpu", cost_gamma=0.5, cost_gae_lambda=0.5)
    # the episode ends (truncated) after step 1, with critic(s_T) = 0.4: bootstrap 0.5 * 0.4 = 0.2
    _fill(buffer, [[1.0], [0.0], [2.0]], [[0.5], [0.2], [0.1]], [[1], [0], [1]], bootstraps=[[0.0], [0.2], [0.0]])
    buffer.compute_cost_returns_and_advantage(np.array([0.3]), dones=np.array([False]))
    # A_2 = 2.05 as before; delta_1 = 0 + 0.2 - 0.2 = 0 (no bootstrap from step 2), A_1 = 0
    # delta_0 = 0.6, A_0 = 0.6 + 0.25 * 0 = 0.6
    assert np.allclose(buffer.cost_advantages[:, 0], [0.6, 0.0, 2.05])
    assert np.allclose(buffer.costs[:, 0], [1.0, 0.0, 2.0])  # the raw costs stay raw


def test_gae_with_lambda_one_is_the_discounted_cost_to_go():
    costs = np.array([[1.0], [0.0], [2.0]], dtype=np.float32)
    _, returns = generalized_advantage_estimate(
        costs, np.zeros_like(costs), np.zeros_like(costs), np.array([4.0]), np.array([False]), 0.5, 1.0
    )
    assert np.allclose(returns[:, 0], [1 + 0.25 * 2 + 0.125 * 4, 0.5 * 2 + 0.25 * 4, 2 + 0.5 * 4])


def test_edge_mask_of_a_two_env_rollout_by_hand():
    #               env 0: one episode (steps 0-3), then a new one (4-5)  env 1: a carried-over episode (0-1), then 2-5
    next_in_edge = np.array([[0, 0], [1, 0], [0, 0], [0, 1], [1, 0], [0, 0]])
    # e_t = e'_{t-1} inside an episode; at an episode start, reset's flag (env 1's second episode starts in Delta)
    in_edge = np.array([[0, 0], [0, 0], [1, 1], [0, 0], [0, 1], [1, 0]])
    starts = np.array([[1, 0], [0, 0], [0, 1], [0, 0], [1, 0], [0, 0]])
    expected = np.array(
        [
            [1, 0],  # env 0: steps 0..2 (s_2 in Delta, tuple 2 leaves it); env 1: its first segment never reaches it
            [1, 0],
            [1, 1],  # env 1: steps 2..4 of its second episode (starts in Delta, s_4 its last edge state)
            [0, 1],
            [1, 1],  # env 0, second episode: steps 4..5 (s_5 in Delta, reached by step 4)
            [1, 0],
        ],
        dtype=bool,
    )
    assert np.array_equal(rollout_edge_mask(in_edge, next_in_edge, starts), expected)
    buffer = CostRolloutBuffer(6, OBS, ACT, device="cpu", n_envs=2)
    _fill(buffer, np.zeros((6, 2)), np.zeros((6, 2)), starts, next_in_edge=next_in_edge, in_edge=in_edge)
    buffer.compute_cost_returns_and_advantage(np.zeros(2), np.zeros(2, dtype=bool))
    assert np.array_equal(buffer.edge_mask.astype(bool), expected)
    samples = next(buffer.get(batch_size=None))
    # flattened consistently: every sample's next observation is its observation + 1, its mask the right one
    assert th.equal(samples.next_observations, samples.observations + 1)
    assert int(samples.edge_mask.sum()) == int(expected.sum())


def test_edge_mask_rejects_bad_shapes():
    with pytest.raises(ValueError, match="shape"):
        rollout_edge_mask(np.zeros(3), np.zeros(3), np.zeros(3))


def test_buffer_rejects_bad_input():
    buffer = CostRolloutBuffer(2, OBS, ACT, device="cpu")
    with pytest.raises(ValueError, match="cost must have shape"):
        _fill(buffer, [[1.0, 2.0]], [[0.0, 0.0]], [[1, 1]])
    buffer.reset()
    with pytest.raises(ValueError, match="finite and >= 0"):
        _fill(buffer, [[-1.0]], [[0.0]], [[1]])
    buffer.reset()
    with pytest.raises(ValueError, match="fill it"):
        next(buffer.get())
    with pytest.raises(ValueError, match="cost_gamma"):
        CostRolloutBuffer(2, OBS, ACT, cost_gamma=1.5)


class ScriptedCostEnv(gym.Env):
    """Observation = steps since reset; cost of step t = costs[t] whatever the action; reset reports ``reset_cost``."""

    observation_space = OBS
    action_space = ACT

    def __init__(self, costs=(0.0, 1.0, 0.0), reset_cost=0.5, report_cost=True):
        self.costs, self.reset_cost, self.report_cost = costs, reset_cost, report_cost
        self.t = 0

    def reset(self, *, seed=None, options=None):
        super().reset(seed=seed)
        self.t = 0
        return np.zeros(1, dtype=np.float32), {"cost": self.reset_cost}

    def step(self, action):
        cost = self.costs[self.t % len(self.costs)]
        self.t += 1
        info = {"cost": cost} if self.report_cost else {}
        return np.full(1, self.t, dtype=np.float32), 1.0, False, False, info


def _model(env, **kwargs):
    kwargs.setdefault("n_steps", 7)
    return LCPO("MlpPolicy", env, batch_size=7, n_critic_updates=1, seed=0, device="cpu", **kwargs)


def _rollout(model):
    _, callback = model._setup_learn(model.n_steps)
    callback.init_callback(model)
    assert model.collect_rollouts(model.env, callback, model.rollout_buffer, model.n_steps)
    return model.rollout_buffer


def test_collect_rollouts_stores_costs_edge_flags_and_terminal_observations():
    model = _model(
        TimeLimit(ScriptedCostEnv(), max_episode_steps=3),
        eta=0.2,
        constraint_form="paper",
        lyapunov_candidate="value",
        safety_gamma=0.5,
        safety_gae_lambda=1.0,
    )
    buffer = _rollout(model)
    # steps: episode of 3 (truncated), episode of 3 (truncated), then one step of a third episode
    assert np.allclose(buffer.costs[:, 0], [0, 1, 0, 0, 1, 0, 0])
    assert np.allclose(buffer.observations[:, 0, 0], [0, 1, 2, 0, 1, 2, 0])
    assert np.allclose(buffer.next_observations[:, 0, 0], [1, 2, 3, 1, 2, 3, 1])  # terminal observation 3
    assert np.allclose(buffer.next_in_edge[:, 0], [0, 1, 0, 0, 1, 0, 0])
    # e: first step of each episode from reset's cost 0.5 > eta, then the previous step's e'
    assert np.allclose(buffer.in_edge[:, 0], [1, 0, 1, 1, 0, 1, 1])
    # D_Delta: each episode up to its last edge state s_2 (tuple 2 leaves Delta); the third episode started in Delta
    assert np.allclose(buffer.edge_mask[:, 0], [1, 1, 1, 1, 1, 1, 1])
    # truncation bootstrap of the cost: safety_gamma * L(terminal observation), at the truncated steps only
    with th.no_grad():
        l_terminal = model.policy.predict_safety_critic(th.tensor([[3.0]])).item()
        l_last = model.policy.predict_safety_critic(th.tensor([[1.0]])).item()
    assert np.allclose(buffer.cost_bootstraps[:, 0], [0, 0, 0.5 * l_terminal, 0, 0, 0.5 * l_terminal, 0], atol=1e-6)
    # "value" candidate targets: discounted cost-to-go with safety_gamma, bootstrapped at truncations and at the end
    first = 0.5 + 0.125 * l_terminal  # 0 + 0.5 * 1 + 0.25 * (0 + 0.5 * L(s_T))
    expected = [first, 1 + 0.25 * l_terminal, 0.5 * l_terminal, first, 1 + 0.25 * l_terminal, 0.5 * l_terminal, 0.5 * l_last]
    assert np.allclose(buffer.cost_returns[:, 0], expected, atol=1e-5)
    # c(s_t): reset's cost 0.5 on each episode's first step, then the previous step's cost
    assert np.allclose(buffer.state_costs[:, 0], [0.5, 0, 1, 0.5, 0, 1, 0.5])
    assert np.allclose(buffer.terminations[:, 0], 0)  # time-limit truncations are not terminations
    assert np.allclose(buffer.segment_starts[:, 0], [1, 0, 0, 1, 0, 0, 1])
    assert np.allclose(buffer.segment_ends[:, 0], [0, 0, 1, 0, 0, 1, 1])  # the running episode ends at the cut


class TerminatingCostEnv(ScriptedCostEnv):
    """ScriptedCostEnv whose episodes terminate (not truncate) after three steps."""

    def step(self, action):
        obs, reward, _, truncated, info = super().step(action)
        return obs, reward, self.t == 3, truncated, info


def test_terminations_are_stored_and_the_value_candidate_is_a_td_lambda_return():
    model = _model(TerminatingCostEnv(), constraint_form="paper", lyapunov_candidate="value")
    assert (model.safety_gamma, model.safety_gae_lambda) == (0.99, 0.5)  # Table 2's gamma; its "safety discount"
    buffer = _rollout(model)
    assert np.allclose(buffer.terminations[:, 0], [0, 0, 1, 0, 0, 1, 0])
    with th.no_grad():
        values = model.policy.predict_safety_critic(th.as_tensor(buffer.observations[:, 0])).numpy()
        last = model.policy.predict_safety_critic(th.tensor([[1.0]])).numpy()
    assert np.allclose(buffer.cost_values[:, 0], values, atol=1e-6)  # L(s_t) at every step: TD(0.5) needs it
    _, returns = generalized_advantage_estimate(
        buffer.costs, buffer.cost_values, buffer.episode_starts, last, np.array([False]), 0.99, 0.5
    )
    assert np.allclose(buffer.cost_returns, returns, atol=1e-6)
    # the paper form's cost candidate needs no per-step values; LCPO-T's edge-cost GAE takes L at every step
    assert np.allclose(_rollout(_model(TerminatingCostEnv(), constraint_form="paper")).cost_values, 0.0)
    telescoped = _model(TerminatingCostEnv())
    buffer = _rollout(telescoped)
    with th.no_grad():
        values = telescoped.policy.predict_safety_critic(th.as_tensor(buffer.observations[:, 0])).numpy()
    assert np.allclose(buffer.cost_values[:, 0], values, atol=1e-6)


def test_rollout_segments_mark_episode_parts_and_the_cut():
    starts = np.array([[0, 1], [0, 0], [1, 0], [0, 1]], dtype=np.float32)
    first, last = rollout_segments(starts)
    assert first.tolist() == [[1, 1], [0, 0], [1, 0], [0, 1]]  # the rollout's first row starts a segment
    assert last.tolist() == [[0, 0], [1, 0], [0, 1], [1, 1]]  # the rollout's last row ends one
    with pytest.raises(ValueError, match="n_steps, n_envs"):
        rollout_segments(np.zeros(3))


def test_missing_cost_is_a_clear_error_naming_the_environment():
    model = _model(TimeLimit(ScriptedCostEnv(report_cost=False), max_episode_steps=3))
    with pytest.raises(MissingCostError, match=r"ScriptedCostEnv.*info\['cost'\]"):
        model.learn(7)
