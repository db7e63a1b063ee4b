"""Stacked critic ensembles against separate SB3 modules with the same weights."""

import copy
import os
import sys

import gymnasium as gym
import numpy as np
import pytest
import torch as th
from stable_baselines3.common.logger import configure
from stable_baselines3.common.policies import ContinuousCritic
from stable_baselines3.common.torch_layers import FlattenExtractor, create_mlp
from stable_baselines3.common.utils import polyak_update
from torch import nn
from torch.distributions import Distribution
from torch.nn import functional as F

from sb3_lyapunov import LSAC, SSAC
from sb3_lyapunov.common.cost import CostInfoWrapper
from sb3_lyapunov.common.ensemble import (
    EnsembleContinuousCritic,
    StackedMLP,
    export_members,
    foreach_optimizer_kwargs,
    fused_adam_available,
    linear_layers,
    load_members,
    polyak_update_foreach,
)

OBS_DIM, ACT_DIM, BATCH = 5, 2, 32
ATOL, RTOL = 1e-5, 1e-5


def close(a: th.Tensor, b: th.Tensor) -> bool:
    return th.allclose(a, b, atol=ATOL, rtol=RTOL)


class LyapunovLike(nn.Module):
    """Reference: hidden MLP + a wide linear head whose outputs are summed as squares (the LAC form)."""

    def __init__(self, input_dim: int, net_arch: list[int]) -> None:
        super().__init__()
        self.net = nn.Sequential(*create_mlp(input_dim, -1, net_arch, nn.ReLU))
        self.head = nn.Linear(net_arch[-1], net_arch[-1])

    def forward(self, x: th.Tensor) -> th.Tensor:
        return self.head(self.net(x)).square().sum(dim=1, keepdim=True)


def sb3_critic(n_critics: int = 2, net_arch: list[int] | None = None) -> ContinuousCritic:
    obs_space = gym.spaces.Box(-1, 1, (OBS_DIM,))
    act_space = gym.spaces.Box(-1, 1, (ACT_DIM,))
    extractor = FlattenExtractor(obs_space)
    return ContinuousCritic(obs_space, act_space, net_arch or [16, 16], extractor, OBS_DIM, n_critics=n_critics)


def batch(seed: int = 0) -> tuple[th.Tensor, th.Tensor, th.Tensor]:
    gen = th.Generator().manual_seed(seed)
    return (
        th.randn(BATCH, OBS_DIM, generator=gen),
        th.rand(BATCH, ACT_DIM, generator=gen) * 2 - 1,
        th.randn(BATCH, 1, generator=gen),
    )


def stacked_grads(stacked: StackedMLP, member: int) -> list[tuple[th.Tensor, th.Tensor]]:
    """Gradients of one member in the nn.Linear layout."""
    grads = []
    for layer_index, (weight, bias) in enumerate(zip(stacked.hidden_weights, stacked.hidden_biases, strict=True)):
        assert weight.grad is not None and bias.grad is not None, f"hidden layer {layer_index} has no gradient"
        grads.append((weight.grad[member].t(), bias.grad[member, 0]))
    group = next(g for g, (a, b) in enumerate(stacked.groups) if a <= member < b)
    index = member - stacked.groups[group][0]
    out_w, out_b = stacked.output_weights[group], stacked.output_biases[group]
    assert out_w.grad is not None and out_b.grad is not None
    grads.append((out_w.grad[index].t(), out_b.grad[index, 0]))
    return grads


def test_twin_q_outputs_losses_gradients_match_sb3() -> None:
    th.manual_seed(0)
    critic = sb3_critic()
    ensemble = StackedMLP(2, OBS_DIM + ACT_DIM, [16, 16])
    load_members(ensemble, critic.q_networks)
    obs, actions, target = batch()

    ref = critic(obs, actions)
    ref_loss = 0.5 * sum(F.mse_loss(q, target) for q in ref)
    ref_loss.backward()
    out = ensemble(th.cat([obs, actions], dim=1))
    assert out.shape == (2, BATCH, 1)
    loss = 0.5 * F.mse_loss(out, target.unsqueeze(0).expand(2, -1, -1), reduction="none").mean(dim=(1, 2)).sum()
    loss.backward()

    for k in range(2):
        assert close(out[k], ref[k])
    assert close(loss, ref_loss)
    for k, q_net in enumerate(critic.q_networks):
        for layer, (grad_w, grad_b) in zip(linear_layers(q_net), stacked_grads(ensemble, k), strict=True):
            assert layer.weight.grad is not None and layer.bias.grad is not None
            assert close(grad_w, layer.weight.grad)
            assert close(grad_b, layer.bias.grad)
    # the loss gradient is not trivially zero
    assert ensemble.hidden_weights[0].grad is not None and ensemble.hidden_weights[0].grad.abs().sum() > 0


@pytest.mark.parametrize("transform", ["relu", "softplus"])
def test_three_members_with_lyapunov_transforms(transform: str) -> None:
    """Q1, Q2 (identity) and a non-negative third member, each compared with its own SB3-style module."""
    th.manual_seed(1)
    q_nets = [nn.Sequential(*create_mlp(OBS_DIM + ACT_DIM, 1, [16, 16])) for _ in range(3)]
    ensemble = StackedMLP(3, OBS_DIM + ACT_DIM, [16, 16], output_transforms=["identity", "identity", transform])
    load_members(ensemble, q_nets)
    obs, actions, target = batch(1)
    x = th.cat([obs, actions], dim=1)
    act = F.relu if transform == "relu" else F.softplus
    refs = [q_nets[0](x), q_nets[1](x), act(q_nets[2](x))]
    out = ensemble(x)
    for k in range(3):
        assert close(out[k], refs[k])
    assert (out[2] >= 0).all()
    # one combined loss on disjoint members = the separate losses
    sum(F.mse_loss(r, target) for r in refs).backward()
    F.mse_loss(out, target.unsqueeze(0).expand(3, -1, -1), reduction="none").mean(dim=(1, 2)).sum().backward()
    for k in range(3):
        for layer, (grad_w, grad_b) in zip(linear_layers(q_nets[k]), stacked_grads(ensemble, k), strict=True):
            assert close(grad_w, layer.weight.grad)
            assert close(grad_b, layer.bias.grad)


def test_square_sum_member_with_wide_head_matches_reference() -> None:
    """Twin Q heads (16 -> 1) and a Lyapunov head (16 -> 16, sum of squares) in one ensemble."""
    th.manual_seed(2)
    q_nets = [nn.Sequential(*create_mlp(OBS_DIM + ACT_DIM, 1, [16, 16])) for _ in range(2)]
    lyap = LyapunovLike(OBS_DIM + ACT_DIM, [16, 16])
    ensemble = StackedMLP(
        3, OBS_DIM + ACT_DIM, [16, 16], output_dims=[1, 1, 16], output_transforms=["identity", "identity", "square_sum"]
    )
    assert ensemble.groups == [(0, 2), (2, 3)]
    load_members(ensemble, [*q_nets, lyap])
    obs, actions, target = batch(2)
    x = th.cat([obs, actions], dim=1)
    out = ensemble(x)
    refs = [q_nets[0](x), q_nets[1](x), lyap(x)]
    for k in range(3):
        assert close(out[k], refs[k])
    # hand check of the square-sum output on one row
    with th.no_grad():
        h = lyap.net(x[:1])
        assert th.allclose(out[2, 0, 0], (lyap.head(h) ** 2).sum(), rtol=RTOL)
    sum(F.mse_loss(r, target) for r in refs).backward()
    F.mse_loss(out, target.unsqueeze(0).expand(3, -1, -1), reduction="none").mean(dim=(1, 2)).sum().backward()
    for k, module in enumerate([*q_nets, lyap]):
        for layer, (grad_w, grad_b) in zip(linear_layers(module), stacked_grads(ensemble, k), strict=True):
            assert close(grad_w, layer.weight.grad)
            assert close(grad_b, layer.bias.grad)


def test_detach_params_gives_input_gradients_only() -> None:
    """The actor-loss path: gradients reach the actions as through SB3's critic, none reach the weights."""
    th.manual_seed(3)
    critic = sb3_critic()
    ensemble = StackedMLP(2, OBS_DIM + ACT_DIM, [16, 16])
    load_members(ensemble, critic.q_networks)
    obs, actions, _ = batch(3)
    actions_ref = actions.clone().requires_grad_(True)
    actions_new = actions.clone().requires_grad_(True)
    th.cat(critic(obs, actions_ref), dim=1).min(dim=1).values.mean().backward()
    out = ensemble(th.cat([obs, actions_new], dim=1), detach_params=True)
    out.min(dim=0).values.mean().backward()
    assert actions_ref.grad is not None and actions_new.grad is not None
    assert close(actions_new.grad, actions_ref.grad)
    assert actions_new.grad.abs().sum() > 0
    assert all(p.grad is None for p in ensemble.parameters())


def test_per_member_inputs() -> None:
    th.manual_seed(4)
    nets = [nn.Sequential(*create_mlp(OBS_DIM, 1, [8])) for _ in range(3)]
    ensemble = StackedMLP(3, OBS_DIM, [8])
    load_members(ensemble, nets)
    inputs = th.randn(3, BATCH, OBS_DIM)
    out = ensemble(inputs)
    for k in range(3):
        assert close(out[k], nets[k](inputs[k]))


def test_ensemble_continuous_critic_stands_in_for_sb3() -> None:
    th.manual_seed(5)
    critic = sb3_critic()
    ens = EnsembleContinuousCritic(
        critic.observation_space, critic.action_space, [16, 16], FlattenExtractor(critic.observation_space), OBS_DIM
    )
    load_members(ens.q_net, critic.q_networks)
    obs, actions, _ = batch(5)
    ref, out = critic(obs, actions), ens(obs, actions)
    assert isinstance(out, tuple) and len(out) == 2
    for a, b in zip(out, ref, strict=True):
        assert a.shape == (BATCH, 1)
        assert close(a, b)
    assert close(ens.q1_forward(obs, actions), critic.q1_forward(obs, actions))
    assert close(ens.forward_stacked(obs, actions), th.stack(ref))


@pytest.mark.parametrize("fused", [False, True])
def test_sac_critic_update_matches_separate_modules(fused: bool) -> None:
    """Three SAC critic steps (loss, backward, Adam) on the stacked and on the SB3 critic give the same weights."""
    if fused and not fused_adam_available("cpu"):
        pytest.skip("fused Adam not available on CPU with this torch")
    th.manual_seed(6)
    critic = sb3_critic()
    ens = EnsembleContinuousCritic(
        critic.observation_space, critic.action_space, [16, 16], FlattenExtractor(critic.observation_space), OBS_DIM
    )
    load_members(ens.q_net, critic.q_networks)
    opt_ref = th.optim.Adam(critic.parameters(), lr=1e-2)
    opt_ens = th.optim.Adam(ens.parameters(), lr=1e-2, fused=fused)
    for step in range(3):
        obs, actions, target = batch(10 + step)
        opt_ref.zero_grad()
        (0.5 * sum(F.mse_loss(q, target) for q in critic(obs, actions))).backward()
        opt_ref.step()
        opt_ens.zero_grad()
        (0.5 * sum(F.mse_loss(q, target) for q in ens(obs, actions))).backward()
        opt_ens.step()
    check = sb3_critic()
    export_members(ens.q_net, check.q_networks)
    moved = False
    for p_ref, p_ens, p_init in zip(critic.parameters(), check.parameters(), sb3_critic().parameters(), strict=True):
        assert th.allclose(p_ref, p_ens, atol=1e-5, rtol=1e-4)
        moved = moved or not th.equal(p_ref, p_init)
    assert moved


def test_load_export_round_trip_and_views() -> None:
    th.manual_seed(7)
    critic = sb3_critic(n_critics=3)
    ensemble = StackedMLP(3, OBS_DIM + ACT_DIM, [16, 16])
    load_members(ensemble, critic.q_networks)
    for k, q_net in enumerate(critic.q_networks):
        for layer, (weight, bias) in zip(linear_layers(q_net), ensemble.layer_parameters(k), strict=True):
            assert th.equal(layer.weight, weight) and th.equal(layer.bias, bias)
    other = sb3_critic(n_critics=3)
    export_members(ensemble, other.q_networks)
    for a, b in zip(critic.parameters(), other.parameters(), strict=True):
        assert th.equal(a, b)


def test_polyak_update_foreach_equals_sb3_bitwise() -> None:
    th.manual_seed(8)
    source, target_ref = sb3_critic(), sb3_critic()
    target_new = sb3_critic()
    target_new.load_state_dict(target_ref.state_dict())
    for tau in (0.005, 0.3, 1.0):
        polyak_update(source.parameters(), target_ref.parameters(), tau)
        polyak_update_foreach(source.parameters(), target_new.parameters(), tau)
        for a, b in zip(target_ref.parameters(), target_new.parameters(), strict=True):
            assert th.equal(a, b)
    # tau = 1 copied the source exactly
    for a, b in zip(source.parameters(), target_new.parameters(), strict=True):
        assert th.equal(a, b)
    # stacked parameters: a hand-computed value
    src, tgt = [th.full((2, 3, 4), 2.0)], [th.zeros(2, 3, 4)]
    polyak_update_foreach(src, tgt, 0.25)
    assert th.allclose(tgt[0], th.full((2, 3, 4), 0.5))


def test_bad_inputs_are_clear_errors() -> None:
    with pytest.raises(ValueError, match="n_members"):
        StackedMLP(0, 4, [8])
    with pytest.raises(ValueError, match="output transform"):
        StackedMLP(2, 4, [8], output_transforms=["identity", "tanh"])
    with pytest.raises(ValueError, match="output dim of 1"):
        StackedMLP(1, 4, [8], output_dims=[3])
    with pytest.raises(ValueError, match="one entry per member"):
        StackedMLP(2, 4, [8], output_dims=[1])
    ensemble = StackedMLP(2, 4, [8])
    with pytest.raises(ValueError, match=r"inputs must have shape"):
        ensemble(th.zeros(5, 3))
    with pytest.raises(ValueError, match=r"inputs must have shape"):
        ensemble(th.zeros(3, 5, 4))
    with pytest.raises(ValueError, match="expected 2 member MLPs"):
        load_members(ensemble, [nn.Sequential(nn.Linear(4, 8), nn.ReLU(), nn.Linear(8, 1))])
    with pytest.raises(ValueError, match="do not match"):
        load_members(ensemble, [nn.Sequential(nn.Linear(4, 9), nn.ReLU(), nn.Linear(9, 1))] * 2)
    with pytest.raises(IndexError, match="out of range"):
        ensemble.layer_parameters(2)
    with pytest.raises(ValueError, match="tau"):
        polyak_update_foreach([th.zeros(1)], [th.zeros(1)], 1.5)
    with pytest.raises(ValueError, match="shape"):
        polyak_update_foreach([th.zeros(2)], [th.zeros(3)], 0.5)
    with pytest.raises(ValueError, match="length"):
        polyak_update_foreach([th.zeros(2)], [], 0.5)


# --- the fast update paths of LSAC and SSAC against the plain ones, on the same batches ---


def pendulum() -> gym.Env:
    """Pendulum with a cost on the angular speed: many states are in the edge set."""
    env = gym.make("Pendulum-v1", max_episode_steps=50)
    return CostInfoWrapper(env, cost_fn=lambda obs, action, info: max(abs(float(obs[2])) - 0.5, 0.0))


def make_safe_sac(algo: type, fused_update: bool, critic_ensemble: bool = False, finite_check: str = "auto") -> LSAC | SSAC:
    return algo(
        "MlpPolicy",
        pendulum(),
        learning_starts=400,
        batch_size=32,
        buffer_size=2000,
        seed=0,
        policy_kwargs={"net_arch": [16, 16], "critic_ensemble": critic_ensemble},
        fused_update=fused_update,
        finite_check=finite_check,
    )


def recorded_grads(optimizers: dict[str, th.optim.Optimizer]) -> dict[str, list[list[th.Tensor]]]:
    """Wrap each optimizer's ``step`` to record the gradients it is given."""
    grads: dict[str, list[list[th.Tensor]]] = {name: [] for name in optimizers}
    for name, optimizer in optimizers.items():

        def step(*args, _name=name, _opt=optimizer, _orig=optimizer.step, **kwargs):
            grads[_name].append([p.grad.detach().clone() for group in _opt.param_groups for p in group["params"]])
            return _orig(*args, **kwargs)

        optimizer.step = step  # type: ignore[method-assign]
    return grads


def model_optimizers(model: LSAC | SSAC, with_critic: bool = True) -> dict[str, th.optim.Optimizer]:
    opts = {"actor": model.actor.optimizer, "lagrange": model.lagrange.optimizer}
    if with_critic:
        opts["critic"] = model.critic.optimizer
    opts["extra"] = model.lyapunov.optimizer if isinstance(model, LSAC) else model.cost_critic.optimizer
    return opts


def twin_models(algo: type, critic_ensemble: bool = False) -> tuple[LSAC | SSAC, LSAC | SSAC]:
    """A plain model and a fast one with the same weights, replay buffer (edge buffer full) and multipliers."""
    plain = make_safe_sac(algo, fused_update=False)
    plain.learn(400)  # random actions only: fills the buffer, no update yet
    fast = make_safe_sac(algo, fused_update=True, critic_ensemble=critic_ensemble)
    if critic_ensemble:
        state = {k: v for k, v in plain.policy.state_dict().items() if not k.startswith("critic")}
        missing, unexpected = fast.policy.load_state_dict(state, strict=False)
        assert all(k.startswith("critic") for k in missing) and not unexpected
        load_members(fast.critic.q_net, plain.critic.q_networks)
        load_members(fast.critic_target.q_net, plain.critic_target.q_networks)
    else:
        fast.policy.load_state_dict(plain.policy.state_dict())
    fast.replay_buffer = copy.deepcopy(plain.replay_buffer)
    for model in (plain, fast):
        model.set_logger(configure(None, []))
    with th.no_grad():
        assert plain.log_ent_coef is not None and fast.log_ent_coef is not None
        fast.log_ent_coef.copy_(plain.log_ent_coef)
        fast.lagrange.raw.copy_(plain.lagrange.raw)
    return plain, fast


def train_both(plain: LSAC | SSAC, fast: LSAC | SSAC, steps: int) -> list[tuple[dict[str, float], dict[str, float]]]:
    """Train both on the same minibatches and action noise; the logged train/ values of each step."""
    logs = []
    for step in range(steps):
        for model in (plain, fast):
            np.random.seed(100 + step)  # noqa: NPY002  (SB3's replay buffer samples with the global generator)
            th.manual_seed(100 + step)
            model.train(gradient_steps=1, batch_size=32)
        logs.append(tuple({k: v for k, v in m.logger.name_to_value.items() if k.startswith("train/")} for m in (plain, fast)))
    return logs  # type: ignore[return-value]


def assert_same_logs(logs: list[tuple[dict[str, float], dict[str, float]]], algo: type) -> None:
    expected = {"train/critic_loss", "train/actor_loss", "train/lambda"}
    expected |= {"train/lyapunov_loss", "train/lyapunov_delta"} if algo is LSAC else {"train/cost_critic_loss"}
    for plain_log, fast_log in logs:
        assert expected <= set(plain_log) and set(plain_log) == set(fast_log)
        for key, value in plain_log.items():
            assert fast_log[key] == pytest.approx(value, rel=1e-4, abs=1e-6), key


@pytest.mark.parametrize("algo", [LSAC, SSAC])
def test_fused_update_same_losses_gradients_parameters(algo: type) -> None:
    plain, fast = twin_models(algo)
    if isinstance(plain, LSAC):
        assert plain.replay_buffer.edge_size >= 32, "the test needs the edge minibatch active"
    assert plain.policy.optimizer_kwargs == {} and fast.policy.optimizer_kwargs == {"foreach": True}
    grads_plain = recorded_grads(model_optimizers(plain))
    grads_fast = recorded_grads(model_optimizers(fast))
    assert_same_logs(train_both(plain, fast, steps=3), algo)
    for name, steps in grads_plain.items():
        assert len(steps) == len(grads_fast[name]) == 3, name
        for step_plain, step_fast in zip(steps, grads_fast[name], strict=True):
            for g_plain, g_fast in zip(step_plain, step_fast, strict=True):
                assert close(g_fast, g_plain), name
            assert any(g.abs().sum() > 0 for g in step_plain), f"{name}: all-zero gradients test nothing"
    for (key, p_plain), p_fast in zip(plain.policy.state_dict().items(), fast.policy.state_dict().values(), strict=True):
        assert th.allclose(p_fast, p_plain, atol=ATOL, rtol=1e-4), key


@pytest.mark.parametrize("algo", [LSAC, SSAC])
def test_critic_ensemble_same_losses_gradients_parameters(algo: type) -> None:
    plain, fast = twin_models(algo, critic_ensemble=True)
    assert isinstance(fast.critic, EnsembleContinuousCritic) and isinstance(fast.critic_target, EnsembleContinuousCritic)
    grads_plain = recorded_grads(model_optimizers(plain, with_critic=False))
    grads_fast = recorded_grads(model_optimizers(fast, with_critic=False))
    assert_same_logs(train_both(plain, fast, steps=3), algo)
    for name, steps in grads_plain.items():  # the actor's gradient goes through the (stacked) critic
        for step_plain, step_fast in zip(steps, grads_fast[name], strict=True):
            for g_plain, g_fast in zip(step_plain, step_fast, strict=True):
                assert close(g_fast, g_plain), name
    for net in ("critic", "critic_target"):
        exported = copy.deepcopy(getattr(plain, net))
        export_members(getattr(fast, net).q_net, exported.q_networks)
        for p_plain, p_fast in zip(getattr(plain, net).parameters(), exported.parameters(), strict=True):
            assert th.allclose(p_fast, p_plain, atol=ATOL, rtol=1e-4), net
    assert th.allclose(fast.actor.mu.weight, plain.actor.mu.weight, atol=ATOL, rtol=1e-4)


def test_lyapunov_delta_fast_equals_plain_on_a_hand_batch() -> None:
    """The split evaluation of Delta L: same value, same gradient into pi(s'), none into L_c."""
    plain, fast = twin_models(LSAC)
    data = plain.replay_buffer.sample(16, edge_batch_size=16)
    edge = type(data)(*(field[16:] for field in data[:-1]))
    actions = (th.rand(16, 1) * 2 - 1).requires_grad_(True)
    actions_fast = actions.detach().clone().requires_grad_(True)
    delta_plain, delta_fast = plain.lyapunov_delta(edge, actions), fast.lyapunov_delta(edge, actions_fast)
    assert close(delta_fast, delta_plain)
    delta_plain.backward()
    delta_fast.backward()
    assert actions.grad is not None and actions_fast.grad is not None and close(actions_fast.grad, actions.grad)
    assert all(p.grad is None for p in fast.lyapunov.parameters())


def test_critic_ensemble_save_load_round_trip(tmp_path) -> None:
    model = make_safe_sac(LSAC, fused_update=True, critic_ensemble=True)
    obs = th.randn(8, 3)
    actions = th.rand(8, 1) * 2 - 1
    model.save(tmp_path / "m.zip")
    loaded = LSAC.load(tmp_path / "m.zip", env=pendulum())
    assert isinstance(loaded.critic, EnsembleContinuousCritic) and loaded.fused_update
    with th.no_grad():
        for a, b in zip(model.critic(obs, actions), loaded.critic(obs, actions), strict=True):
            assert th.equal(a, b)


def test_foreach_optimizer_kwargs() -> None:
    assert foreach_optimizer_kwargs({}) == {"optimizer_kwargs": {"foreach": True}}
    kept = {"optimizer_kwargs": {"fused": True, "eps": 1e-5}, "net_arch": [8]}
    assert foreach_optimizer_kwargs(kept) == kept
    assert foreach_optimizer_kwargs({"optimizer_kwargs": {"eps": 1e-5}}) == {
        "optimizer_kwargs": {"eps": 1e-5, "foreach": True}
    }
    assert foreach_optimizer_kwargs({"optimizer_class": th.optim.LBFGS}) == {"optimizer_class": th.optim.LBFGS}


@pytest.mark.skipif(not th.cuda.is_available(), reason="needs a CUDA device")
def test_lsac_trains_on_cuda() -> None:
    model = LSAC(
        "MlpPolicy", pendulum(), learning_starts=64, batch_size=32, policy_kwargs={"net_arch": [16, 16]}, device="cuda"
    )
    model.learn(200)
    assert model.critic.q_networks[0][0].weight.device.type == "cuda"


# --- host synchronisations in the gradient steps (each one stalls a GPU) ---

HOST_READS = ("__bool__", "__float__", "__int__", "item", "tolist", "numpy", "cpu")


def count_host_reads(monkeypatch: pytest.MonkeyPatch) -> list[str]:
    """
    Record every read of a tensor's value by the host, except torch.optim's reads of Adam's step counters (host
    tensors by design unless ``capturable``). On a GPU each recorded read would be a synchronisation.
    """
    reads: list[str] = []
    for name in HOST_READS:
        original = getattr(th.Tensor, name)

        def read(self, *args, _name=name, _original=original, **kwargs):
            caller = sys._getframe(1).f_code.co_filename
            if f"torch{os.sep}optim{os.sep}" not in caller:
                reads.append(f"{_name} in {caller}")
            return _original(self, *args, **kwargs)

        monkeypatch.setattr(th.Tensor, name, read)
    return reads


@pytest.mark.parametrize("algo", [LSAC, SSAC])
def test_fast_update_reads_the_host_once_per_train_call(algo: type, monkeypatch: pytest.MonkeyPatch) -> None:
    per_call = {}
    for fused_update in (True, False):  # finite_check="call", the GPU's default ("step" on a CPU reads once per step)
        model = make_safe_sac(algo, fused_update=fused_update, finite_check="call")
        model.learn(400)
        if isinstance(model, LSAC):
            assert model.replay_buffer.edge_size >= 32, "the test needs the edge minibatch active"
        model.set_logger(configure(None, []))
        with monkeypatch.context() as patch:
            reads = count_host_reads(patch)
            counts = []
            for gradient_steps in (1, 6):
                reads.clear()
                model.train(gradient_steps=gradient_steps, batch_size=32)
                counts.append(len(reads))
        per_call[fused_update] = counts
    assert per_call[True] == [1, 1], "the fast path reads the logs once per train() call, whatever the gradient steps"
    plain_one, plain_six = per_call[False]
    assert plain_six - plain_one == 5 * 6, "SB3's path: the Gaussian actor's three argument checks, twice per step"
    assert Distribution._validate_args is True, "torch's global default is never touched"
    assert model.actor.action_dist.validate_args is None, "the actor's own checks are back on after train()"


@pytest.mark.parametrize("algo", [LSAC, SSAC])
def test_non_finite_networks_are_a_clear_error_on_both_paths(algo: type) -> None:
    cases = ((True, FloatingPointError, "non-finite training values"), (False, ValueError, "invalid values"))
    for fused_update, error, match in cases:  # fast path: the finite check; SB3's path: torch's argument check
        model = make_safe_sac(algo, fused_update=fused_update)
        model.learn(400)
        model.set_logger(configure(None, []))
        with th.no_grad():
            model.actor.mu.weight.fill_(float("nan"))
        with pytest.raises(error, match=match):
            model.train(gradient_steps=2, batch_size=32)
        assert Distribution._validate_args is True, "the checks come back after an error too"
