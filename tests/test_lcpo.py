"""LCPO: networks, defaults, validation, the constraint by hand, update signs, feasibility, the alpha3 ramp, recovery."""

from types import SimpleNamespace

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
    assert model.target_kl == 0.01 and model.alpha3 == 0.2 and model.gamma == 0.99
    # Table 2's "safety discount" 0.5 read as the authors' safety_gae_lamda; the return's discount is Table 2's gamma
    assert model.safety_gamma == 0.99 and model.safety_gae_lambda == 0.5
    # the default form is LCPO-T (docs/results.md, (b)); the paper's Algorithm 2 is constraint_form="paper"
    assert model.constraint_form == "telescoped" and (model.edge_budget, model.absorbing_gamma) == (1.0, 0.99)
    assert (model.edge_gamma, model.edge_gae_lambda, model.excess_contraction) == (0.99, 0.95, None)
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


@pytest.mark.parametrize("output", ["relu", "softplus"])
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
        ({"policy_kwargs": {"safety_output": "square"}}, r"safety_output must be one of \('relu', 'softplus', 'linear'\)"),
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
    model = small(pendulum(), alpha3=0.5, constraint_form="paper")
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
        state_costs=zeros, terminations=zeros, segment_starts=zeros, segment_ends=zeros,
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
    model = small(env, constraint_form="paper")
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
def test_critics_fused_adam_trains_as_sb3s_for_loop_adam_within_a_few_ulp(algo):
    """The critics' fused Adam (the default) is SB3's for-loop Adam in another order: within 1e-5 after three updates."""
    cls = getattr(sb3_lyapunov, algo)
    states, implementations = [], []
    for optimizer_kwargs in ({"eps": 1e-5, "foreach": False}, None):  # one after the other: the same RNG stream
        model = cls(
            "MlpPolicy", pendulum(), n_steps=128, batch_size=32, n_critic_updates=3, seed=0,
            policy_kwargs={"optimizer_kwargs": optimizer_kwargs},
        )  # fmt: skip
        model.learn(384)
        assert model.logger.name_to_value["train/n_updates"] == 3
        states.append(model.policy.state_dict())
        optimizers = (model.policy.optimizer, model.policy.safety_critic_optimizer)
        groups = [group for optimizer in optimizers for group in optimizer.param_groups]
        implementations.append({(group["fused"], group["eps"]) for group in groups})
    assert implementations == [{(None, 1e-5)}, {(True, 1e-5)}]  # SB3's eps kept on the default path
    plain, fast = states
    initial = cls("MlpPolicy", pendulum(), seed=0).policy.state_dict()
    for key, value in plain.items():
        th.testing.assert_close(fast[key], value, rtol=0, atol=1e-5, msg=key)
    assert any(not th.equal(initial[key], value) for key in plain if key.startswith("safety_critic")), "the critics moved"


def test_a_chosen_optimizer_implementation_is_left_alone():
    model = small(pendulum(), policy_kwargs={"optimizer_kwargs": {"foreach": False}})
    assert model.policy.optimizer_kwargs == {"foreach": False}
    assert all(group["foreach"] is False for group in model.policy.safety_critic_optimizer.param_groups)


# ---------------------------------------------------------------- feasibility: the telescoping identity and the edge rows
def _cost_of(state):
    """Cost of a 1-D state (Delta = {s > 1}); L(s) = s^2 in these tests."""
    return max(float(state) - 1.0, 0.0)


def _episode_batch(
    states, alpha3=0.2, first=True, done=True, terminated=False, lyapunov=None, constraint_form="paper", **kwargs
):
    """
    One episode s_0 ... s_T of a 1-D system through a CostRolloutBuffer, indexed as the package does: the cost of
    step t is the cost of s_{t+1}, e'_t = [c_t > 0], e_t = e'_{t-1} (e_0 from reset's cost). Returns the model
    (L(s) = s^2 instead of the network, or ``lyapunov``), the whole batch in time order and the costs c_0 ... c_{T-1}.
    ``first=False`` / ``done=False``: the states are a part of an episode cut by the rollout's start / end;
    ``terminated``: the episode's last step is a true termination. The model's form is the paper's unless
    ``constraint_form`` says otherwise.
    """
    from gymnasium import spaces

    from sb3_lyapunov.common.rollout_buffers import CostRolloutBuffer

    model = small(pendulum(), alpha3=alpha3, constraint_form=constraint_form, **kwargs)
    model.policy.predict_safety_critic = lyapunov or (lambda obs: obs[:, 0] ** 2)  # type: ignore[method-assign]
    box = spaces.Box(-np.inf, np.inf, (1,), np.float32)
    n_steps = len(states) - 1
    buffer = CostRolloutBuffer(n_steps, box, box, device="cpu")
    costs = [_cost_of(s) for s in states[1:]]
    in_edge = float(_cost_of(states[0]) > 0)
    for t in range(n_steps):
        next_in_edge = float(costs[t] > 0)
        buffer.add(
            np.array([[states[t]]], np.float32), np.zeros((1, 1), np.float32), np.zeros(1, np.float32),
            np.array([float(t == 0 and first)]), th.zeros(1), th.zeros(1),
            next_obs=np.array([[states[t + 1]]], np.float32), cost=np.array([costs[t]]),
            in_edge=np.array([in_edge]), next_in_edge=np.array([next_in_edge]),
            state_cost=np.array([_cost_of(states[t])]), termination=np.array([float(terminated and t == n_steps - 1)]),
        )  # fmt: skip
        in_edge = next_in_edge
    buffer.compute_returns_and_advantage(last_values=th.zeros(1), dones=np.array([done]))
    buffer.compute_cost_returns_and_advantage(np.zeros(1), np.array([done]), model._cost_signal(buffer, np.array([done])))
    next(buffer.get())  # flattens the buffer (in random order); its arrays are then in time order (one environment)
    samples = buffer._get_samples(np.arange(n_steps))
    return model, samples, np.array(costs)


def _episode_sum(model, samples, ratio=None):
    """The sum of the constraint's terms over the decrease rows (the mean times their number), and its gradient."""
    constraint = model._constraint(samples)
    n = len(samples.costs)
    ratio = th.ones(n, requires_grad=True) if ratio is None else ratio.clone().requires_grad_(True)
    value = constraint.value_fn(ratio) * constraint.info["decrease_rows"]
    return value.item(), th.autograd.grad(value, ratio, allow_unused=True)[0], constraint


# s_1 ... s_3 in Delta (s > 1), entered from outside and left for good
OUTSIDE_START = [0.5, 1.5, 2.0, 1.8, 0.7, 0.3, 0.2]


def test_buffer_indexing_of_costs_and_edge_flags():
    _, samples, costs = _episode_batch([1.5, 0.5, 2.0, 3.0, 0.5, 1.2])
    assert np.allclose(samples.costs.numpy(), costs) and np.allclose(costs, [0, 1, 2, 0, 0.2])  # c_t = c(s_{t+1})
    assert samples.in_edge.tolist() == [1, 0, 1, 1, 0]  # e_0 from reset's cost, then e_t = e'_{t-1}
    assert samples.next_in_edge.tolist() == [0, 1, 1, 0, 1]
    assert samples.edge_mask.tolist() == [1, 1, 1, 1, 1]  # ends in Delta: N = T


@pytest.mark.parametrize("alpha3", [0.2, 1.0])
def test_telescoping_identity_of_the_paper_condition(alpha3):
    model, samples, costs = _episode_batch(OUTSIDE_START, alpha3=alpha3)
    total, _, constraint = _episode_sum(model, samples)
    n_last = 3  # N: the last row with e or e' (the step leaving Delta), s_{N+1} = 0.7 outside Delta
    assert constraint.info["decrease_rows"] == n_last + 1
    e = samples.in_edge.numpy()
    # L(s_{N+1}) e'_N - L(s_0) e_0 + alpha3 sum_{t<=N} c_t e_t, with e'_N = 0 and e_0 = 0
    identity = 0.0 - 0.0 + alpha3 * float((costs[: n_last + 1] * e[: n_last + 1]).sum())
    assert total == pytest.approx(identity, abs=1e-5) and identity == pytest.approx(alpha3 * (1.0 + 0.8))
    assert total > 0  # an episode that starts outside Delta violates the condition, whatever the policy


def test_telescoping_identity_holds_on_random_episodes():
    rng = np.random.default_rng(0)
    for _ in range(20):
        states = list(rng.uniform(0.0, 2.5, size=rng.integers(3, 12)))
        model, samples, costs = _episode_batch(states)
        total, _, _constraint = _episode_sum(model, samples)
        mask = samples.edge_mask.numpy() > 0.5
        if not mask.any():
            assert total == 0.0
            continue
        last = np.flatnonzero(mask)[-1]
        e, e_next = samples.in_edge.numpy(), samples.next_in_edge.numpy()
        identity = states[last + 1] ** 2 * e_next[last] - states[0] ** 2 * e[0] + 0.2 * float((costs * e)[mask].sum())
        assert total == pytest.approx(identity, abs=1e-5)
        if e[0] == 0:
            assert total >= 0


def test_in_edge_rows_sum_to_the_decrease_of_each_edge_run():
    model, samples, _costs = _episode_batch(OUTSIDE_START, decrease_rows="in_edge")
    total, grad, constraint = _episode_sum(model, samples, ratio=th.tensor([1.0, 1.5, 0.5, 2.0, 1.0, 1.0]))
    assert constraint.info["decrease_rows"] == 3  # rows 1, 2, 3 start in Delta; the entry row 0 is dropped
    # value: sum_{e=1} rho L(s') e' - L(s) + 0.2 c = 1.5 * 4 - 2.25 + 0.2 + 0.5 * 3.24 - 4 + 0.16 + 0 - 3.24 + 0
    assert total == pytest.approx(6.0 - 2.25 + 0.2 + 1.62 - 4.0 + 0.16 - 3.24)
    assert th.allclose(grad, th.tensor([0.0, 4.0, 3.24, 0.0, 0.0, 0.0]))
    # at rho = 1 the run s_1 ... s_3 sums to -L(s_1) + alpha3 (c_1 + c_2 + c_3): satisfiable by leaving Delta
    total, _, _ = _episode_sum(model, samples)
    assert total == pytest.approx(-(1.5**2) + 0.2 * (1.0 + 0.8 + 0.0)) and total < 0


def test_in_edge_rows_without_a_state_in_delta_are_a_zero_constraint():
    # the episode ends as it enters Delta: D_Delta holds the entry rows only, none of which starts in Delta
    model, samples, _ = _episode_batch([0.5, 0.7, 1.5], decrease_rows="in_edge")
    assert samples.edge_mask.tolist() == [1, 1] and samples.in_edge.tolist() == [0, 0]
    constraint = model._constraint(samples)
    assert constraint.zero_gradient and constraint.info["decrease_rows"] == 0 and constraint.info["edge_set_size"] == 2
    assert constraint.value_fn(th.ones(2)).item() == 0.0
    # the paper's rows: the entry row's + L(s_2) e'_1 has no matching - L(s_1) e_1, the condition is violated
    model, samples, _ = _episode_batch([0.5, 0.7, 1.5])
    total, grad, constraint = _episode_sum(model, samples)
    assert not constraint.zero_gradient and total == pytest.approx(1.5**2) and th.allclose(grad, th.tensor([0.0, 2.25]))


@pytest.mark.parametrize(
    ("kwargs", "match"),
    [
        ({"decrease_rows": "entry"}, "decrease_rows"),
        ({"alpha3_schedule": "linear"}, "alpha3_schedule"),
    ],
)
def test_bad_formulation_options_are_clear_errors(kwargs, match):
    with pytest.raises(ValueError, match=match):
        small(pendulum(), **kwargs)


def test_alpha3_ramp_follows_the_authors_schedule():
    model = small(pendulum(), constraint_form="paper", alpha3_schedule="ramp", alpha3=0.2)
    assert model.alpha3_current == 1e-9
    assert model._ramp_alpha3(1e-9, costly=True) == pytest.approx(1.5e-9)
    assert model._ramp_alpha3(1e-9, costly=False) == pytest.approx(1.01e-9)
    assert model._ramp_alpha3(0.19, costly=True) == 0.2  # capped at alpha3
    model.learn(256)  # pendulum is costly from its first steps: x1.5 per update
    assert model.alpha3_current == pytest.approx(1e-9 * 1.5**2)
    assert model.logger.name_to_value["train/alpha3"] == pytest.approx(1.5e-9)  # the alpha3 the update used
    assert small(pendulum(), constraint_form="paper").alpha3_current == 0.2  # constant schedule: Table 2's alpha3


class _InfeasibleLCPO(LCPO):
    """A constraint far above what the trust region can reach: every update is a recovery step."""

    def _constraint(self, samples):
        constraint = super()._constraint(samples)
        return type(constraint)(lambda ratio: 1e3 + 1e-3 * ratio.mean(), constraint.info)


def test_recovery_is_logged_counted_and_warned_about_once(tmp_path):
    model = _InfeasibleLCPO(
        "MlpPolicy", pendulum(), constraint_form="paper", n_steps=64, batch_size=64, n_critic_updates=1, seed=0, device="cpu"
    )
    model.set_logger(configure(str(tmp_path), ["csv"]))
    with pytest.warns(UserWarning, match=r"last 10 updates all took the recovery step.*telescope.*ramp") as record:
        model.learn(64 * 12)
    assert sum("recovery step" in str(w.message) for w in record) == 1  # once, although 12 updates recovered
    logs = model.logger.name_to_value
    assert model.n_recovery_updates == 12 and model.consecutive_recovery_updates == 12 and model.recovery_warned
    progress = (tmp_path / "progress.csv").read_text().splitlines()
    header = progress[0].split(",")
    assert "train/recovery_fraction" in header
    rows = [dict(zip(header, line.split(","), strict=True)) for line in progress[1:]]
    rows = [row for row in rows if row["train/n_updates"]]  # SB3 dumps an iteration's logs before its update
    assert len(rows) == 11
    assert all(float(row["train/recovery_fraction"]) == 1.0 for row in rows)
    # no NaN multipliers: a recovery step logs none
    assert all(row.get("train/constraint_multiplier", "") == "" for row in rows) and "nan" not in "".join(progress)
    assert "train/kl_multiplier" not in logs
    # save / load keeps the counters
    model.save(tmp_path / "lcpo.zip")
    loaded = _InfeasibleLCPO.load(tmp_path / "lcpo.zip", env=pendulum(), device="cpu")
    assert (loaded.n_recovery_updates, loaded.consecutive_recovery_updates, loaded.recovery_warned) == (12, 12, True)


def test_recovery_fraction_is_zero_when_no_update_recovers():
    env = CostInfoWrapper(gym.make("Pendulum-v1"), cost_fn=lambda obs, action, info: 0.0)
    model = small(env)
    model.learn(256)
    assert model.logger.name_to_value["train/recovery_fraction"] == 0.0 and model.n_recovery_updates == 0
    assert np.isfinite(model.logger.name_to_value["train/constraint_multiplier"])


def test_recovery_hint_names_the_cause_of_the_formulation():
    assert "telescope" in small(pendulum(), constraint_form="paper")._recovery_hint()
    hint = small(pendulum(), constraint_form="paper", decrease_rows="in_edge")._recovery_hint()
    assert "each edge run" in hint and "telescope" not in hint


# ---------------------------------------------------------------- LCPO-T (constraint_form="telescoped") and its control
def _cost_lyapunov(obs):
    """L(s) = c(s) of the 1-D test system (Delta = {s > 1}): the paper's cost candidate, exactly."""
    return th.clamp(obs[:, 0] - 1.0, min=0.0)


def _paper_sum_with_cost_candidate(states, alpha3, **kwargs):
    """The paper's D_Delta sum at rho = 1 with L(s) = c(s) (0 when D_Delta is empty)."""
    model, samples, _ = _episode_batch(states, alpha3=alpha3, lyapunov=_cost_lyapunov, **kwargs)
    if not (samples.edge_mask > 0.5).any():
        return 0.0
    return _episode_sum(model, samples)[0]


def _uub(states, form="telescoped", alpha3=0.2, **kwargs):
    """u_t of each row of one episode (or part of one) under ``form``."""
    model, samples, costs = _episode_batch(states, alpha3=alpha3, constraint_form=form, **kwargs)
    return model.uub_signal(samples).numpy(), samples, costs, model


@pytest.mark.parametrize("alpha3", [0.2, 1.0])
def test_telescoped_signal_sums_to_the_paper_sum_over_alpha3(alpha3):
    states = OUTSIDE_START
    u, _, _, _ = _uub(states, alpha3=alpha3)
    assert u.sum() == pytest.approx(_paper_sum_with_cost_candidate(states, alpha3) / alpha3, abs=1e-5)
    assert u.sum() == pytest.approx(1.0 + 0.8)  # sum_t c_t e_t: the edge cost, the boundary terms are 0 here
    rng = np.random.default_rng(1)
    for _ in range(20):
        states = list(rng.uniform(0.0, 2.5, size=rng.integers(3, 12)))
        u, _, _, _ = _uub(states, alpha3=alpha3)
        assert u.sum() == pytest.approx(_paper_sum_with_cost_candidate(states, alpha3) / alpha3, abs=1e-4)


def test_reset_cost_enters_the_start_term_and_the_last_state_the_end_term():
    # starts in Delta (c(s_0) = 0.5, reset's cost), ends in Delta (c(s_T) = 0.2), truncated: no absorbing term
    states = [1.5, 2.0, 0.5, 1.2]
    u, samples, _, _ = _uub(states, alpha3=0.5)
    assert samples.state_costs[0].item() == pytest.approx(0.5) and samples.in_edge[0].item() == 1.0
    # u_0 = c_0 e_0 - c(s_0) e_0 / alpha3;  u_2 = c_2 e_2 + c(s_3) e'_2 / alpha3 (e_2 = 0)
    assert u[0] == pytest.approx(1.0 - 0.5 / 0.5)
    assert u[1] == pytest.approx(0.0)  # c_1 = 0: the step leaves Delta
    assert u[2] == pytest.approx(0.2 / 0.5, abs=1e-6)
    assert u.sum() == pytest.approx(_paper_sum_with_cost_candidate(states, 0.5) / 0.5, abs=1e-5)


def test_a_termination_in_delta_receives_the_absorbing_cost():
    states = [0.5, 1.5, 2.0]  # enters Delta and terminates there: c_1 = 1.0
    truncated, _, _, _ = _uub(states)
    terminated, _, _, model = _uub(states, terminated=True)
    kappa = 0.99 / 0.01
    assert model.absorbing_coefficient == pytest.approx(kappa)
    assert terminated[-1] - truncated[-1] == pytest.approx(kappa * 1.0)
    assert np.allclose(terminated[:-1], truncated[:-1])
    paper = _paper_sum_with_cost_candidate(states, 0.2, terminated=True)
    assert terminated.sum() == pytest.approx(paper / 0.2 + kappa * 1.0, rel=1e-5)
    # absorbing_gamma = 0 switches it off
    off, _, _, _ = _uub(states, terminated=True, absorbing_gamma=0.0)
    assert np.allclose(off, truncated)
    # a termination outside Delta costs nothing more
    outside, _, _, _ = _uub([0.5, 1.5, 0.7], terminated=True)
    assert np.allclose(outside, _uub([0.5, 1.5, 0.7])[0])


def _signal(model, states, done=True, terminated=False):
    """The cost signal of :meth:`LCPO._cost_signal` for one episode (or part of one) of the 1-D test system."""
    costs = np.array([_cost_of(s) for s in states[1:]], np.float32)[:, None]
    next_in_edge = (costs > 0).astype(np.float32)
    in_edge = np.concatenate([[[float(_cost_of(states[0]) > 0)]], next_in_edge[:-1]]).astype(np.float32)
    buffer = SimpleNamespace(
        costs=costs, in_edge=in_edge, next_in_edge=next_in_edge,
        terminations=np.eye(len(costs), dtype=np.float32)[-1:].T * float(terminated),
        episode_starts=np.eye(len(costs), dtype=np.float32)[:1].T,
    )  # fmt: skip
    return model._cost_signal(buffer, np.array([done]))[:, 0]


def test_end_term_credit_charges_the_end_term_where_the_episode_ends():
    states = [0.5, 1.5, 2.0, 1.8]  # enters Delta and is truncated there: c(s_T) = 0.8
    plain = small(pendulum(), alpha3=0.2)
    credited = small(pendulum(), alpha3=0.2, end_term_credit=True)
    without, with_end = _signal(plain, states), _signal(credited, states)
    assert with_end[-1] - without[-1] == pytest.approx(0.8 / 0.2)  # (1/alpha3) c(s_T) e'_T on the last step
    assert np.allclose(with_end[:-1], without[:-1])
    # a rollout's cut is not an episode's end: the next rollout's start term cancels it, the bootstrap covers the rest
    assert np.allclose(_signal(credited, states, done=False), without)
    # the signal's episode sum is sum_t u_t without the start term, which the reset fixes (it has no gradient)
    rng = np.random.default_rng(2)
    for _ in range(10):
        states = list(rng.uniform(0.0, 2.5, size=rng.integers(3, 12)))
        u, _, _, _ = _uub(states)
        start = _cost_of(states[0]) / 0.2
        assert _signal(credited, states).sum() == pytest.approx(u.sum() + start, abs=1e-4)
    # the option belongs to LCPO-T: the control has no end term, the paper's form no such signal
    for form in ("edge_cost", "paper"):
        with pytest.raises(ValueError, match="end_term_credit=True applies to constraint_form='telescoped'"):
            small(pendulum(), constraint_form=form, end_term_credit=True)


def test_the_control_has_no_boundary_terms():
    states = [1.5, 2.0, 0.5, 1.2, 1.6]
    for terminated in (False, True):
        u, samples, costs, model = _uub(states, form="edge_cost", terminated=terminated, alpha3=0.3)
        e, e_next, term = samples.in_edge.numpy(), samples.next_in_edge.numpy(), samples.terminations.numpy()
        assert np.allclose(u, costs * e + model.absorbing_coefficient * costs * e_next * term, atol=1e-5)
    # c_t e_t + kappa_abs c_t e'_t term_t is what the Lyapunov network learns the value of, in both forms
    from sb3_lyapunov.common.rollout_buffers import generalized_advantage_estimate

    for form in ("telescoped", "edge_cost"):
        model, samples, costs = _episode_batch(states, constraint_form=form, terminated=True)
        e, e_next, term = samples.in_edge.numpy(), samples.next_in_edge.numpy(), samples.terminations.numpy()
        signal = (costs * e + model.absorbing_coefficient * costs * e_next * term)[:, None].astype(np.float32)
        starts = np.zeros_like(signal)
        starts[0] = 1.0
        _, returns = generalized_advantage_estimate(signal, np.zeros_like(signal), starts, np.zeros(1), [True], 0.99, 0.95)
        assert np.allclose(samples.cost_returns.numpy(), returns[:, 0], rtol=1e-5)
        assert th.equal(model._safety_critic_targets(samples), samples.cost_returns)


def test_a_rollout_cut_keeps_the_episode_sum():
    # one episode cut in two rollouts at s_3 (in Delta): the boundary terms at the cut cancel
    states = [0.5, 1.5, 2.0, 1.8, 0.7, 1.4, 0.3]
    whole, _, _, _ = _uub(states)
    head, _, _, _ = _uub(states[:4], done=False)
    tail, tail_samples, _, _ = _uub(states[3:], first=False)
    assert tail_samples.segment_starts[0].item() == 1.0 and tail_samples.state_costs[0].item() == pytest.approx(0.8)
    assert head[-1] == pytest.approx(0.8 * 1.0 + 0.8 / 0.2)  # the cut row: + c(s_3) e'_2 / alpha3
    assert head.sum() + tail.sum() == pytest.approx(whole.sum(), abs=1e-5)
    # each part sums to the paper's sum over that part (as D_Delta treats a cut episode) / alpha3
    assert head.sum() == pytest.approx(_paper_sum_with_cost_candidate(states[:4], 0.2, done=False) / 0.2, abs=1e-5)


def test_h_is_negative_for_a_policy_that_never_enters_delta():
    env = CostInfoWrapper(gym.make("Pendulum-v1"), cost_fn=lambda obs, action, info: 0.0)
    for form in ("telescoped", "edge_cost"):
        model = small(env, constraint_form=form, n_steps=256)
        model.learn(256)
        logs = model.logger.name_to_value
        assert logs["train/uub_excess"] == 0.0 and logs["train/episode_length_estimate"] == 200.0
        assert logs["train/constraint_value"] == pytest.approx(-1.0 / 200) and logs["train/constraint_value"] <= 0
        assert logs["train/dual_case"] != int(DualCase.RECOVERY)


def test_excess_contraction_asks_a_positive_excess_to_fall_by_its_fraction():
    _, samples, _ = _episode_batch(OUTSIDE_START, constraint_form="telescoped")
    model = small(pendulum(), constraint_form="telescoped", excess_contraction=0.5)
    model._rollout_episode_lengths, model._rollout_episode_costs = [6], [2.0]
    full = small(pendulum(), constraint_form="telescoped")
    full._rollout_episode_lengths, full._rollout_episode_costs = [6], [2.0]
    excess = float(full.uub_signal(samples).mean()) - 1.0 / 6
    assert excess > 0
    ones = th.ones(len(samples.costs))
    assert full._constraint(samples).value_fn(ones).item() == pytest.approx(excess, rel=1e-5)
    assert model._constraint(samples).value_fn(ones).item() == pytest.approx(0.5 * excess, rel=1e-5)
    assert model._constraint(samples).info["uub_excess"] == pytest.approx(6 * (excess + 1.0 / 6), rel=1e-5)
    # a non-positive excess is left alone (the new excess must stay <= 0)
    model.edge_budget = 100.0
    full.edge_budget = 100.0
    assert model._constraint(samples).value_fn(ones).item() == pytest.approx(full._constraint(samples).value_fn(ones).item())


def test_telescoped_constraint_gradient_is_the_gradient_of_mean_rho_advantage():
    model = small(pendulum(), constraint_form="telescoped", n_steps=128)
    model.learn(128)
    samples = next(model.rollout_buffer.get(batch_size=None))
    constraint = model._constraint(samples)
    params = model.policy.actor_parameters()
    advantages = samples.cost_advantages.double()
    assert advantages.abs().sum() > 0

    def surrogate():
        ratio = th.exp(model.policy.get_distribution(samples.observations).log_prob(samples.actions) - samples.old_log_prob)
        return ratio

    from sb3_contrib.common.utils import flat_grad
    from torch.nn.utils import parameters_to_vector

    b = flat_grad(constraint.value_fn(surrogate()), params).double()
    theta = parameters_to_vector(params).detach().clone()
    direction = th.randn(theta.shape, generator=th.Generator().manual_seed(0))
    direction /= direction.norm()
    eps = 1e-3
    values = []
    from sb3_lyapunov.common.trust_region import assign_flat_parameters

    for sign in (1.0, -1.0):
        with th.no_grad():
            assign_flat_parameters(params, theta + sign * eps * direction)
            values.append(float((surrogate().double() * advantages).mean()))
    assign_flat_parameters(params, theta)
    finite_difference = (values[0] - values[1]) / (2 * eps)
    assert float(b @ direction.double()) == pytest.approx(finite_difference, rel=2e-2, abs=1e-7)
    assert float(b.norm()) > 0


def test_telescoped_forms_log_the_excess_and_every_model_the_violations_per_1000_steps(tmp_path):
    import sb3_lyapunov

    for algo, kwargs in (("LCPO", {}), ("LCPO", {"constraint_form": "paper"}), ("CPO", {})):
        folder = tmp_path / f"{algo}{len(kwargs)}"
        model = getattr(sb3_lyapunov, algo)("MlpPolicy", pendulum(), n_steps=128, batch_size=64, seed=0, **kwargs)
        model.set_logger(configure(str(folder), ["csv"]))
        model.learn(256)
        lines = (folder / "progress.csv").read_text().splitlines()
        rows = [dict(zip(lines[0].split(","), line.split(","), strict=True)) for line in lines[1:]]
        violations = model.rollout_buffer.costs > 0  # Pendulum reports no "violation": a positive cost is one
        assert float(rows[-1]["rollout/violations_per_1000_steps"]) == pytest.approx(1000 * violations.mean(), rel=1e-6)
        assert ("train/uub_excess" in lines[0]) == (algo == "LCPO" and not kwargs)


@pytest.mark.parametrize(
    ("kwargs", "match"),
    [
        ({"constraint_form": "uub"}, "constraint_form must be one of"),
        ({"constraint_form": "telescoped", "edge_budget": -1.0}, "edge_budget must be a finite number >= 0"),
        ({"constraint_form": "telescoped", "absorbing_gamma": 1.0}, r"absorbing_gamma must be in \[0, 1\)"),
        ({"constraint_form": "telescoped", "edge_gamma": 1.5}, "edge_gamma must be in"),
        ({"constraint_form": "edge_cost", "edge_gae_lambda": -0.1}, "edge_gae_lambda must be in"),
        ({"constraint_form": "telescoped", "excess_contraction": 0.0}, r"excess_contraction must be in \(0, 1\]"),
        ({"constraint_form": "telescoped", "excess_contraction": 1.5}, "excess_contraction must be in"),
        ({"safety_gae_lambda": 2.0}, "safety_gae_lambda must be in"),
        ({"constraint_form": "telescoped", "decrease_rows": "in_edge"}, "decrease_rows='in_edge' belongs to"),
        ({"constraint_form": "edge_cost", "alpha3_schedule": "ramp"}, "alpha3_schedule='ramp' belongs to"),
        ({"constraint_form": "telescoped", "lyapunov_candidate": "value"}, "lyapunov_candidate='value' belongs to"),
        ({"constraint_form": "paper", "edge_budget": 3.0}, "edge_budget=3.0 applies to constraint_form='telescoped'"),
        ({"constraint_form": "paper", "excess_contraction": 0.5}, "excess_contraction=0.5 applies to"),
        ({"constraint_form": "paper", "absorbing_gamma": 0.95}, "absorbing_gamma=0.95 applies to"),
    ],
)
def test_bad_constraint_form_options_are_clear_errors(kwargs, match):
    with pytest.raises(ValueError, match=f"LCPO: {match}"):
        small(pendulum(), **kwargs)


def test_save_and_load_keep_the_constraint_form_settings(tmp_path):
    settings = {
        "constraint_form": "telescoped",
        "edge_budget": 0.3,
        "absorbing_gamma": 0.95,
        "edge_gamma": 0.9,
        "edge_gae_lambda": 0.8,
        "excess_contraction": 0.5,
    }
    model = small(pendulum(), **settings)
    model.learn(128)
    model.save(tmp_path / "lcpo_t.zip")
    loaded = LCPO.load(tmp_path / "lcpo_t.zip", env=pendulum(), device="cpu")
    assert {key: getattr(loaded, key) for key in settings} == settings
    assert (loaded.rollout_buffer.cost_gamma, loaded.rollout_buffer.cost_gae_lambda) == (0.9, 0.8)
    loaded.learn(128, reset_num_timesteps=False)
    assert "train/uub_excess" in loaded.logger.name_to_value
