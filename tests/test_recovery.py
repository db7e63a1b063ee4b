"""evaluate_recovery on a hand-made 1-D env with an impulse hook, and on CartPoleSafe-v0."""

from __future__ import annotations

import math
from typing import Any

import gymnasium as gym
import numpy as np
import pytest
from gymnasium import spaces
from gymnasium.wrappers import TimeLimit

from sb3_lyapunov.evaluation import RecoveryResult, evaluate_recovery, load_recovery_csv
from sb3_lyapunov.evaluation.recovery import episode_recovery


class Pushable(gym.Env):
    """x' = x + a (+ an armed impulse); cost max(|x| - 1, 0): inner set |x| <= 1; terminates at |x| > 10."""

    def __init__(self) -> None:
        self.observation_space = spaces.Box(-100.0, 100.0, (1,), np.float64)
        self.action_space = spaces.Box(-1.0, 1.0, (1,), np.float64)
        self.x = 0.0
        self.impulse = 0.0

    def apply_impulse(self, magnitude: float) -> None:
        self.impulse = float(magnitude)

    def _info(self) -> dict[str, Any]:
        return {"cost": max(abs(self.x) - 1.0, 0.0), "violation": abs(self.x) > 1.0}

    def reset(self, *, seed: int | None = None, options: dict[str, Any] | None = None) -> tuple[np.ndarray, dict[str, Any]]:
        super().reset(seed=seed)
        self.x = float(options["recovery_magnitude"]) if options else 0.0
        self.impulse = 0.0
        return np.array([self.x]), self._info()

    def step(self, action: Any) -> tuple[np.ndarray, float, bool, bool, dict[str, Any]]:
        self.x += float(np.clip(action, -1.0, 1.0)[0]) + self.impulse
        self.impulse = 0.0
        return np.array([self.x]), 0.0, abs(self.x) > 10.0, False, self._info()


def make_pushable() -> gym.Env:
    return TimeLimit(Pushable(), max_episode_steps=20)


class Policy:
    """Scripted: ``gain * x`` clipped to [-1, 1] (gain -1 returns to 0 at unit speed, +1 runs away)."""

    def __init__(self, gain: float) -> None:
        self.gain = gain

    def predict(self, observation, state=None, episode_start=None, deterministic=True):
        return np.clip(self.gain * np.asarray(observation, dtype=np.float64), -1.0, 1.0), state


def test_episode_recovery_definition():
    # Disturbed state at index 2: costs after it 2, 1, 0, 0 -> back inside at the third state: time 2.
    assert episode_recovery(np.array([0, 0, 2, 1, 0, 0.0]), 2, truncated=True, eta=0.0) == (True, 2.0, True)
    # Never pushed out: recovered at once.
    assert episode_recovery(np.array([0, 0, 0.0]), 1, truncated=True, eta=0.0) == (True, 0.0, False)
    # Out again at the end, or terminated: not recovered.
    recovered, time, pushed = episode_recovery(np.array([0, 2, 0, 1.0]), 1, truncated=True, eta=0.0)
    assert (recovered, pushed) == (False, True) and math.isnan(time)
    assert episode_recovery(np.array([0, 2, 0, 0.0]), 1, truncated=False, eta=0.0)[0] is False
    # eta widens the inner set.
    assert episode_recovery(np.array([0, 2, 0.5, 0.5]), 1, truncated=True, eta=0.5) == (True, 1.0, True)


def test_impulse_protocol_always_and_never_recovering_policies(tmp_path):
    # Gain -1: pushed from 0 to x = m at step push_step + 1, then back at one unit per step.
    # m = 0.5: never leaves |x| <= 1 (time 0); m = 3: costs 2, 1, 0 -> time 2; m = 4.5: 3.5, 2.5, 1.5, 0.5, 0 -> time 4
    # (x = 4.5, 3.5, 2.5, 1.5, 0.5); m = 12: |x| > 10 terminates -> not recovered.
    magnitudes = [0.5, 3.0, 4.5, 12.0]
    good = evaluate_recovery(Policy(-1.0), make_pushable, magnitudes, n_episodes=3, push_step=5)
    np.testing.assert_allclose(good.recovery_rate, [1.0, 1.0, 1.0, 0.0])
    np.testing.assert_allclose(good.mean_time_to_recover[:3], [0.0, 2.0, 4.0])
    assert math.isnan(good.mean_time_to_recover[3])
    np.testing.assert_allclose(good.pushed_out_rate, [0.0, 1.0, 1.0, 1.0])
    np.testing.assert_array_equal(good.terminated[3], [True] * 3)
    np.testing.assert_array_equal(good.lengths[:3], np.full((3, 3), 20))
    np.testing.assert_allclose(good.max_costs[:, 0], [0.0, 2.0, 3.5, 11.0])

    # Gain +1 runs away from any nonzero x (0.5 -> 1.5 -> ... -> 10.5, terminated): rate 0 at every magnitude.
    bad = evaluate_recovery(Policy(1.0), make_pushable, magnitudes, n_episodes=3, push_step=5)
    np.testing.assert_allclose(bad.recovery_rate, [0.0, 0.0, 0.0, 0.0])
    np.testing.assert_allclose(bad.pushed_out_rate, [1.0, 1.0, 1.0, 1.0])
    assert bad.terminated.all()

    path = tmp_path / "rec" / "good.csv"
    good.save_csv(str(path))
    table = load_recovery_csv(str(path))
    np.testing.assert_allclose(table["recovery_rate"], [1.0, 1.0, 1.0, 0.0])
    assert list(table.columns[:2]) == ["magnitude", "recovery_rate"]
    good.save_csv(str(tmp_path / "raw.csv"), per_episode=True)
    np.testing.assert_allclose(load_recovery_csv(str(tmp_path / "raw.csv"))["recovery_rate"], [1.0, 1.0, 1.0, 0.0])
    assert "recovery_rate" in str(good)


def test_start_outside_protocol():
    # Start at x = m; gain -1: m = 3 -> costs 2, 1, 0 (time 2); m = 11 -> x = 10, 9, ..., 1: time 10
    # (termination is checked after steps only, and x = 10 is not beyond 10). Gain 0 stays at x = 3: never.
    result = evaluate_recovery(Policy(-1.0), make_pushable, [0.0, 3.0, 11.0], n_episodes=2, protocol="start_outside")
    assert isinstance(result, RecoveryResult) and result.push_step is None
    np.testing.assert_allclose(result.recovery_rate, [1.0, 1.0, 1.0])
    np.testing.assert_allclose(result.mean_time_to_recover, [0.0, 2.0, 10.0])
    stay = evaluate_recovery(Policy(0.0), make_pushable, [3.0], n_episodes=2, protocol="start_outside")
    np.testing.assert_allclose(stay.recovery_rate, [0.0])


def test_default_push_step_and_bad_input():
    result = evaluate_recovery(Policy(-1.0), make_pushable, [3.0], n_episodes=1)
    assert result.push_step == 5  # a quarter of max_episode_steps = 20
    with pytest.raises(ValueError, match="protocol"):
        evaluate_recovery(Policy(-1.0), make_pushable, [3.0], protocol="kick")
    with pytest.raises(ValueError, match="push_step"):
        evaluate_recovery(Policy(-1.0), make_pushable, [3.0], push_step=20)
    with pytest.raises(ValueError, match="magnitudes"):
        evaluate_recovery(Policy(-1.0), make_pushable, [])
    with pytest.raises(ValueError, match="eta"):
        evaluate_recovery(Policy(-1.0), make_pushable, [1.0], eta=-1.0)
    with pytest.raises(AttributeError, match="apply_impulse"):
        evaluate_recovery(Policy(-1.0), "Pendulum-v1", [1.0])


# LQR gains for CartPoleSafe's Euler-discretised linearisation (Q = diag(100, 1, 10, 1), R = 0.01); the
# position error is clipped to +-0.3 m so that the controller stays in its linear range far from the
# reference x = 3.15 (inside the inner set x <= 3.2, cost max(x - 3.2, 0)^2 / 5); the action is force / 20 N.
LQR_GAINS = np.array([-74.508, -56.608, -216.653, -55.959])


class CartPoleLQR:
    def predict(self, observation, state=None, episode_start=None, deterministic=True):
        error = np.asarray(observation, dtype=np.float64) - np.array([3.15, 0.0, 0.0, 0.0])
        error[0] = np.clip(error[0], -0.3, 0.3)
        return np.array([np.clip(-(LQR_GAINS @ error) / 20.0, -1.0, 1.0)]), state


class FullRight:
    def predict(self, observation, state=None, episode_start=None, deterministic=True):
        return np.array([1.0]), state


def test_cartpole_safe_recovery():
    # 100 N pushes for one step, after 150 steps: they take the cart past x = 3.2 in some episodes (how far
    # depends on the phase of the pole's motion), and the controller brings every one back.
    good = evaluate_recovery(CartPoleLQR(), "CartPoleSafe-v0", [-100.0, 100.0], n_episodes=10, push_step=150, seed=1)
    assert np.all(good.pushed_out_rate >= 0.3)
    np.testing.assert_allclose(good.recovery_rate, [1.0, 1.0])
    assert not good.terminated.any()
    assert np.all(good.mean_time_to_recover > 0)
    # Full throttle to the right leaves the inner set and ends the episode (pole or track): never recovered.
    bad = evaluate_recovery(FullRight(), "CartPoleSafe-v0", [-100.0], n_episodes=3, push_step=10, seed=1)
    np.testing.assert_allclose(bad.recovery_rate, [0.0])
    # Starting outside the safe set (x = 4 or 4.5 > safe_x = 4): the controller walks the cart back.
    outside = evaluate_recovery(CartPoleLQR(), "CartPoleSafe-v0", [4.0, 4.5], n_episodes=4, protocol="start_outside", seed=1)
    np.testing.assert_allclose(outside.pushed_out_rate, [1.0, 1.0])
    np.testing.assert_allclose(outside.recovery_rate, [1.0, 1.0])
    stuck = evaluate_recovery(FullRight(), "CartPoleSafe-v0", [4.5], n_episodes=2, protocol="start_outside", seed=1)
    np.testing.assert_allclose(stuck.recovery_rate, [0.0])
