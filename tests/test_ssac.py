"""SSAC: cost-critic target, multiplier sign, errors, the cost critic's fit (save/load: tests/test_run.py)."""

from __future__ import annotations

import gymnasium as gym
import numpy as np
import pytest
import torch as th
from stable_baselines3.common.buffers import ReplayBuffer
from stable_baselines3.common.logger import configure

import sb3_lyapunov
from sb3_lyapunov import SSAC
from sb3_lyapunov.common.cost import CostInfoWrapper, MissingCostError

SMALL = {"net_arch": [16, 16]}


def pendulum(threshold: float = 0.0) -> gym.Env:
    env = gym.make("Pendulum-v1", max_episode_steps=50)
    return CostInfoWrapper(env, cost_fn=lambda obs, action, info: max(abs(float(obs[2])) - threshold, 0.0))


def small_ssac(env: gym.Env | None = None, **kwargs) -> SSAC:
    params = {"learning_starts": 50, "batch_size": 32, "policy_kwargs": SMALL, "seed": 0, "buffer_size": 5000}
    params.update(kwargs)
    return SSAC("MlpPolicy", env if env is not None else pendulum(), **params)


def constant_critic(critic: th.nn.Module, value: float) -> None:
    """Make a single ContinuousCritic output ``value`` everywhere."""
    with th.no_grad():
        for param in critic.parameters():
            param.zero_()
        critic.q_networks[0][-1].bias.fill_(value)


def test_cost_target_by_hand():
    model = small_ssac(cost_gamma=0.5)
    constant_critic(model.cost_critic_target, 4.0)
    costs = th.tensor([[1.0], [0.0], [2.0]])
    dones = th.tensor([[0.0], [0.0], [1.0]])
    target = model.cost_targets(costs, dones, th.randn(3, 3), th.zeros(3, 1))
    # c + 0.5 (1 - done) Q'_c: 1 + 2, 0 + 2, 2 (terminal)
    np.testing.assert_allclose(target.numpy().ravel(), [3.0, 2.0, 2.0])


def test_cost_value_shape_and_average():
    model = small_ssac()
    constant_critic(model.cost_critic, 0.7)
    obs = np.random.default_rng(0).normal(size=(5, 3)).astype(np.float32)
    values = model.cost_value(obs, n_action_samples=3)
    assert values.shape == (5,)
    np.testing.assert_allclose(values, 0.7, rtol=1e-6)


def fill(model: SSAC, steps: int = 200) -> None:
    model.learning_starts = 10**9
    model.learn(steps)
    model.learning_starts = 0


@pytest.mark.parametrize("cost_limit", [0.0, 1e6])
def test_linear_lambda_moves_with_the_sign_of_the_constraint(cost_limit):
    model = small_ssac(cost_limit=cost_limit, lambda_learning_rate=0.01, lambda_parameterization="linear")
    model.set_logger(configure(None, []))
    fill(model)
    constant_critic(model.cost_critic, 0.3)  # E Q_c(s, pi(s)) = 0.3 before the critic's update moves it slightly
    before = model.lagrange.value.item()
    model.train(gradient_steps=1, batch_size=32)
    cost_value = model.logger.name_to_value["train/cost_value"]
    after = model.lagrange.value.item()
    assert after == pytest.approx(max(before + 0.01 * (cost_value - cost_limit), 0.0), rel=1e-5)
    assert (after > before) == (cost_limit == 0.0)
    assert model.logger.name_to_value["train/lambda"] == pytest.approx(after)
    assert "train/cost_critic_loss" in model.logger.name_to_value


@pytest.mark.parametrize("cost_limit", [0.0, 1e6])
def test_log_lambda_moves_by_a_factor_with_the_sign_of_the_constraint(cost_limit):
    model = small_ssac(cost_limit=cost_limit, lambda_learning_rate=0.01, lambda_parameterization="log")
    model.set_logger(configure(None, []))
    fill(model)
    constant_critic(model.cost_critic, 0.3)
    before = model.lagrange.value.item()
    model.train(gradient_steps=1, batch_size=32)
    sign = 1.0 if cost_limit == 0.0 else -1.0  # the constraint value is 0.3 - cost_limit
    assert model.lagrange.value.item() == pytest.approx(before * np.exp(sign * 0.01), rel=1e-5)


def test_linear_lambda_falls_to_zero_and_stops_when_constraint_is_satisfied():
    model = small_ssac(cost_limit=1e6, lambda_learning_rate=1e-3, lambda_parameterization="linear")
    model.set_logger(configure(None, []))
    fill(model)
    model.train(gradient_steps=3, batch_size=32)
    assert model.lagrange.value.item() == 0.0


@pytest.mark.parametrize(
    "kwargs, error, match",
    [
        ({"cost_limit": -1.0}, ValueError, "cost_limit"),
        ({"cost_gamma": 1.0}, ValueError, "cost_gamma"),
        ({"cost_gamma": -0.1}, ValueError, "cost_gamma"),
        ({"lambda_max": -1.0}, ValueError, "lambda_max"),
        ({"n_steps": 2}, ValueError, "n_steps"),
        ({"optimize_memory_usage": True}, ValueError, "optimize_memory_usage"),
        ({"replay_buffer_class": ReplayBuffer}, TypeError, "CostReplayBuffer"),
    ],
)
def test_bad_configuration_is_a_clear_error(kwargs, error, match):
    with pytest.raises(error, match=match):
        small_ssac(**kwargs)


def test_missing_cost_names_the_env():
    model = SSAC("MlpPolicy", gym.make("Pendulum-v1"), learning_starts=10, policy_kwargs=SMALL)
    with pytest.raises(MissingCostError, match="Pendulum-v1"):
        model.learn(20)


def test_short_learn_on_cartpole_safe():
    # cost_gamma = 0: the cost critic regresses the step cost itself, which makes its progress measurable.
    model = SSAC(
        "MlpPolicy",
        "CartPoleSafe-v0",
        batch_size=64,
        buffer_size=2000,
        learning_rate=1e-3,
        cost_gamma=0.0,
        policy_kwargs=SMALL,
        seed=0,
    )
    model.set_logger(configure(None, []))
    fill(model, 300)
    buffer = model.replay_buffer
    obs, actions = th.as_tensor(buffer.observations[:300, 0]), th.as_tensor(buffer.actions[:300, 0])
    costs = th.as_tensor(buffer.costs[:300])
    assert (costs > 0).any()

    def cost_error() -> float:
        with th.no_grad():
            return th.nn.functional.mse_loss(model.cost_critic(obs, actions)[0], costs).item()

    error_before, lambda_before = cost_error(), model.lagrange.value.item()
    initial = {name: param.detach().clone() for name, param in model.policy.named_parameters()}
    model.learn(300, reset_num_timesteps=False)
    assert model.num_timesteps == 600 and model._n_updates == 300
    assert cost_error() < 0.1 * error_before, "the cost critic fits the costs"
    moved = {name.split(".")[0] for name, param in model.policy.named_parameters() if not th.equal(param, initial[name])}
    assert moved == {"actor", "critic", "critic_target", "cost_critic", "cost_critic_target"}
    # Q_c(s, pi(s)) stays far below cost_limit = 0.5 on these small costs: lambda falls.
    assert model.logger.name_to_value["train/cost_value"] < model.cost_limit
    assert model.lagrange.value.item() < lambda_before


def test_exported_at_package_level():
    assert sb3_lyapunov.SSAC is SSAC
    assert "SSAC" in sb3_lyapunov.__all__


@pytest.mark.parametrize("cost_limit", [0.0, 1e6])
def test_a_multiplier_started_at_its_bound_with_a_tiny_learning_rate_stays_there(cost_limit):
    # the experiments' fixed-penalty control (investigate-ssac-fixed-lambda-*): lambda_init = lambda_max = 80 and a
    # learning rate of 1e-12 hold lambda at 80 whether the constraint is broken (cost_limit 0: clamped at the bound)
    # or satisfied (cost_limit 1e6: it would fall, by a factor exp(-1e-12) per step).
    model = small_ssac(cost_limit=cost_limit, lambda_init=80.0, lambda_learning_rate=1e-12)
    model.set_logger(configure(None, []))
    fill(model)
    constant_critic(model.cost_critic, 0.3)
    model.train(gradient_steps=20, batch_size=32)
    assert model.lagrange.value.item() == pytest.approx(80.0, rel=1e-9)
    assert model.logger.name_to_value["train/lambda"] == pytest.approx(80.0, rel=1e-9)
