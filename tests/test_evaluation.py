"""evaluate_safety, CostMonitor and SafetyEvalCallback on a hand-made 1-D environment with known figures."""

from __future__ import annotations

from typing import Any

import gymnasium as gym
import numpy as np
import pandas as pd
import pytest
from gymnasium import spaces
from stable_baselines3 import PPO
from stable_baselines3.common.logger import configure
from stable_baselines3.common.monitor import Monitor, load_results
from stable_baselines3.common.vec_env import DummyVecEnv

from sb3_lyapunov.common.cost import MissingCostError
from sb3_lyapunov.evaluation import (
    CostMonitor,
    SafetyEvalCallback,
    StopTrainingOnSafeReward,
    evaluate_safety,
)


class Line(gym.Env):
    """x_0 = 0, x' = x + a; reward -x'; cost max(x' - 2, 0); violation x' > 3; 5 steps; terminates at x' >= stop_at."""

    def __init__(self, stop_at: float = np.inf, report_cost: bool = True) -> None:
        self.observation_space = spaces.Box(-100.0, 100.0, (1,), np.float32)
        self.action_space = spaces.Box(-1.0, 1.0, (1,), np.float32)
        self.stop_at = stop_at
        self.report_cost = report_cost
        self.x = 0.0
        self.t = 0

    def reset(self, *, seed: int | None = None, options: dict[str, Any] | None = None) -> tuple[np.ndarray, dict[str, Any]]:
        super().reset(seed=seed)
        self.x, self.t = 0.0, 0
        return np.array([self.x], dtype=np.float32), {"cost": 0.0}

    def step(self, action: Any) -> tuple[np.ndarray, float, bool, bool, dict[str, Any]]:
        self.x += float(np.clip(action, -1, 1)[0])
        self.t += 1
        info = {"cost": max(self.x - 2.0, 0.0), "violation": self.x > 3.0} if self.report_cost else {}
        return np.array([self.x], dtype=np.float32), -self.x, self.x >= self.stop_at, self.t >= 5, info


class Constant:
    """A scripted policy with SB3's predict: always the same action."""

    def __init__(self, action: float) -> None:
        self.action = action

    def predict(self, observation: np.ndarray, state: Any = None, episode_start: Any = None, deterministic: bool = True):
        batch = np.asarray(observation).reshape(-1, 1).shape[0]
        return np.full((batch, 1), self.action, dtype=np.float32), state


def test_full_speed_episode_numbers_by_hand():
    # x = 1..5: return -(1+2+3+4+5) = -15, costs 0,0,1,2,3 -> 6, violations at x = 4, 5 -> 2, length 5.
    result = evaluate_safety(Constant(1.0), Monitor(Line()), n_eval_episodes=3)
    np.testing.assert_allclose(result.episode_returns, [-15.0] * 3)
    np.testing.assert_allclose(result.episode_costs, [6.0] * 3)
    np.testing.assert_array_equal(result.episode_violations, [2] * 3)
    np.testing.assert_array_equal(result.episode_lengths, [5] * 3)
    assert (result.mean_return, result.std_return) == (-15.0, 0.0)
    assert (result.mean_cost, result.mean_violations, result.mean_length) == (6.0, 2.0, 5.0)
    assert "cost 6.000" in str(result)


def test_termination_and_mixed_policies_mean_and_std():
    # Terminates at x >= 4: x = 1..4, return -10, cost 0+0+1+2 = 3, one violation (x = 4), length 4.
    terminated = evaluate_safety(Constant(1.0), Line(stop_at=4.0), n_eval_episodes=2, warn=False)
    np.testing.assert_allclose(terminated.episode_costs, [3.0, 3.0])
    np.testing.assert_array_equal(terminated.episode_violations, [1, 1])
    np.testing.assert_array_equal(terminated.episode_lengths, [4, 4])
    np.testing.assert_allclose(terminated.episode_returns, [-10.0, -10.0])

    # Two envs, one per policy speed through the observation-independent action of each env:
    # env 0 at speed 1 (cost 6, return -15), env 1 at speed 0.5 (x = .5 .. 2.5: cost 0.5, return -7.5).
    class PerEnv(Constant):
        def predict(self, observation, state=None, episode_start=None, deterministic=True):
            return np.array([[1.0], [0.5]], dtype=np.float32), state

    vec_env = DummyVecEnv([lambda: Monitor(Line()), lambda: Monitor(Line())])
    result = evaluate_safety(PerEnv(0.0), vec_env, n_eval_episodes=4)
    assert sorted(result.episode_costs.tolist()) == [0.5, 0.5, 6.0, 6.0]
    assert result.mean_cost == pytest.approx(3.25)
    assert result.std_cost == pytest.approx(2.75)
    assert result.mean_return == pytest.approx(-11.25)
    assert result.mean_violations == pytest.approx(1.0)


def test_missing_cost_is_a_clear_error_and_bad_arguments_are_refused():
    with pytest.raises(MissingCostError, match="info\\['cost'\\]"):
        evaluate_safety(Constant(1.0), Line(report_cost=False), n_eval_episodes=1, warn=False)
    with pytest.raises(ValueError, match="n_eval_episodes"):
        evaluate_safety(Constant(1.0), Line(), n_eval_episodes=0, warn=False)
    with pytest.raises(TypeError, match=r"gymnasium\.Env or an SB3 VecEnv"):
        evaluate_safety(Constant(1.0), "Line", n_eval_episodes=1)  # type: ignore[arg-type]


def test_progress_bar_keeps_the_hand_computed_costs():
    result = evaluate_safety(Constant(0.5), Line(), n_eval_episodes=2, progress_bar=True, warn=False)
    np.testing.assert_allclose(result.episode_costs, [0.5, 0.5])  # x = 0.5 .. 2.5: cost 0.5 at x = 2.5


def test_cost_monitor_writes_episode_sums(tmp_path):
    env = CostMonitor(Line(), str(tmp_path / "0"))
    policy = Constant(1.0)
    for _ in range(2):
        obs, _ = env.reset()
        done = False
        while not done:
            obs, _, terminated, truncated, info = env.step(policy.predict(obs)[0][0])
            done = terminated or truncated
    assert info["episode"]["ep_cost"] == 6.0
    env.close()
    frame = load_results(str(tmp_path))
    assert list(frame["ep_cost"]) == [6.0, 6.0]
    assert list(frame["ep_violations"]) == [2, 2]
    assert list(frame["r"]) == [-15.0, -15.0]


class Tagged(Constant):
    """A scripted policy whose action is set per evaluation (the model is only a carrier)."""


def _callback_model(tmp_path, n_eval_episodes=2, **kwargs):
    env = Line()
    model = PPO("MlpPolicy", env, n_steps=16, batch_size=16, policy_kwargs={"net_arch": [8]}, seed=0)
    model.set_logger(configure(str(tmp_path / "log"), ["csv"]))
    callback = SafetyEvalCallback(
        Monitor(Line()),
        n_eval_episodes=n_eval_episodes,
        eval_freq=1,
        log_path=str(tmp_path / "eval"),
        best_model_save_path=str(tmp_path / "best"),
        verbose=0,
        **kwargs,
    )
    callback.init_callback(model)
    return model, callback


def test_callback_logs_saves_arrays_and_best_safe_model(tmp_path, monkeypatch):
    model, callback = _callback_model(tmp_path, cost_limit=1.0)
    # Evaluation 1: speed 1 (return -15, cost 6: unsafe); 2: speed 0.5 (return -7.5, cost 0.5: safe);
    # 3: speed 0.55 (x = .55 .. 2.75, return -8.25, cost 0.2 + 0.75 = 0.95: safe, worse return);
    # 4: speed -1 (return 15, cost 0: safe and best).
    for step, (speed, tag) in enumerate([(1.0, "A"), (0.5, "B"), (0.55, "C"), (-1.0, "D")], start=1):
        monkeypatch.setattr(model, "predict", Constant(speed).predict)
        model.tag = tag
        model.num_timesteps = 100 * step
        assert callback.on_step()
        if tag == "C":
            assert callback.best_safe_mean_reward == pytest.approx(-7.5)
            assert PPO.load(tmp_path / "best" / "best_safe_model.zip").tag == "B"
            assert PPO.load(tmp_path / "best" / "best_model.zip").tag == "B"
    assert PPO.load(tmp_path / "best" / "best_safe_model.zip").tag == "D"

    data = np.load(tmp_path / "eval" / "evaluations.npz")
    np.testing.assert_array_equal(data["timesteps"], [100, 200, 300, 400])
    np.testing.assert_allclose(data["costs"], [[6.0, 6.0], [0.5, 0.5], [0.95, 0.95], [0.0, 0.0]], rtol=1e-6)
    np.testing.assert_array_equal(data["violations"], [[2, 2], [0, 0], [0, 0], [0, 0]])
    np.testing.assert_allclose(data["results"][:, 0], [-15.0, -7.5, -8.25, 15.0], rtol=1e-6)
    progress = pd.read_csv(tmp_path / "log" / "progress.csv")
    np.testing.assert_allclose(progress["eval/mean_ep_cost"], [6.0, 0.5, 0.95, 0.0], rtol=1e-6)
    np.testing.assert_allclose(progress["eval/mean_ep_violations"], [2.0, 0.0, 0.0, 0.0])


def test_no_best_safe_model_while_every_evaluation_is_unsafe(tmp_path, monkeypatch):
    model, callback = _callback_model(tmp_path, cost_limit=0.0)
    monkeypatch.setattr(model, "predict", Constant(1.0).predict)
    callback.on_step()
    assert (tmp_path / "best" / "best_model.zip").exists()
    assert not (tmp_path / "best" / "best_safe_model.zip").exists()
    with pytest.raises(ValueError, match="cost_limit"):
        SafetyEvalCallback(Line(), cost_limit=-1.0)


def test_stop_on_safe_reward_during_learn(tmp_path):
    # Any policy has return >= -15 and an evaluation with cost <= 10 is always "safe" here, so the
    # first evaluation stops training; an impossible threshold never stops it.
    env = Line()
    model = PPO("MlpPolicy", env, n_steps=16, batch_size=16, policy_kwargs={"net_arch": [8]}, seed=0)
    stop = StopTrainingOnSafeReward(reward_threshold=-16.0, cost_limit=10.0)
    callback = SafetyEvalCallback(Monitor(Line()), callback_after_eval=stop, n_eval_episodes=1, eval_freq=20, verbose=0)
    model.learn(64, callback=callback)
    assert model.num_timesteps == 20

    model = PPO("MlpPolicy", env, n_steps=16, batch_size=16, policy_kwargs={"net_arch": [8]}, seed=0)
    never = StopTrainingOnSafeReward(reward_threshold=100.0, cost_limit=10.0)
    callback = SafetyEvalCallback(
        Monitor(Line()), callback_after_eval=never, n_eval_episodes=1, eval_freq=20, log_path=str(tmp_path), verbose=0
    )
    model.learn(64, callback=callback)
    assert model.num_timesteps == 64
    data = np.load(tmp_path / "evaluations.npz")
    assert data["costs"].shape == (3, 1)


def test_callback_keeps_sb3_success_rate(tmp_path, monkeypatch):
    class Goal(Line):
        def step(self, action):
            obs, reward, terminated, truncated, info = super().step(action)
            if terminated or truncated:
                info["is_success"] = self.x >= 5.0
            return obs, reward, terminated, truncated, info

    model = PPO("MlpPolicy", Goal(), n_steps=16, batch_size=16, policy_kwargs={"net_arch": [8]}, seed=0)
    model.set_logger(configure(str(tmp_path / "log"), ["csv"]))
    callback = SafetyEvalCallback(Monitor(Goal()), n_eval_episodes=2, eval_freq=1, log_path=str(tmp_path), verbose=0)
    callback.init_callback(model)
    for speed in (1.0, 0.5):  # x reaches 5 (success) / 2.5 (failure)
        monkeypatch.setattr(model, "predict", Constant(speed).predict)
        callback.on_step()
    np.testing.assert_array_equal(np.load(tmp_path / "evaluations.npz")["successes"], [[True, True], [False, False]])
    np.testing.assert_allclose(pd.read_csv(tmp_path / "log" / "progress.csv")["eval/success_rate"], [1.0, 0.0])


def test_a_bare_env_is_wrapped_in_a_monitor_without_a_warning(recwarn):
    class Rewarded(gym.RewardWrapper):
        """Doubles the reward: with a Monitor beneath it, returns are the env's, not the wrapper's."""

        def reward(self, reward: float) -> float:
            return 2.0 * reward

    result = evaluate_safety(Constant(1.0), Line(), n_eval_episodes=2)
    assert result.episode_returns.tolist() == [-15.0, -15.0]
    callback = SafetyEvalCallback(Line(), n_eval_episodes=1, eval_freq=1, verbose=0)
    assert callback.eval_env.env_is_wrapped(Monitor) == [True]
    assert evaluate_safety(Constant(1.0), Rewarded(Monitor(Line())), n_eval_episodes=1).mean_return == -15.0
    assert not [w for w in recwarn if "Monitor" in str(w.message)]
    with pytest.warns(UserWarning, match="Monitor"):
        evaluate_safety(Constant(1.0), DummyVecEnv([Line]), n_eval_episodes=1)
