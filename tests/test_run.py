"""Every algorithm: a short run and a save/load round trip (sb3-contrib's test_run.py / test_save_load.py shape)."""

from __future__ import annotations

from typing import Any

import gymnasium as gym
import numpy as np
import pytest
import torch as th
from stable_baselines3.common.base_class import BaseAlgorithm
from stable_baselines3.common.save_util import recursive_getattr

from sb3_lyapunov import CPO, LCPO, LSAC, SSAC

ENV_ID = "CartPoleSafe-v0"
SMALL = {"net_arch": [16, 16]}  # copied per model: SB3 off-policy algorithms add "use_sde" to the dict
#: Tiny budgets: a few updates of every network.
KWARGS: dict[type[BaseAlgorithm], dict[str, Any]] = {
    LSAC: {"learning_starts": 16, "batch_size": 16, "edge_batch_size": 16, "buffer_size": 2000},
    SSAC: {"learning_starts": 16, "batch_size": 16, "buffer_size": 2000},
    LCPO: {"n_steps": 64, "batch_size": 64},
    CPO: {"n_steps": 64, "batch_size": 64},
}
ALGOS = list(KWARGS)
#: The safety critic of each algorithm (its parameters' prefix in the policy).
SAFETY_CRITIC: dict[type[BaseAlgorithm], str] = {
    LSAC: "lyapunov",
    SSAC: "cost_critic",
    LCPO: "safety_critic",
    CPO: "safety_critic",
}
STEPS = 128


def make(algo: type[BaseAlgorithm]) -> Any:
    return algo("MlpPolicy", ENV_ID, policy_kwargs=dict(SMALL), seed=0, device="cpu", **KWARGS[algo])


def saved_state(model: Any) -> dict[str, Any]:
    """Everything SB3 saves of the model's torch state: modules, optimizers, loose tensors."""
    state_dicts, tensors = model._get_torch_save_params()
    state = {name: recursive_getattr(model, name).state_dict() for name in state_dicts}
    state.update({name: recursive_getattr(model, name) for name in tensors})
    return state


@pytest.mark.parametrize("algo", ALGOS)
def test_run(algo: type[BaseAlgorithm]) -> None:
    model = make(algo)
    before = {name: param.detach().clone() for name, param in model.policy.named_parameters()}
    model.learn(STEPS)
    assert model.num_timesteps >= STEPS and model._n_updates > 0
    moved = {name.split(".")[0] for name, param in model.policy.named_parameters() if not th.equal(param, before[name])}
    assert {"actor" if algo in (LSAC, SSAC) else "action_net", SAFETY_CRITIC[algo]} <= moved, moved
    assert np.isfinite(model.logger.name_to_value["train/lambda" if algo in (LSAC, SSAC) else "train/value_loss"])


@pytest.mark.parametrize("algo", ALGOS)
def test_save_load(algo: type[BaseAlgorithm], tmp_path) -> None:
    model = make(algo)
    model.learn(STEPS)
    if algo in (LSAC, SSAC):  # the multiplier has moved: the round trip is not the initial value again
        assert model.lagrange.value.item() != pytest.approx(model.lambda_init)
    model.save(tmp_path / "model.zip")
    loaded: Any = algo.load(tmp_path / "model.zip", device="cpu")

    # States the task visits (its Box spans +-3.4e38, so observation_space.sample() overflows the networks)
    env = gym.make(ENV_ID)
    obs = np.stack([env.reset(seed=seed)[0] for seed in range(8)])
    np.testing.assert_array_equal(model.predict(obs, deterministic=True)[0], loaded.predict(obs, deterministic=True)[0])
    mine, theirs = saved_state(model), saved_state(loaded)
    assert mine.keys() == theirs.keys()
    for name in mine:  # networks (the safety critics and their targets), optimizers, multiplier, entropy coefficient
        th.testing.assert_close(mine[name], theirs[name], rtol=0, atol=0, msg=f"{name} differs after loading")
    if algo in (LSAC, SSAC):
        assert loaded.lagrange.value.item() == model.lagrange.value.item()
    assert any(key.startswith(f"{SAFETY_CRITIC[algo]}.") for key in theirs["policy"])
