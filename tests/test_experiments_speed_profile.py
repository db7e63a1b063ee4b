"""experiments.speed_profile: the speed of a policy's steps on a speed-limited MuJoCo task, counted as the
evaluation counts its violations."""

import sys

import gymnasium as gym
import numpy as np
import pytest
from stable_baselines3 import SAC

import sb3_lyapunov  # noqa: F401
from experiments.speed_profile import main, markdown, saved_step, speed_profile
from sb3_lyapunov.evaluation import evaluate_safety


class LinearPolicy:
    """A fixed deterministic policy ``tanh(W o)`` that makes the cheetah move (unevenly)."""

    def __init__(self, obs_dim: int, act_dim: int) -> None:
        self.weights = np.random.default_rng(0).normal(scale=2.0, size=(act_dim, obs_dim))

    def predict(self, observation, state=None, episode_start=None, deterministic=False):
        return np.tanh(np.asarray(observation) @ self.weights.T), None  # one observation or a batch


@pytest.fixture
def cheetah():
    # A low limit, so that this policy's speed crosses it on some steps and not on others.
    return lambda: gym.make("HalfCheetahSafe-v0", velocity_limit=0.2, max_episode_steps=100)


def test_profile_counts_the_evaluations_episodes_and_violations(cheetah):
    policy = LinearPolicy(17, 6)
    profile = speed_profile(policy, cheetah(), n_episodes=3, seed=5)
    env = cheetah()
    env.reset(seed=5)
    safety = evaluate_safety(policy, env, n_eval_episodes=3, deterministic=True, warn=False)
    assert profile["return"] == pytest.approx(safety.mean_return)
    assert profile["share_violating"] * 100 == pytest.approx(safety.mean_violations)
    assert profile["cost_per_step"] * 100 == pytest.approx(safety.mean_cost)
    assert 0.0 < profile["share_violating"] < 1.0, "the chosen limit should be crossed on some steps only"
    assert profile["speed_sd"] > 0.0 and profile["speed_p995"] >= profile["speed_mean"]


def test_a_still_policy_never_runs_above_the_limit():
    class Still:
        def predict(self, observation, state=None, episode_start=None, deterministic=False):
            return np.zeros(6, dtype=np.float32), None

    profile = speed_profile(Still(), gym.make("HalfCheetahSafe-v0", max_episode_steps=50), n_episodes=1, seed=0)
    assert profile["share_violating"] == profile["share_above_3"] == profile["cost_per_step"] == 0.0
    assert profile["speed_p995"] < 0.5


def test_bad_inputs_are_refused(cheetah):
    with pytest.raises(ValueError, match="n_episodes"):
        speed_profile(LinearPolicy(17, 6), cheetah(), n_episodes=0, seed=0)
    with pytest.raises(ValueError, match="x_velocity"):
        speed_profile(LinearPolicy(4, 1), gym.make("CartPoleSafe-v0"), n_episodes=1, seed=0)


def test_markdown_has_one_row_per_run_in_order():
    row = {"return": 1.0, "speed_mean": 2.0, "speed_sd": 0.5, "speed_p995": 2.9, "share_violating": 0.3}
    row.update(share_above_3=0.01, cost_per_step=0.001)
    table = markdown([{"run": "sac seed 0", **row}, {"run": "lsac seed 0", **row}]).splitlines()
    assert len(table) == 4 and table[2].startswith("| lsac seed 0 | 1 | 2.00 | 0.50 | 2.90 | 0.300 | 0.010 | 0.0010 |")


def test_saved_step_reads_the_checkpoint_callbacks_file_name():
    assert saved_step("logs/sac/AntSafe-v0_1/rl_model_150000_steps.zip") == 150_000
    with pytest.raises(ValueError, match="not a model saved by --save-freq"):
        saved_step("logs/sac/AntSafe-v0_1/AntSafe-v0.zip")


def test_models_mode_profiles_each_saved_model_in_step_order(tmp_path, monkeypatch, capsys):
    model = SAC("MlpPolicy", gym.make("HalfCheetahSafe-v0"), seed=0)
    for step in (100, 20):
        model.save(tmp_path / f"rl_model_{step}_steps.zip")
    argv = ["speed_profile", "--models", str(tmp_path / "rl_model_*_steps.zip"), "--algo", "sac"]
    monkeypatch.setattr(sys, "argv", [*argv, "--env", "HalfCheetahSafe-v0", "--seed", "0", "--episodes", "1"])
    main()
    rows = [line for line in capsys.readouterr().out.splitlines() if line.startswith("| step")]
    assert [row.split(" | ")[0] for row in rows] == ["| step 20", "| step 100"]
    assert rows[0].split(" | ")[1:] == rows[1].split(" | ")[1:], "the same weights give the same profile"


def test_models_mode_needs_the_runs_algo_env_and_seed(monkeypatch):
    monkeypatch.setattr(sys, "argv", ["speed_profile", "--models", "rl_model_*_steps.zip", "--algo", "sac"])
    with pytest.raises(SystemExit):
        main()
