"""Bad input never damages a model: NaN/inf data, losses and gradients, argument checks, thread safety (issue 16)."""

from __future__ import annotations

import copy
import math
import os
import sys
import threading
import warnings
from typing import Any

import gymnasium as gym
import numpy as np
import pytest
import torch as th
from gymnasium import spaces
from stable_baselines3.common.callbacks import BaseCallback
from stable_baselines3.common.logger import configure
from stable_baselines3.common.save_util import recursive_getattr
from stable_baselines3.common.vec_env import DummyVecEnv
from torch.distributions import Distribution

import sb3_lyapunov.lsac.lsac as lsac_module
from sb3_lyapunov import CPO, LCPO, LSAC, SSAC
from sb3_lyapunov.common.cost import CostInfoWrapper, reset_costs
from sb3_lyapunov.common.validation import check_finite_data, check_interval, check_unit_interval

OFF_POLICY = (LSAC, SSAC)
ON_POLICY = (LCPO, CPO)
SMALL = {"net_arch": [16, 16]}


class ScriptedEnv(gym.Env):
    """
    A 3-D random walk with cost ``|x_0|``; one entry of one step can be made bad (NaN/inf observation, terminal
    observation or reward) and ``reset`` reports ``reset_cost``.
    """

    observation_space = spaces.Box(-np.inf, np.inf, (3,), np.float32)
    action_space = spaces.Box(-1.0, 1.0, (1,), np.float32)

    def __init__(
        self, bad_step: int | None = None, field: str = "observation", value: float = math.nan, reset_cost: Any = 0.0
    ):
        self.bad_step, self.field, self.value, self.reset_cost = bad_step, field, value, reset_cost
        self.episode_length = 10
        self.total_steps = 0

    def reset(self, *, seed: int | None = None, options: dict | None = None) -> tuple[np.ndarray, dict]:
        super().reset(seed=seed)
        self.t = 0
        self.state = self.np_random.normal(size=3).astype(np.float32)
        return self.state.copy(), {"cost": self.reset_cost}

    def step(self, action: np.ndarray) -> tuple[np.ndarray, float, bool, bool, dict]:
        self.t += 1
        self.total_steps += 1
        self.state = (0.9 * self.state + 0.1 * float(action[0]) + 0.05 * self.np_random.normal(size=3)).astype(np.float32)
        obs, reward = self.state.copy(), -float(self.state[0] ** 2)
        bad = self.total_steps == self.bad_step
        if bad and self.field in ("observation", "terminal observation"):
            obs[1] = self.value
        if bad and self.field == "reward":
            reward = self.value
        terminal = self.t >= self.episode_length or (bad and self.field == "terminal observation")
        return obs, reward, terminal, False, {"cost": abs(float(self.state[0]))}


def make(algo: type, env: gym.Env | None = None, **kwargs: Any) -> Any:
    env = env if env is not None else ScriptedEnv()
    if algo in OFF_POLICY:
        params = {"learning_starts": 50, "batch_size": 32, "buffer_size": 1000, "policy_kwargs": SMALL, "seed": 0}
    else:
        params = {"n_steps": 64, "batch_size": 32, "n_critic_updates": 1, "seed": 0}
    return algo("MlpPolicy", env, device="cpu", **{**params, **kwargs})


def trained(algo: type, **kwargs: Any) -> Any:
    """A small model after 100 steps of learning, with a silent logger (for direct ``train()`` calls)."""
    model = make(algo, **kwargs)
    model.learn(100)
    model.set_logger(configure(None, []))
    return model


def nan_actor_gradient(model: Any) -> Any:
    """:return: The hook handle that makes the gradient of the actor's mean layer NaN (``.remove()`` it)."""
    return model.actor.mu.weight.register_hook(lambda grad: grad * math.nan)


def trainable_state(model: Any) -> dict[str, Any]:
    """Deep copy of everything SB3 saves of a model's torch state (modules, optimizers, loose tensors)."""
    state_dicts, tensors = model._get_torch_save_params()
    state = {name: copy.deepcopy(recursive_getattr(model, name).state_dict()) for name in state_dicts}
    state.update({name: recursive_getattr(model, name).detach().clone() for name in tensors})
    return state


def assert_same_state(first: dict[str, Any], second: dict[str, Any]) -> None:
    assert first.keys() == second.keys()
    for name in first:
        th.testing.assert_close(first[name], second[name], rtol=0, atol=0, msg=lambda m, _name=name: f"{_name}: {m}")


# --- 1. NaN/inf in a minibatch, a loss or a gradient never reaches the model ---


def assert_finite_state(state: dict[str, Any]) -> None:
    for name, value in state.items():
        tensors = [value] if isinstance(value, th.Tensor) else list(_tensors(value))
        assert all(bool(th.isfinite(t).all()) for t in tensors if t.is_floating_point()), f"{name} holds NaN/inf"


def _tensors(tree: Any) -> Any:
    if isinstance(tree, th.Tensor):
        yield tree
    elif isinstance(tree, dict):
        for value in tree.values():
            yield from _tensors(value)
    elif isinstance(tree, (list, tuple)):
        for value in tree:
            yield from _tensors(value)


#: ``finite_check`` -> the message's wording: "step" stops before the failing optimizer step, "call" restores the state.
CHECKS = {"step": "every optimizer step is checked", "call": "restored"}


@pytest.mark.parametrize("algo", OFF_POLICY)
@pytest.mark.parametrize("gradient_steps", [1, 4])
@pytest.mark.parametrize("finite_check", CHECKS)
def test_nan_data_in_the_replay_buffer_leaves_the_model_untouched(algo: type, gradient_steps: int, finite_check: str):
    model = trained(algo, finite_check=finite_check)
    buffer = model.replay_buffer
    buffer.next_observations[: buffer.pos : 3, 0, 1] = np.nan  # stored without the checks of add(), never acted on
    before = trainable_state(model)
    with pytest.raises(
        FloatingPointError,
        match=rf"{CHECKS[finite_check]}.*non-finite next observation .*next_observations\[0, 0, 1\].*data",
    ):
        model.train(gradient_steps=gradient_steps, batch_size=32)
    # "step": the first minibatch already holds a NaN, so the check stops the call before any optimizer step
    assert_same_state(before, trainable_state(model))
    assert 0.0 <= model.lagrange.value.item() <= model.lambda_max


def test_finite_check_auto_is_step_on_cpu_and_checked():
    assert make(LSAC).finite_guard.checks_each_step and make(SSAC, finite_check="auto").checks_each_step
    assert not make(LSAC, finite_check="call").finite_guard.checks_each_step
    with pytest.raises(ValueError, match=r"finite_check must be one of \('auto', 'step', 'call'\), got 'never'"):
        make(SSAC, finite_check="never")


@pytest.mark.parametrize("algo", OFF_POLICY)
def test_both_finite_checks_train_the_same_model(algo: type):
    states = []
    for check in CHECKS:  # each model seeds the global generators when built: build and train one at a time
        model = make(algo, finite_check=check, gradient_steps=2)
        model.learn(120)
        states.append(trainable_state(model))
    assert_same_state(*states)


@pytest.mark.parametrize("algo", OFF_POLICY)
def test_nan_gradient_with_finite_losses_leaves_the_model_untouched(algo: type):
    model = trained(algo, finite_check="call")
    before = trainable_state(model)
    hook = nan_actor_gradient(model)
    with pytest.raises(FloatingPointError, match=r"restored.*non-finite gradient reached policy\.actor\.mu\.weight"):
        model.train(gradient_steps=1, batch_size=32)
    hook.remove()
    assert_same_state(before, trainable_state(model))
    model.train(gradient_steps=2, batch_size=32)  # trains on as before
    assert np.isfinite(model.logger.name_to_value["train/actor_loss"])


@pytest.mark.parametrize("algo", OFF_POLICY)
def test_nan_gradient_stops_the_step_that_would_apply_it(algo: type):
    model = trained(algo, finite_check="step")
    before = trainable_state(model)
    hook = nan_actor_gradient(model)
    with pytest.raises(
        FloatingPointError,
        match=r"the actor step after update 50;.*non-finite gradient of policy\.actor\.mu\.weight \(the actor loss",
    ):
        model.train(gradient_steps=1, batch_size=32)
    hook.remove()
    after = trainable_state(model)
    assert_finite_state(after)
    # the entropy and critic steps before it were taken; the actor and its optimizer are as before
    assert_same_state(before["actor.optimizer"], after["actor.optimizer"])
    actor = {key: value for key, value in after["policy"].items() if key.startswith("actor.")}
    assert_same_state({key: before["policy"][key] for key in actor}, actor)
    assert not th.equal(before["policy"]["critic.qf0.0.weight"], after["policy"]["critic.qf0.0.weight"])
    model.train(gradient_steps=2, batch_size=32)  # trains on as before
    assert np.isfinite(model.logger.name_to_value["train/actor_loss"])


@pytest.mark.parametrize("finite_check", CHECKS)
def test_diverged_losses_name_the_first_one_and_leave_the_critic_untouched(finite_check: str):
    model = trained(LSAC, finite_check=finite_check)
    buffer = model.replay_buffer
    buffer.rewards[: buffer.pos, 0] = 1e38  # finite data whose squared TD error overflows
    before = trainable_state(model)
    message = {
        "call": r"restored.*First non-finite: the mean train/critic_loss=inf",
        "step": r"the critic step after update 50;.*First non-finite: the critic loss inf",
    }[finite_check]
    with pytest.raises(FloatingPointError, match=message):
        model.train(gradient_steps=1, batch_size=32)
    after = trainable_state(model)
    assert_finite_state(after)
    if finite_check == "call":
        assert_same_state(before, after)
    else:  # the entropy step before it was taken, not the critic's
        assert_same_state(before["critic.optimizer"], after["critic.optimizer"])
        critic = {key: value for key, value in after["policy"].items() if key.startswith("critic.")}
        assert_same_state({key: before["policy"][key] for key in critic}, critic)


class CorruptRollout(BaseCallback):
    """At the end of the first rollout: record the model's state, then put a NaN into one buffer field."""

    def __init__(self, field: str) -> None:
        super().__init__()
        self.field = field
        self.before: dict[str, Any] | None = None

    def _on_step(self) -> bool:
        return True

    def _on_rollout_end(self) -> None:
        if self.before is None:
            self.before = trainable_state(self.model)
            getattr(self.model.rollout_buffer, self.field)[5, 0] = np.nan


@pytest.mark.parametrize(("algo", "field"), [(LCPO, "observations"), (LCPO, "costs"), (CPO, "observations")])
def test_nan_data_in_the_rollout_leaves_the_model_untouched(algo: type, field: str):
    model = make(algo)
    callback = CorruptRollout(field)
    label = {"observations": "observation", "costs": "cost"}[field]
    with pytest.raises(FloatingPointError, match=rf"restored.*non-finite {label} \({field}\[.*data"):
        model.learn(128, callback=callback)
    assert callback.before is not None
    assert_same_state(callback.before, trainable_state(model))


class _NoCallback(BaseCallback):
    def _on_step(self) -> bool:
        return True


@pytest.mark.parametrize("algo", ON_POLICY)
def test_nan_critic_gradient_in_the_trust_region_update_is_undone(algo: type):
    model = make(algo)
    model.learn(64)
    callback = _NoCallback()
    callback.init_callback(model)
    model.collect_rollouts(model.env, callback, model.rollout_buffer, model.n_steps)
    hook = next(model.policy.safety_critic.parameters()).register_hook(lambda grad: grad * math.nan)
    before = trainable_state(model)
    with pytest.raises(FloatingPointError, match="restored"):
        model.train()
    hook.remove()
    assert_same_state(before, trainable_state(model))


# --- 2. the guard's host reads, torch's own checks, two models in two threads ---

HOST_READS = ("__bool__", "__float__", "__int__", "item", "tolist", "numpy", "cpu")


def count_host_reads(monkeypatch: pytest.MonkeyPatch) -> list[str]:
    """
    Record every read of a tensor's value by the host outside torch (torch.optim reads Adam's step counters, host
    tensors by design; torch.distributions checks the actor's arguments, as in SB3). On a GPU each recorded read
    would be a synchronisation.
    """
    reads: list[str] = []
    for name in HOST_READS:
        original = getattr(th.Tensor, name)

        def read(self, *args, _name=name, _original=original, **kwargs):
            caller = sys._getframe(1).f_code.co_filename
            if f"torch{os.sep}" not in caller:
                reads.append(f"{_name} in {caller}")
            return _original(self, *args, **kwargs)

        monkeypatch.setattr(th.Tensor, name, read)
    return reads


@pytest.mark.parametrize("algo", OFF_POLICY)
def test_call_check_reads_the_host_once_per_train_call(algo: type, monkeypatch: pytest.MonkeyPatch) -> None:
    model = trained(algo, finite_check="call", edge_batch_size=16) if algo is LSAC else trained(algo, finite_check="call")
    if isinstance(model, LSAC):
        assert model.replay_buffer.edge_size >= 16, "the test needs the edge minibatch active"
    with monkeypatch.context() as patch:
        reads = count_host_reads(patch)
        counts = []
        for gradient_steps in (1, 6):
            reads.clear()
            model.train(gradient_steps=gradient_steps, batch_size=32)
            counts.append(len(reads))
    assert counts == [1, 1], "the logs and the trained parameters are read once per train() call, whatever the steps"


@pytest.mark.parametrize("algo", OFF_POLICY)
@pytest.mark.parametrize("finite_check", CHECKS)
def test_non_finite_networks_are_a_clear_error(algo: type, finite_check: str) -> None:
    model = trained(algo, finite_check=finite_check)
    with th.no_grad():
        model.actor.mu.weight.fill_(float("nan"))
    with pytest.raises(ValueError, match="invalid values"):  # torch's argument check of the actor's distribution
        model.train(gradient_steps=2, batch_size=32)


@pytest.mark.skipif(not th.cuda.is_available(), reason="needs a CUDA device")
def test_lsac_trains_on_cuda() -> None:
    model = make(LSAC, device="cuda", learning_starts=64)
    assert not model.checks_each_step, "finite_check='auto' is 'call' on a GPU"
    model.learn(200)
    assert model.critic.q_networks[0][0].weight.device.type == "cuda"


def test_two_models_training_in_two_threads_leave_torch_checks_on():
    models = [make(LSAC, learning_starts=20, seed=seed) for seed in (0, 1)]
    seen: list[bool] = []
    for model in models:  # what torch's global default is while the gradient steps run
        model.critic.register_forward_hook(lambda *_: seen.append(Distribution._validate_args))
    errors: list[BaseException] = []

    def learn(model: LSAC) -> None:
        try:
            model.learn(150)
        except BaseException as error:  # pragma: no cover - reported below
            errors.append(error)

    threads = [threading.Thread(target=learn, args=(model,)) for model in models]
    for thread in threads:
        thread.start()
    for thread in threads:
        thread.join()
    assert not errors
    assert seen and all(seen), "the global default of torch.distributions was switched during training"
    assert Distribution._validate_args is True
    for model in models:
        with pytest.raises(ValueError, match="loc"):  # as SB3: torch's check of the actor's distribution
            model.predict(np.full((1, 3), np.nan, dtype=np.float32))


# --- 3. argument checks: the same message form in all four algorithms ---


@pytest.mark.parametrize("algo", OFF_POLICY)
@pytest.mark.parametrize(
    ("kwargs", "message"),
    [
        ({"gamma": 1.5}, "gamma must be in [0, 1], got 1.5"),
        ({"batch_size": 0}, "batch_size must be an integer >= 1, got 0"),
        ({"buffer_size": 0}, "buffer_size must be an integer >= 1, got 0"),
        ({"learning_starts": -1}, "learning_starts must be an integer >= 0, got -1"),
        ({"tau": 0.0}, "tau must be in (0, 1], got 0.0"),
        ({"learning_rate": 0.0}, "learning_rate must be a finite number > 0 or a schedule (callable), got 0.0"),
        ({"actor_learning_rate": math.nan}, "actor_learning_rate must be a finite number > 0 or a schedule"),
        ({"train_freq": 0}, "train_freq must be an integer >= 1, got 0"),
        ({"train_freq": (1, "epoch")}, "train_freq must be an integer >= 1 or a pair"),
        ({"gradient_steps": 0}, "gradient_steps must be an integer >= 1 or -1"),
        ({"target_update_interval": 0}, "target_update_interval must be an integer >= 1, got 0"),
        ({"ent_coef": -0.1}, "ent_coef must be a finite number >= 0, got -0.1"),
        ({"target_entropy": math.nan}, "target_entropy must be a finite number, got nan"),
        ({"lambda_max": 0.0}, "lambda_max must be a finite number > 0, got 0.0"),
        ({"lambda_init": 100.0}, "lambda_init must be in [0.008, 80], got 100.0"),
        (
            {"lambda_learning_rate": -1.0},
            "lambda_learning_rate must be a finite number > 0 or a schedule (callable), got -1.0",
        ),
        ({"lambda_parameterization": "exp"}, "lambda_parameterization must be one of ('log', 'linear'), got 'exp'"),
    ],
)
def test_off_policy_arguments_are_checked(algo: type, kwargs: dict[str, Any], message: str):
    with pytest.raises(ValueError, match="^" + re_escape(f"{algo.__name__}: {message}")):
        make(algo, **kwargs)


@pytest.mark.parametrize(
    ("algo", "kwargs", "message"),
    [
        (LSAC, {"eta": -1.0}, "eta must be a finite number >= 0, got -1.0"),
        (LSAC, {"alpha3": 0.0}, "alpha3 must be a finite number > 0, got 0.0"),
        (LSAC, {"lyapunov_learning_rate": -1.0}, "lyapunov_learning_rate must be a finite number > 0 or a schedule"),
        (LSAC, {"edge_batch_size": 0}, "edge_batch_size must be an integer >= 1, got 0"),
        (LSAC, {"edge_batch_size": 2000}, "edge_batch_size must be <= buffer_size"),
        (
            LSAC,
            {"batch_size": 2000},
            "edge_batch_size must be <= buffer_size (D_Delta is part of the replay buffer), got batch_size=2000",
        ),
        (LSAC, {"lyapunov_candidate": "norm"}, "lyapunov_candidate must be one of ('value', 'cost'), got 'norm'"),
        (SSAC, {"cost_gamma": 1.0}, "cost_gamma must be in [0, 1), got 1.0"),
        (SSAC, {"cost_limit": -1.0}, "cost_limit must be a finite number >= 0, got -1.0"),
        (LCPO, {"gamma": 1.5}, "gamma must be in [0, 1], got 1.5"),
        (LCPO, {"batch_size": 0}, "batch_size must be an integer >= 1, got 0"),
        (LCPO, {"n_steps": 0}, "n_steps must be an integer >= 1, got 0"),
        (LCPO, {"target_kl": 0.0}, "target_kl must be a finite number > 0, got 0.0"),
        (LCPO, {"alpha3": -1.0}, "alpha3 must be a finite number > 0, got -1.0"),
        (LCPO, {"safety_gamma": 1.0}, "safety_gamma must be in [0, 1), got 1.0"),
        (LCPO, {"line_search_shrinking_factor": 1.0}, "line_search_shrinking_factor must be in (0, 1), got 1.0"),
        (LCPO, {"eta": math.inf}, "eta must be a finite number >= 0, got inf"),
        (CPO, {"cost_limit": math.nan}, "cost_limit must be a finite number >= 0, got nan"),
        (CPO, {"cost_gae_lambda": 2.0}, "cost_gae_lambda must be in [0, 1], got 2.0"),
        (CPO, {"n_critic_updates": -1}, "n_critic_updates must be an integer >= 0, got -1"),
    ],
)
def test_algorithm_arguments_are_checked_with_the_same_message_form(algo: type, kwargs: dict[str, Any], message: str):
    with pytest.raises(ValueError, match="^" + re_escape(f"{algo.__name__}: {message}")):
        make(algo, **kwargs)


def re_escape(text: str) -> str:
    import re

    return re.escape(text)


def test_validation_helpers():
    assert check_unit_interval("X", "gamma", 1) == 1.0 and isinstance(check_unit_interval("X", "gamma", 1), float)
    with pytest.raises(ValueError, match=r"^X: gamma must be in \[0, 1\), got 1.0$"):
        check_unit_interval("X", "gamma", 1.0, open_high=True)
    with pytest.raises(ValueError, match=r"^X: tau must be in \(0, 1\], got True$"):
        check_interval("X", "tau", True, 0.0, 1.0, open_low=True)
    check_finite_data("X", "at step 3", observations=np.zeros((2, 3)), rewards=np.zeros(2))
    with pytest.raises(ValueError, match=r"^X: non-finite reward from env 1 at step 3: inf$"):
        check_finite_data("X", "at step 3", observations=np.zeros((2, 3)), rewards=np.array([0.0, np.inf]))


def test_lsac_warns_once_and_logs_while_the_edge_buffer_is_too_small(monkeypatch: pytest.MonkeyPatch):
    monkeypatch.setattr(lsac_module, "EDGE_WARNING_STEPS", 60)
    model = make(LSAC, learning_starts=20, buffer_size=1000, edge_batch_size=1000)
    model.set_logger(configure(None, []))
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")
        model.learn(150)
    frozen = [w for w in caught if "D_Delta" in str(w.message)]
    assert len(frozen) == 1
    assert "lambda stays at 0.8" in str(frozen[0].message) and "edge_batch_size=1000" in str(frozen[0].message)
    assert model.edge_steps_skipped == 130
    assert model.logger.name_to_value["train/edge_steps_skipped"] == 130
    assert model.lagrange.value.item() == pytest.approx(0.8)


# --- 4. reset's cost is validated as a step's ---


@pytest.mark.parametrize("algo", [*OFF_POLICY, *ON_POLICY])
@pytest.mark.parametrize("cost", [math.nan, -1.0, math.inf])
def test_bad_reset_cost_is_the_step_cost_error(algo: type, cost: float):
    model = make(algo, env=ScriptedEnv(reset_cost=cost))
    with pytest.raises(ValueError, match=r"reported info\['cost'\] = .* in reset\(\); the cost must be a finite number >= 0"):
        model.learn(20)


def test_reset_costs_reads_valid_costs_and_defaults_to_zero():
    env = DummyVecEnv([lambda: ScriptedEnv(reset_cost=0.5), lambda: CostInfoWrapper(gym.make("Pendulum-v1"), lambda *_: 0.0)])
    env.reset()
    np.testing.assert_array_equal(reset_costs(env), [0.5, 0.0])
    env.unwrapped.reset_infos[0]["cost"] = -1.0  # type: ignore[attr-defined]
    with pytest.raises(ValueError, match=r"'ScriptedEnv'.*= -1.0 in reset\(\)"):
        reset_costs(env)


# --- 5. NaN/inf observations and rewards are named where they enter ---


@pytest.mark.parametrize("algo", [*OFF_POLICY, *ON_POLICY])
@pytest.mark.parametrize(
    ("field", "value", "named"),
    [
        ("observation", math.nan, "next observation"),
        ("terminal observation", math.inf, "next observation"),
        ("reward", math.nan, "reward"),
    ],
)
def test_bad_observations_and_rewards_are_named_where_they_enter(algo: type, field: str, value: float, named: str):
    model = make(algo, env=ScriptedEnv(bad_step=7, field=field, value=value))
    with pytest.raises(ValueError, match=rf"^{algo.__name__}: non-finite {named} from env 0 at step 7: "):
        model.learn(100)
