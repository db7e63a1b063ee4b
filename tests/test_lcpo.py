"""LCPO: networks, defaults, validation, the constraint by hand, update signs, save/load, short learning runs."""

import gymnasium as gym
import numpy as np
import pytest
import torch as th
from stable_baselines3.common.logger import configure
from torch import nn

import sb3_lyapunov
from sb3_lyapunov import LCPO
from sb3_lyapunov.common.cost import CostInfoWrapper
from sb3_lyapunov.common.rollout_buffers import CostRolloutBufferSamples
from sb3_lyapunov.common.trust_region import DualCase
from sb3_lyapunov.envs import SAFE_ENVS
from sb3_lyapunov.lcpo.policies import LCPOPolicy


def pendulum():
    """Pendulum with a cost on the angular velocity (costly from the first steps)."""
    return CostInfoWrapper(gym.make("Pendulum-v1"), cost_fn=lambda obs, action, info: max(abs(float(obs[2])) - 1.0, 0.0))


def small(env, **kwargs):
    kwargs = {"n_steps": 128, "batch_size": 64, "n_critic_updates": 2, "seed": 0, "device": "cpu", **kwargs}
    return LCPO("MlpPolicy", env, **kwargs)


def _linear_layers(module):
    return [m for m in module.modules() if isinstance(m, nn.Linear)]


def test_networks_and_defaults_follow_the_paper():
    model = LCPO("MlpPolicy", pendulum(), device="cpu")
    policy = model.policy
    assert isinstance(policy, LCPOPolicy)
    assert [layer.out_features for layer in _linear_layers(policy.mlp_extractor.policy_net)] == [64, 32]
    assert all(isinstance(m, nn.Tanh) for m in policy.mlp_extractor.policy_net if not isinstance(m, nn.Linear))
    assert [layer.out_features for layer in _linear_layers(policy.mlp_extractor.value_net)] == [256, 128]
    assert all(isinstance(m, nn.ReLU) for m in policy.mlp_extractor.value_net if not isinstance(m, nn.Linear))
    assert [layer.out_features for layer in _linear_layers(policy.safety_critic)] == [256, 256, 1]
    # Table 2
    assert model.target_kl == 0.01 and model.alpha3 == 0.2 and model.gamma == 0.99 and model.safety_gamma == 0.5
    assert model.lyapunov_candidate == "cost" and model.eta == 0.0 and model.n_steps == 10_000
    assert model.lr_schedule(1.0) == 1e-4 and model.safety_critic_lr_schedule(1.0) == 1e-4
    # the two optimizers never share parameters
    value_ids = {id(p) for group in policy.optimizer.param_groups for p in group["params"]}
    lyap_ids = {id(p) for group in policy.safety_critic_optimizer.param_groups for p in group["params"]}
    assert value_ids.isdisjoint(lyap_ids) and lyap_ids == {id(p) for p in policy.safety_critic.parameters()}


def test_lyapunov_value_is_non_negative_with_shape_n():
    model = small(pendulum())
    obs = np.random.default_rng(0).normal(size=(5, 3)) * 10
    values = model.lyapunov_value(obs)
    assert values.shape == (5,) and (values >= 0).all()
    with pytest.raises(ValueError, match=r"shape \(n, 3\)"):
        model.lyapunov_value(np.zeros(3))
    with pytest.raises(ValueError, match="NaN"):
        model.lyapunov_value(np.full((2, 3), np.nan))


@pytest.mark.parametrize("output", ["relu", "softplus", "square"])
def test_every_non_negative_output_is_non_negative(output):
    model = small(pendulum(), policy_kwargs={"safety_output": output})
    critic = model.policy.safety_critic
    layers = list(critic.net)
    last_linear = max(i for i, layer in enumerate(layers) if isinstance(layer, nn.Linear))
    generator = th.Generator().manual_seed(0)
    with th.no_grad():  # a perturbed network whose last linear layer is negative on most inputs
        for param in critic.parameters():
            param.add_(3.0 * th.randn(param.shape, generator=generator))
        layers[last_linear].bias.sub_(5.0)
    obs = (np.random.default_rng(1).normal(size=(50, 3)) * 5).astype(np.float32)
    with th.no_grad():
        unconstrained = critic.net[: last_linear + 1](th.as_tensor(obs))
    assert (unconstrained < 0).any(), "the inputs must make an unconstrained output negative"
    values = model.lyapunov_value(obs)
    assert (values >= 0).all() and (values > 0).any()


@pytest.mark.parametrize(
    ("kwargs", "match"),
    [
        ({"alpha3": 0.0}, "alpha3"),
        ({"lyapunov_candidate": "norm"}, "lyapunov_candidate"),
        ({"safety_gamma": 1.0}, "safety_gamma"),
        ({"target_kl": 0.0}, "target_kl"),
        ({"cg_max_steps": 0}, "cg_max_steps"),
        ({"cg_damping": -1.0}, "cg_damping"),
        ({"line_search_shrinking_factor": 1.0}, "line_search_shrinking_factor"),
        ({"line_search_max_iter": 0}, "line_search_max_iter"),
        ({"batch_size": 0}, "batch_size"),
        ({"n_steps": 1}, "n_steps \\* n_envs"),
        ({"gamma": 1.5}, "gamma"),
        ({"gae_lambda": -0.1}, "gae_lambda"),
        ({"learning_rate": -1e-4}, "learning_rate"),
        ({"lyapunov_learning_rate": 0.0}, "LCPO: lyapunov_learning_rate must be"),
        ({"eta": -1.0}, "eta"),
        ({"policy_kwargs": {"safety_output": "linear"}}, "non-negative"),
    ],
)
def test_bad_hyperparameters_are_clear_errors(kwargs, match):
    with pytest.raises(ValueError, match=match):
        small(pendulum(), **kwargs)


def test_discrete_actions_are_refused():
    env = CostInfoWrapper(gym.make("CartPole-v1"), cost_fn=lambda obs, action, info: 0.0)
    with pytest.raises(AssertionError, match="Box"):
        small(env)


def test_constraint_by_hand():
    model = small(pendulum(), alpha3=0.5)
    # L(s) = s_0^2 instead of the network
    model.policy.predict_safety_critic = lambda obs: obs[:, 0] ** 2  # type: ignore[method-assign]
    t = th.tensor
    obs = t([[1.0, 0, 0], [2.0, 0, 0], [3.0, 0, 0], [4.0, 0, 0]])
    next_obs = t([[2.0, 0, 0], [3.0, 0, 0], [0.5, 0, 0], [1.0, 0, 0]])
    zeros = th.zeros(4)
    samples = CostRolloutBufferSamples(
        observations=obs, actions=zeros[:, None], old_values=zeros, old_log_prob=zeros, advantages=zeros, returns=zeros,
        next_observations=next_obs,
        costs=t([0.4, 0.2, 0.0, 9.0]),
        in_edge=t([1.0, 1.0, 0.0, 1.0]),
        next_in_edge=t([1.0, 0.0, 0.0, 1.0]),
        edge_mask=t([1.0, 1.0, 1.0, 0.0]),  # the last transition is not in D_Delta
        cost_values=zeros, cost_advantages=zeros, cost_returns=zeros,
    )  # fmt: skip
    constraint = model._constraint(samples)
    assert constraint.info["edge_set_size"] == 3
    ratio = t([1.5, 1.0, 2.0, 7.0], requires_grad=True)
    value = constraint.value_fn(ratio)
    # mean over D_Delta of rho L(s') e' - (L(s) - alpha3 c) e:
    #   (1.5 * 4 * 1 - (1 - 0.2) * 1) + (1.0 * 9 * 0 - (4 - 0.1) * 1) + (2 * 0.25 * 0 - (9 - 0) * 0)  = 5.2 - 3.9 + 0
    assert value.item() == pytest.approx((5.2 - 3.9) / 3)
    (grad,) = th.autograd.grad(value, ratio)
    assert th.allclose(grad, t([4.0 / 3, 0.0, 0.0, 0.0]))  # only through rho L(s') e'


def test_empty_edge_set_is_a_trpo_step():
    # no state of this rollout is ever costly: D_Delta is empty, h = 0, g_L = 0
    env = CostInfoWrapper(gym.make("Pendulum-v1"), cost_fn=lambda obs, action, info: 0.0)
    model = small(env)
    model.learn(128)
    logs = model.logger.name_to_value
    assert logs["train/edge_set_size"] == 0
    assert logs["train/dual_case"] == int(DualCase.ZERO_CONSTRAINT_GRADIENT)
    assert logs["train/constraint_value"] == 0.0


def _objective_and_constraint_change(model):
    logs = model.logger.name_to_value
    return logs["train/dual_case"], logs["train/constraint_value"], logs["train/constraint_value_after"], logs


def test_violated_constraint_is_decreased_by_the_update():
    # alpha3 large: the decrease condition is violated (h > 0), the update must take a recovery-type step
    model = small(pendulum(), alpha3=50.0, n_steps=256, n_critic_updates=5)
    model.learn(256)
    case, before, after, logs = _objective_and_constraint_change(model)
    assert before > 0
    assert case in (DualCase.RECOVERY, DualCase.PARTLY_FEASIBLE_INFEASIBLE_START)
    assert logs["train/line_search_success"] == 1.0
    assert after < before
    assert 0 < logs["train/kl"] <= model.target_kl


def test_policy_improves_its_surrogate_when_feasible():
    env = CostInfoWrapper(gym.make("Pendulum-v1"), cost_fn=lambda obs, action, info: 0.0)
    model = small(env, n_steps=256)
    params_before = th.nn.utils.parameters_to_vector(model.policy.actor_parameters()).detach().clone()
    model.learn(256)
    logs = model.logger.name_to_value
    params_after = th.nn.utils.parameters_to_vector(model.policy.actor_parameters()).detach()
    assert logs["train/line_search_success"] == 1.0
    assert logs["train/policy_objective"] > 0  # normalised advantages: the surrogate at theta_k is ~0
    assert 0 < logs["train/kl"] <= model.target_kl
    assert not th.equal(params_before, params_after)


def test_logs_contain_the_cost_and_trust_region_keys(tmp_path):
    model = small(pendulum())
    model.set_logger(configure(str(tmp_path), ["csv"]))
    model.learn(256)
    header = (tmp_path / "progress.csv").read_text().splitlines()[0].split(",")
    for key in (
        "rollout/ep_cost_mean",
        "rollout/ep_violations_mean",
        "train/dual_case",
        "train/kl",
        "train/constraint_value",
        "train/line_search_steps",
        "train/value_loss",
        "train/lyapunov_loss",
    ):
        assert key in header, key


def test_save_load_round_trip(tmp_path):
    model = small(pendulum(), policy_kwargs={"safety_output": "relu"})
    model.learn(256)
    obs = np.random.default_rng(0).normal(size=(8, 3)).astype(np.float32)
    actions, _ = model.predict(obs, deterministic=True)
    path = tmp_path / "lcpo.zip"
    model.save(path)
    loaded = LCPO.load(path, env=pendulum(), device="cpu")
    assert loaded.policy.safety_output == "relu" and loaded.alpha3 == model.alpha3
    assert np.allclose(loaded.predict(obs, deterministic=True)[0], actions)
    assert np.allclose(loaded.lyapunov_value(obs), model.lyapunov_value(obs))
    for name in ("optimizer", "safety_critic_optimizer"):
        saved, restored = getattr(model.policy, name).state_dict(), getattr(loaded.policy, name).state_dict()
        assert saved["param_groups"][0]["lr"] == restored["param_groups"][0]["lr"]
        assert len(saved["state"]) > 0 and saved["state"].keys() == restored["state"].keys()
        for key, state in saved["state"].items():
            assert th.equal(state["exp_avg"], restored["state"][key]["exp_avg"])
    loaded.learn(128)  # training goes on after loading


@pytest.mark.parametrize("env_id", list(SAFE_ENVS))
def test_short_learn_on_every_safe_env(env_id):
    assert sb3_lyapunov.LCPO is LCPO
    model = small(gym.make(env_id), n_critic_updates=1)
    model.learn(256)
    logs = model.logger.name_to_value
    assert logs["train/n_updates"] == 2
    assert int(logs["train/dual_case"]) in {int(c) for c in DualCase}
    assert np.isfinite(logs["train/lyapunov_loss"])


def test_several_environments_and_continued_learning():
    from stable_baselines3.common.env_util import make_vec_env

    model = small(make_vec_env(pendulum, n_envs=2, seed=0), n_steps=32, batch_size=32)
    model.learn(128)
    assert model.rollout_buffer.costs.size == 64  # 32 steps x 2 envs
    assert model.logger.name_to_value["train/n_updates"] == 2
    assert model._last_in_edge is not None and model._last_in_edge.shape == (2,)
    model.learn(64, reset_num_timesteps=False)  # continues without resetting the environments
    assert model.num_timesteps == 192 and model.logger.name_to_value["train/n_updates"] == 3


@pytest.mark.parametrize("algo", ["LCPO", "CPO"])
def test_fused_update_gives_the_same_parameters_as_the_plain_path(algo):
    """foreach Adam for the critics (the default) is bit-identical to SB3's for-loop Adam over whole updates."""
    cls = getattr(sb3_lyapunov, algo)
    states, foreach = [], []
    for fused_update in (False, True):  # built and trained one after the other: the same global RNG stream
        model = cls("MlpPolicy", pendulum(), n_steps=128, batch_size=32, n_critic_updates=3, seed=0, fused_update=fused_update)
        model.learn(384)
        logs = model.logger.name_to_value
        assert (
            logs["train/n_updates"] == 3
            and np.isfinite(logs["train/value_loss"])
            and np.isfinite(logs["train/lyapunov_loss" if algo == "LCPO" else "train/cost_value_loss"])
        )
        states.append(model.policy.state_dict())
        optimizers = (model.policy.optimizer, model.policy.safety_critic_optimizer)
        foreach.append({group["foreach"] for optimizer in optimizers for group in optimizer.param_groups})
    assert foreach == [{None}, {True}]  # None: torch's default, the for-loop Adam on CPU
    plain, fast = states
    initial = cls("MlpPolicy", pendulum(), seed=0).policy.state_dict()
    for key, value in plain.items():
        assert th.equal(fast[key], value), key
    assert any(not th.equal(initial[key], value) for key in plain if key.startswith("safety_critic")), "the critics moved"


def test_fused_update_leaves_a_chosen_optimizer_implementation_alone():
    model = small(pendulum(), policy_kwargs={"optimizer_kwargs": {"foreach": False}})
    assert model.policy.optimizer_kwargs == {"foreach": False}
    assert all(group["foreach"] is False for group in model.policy.safety_critic_optimizer.param_groups)
