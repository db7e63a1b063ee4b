"""CPO: the episode-cost constraint by hand, defaults, validation, update signs, the logged step on every env."""

import copy

import gymnasium as gym
import numpy as np
import pytest
import torch as th
from stable_baselines3.common.callbacks import BaseCallback
from stable_baselines3.common.distributions import kl_divergence
from torch import nn

from sb3_lyapunov import CPO
from sb3_lyapunov.common.cost import CostInfoWrapper
from sb3_lyapunov.common.safe_trust_region import SafeTrustRegionAlgorithm
from sb3_lyapunov.common.trust_region import DualCase
from sb3_lyapunov.cpo.policies import CPOPolicy


def pendulum():
    return CostInfoWrapper(gym.make("Pendulum-v1"), cost_fn=lambda obs, action, info: max(abs(float(obs[2])) - 1.0, 0.0))


def small(env, **kwargs):
    kwargs = {"n_steps": 200, "batch_size": 100, "n_critic_updates": 2, "seed": 0, "device": "cpu", **kwargs}
    return CPO("MlpPolicy", env, **kwargs)


def test_shares_the_trust_region_core_and_has_a_cost_value_network():
    model = CPO("MlpPolicy", pendulum(), device="cpu")
    assert isinstance(model, SafeTrustRegionAlgorithm)
    assert isinstance(model.policy, CPOPolicy)
    layers = [m for m in model.policy.safety_critic.modules() if isinstance(m, nn.Linear)]
    assert [layer.out_features for layer in layers] == [256, 128, 1]
    assert model.policy.safety_output == "linear"
    assert model.cost_limit == 10.0 and model.cost_gamma == 0.99 and model.target_kl == 0.01


def test_constraint_by_hand():
    model = small(pendulum(), cost_limit=10.0)
    model._rollout_episode_costs, model._rollout_episode_lengths = [12.0, 8.0, 16.0], [10, 10, 10]
    cost_advantages = th.tensor([1.0, 2.0])
    samples = type("Samples", (), {"cost_advantages": cost_advantages})()
    constraint = model._constraint(samples)  # type: ignore[arg-type]
    ratio = th.tensor([1.1, 0.9], requires_grad=True)
    value = constraint.value_fn(ratio)
    # h = (J_C - d) / T = (12 - 10) / 10 = 0.2;  + mean[(rho - 1) A_c] = (0.1 * 1 - 0.1 * 2) / 2 = -0.05
    assert value.item() == pytest.approx(0.15)
    assert constraint.value_fn(th.ones(2)).item() == pytest.approx(0.2)
    (grad,) = th.autograd.grad(value, ratio)
    assert th.allclose(grad, cost_advantages / 2)
    assert constraint.info["episode_cost_estimate"] == pytest.approx(12.0)


def test_running_episodes_stand_in_when_none_ended():
    model = small(pendulum())
    model._rollout_episode_costs, model._rollout_episode_lengths = [], []
    model._episode_cost_acc, model._episode_len_acc = np.array([3.0, 5.0]), np.array([40, 60])
    assert model.episode_cost_estimate() == (4.0, 50.0)


def test_cost_value_network_is_used_at_every_step():
    model = small(pendulum())
    model.learn(200)
    assert np.abs(model.rollout_buffer.cost_values).max() > 0
    logs = model.logger.name_to_value
    assert "train/cost_value_loss" in logs and np.isfinite(logs["train/cost_value_loss"])
    assert logs["train/episode_length_estimate"] == 200  # Pendulum's episodes: 200 steps


def test_violated_limit_takes_a_restoring_step():
    model = small(pendulum(), cost_limit=0.0, n_steps=400)
    model.learn(400)
    logs = model.logger.name_to_value
    assert logs["train/constraint_value"] > 0
    assert logs["train/dual_case"] in (DualCase.RECOVERY, DualCase.PARTLY_FEASIBLE_INFEASIBLE_START)
    assert logs["train/line_search_success"] == 1.0
    assert logs["train/constraint_value_after"] < logs["train/constraint_value"]


def test_loose_limit_is_a_feasible_step():
    model = small(pendulum(), cost_limit=1e6)
    model.learn(200)
    assert model.logger.name_to_value["train/dual_case"] == DualCase.TRUST_REGION_FEASIBLE


@pytest.mark.parametrize(
    ("kwargs", "match"),
    [
        ({"cost_limit": -1.0}, "cost_limit"),
        ({"cost_limit": float("nan")}, "cost_limit"),
        ({"cost_gamma": 1.5}, "cost_gamma"),
        ({"cost_gae_lambda": 2.0}, "cost_gae_lambda"),
        ({"cost_value_learning_rate": 0.0}, "CPO: cost_value_learning_rate must be"),
    ],
)
def test_bad_hyperparameters_are_clear_errors(kwargs, match):
    with pytest.raises(ValueError, match=match):
        small(pendulum(), **kwargs)


@pytest.mark.parametrize(
    "env_id", ["CartPoleSafe-v0", "PointCircle-v0", "HalfCheetahSafe-v0", "AntSafe-v0", "QuadrotorSafe-v0"]
)
def test_logged_kl_is_the_policy_move_and_the_critics_are_fitted(env_id):
    model = small(gym.make(env_id), n_steps=128, batch_size=64, n_critic_updates=1)
    callback = PolicyBeforeUpdate()
    model.learn(256, callback=callback)
    logs = model.logger.name_to_value
    assert logs["train/n_updates"] == 2
    assert all(np.isfinite(logs[key]) for key in ("train/value_loss", "train/cost_value_loss", "train/constraint_value"))
    # The last update's accepted step is inside the trust region, and the logged KL is the policy's real move.
    assert logs["train/line_search_success"] == 1.0
    assert 0.0 < logs["train/kl"] <= model.target_kl
    before = copy.deepcopy(model.policy)
    before.load_state_dict(callback.state)
    obs = th.as_tensor(model.rollout_buffer.observations)  # the last rollout (flattened by the update)
    with th.no_grad():
        kl = kl_divergence(model.policy.get_distribution(obs), before.get_distribution(obs)).mean().item()
    assert kl == pytest.approx(logs["train/kl"], rel=1e-4)
    for network in ("value_net", "safety_critic"):  # the critics were fitted
        moved = [
            not th.equal(a, b)
            for a, b in zip(getattr(model.policy, network).parameters(), getattr(before, network).parameters(), strict=True)
        ]
        assert any(moved), network


class PolicyBeforeUpdate(BaseCallback):
    """Keeps a copy of the policy's state at the end of each rollout (before its update)."""

    def _on_step(self) -> bool:
        return True

    def _on_rollout_end(self) -> None:
        self.state = copy.deepcopy(self.model.policy.state_dict())
