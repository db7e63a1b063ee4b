"""LSAC: Lyapunov target and decrease, multiplier, cold start (SAC bit for bit), SAC's parameter order, errors, resume."""

from __future__ import annotations

import inspect

import gymnasium as gym
import numpy as np
import pytest
import torch as th
from stable_baselines3 import SAC
from stable_baselines3.common.buffers import ReplayBuffer
from stable_baselines3.common.logger import configure
from stable_baselines3.common.save_util import recursive_getattr
from stable_baselines3.common.utils import polyak_update
from stable_baselines3.common.vec_env import DummyVecEnv

import sb3_lyapunov
from sb3_lyapunov import LSAC, SSAC
from sb3_lyapunov.common.cost import CostInfoWrapper, MissingCostError
from sb3_lyapunov.common.lagrange import LOG_FLOOR_RATIO, BoundedLagrangeMultiplier
from sb3_lyapunov.common.replay_buffers import CostReplayBufferSamples
from sb3_lyapunov.common.utils import fast_optimizer_kwargs, polyak_update_foreach
from sb3_lyapunov.envs import SAFE_ENVS

SMALL = {"net_arch": [16, 16]}


def pendulum(threshold: float = 0.5, max_episode_steps: int = 200) -> gym.Env:
    """Pendulum with a cost on the angular speed (positive on many states)."""
    env = gym.make("Pendulum-v1", max_episode_steps=max_episode_steps)
    return CostInfoWrapper(env, cost_fn=lambda obs, action, info: max(abs(float(obs[2])) - threshold, 0.0))


def small_lsac(env: gym.Env | None = None, **kwargs) -> LSAC:
    params = {"learning_starts": 50, "batch_size": 32, "policy_kwargs": SMALL, "seed": 0, "buffer_size": 5000}
    params.update(kwargs)
    return LSAC("MlpPolicy", env if env is not None else pendulum(), **params)


def constant_lyapunov(net: th.nn.Module, value: float) -> None:
    """Make a ``"relu"`` Lyapunov critic output ``value`` everywhere (zero weights, bias ``value``)."""
    with th.no_grad():
        for param in net.parameters():
            param.zero_()
        net.head.bias.fill_(value)


def edge_batch(costs, in_edge, next_in_edge, obs_dim: int = 3, act_dim: int = 1) -> CostReplayBufferSamples:
    n = len(costs)

    def col(x):
        return th.tensor(x, dtype=th.float32).reshape(n, 1)

    return CostReplayBufferSamples(
        observations=th.randn(n, obs_dim),
        actions=th.rand(n, act_dim) * 2 - 1,
        next_observations=th.randn(n, obs_dim),
        dones=th.zeros(n, 1),
        rewards=th.zeros(n, 1),
        costs=col(costs),
        in_edge=col(in_edge),
        next_in_edge=col(next_in_edge),
    )


# --- the multiplier ---


def test_multiplier_rises_when_violated_falls_to_zero_and_stops_there():
    multiplier = BoundedLagrangeMultiplier(0.8, 80.0, learning_rate=0.1)
    multiplier.step(th.tensor(2.0))
    assert multiplier.value.item() == pytest.approx(1.0)  # 0.8 + 0.1 * 2
    for _ in range(100):
        multiplier.step(th.tensor(-1.0))
        assert multiplier.value.item() >= 0.0
    assert multiplier.value.item() == 0.0
    multiplier.step(th.tensor(-5.0))
    assert multiplier.value.item() == 0.0


def test_multiplier_never_exceeds_max_and_has_no_wind_up():
    multiplier = BoundedLagrangeMultiplier(0.8, 2.0, learning_rate=0.1)
    for _ in range(500):
        multiplier.step(th.tensor(10.0))
        assert multiplier.value.item() <= 2.0
    assert multiplier.value.item() == pytest.approx(2.0)
    # No hidden excess to unlearn: the first step with the constraint satisfied moves it below the bound.
    multiplier.step(th.tensor(-1.0))
    assert multiplier.value.item() < 2.0


def test_log_multiplier_moves_by_a_constant_factor_whatever_the_violation():
    for violation in (1e-3, 1.0, 1e3):
        multiplier = BoundedLagrangeMultiplier(0.8, 80.0, learning_rate=0.1, parameterization="log")
        multiplier.step(th.tensor(violation))  # Adam's first step is lr in log(lambda)
        assert multiplier.value.item() == pytest.approx(0.8 * np.exp(0.1), rel=1e-5)
        multiplier = BoundedLagrangeMultiplier(0.8, 80.0, learning_rate=0.1, parameterization="log")
        multiplier.step(th.tensor(-violation))
        assert multiplier.value.item() == pytest.approx(0.8 * np.exp(-0.1), rel=1e-5)


def test_log_multiplier_stays_in_its_bounds_and_turns_back_soon():
    multiplier = BoundedLagrangeMultiplier(0.8, 2.0, learning_rate=0.1, parameterization="log")
    for _ in range(500):
        multiplier.step(th.tensor(10.0))
        assert multiplier.value.item() <= 2.0 * (1 + 1e-6)
    assert multiplier.value.item() == pytest.approx(2.0)
    # Adam's momentum holds it at the bound for a few steps only: the clamped parameter has no excess.
    for _ in range(10):
        multiplier.step(th.tensor(-10.0))
    assert multiplier.value.item() < 1.99
    for _ in range(2000):
        multiplier.step(th.tensor(-10.0))
        assert multiplier.value.item() >= 2.0 * LOG_FLOOR_RATIO * (1 - 1e-5)
    assert multiplier.value.item() == pytest.approx(2.0 * LOG_FLOOR_RATIO, rel=1e-5)


@pytest.mark.parametrize(
    "kwargs, match",
    [
        ({"init_value": 0.8, "max_value": 0.0, "learning_rate": 0.1}, "lambda_max"),
        ({"init_value": 0.0, "max_value": 1.0, "learning_rate": 0.1, "parameterization": "log"}, "lambda_init"),
        ({"init_value": 0.5, "max_value": 1.0, "learning_rate": 0.1, "parameterization": "exp"}, "lambda_parameterization"),
        ({"init_value": -1.0, "max_value": 1.0, "learning_rate": 0.1}, "lambda_init"),
        ({"init_value": 2.0, "max_value": 1.0, "learning_rate": 0.1}, "lambda_init"),
        ({"init_value": 0.5, "max_value": 1.0, "learning_rate": 0.0}, "lambda_learning_rate"),
    ],
)
def test_multiplier_bad_arguments(kwargs, match):
    with pytest.raises(ValueError, match=match):
        BoundedLagrangeMultiplier(**kwargs)


# --- targets and decrease, by hand ---


def test_lyapunov_target_value_candidate_by_hand():
    model = small_lsac(lyapunov_output="relu", gamma=0.9)
    assert model.lyapunov_target is not None
    constant_lyapunov(model.lyapunov_target, 2.0)
    costs = th.tensor([[0.5], [1.0], [0.0]])
    dones = th.tensor([[0.0], [1.0], [0.0]])
    target = model.lyapunov_targets(costs, dones, th.randn(3, 3), th.zeros(3, 1))
    # c + gamma (1 - done) L'(s', a') with L' = 2: 0.5 + 0.9 * 2, 1.0 (terminal), 0 + 0.9 * 2
    np.testing.assert_allclose(target.numpy().ravel(), [2.3, 1.0, 1.8], rtol=1e-6)


def test_lyapunov_target_cost_candidate_is_the_cost_and_has_no_target_net():
    model = small_lsac(lyapunov_candidate="cost")
    assert model.lyapunov_target is None
    costs = th.tensor([[0.5], [3.0]])
    target = model.lyapunov_targets(costs, th.tensor([[0.0], [1.0]]), th.randn(2, 3), th.zeros(2, 1))
    np.testing.assert_array_equal(target.numpy(), costs.numpy())
    model.learn(120)  # trains without a target network


def test_square_output_is_sum_of_squares_of_last_layer():
    model = small_lsac(lyapunov_output="square")
    net = model.lyapunov
    with th.no_grad():
        for param in net.parameters():
            param.zero_()
        net.head.bias.copy_(th.arange(net.head.out_features, dtype=th.float32))
    expected = float(sum(i * i for i in range(net.head.out_features)))
    np.testing.assert_allclose(net(th.randn(4, 3), th.zeros(4, 1)).detach().numpy().ravel(), expected)


def test_default_output_is_softplus_of_one_linear_unit():
    model = small_lsac()
    net = model.lyapunov
    assert model.lyapunov_output == "softplus" and net.head.out_features == 1
    with th.no_grad():
        for param in net.parameters():
            param.zero_()
        net.head.bias.fill_(-2.0)
    expected = np.log1p(np.exp(-2.0))
    np.testing.assert_allclose(net(th.randn(4, 3), th.zeros(4, 1)).detach().numpy().ravel(), expected, rtol=1e-6)


def test_lyapunov_delta_by_hand():
    model = small_lsac(lyapunov_output="relu", alpha3=0.5)
    constant_lyapunov(model.lyapunov, 3.0)
    batch = edge_batch(costs=[1.0, 2.0, 0.0, 4.0], in_edge=[1, 1, 0, 0], next_in_edge=[1, 0, 1, 0])
    delta = model.lyapunov_delta(batch, th.zeros(4, 1))
    # rows: 3*1 - (3 - 0.5*1)*1 = 0.5; 0 - (3 - 1)*1 = -2; 3*1 - 0 = 3; 0 - 0 = 0 -> mean 0.375
    assert delta.item() == pytest.approx(0.375)


def test_delta_gradient_reaches_only_the_actor():
    model = small_lsac()
    batch = edge_batch(costs=[1.0, 2.0, 0.5], in_edge=[1, 1, 1], next_in_edge=[1, 1, 1])
    actions_pi, _ = model.actor.action_log_prob(batch.next_observations)
    delta = model.lyapunov_delta(batch, actions_pi)
    delta.backward()
    assert all(param.grad is None for param in model.lyapunov.parameters())
    assert all(param.requires_grad for param in model.lyapunov.parameters())  # unfrozen afterwards
    actor_grads = [param.grad for param in model.actor.parameters() if param.grad is not None]
    assert actor_grads and any(grad.abs().sum() > 0 for grad in actor_grads)


# --- one training step ---


def fill(model, steps: int = 300) -> None:
    """Collect transitions with random actions (no training)."""
    model.learning_starts = 10**9
    model.learn(steps)
    model.learning_starts = 0


@pytest.mark.parametrize("parameterization", ["log", "linear"])
def test_train_step_moves_lambda_with_the_sign_of_the_decrease(parameterization):
    moved = set()
    for alpha3, candidate in [(1e-3, "value"), (50.0, "value"), (1e-3, "cost")]:
        model = small_lsac(
            pendulum(0.0),
            alpha3=alpha3,
            lyapunov_candidate=candidate,
            lambda_learning_rate=0.01,
            lambda_parameterization=parameterization,
        )
        model.set_logger(configure(None, []))
        fill(model)
        assert model.replay_buffer.edge_size >= model.batch_size
        before = model.lagrange.value.item()
        model.train(gradient_steps=1, batch_size=model.batch_size)
        delta = model.logger.name_to_value["train/lyapunov_delta"]
        after = model.lagrange.value.item()
        # linear: plain gradient ascent (Algorithm 1), lambda + lr * delta clamped at 0;
        # log: Adam's first step on log(lambda) is lr * sign(delta).
        linear = max(before + 0.01 * delta, 0.0)
        expected = linear if parameterization == "linear" else before * np.exp(0.01 * np.sign(delta))
        assert after == pytest.approx(expected, rel=1e-5), (alpha3, candidate, delta)
        assert model.logger.name_to_value["train/lambda"] == pytest.approx(after)
        moved.add(np.sign(delta))
    # A large alpha3 makes the decrease condition easy (delta < 0): both directions are exercised.
    assert moved == {-1.0, 1.0}


def test_cold_start_is_plain_sac_and_lambda_frozen():
    env = pendulum(0.0)
    model = small_lsac(env, actor_learning_rate=3e-4, edge_batch_size=5000)  # = buffer_size, never reached here
    model.set_logger(configure(None, []))
    fill(model, 200)
    fused = {**SMALL, "optimizer_kwargs": {"fused": True}}  # LSAC's default Adam, so that the arithmetic is the same
    sac = SAC("MlpPolicy", env, learning_rate=3e-4, batch_size=32, policy_kwargs=fused, seed=0, buffer_size=5000)
    sac.set_logger(configure(None, []))
    sac.actor.load_state_dict(model.actor.state_dict())
    sac.critic.load_state_dict(model.critic.state_dict())
    sac.critic_target.load_state_dict(model.critic_target.state_dict())
    assert isinstance(sac.replay_buffer, ReplayBuffer)
    for name in ("observations", "next_observations", "actions", "rewards", "dones", "timeouts"):
        setattr(sac.replay_buffer, name, getattr(model.replay_buffer, name).copy())
    sac.replay_buffer.pos, sac.replay_buffer.full = model.replay_buffer.pos, model.replay_buffer.full
    lambda_before = model.lagrange.value.item()
    for algo in (model, sac):
        np.random.seed(1)  # noqa: NPY002 - SB3 buffers sample with the global generator
        th.manual_seed(1)
        algo.train(gradient_steps=3, batch_size=32)
    assert model.lagrange.value.item() == lambda_before
    assert "train/lyapunov_delta" not in model.logger.name_to_value
    assert model.logger.name_to_value["train/actor_loss"] == pytest.approx(sac.logger.name_to_value["train/actor_loss"])
    # bit for bit: the same arithmetic as SB3's SAC.train, critic, actor, Polyak target and entropy coefficient
    for net in ("actor", "critic", "critic_target"):
        th.testing.assert_close(getattr(model, net).state_dict(), getattr(sac, net).state_dict(), rtol=0, atol=0)
    th.testing.assert_close(model.log_ent_coef, sac.log_ent_coef, rtol=0, atol=0)


def test_polyak_update_foreach_equals_sb3_bitwise():
    sources = [th.randn(4, 3), th.randn(7)]
    targets = [th.randn(4, 3), th.randn(7)]
    expected = [target.clone() for target in targets]
    polyak_update(sources, expected, 0.005)
    polyak_update_foreach(sources, targets, 0.005)
    for mine, theirs in zip(targets, expected, strict=True):
        assert th.equal(mine, theirs)


@pytest.mark.parametrize("algo", [LSAC, SSAC])
def test_the_first_parameters_are_sacs_in_sacs_order(algo):
    sac = list(inspect.signature(SAC.__init__).parameters)
    ours = list(inspect.signature(algo.__init__).parameters)
    end = sac.index("target_entropy") + 1
    assert ours[:end] == sac[:end]
    assert ours[-len(sac[end:]) :] == sac[end:], "SAC's remaining parameters keep their place at the end, as in TQC"
    assert "fused_update" not in ours


def test_fast_optimizer_kwargs():
    cpu, mps = th.device("cpu"), th.device("mps")
    assert fast_optimizer_kwargs({}, cpu) == {"optimizer_kwargs": {"fused": True}}
    assert fast_optimizer_kwargs({}, th.device("cuda")) == {"optimizer_kwargs": {"fused": True}}
    assert fast_optimizer_kwargs({}, mps) == {"optimizer_kwargs": {"foreach": True}}, "no fused kernel: foreach"
    kept = {"optimizer_kwargs": {"foreach": False, "eps": 1e-5}, "net_arch": [8]}
    assert fast_optimizer_kwargs(kept, cpu) == kept
    with_eps = {"optimizer_kwargs": {"eps": 1e-5, "fused": True}}
    assert fast_optimizer_kwargs({"optimizer_kwargs": {"eps": 1e-5}}, cpu) == with_eps
    assert fast_optimizer_kwargs({"optimizer_class": th.optim.LBFGS}, cpu) == {"optimizer_class": th.optim.LBFGS}
    # On-policy: SB3's ActorCriticPolicy gives its default Adam eps=1e-5, kept unless optimizer_kwargs are given
    assert fast_optimizer_kwargs({}, cpu, adam_defaults={"eps": 1e-5}) == {"optimizer_kwargs": {"eps": 1e-5, "fused": True}}
    assert fast_optimizer_kwargs({"optimizer_kwargs": {}}, cpu, adam_defaults={"eps": 1e-5}) == {
        "optimizer_kwargs": {"fused": True}
    }
    assert small_lsac().policy.optimizer_kwargs == {"fused": True}


@pytest.mark.parametrize("algo", [LSAC, SSAC])
def test_fused_adam_trains_as_sb3s_for_loop_adam_within_a_few_ulp(algo):
    """The default fused Adam computes SB3's for-loop update in another order: the same model to within 1e-6."""
    states = []
    for optimizer_kwargs in ({"foreach": False}, None):  # one after the other: the same RNG stream
        model = algo(
            "MlpPolicy", "CartPoleSafe-v0", learning_starts=100, batch_size=64, seed=1,
            policy_kwargs={"net_arch": [64, 64], "optimizer_kwargs": optimizer_kwargs},
        )  # fmt: skip
        model.learn(150)
        states.append({key: value.clone() for key, value in model.policy.state_dict().items()})
    loop, fused = states
    initial = algo("MlpPolicy", "CartPoleSafe-v0", seed=1, policy_kwargs={"net_arch": [64, 64]}).policy.state_dict()
    for key, value in loop.items():
        th.testing.assert_close(fused[key], value, rtol=0, atol=1e-6, msg=key)
    assert any(not th.equal(initial[key], value) for key, value in loop.items()), "the networks moved"


def test_positional_arguments_mean_what_they_mean_for_sac():
    model = LSAC("MlpPolicy", pendulum(), 3e-4, 1_000_000, 50)
    assert model.buffer_size == 1_000_000 and model.learning_starts == 50
    assert model.actor_learning_rate == 1e-4


def test_lyapunov_value_shape_and_average():
    model = small_lsac(lyapunov_output="relu")
    constant_lyapunov(model.lyapunov, 1.25)
    obs = np.random.default_rng(0).normal(size=(7, 3)).astype(np.float32)
    values = model.lyapunov_value(obs, n_action_samples=4)
    assert values.shape == (7,)
    np.testing.assert_allclose(values, 1.25)
    trained = small_lsac()
    assert np.all(trained.lyapunov_value(obs) >= 0.0)
    assert trained.lyapunov_value(obs[0]).shape == (1,)
    with pytest.raises(ValueError, match="n_action_samples"):
        trained.lyapunov_value(obs, n_action_samples=0)


# --- errors ---


@pytest.mark.parametrize(
    "kwargs, error, match",
    [
        ({"alpha3": 0.0}, ValueError, "alpha3"),
        ({"alpha3": -1.0}, ValueError, "alpha3"),
        ({"eta": -0.1}, ValueError, "eta"),
        ({"lambda_max": 0.0}, ValueError, "lambda_max"),
        ({"lambda_init": 100.0}, ValueError, "lambda_init"),
        ({"lambda_learning_rate": -1.0}, ValueError, "lambda_learning_rate"),
        ({"lambda_parameterization": "exp"}, ValueError, "lambda_parameterization"),
        ({"lambda_init": 0.0, "lambda_parameterization": "log"}, ValueError, "lambda_init"),
        ({"lyapunov_candidate": "norm"}, ValueError, "lyapunov_candidate"),
        ({"lyapunov_output": "abs"}, ValueError, "lyapunov_output"),
        ({"edge_batch_size": 0}, ValueError, "edge_batch_size"),
        ({"lyapunov_learning_rate": 0.0}, ValueError, "lyapunov_learning_rate"),
        ({"n_steps": 3}, ValueError, "n_steps"),
        ({"optimize_memory_usage": True}, ValueError, "optimize_memory_usage"),
        ({"replay_buffer_class": ReplayBuffer}, TypeError, "CostReplayBuffer"),
        ({"policy_kwargs": {"lyapunov_output": "relu"}}, ValueError, "lyapunov_output"),
    ],
)
def test_bad_configuration_is_a_clear_error(kwargs, error, match):
    with pytest.raises(error, match=match):
        small_lsac(**kwargs)


def test_discrete_actions_are_rejected():
    env = CostInfoWrapper(gym.make("CartPole-v1"), cost_fn=lambda obs, action, info: 0.0)
    with pytest.raises(AssertionError, match="action spaces"):
        LSAC("MlpPolicy", env)


class DictObsEnv(gym.Env):
    observation_space = gym.spaces.Dict({"x": gym.spaces.Box(-1.0, 1.0, shape=(2,))})
    action_space = gym.spaces.Box(-1.0, 1.0, shape=(1,))

    def reset(self, *, seed=None, options=None):
        return self.observation_space.sample(), {"cost": 0.0}

    def step(self, action):
        return self.observation_space.sample(), 0.0, False, False, {"cost": 0.0}


def test_dict_observations_are_rejected():
    with pytest.raises(ValueError, match="dict observation space"):  # SB3's own check
        LSAC("MlpPolicy", DictObsEnv())
    with pytest.raises(ValueError, match="MultiInputPolicy"):  # not among LSAC's policy aliases
        LSAC("MultiInputPolicy", DictObsEnv())


def test_missing_cost_names_the_env():
    model = LSAC("MlpPolicy", gym.make("Pendulum-v1"), learning_starts=10, policy_kwargs=SMALL)
    with pytest.raises(MissingCostError, match="Pendulum-v1"):
        model.learn(20)


# --- learning, logs, VecEnv ---


def test_learn_logs_and_multiple_envs():
    vec_env = DummyVecEnv([lambda: pendulum(0.0), lambda: pendulum(0.0)])
    model = small_lsac(vec_env, train_freq=2, gradient_steps=3, edge_batch_size=16)
    model.set_logger(configure(None, []))
    model.learn(400)
    logs = model.logger.name_to_value
    for key in ("train/lambda", "train/lyapunov_loss", "train/lyapunov_delta", "train/edge_buffer_size"):
        assert key in logs
    assert logs["train/edge_buffer_size"] == model.replay_buffer.edge_size > 0
    assert model.num_timesteps == 400
    # train_freq=2 steps of 2 envs: a rollout every 4 timesteps, trained once past learning_starts (52, ..., 400).
    assert model._n_updates == 3 * ((400 - 52) // 4 + 1)


def test_rollout_cost_logs_are_recorded():
    model = small_lsac(pendulum(0.0, max_episode_steps=40))
    model.set_logger(configure(None, []))
    recorded = {}
    original = model.logger.dump

    def dump(step=0):
        recorded.update(model.logger.name_to_value)
        original(step)

    model.logger.dump = dump  # type: ignore[method-assign]
    model.learn(100, log_interval=1)
    assert recorded["rollout/ep_cost_mean"] > 0.0
    assert "rollout/ep_violations_mean" in recorded


ENV_IDS = sorted(SAFE_ENVS)


@pytest.mark.parametrize("env_id", ENV_IDS)
def test_short_learn_on_every_safe_env(env_id):
    try:
        env = gym.make(env_id)
    except (ImportError, ModuleNotFoundError, gym.error.Error) as exc:  # the environments land one by one
        pytest.skip(f"{env_id} is not available yet: {exc}")
    model = LSAC("MlpPolicy", env, learning_starts=40, batch_size=16, buffer_size=2000, policy_kwargs=SMALL, seed=0)
    model.learn(200)
    assert model.num_timesteps == 200
    obs, _ = env.reset(seed=0)
    assert model.lyapunov_value(obs[None], n_action_samples=2).shape == (1,)


# --- save / load ---


def test_a_model_saved_with_another_head_loads_with_it(tmp_path):
    model = small_lsac(lyapunov_output="square")
    model.save(tmp_path / "square.zip")
    loaded = LSAC.load(tmp_path / "square.zip", env=pendulum())
    assert loaded.lyapunov_output == "square" and loaded.lyapunov.head.out_features == model.lyapunov.head.out_features > 1
    obs, action = th.randn(5, 3), th.rand(5, 1) * 2 - 1
    th.testing.assert_close(model.lyapunov(obs, action), loaded.lyapunov(obs, action))


@pytest.mark.parametrize("parameterization", ["linear", "log"])
def test_save_load_round_trip_and_resume(tmp_path, parameterization):
    env = pendulum(0.0)
    model = small_lsac(env, lambda_learning_rate=0.05, lambda_parameterization=parameterization)
    model.learn(300)
    assert model.replay_buffer.edge_size >= model.batch_size  # lambda and the edge buffer have moved
    assert model.lagrange.value.item() != pytest.approx(0.8)
    model.save(tmp_path / "lsac.zip")
    model.save_replay_buffer(tmp_path / "buffer.pkl")

    # tests/test_run.py checks the saved networks, optimizers and multiplier; here: the buffer and resuming
    loaded = LSAC.load(tmp_path / "lsac.zip", env=pendulum(0.0))
    assert loaded.actor.optimizer.param_groups[0]["lr"] == pytest.approx(1e-4)
    loaded.load_replay_buffer(tmp_path / "buffer.pkl")
    np.testing.assert_array_equal(loaded.replay_buffer.costs, model.replay_buffer.costs)
    for mine_idx, their_idx in zip(model.replay_buffer.edge_indices(), loaded.replay_buffer.edge_indices(), strict=True):
        np.testing.assert_array_equal(mine_idx, their_idx)

    # Resuming is training on uninterrupted: the same environment state and seeds give the same model.
    steps_before = model.num_timesteps
    model.set_env(pendulum(0.0))  # a fresh environment for both (the loaded model's is new)
    for algo in (model, loaded):
        algo.set_random_seed(7)
        algo.learn(200, reset_num_timesteps=False)
    assert loaded.num_timesteps == model.num_timesteps == steps_before + 200
    assert loaded._n_updates == model._n_updates
    state_dicts, tensors = model._get_torch_save_params()
    for name in [*state_dicts, *tensors]:
        mine, theirs = recursive_getattr(model, name), recursive_getattr(loaded, name)
        if isinstance(mine, th.Tensor):
            th.testing.assert_close(mine, theirs, rtol=0, atol=0, msg=name)
        else:  # modules (actor, critics, Lyapunov critic, targets, lambda) and optimizers
            th.testing.assert_close(mine.state_dict(), theirs.state_dict(), rtol=0, atol=0, msg=name)
    for field in ("observations", "costs", "in_edge", "next_in_edge"):
        np.testing.assert_array_equal(getattr(model.replay_buffer, field), getattr(loaded.replay_buffer, field))
    np.testing.assert_array_equal(
        np.sort(model.replay_buffer.edge_indices()[0]), np.sort(loaded.replay_buffer.edge_indices()[0])
    )


def test_loading_a_buffer_with_another_eta_is_an_error(tmp_path):
    model = small_lsac(eta=0.0)
    model.save_replay_buffer(tmp_path / "buffer.pkl")
    other = small_lsac(eta=0.3)
    with pytest.raises(ValueError, match="eta"):
        other.load_replay_buffer(tmp_path / "buffer.pkl")


def test_exported_at_package_level():
    assert sb3_lyapunov.LSAC is LSAC
    assert "LSAC" in sb3_lyapunov.__all__
