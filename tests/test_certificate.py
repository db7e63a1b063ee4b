"""certify_uub on hand-made linear systems x' = k x with c = x**2 and L = x**2, numbers computed by hand."""

from __future__ import annotations

from typing import Any

import gymnasium as gym
import numpy as np
import pandas as pd
import pytest
from gymnasium import spaces
from stable_baselines3 import PPO
from stable_baselines3.common.logger import configure
from stable_baselines3.common.utils import set_random_seed

from sb3_lyapunov.evaluation import UUBCertificateCallback, certify_uub


class Linear(gym.Env):
    """x_0 = x0 (or +-x0 at random), x' = k x; cost x**2 (also in reset's info); 10 steps; optional termination."""

    def __init__(self, k: float, x0: float = 1.0, random_sign: bool = False, stop_above: float = np.inf) -> None:
        self.observation_space = spaces.Box(-1e6, 1e6, (1,), np.float64)
        self.action_space = spaces.Box(-1.0, 1.0, (1,), np.float32)
        self.k, self.x0, self.random_sign, self.stop_above = k, x0, random_sign, stop_above
        self.x, self.t = x0, 0

    def reset(self, *, seed: int | None = None, options: dict[str, Any] | None = None) -> tuple[np.ndarray, dict[str, Any]]:
        super().reset(seed=seed)
        sign = self.np_random.choice([-1.0, 1.0]) if self.random_sign else 1.0
        self.x, self.t = sign * self.x0, 0
        return np.array([self.x]), {"cost": self.x**2}

    def step(self, action: Any) -> tuple[np.ndarray, float, bool, bool, dict[str, Any]]:
        self.x *= self.k
        self.t += 1
        return np.array([self.x]), 0.0, abs(self.x) > self.stop_above, self.t >= 10, {"cost": self.x**2}


class Zero:
    def predict(self, observation, state=None, episode_start=None, deterministic=True):
        return np.zeros((len(observation), 1), dtype=np.float32), state


def squared(observations: np.ndarray) -> np.ndarray:
    return observations[:, 0] ** 2


def test_contraction_holds_with_hand_computed_numbers():
    # x' = 0.5 x from x0 = 1: c_t = 0.25**t; eta = 0.01 puts t = 0..3 in the edge set (0.25**4 < 0.01): N = 3.
    # lhs = (L(s_4)1(s_4) - L(s_0)1(s_0)) / 4 = (0 - 1) / 4 (telescoping sum over the window t = 0..3);
    # rhs = -alpha3 * (1 + 0.25 + 0.0625 + 0.015625) / 4; alpha1 = alpha2 = 1; b = 1; bound = 1 * 1 / 0.5 + 0.01.
    cert = certify_uub(Zero(), Linear(0.5, random_sign=True), n_episodes=8, eta=0.01, alpha3=0.5, lyapunov_fn=squared, seed=0)
    assert cert.verdict == "holds" and cert.holds
    assert cert.last_edge_instant.estimate == 3
    assert cert.decrease_lhs.estimate == pytest.approx(-0.25)
    assert cert.decrease_rhs.estimate == pytest.approx(-0.5 * 1.328125 / 4)
    assert cert.decrease_margin.estimate == pytest.approx(-0.25 + 0.5 * 1.328125 / 4)
    # Every episode is the same (up to the sign of x): the intervals collapse on the estimates.
    assert cert.decrease_margin.low == pytest.approx(cert.decrease_margin.high)
    assert cert.alpha1 is not None and cert.alpha2 is not None
    assert (cert.alpha1.estimate, cert.alpha2.estimate) == (pytest.approx(1.0), pytest.approx(1.0))
    assert cert.start_cost_bound.estimate == pytest.approx(1.0)
    assert cert.cost_bound is not None and cert.cost_bound.estimate == pytest.approx(2.01)
    assert cert.max_expected_cost.estimate == pytest.approx(1.0)
    assert cert.bound_respected
    assert cert.n_edge_states == 8 * 4 and cert.n_episodes_ending_in_edge == 0
    np.testing.assert_allclose(cert.expected_cost[:3], [1.0, 0.25, 0.0625])
    text = cert.report()
    assert "HOLDS" in text and "margin" in text and str(cert) == text


def test_a_large_alpha3_breaks_the_decrease_condition():
    # Same system, alpha3 = 0.9: rhs = -0.9 * 0.33203125 = -0.2988 < lhs = -0.25.
    cert = certify_uub(Zero(), Linear(0.5), n_episodes=4, eta=0.01, alpha3=0.9, lyapunov_fn=squared, seed=0)
    assert cert.verdict == "does not hold"
    assert cert.decrease_margin.estimate == pytest.approx(-0.25 + 0.9 * 1.328125 / 4)


def test_expansion_does_not_hold():
    # x' = 1.1 x: c_t = 1.21**t never falls under eta: N = H = 10, window t = 0..9,
    # lhs = (1.21**10 - 1) / 10 > 0 while rhs < 0.
    cert = certify_uub(Zero(), Linear(1.1), n_episodes=5, eta=0.01, alpha3=0.5, lyapunov_fn=squared, seed=0)
    assert cert.verdict == "does not hold" and not cert.holds
    assert cert.last_edge_instant.estimate == 10 and cert.horizon == 10
    assert cert.decrease_lhs.estimate == pytest.approx((1.21**10 - 1) / 10)
    rhs = -0.5 * sum(1.21**t for t in range(10)) / 10
    assert cert.decrease_rhs.estimate == pytest.approx(rhs)
    assert cert.n_episodes_ending_in_edge == 5
    assert cert.max_expected_cost.estimate == pytest.approx(1.21**10)
    assert not cert.bound_respected  # 1.21**10 > 1 * 1 / 0.5 + 0.01
    assert "DOES NOT HOLD" in cert.report() and "not left within the horizon" in cert.report()


def test_terminated_episode_stays_in_its_last_state():
    # x' = 2 x terminating when |x| > 5: states 1, 2, 4, 8 (terminated, H = 3); the absorbed state 8 is the
    # last one. Window t = 0..2: lhs = (64 - 1) / 3, rhs = -alpha3 (1 + 4 + 16) / 3.
    cert = certify_uub(Zero(), Linear(2.0, stop_above=5.0), n_episodes=3, eta=0.0, alpha3=1.0, lyapunov_fn=squared)
    assert cert.horizon == 3
    assert cert.decrease_lhs.estimate == pytest.approx(63 / 3)
    assert cert.decrease_rhs.estimate == pytest.approx(-21 / 3)
    assert cert.n_episodes_ending_in_edge == 3


def test_mixed_episodes_bootstrap_interval_and_condition_one_diagnostics():
    # Starting at 0 the system stays at 0 (no edge state); starting at 1 it contracts. With L = x**2 + 0.5
    # the zero-cost states have L > 0: reported, and the ratios over c > 0 states are then above 1.
    class Mixed(Linear):
        def reset(self, *, seed=None, options=None):
            obs, info = super().reset(seed=seed)
            if self.np_random.random() < 0.5:
                self.x = 0.0
                return np.array([0.0]), {"cost": 0.0}
            return obs, info

    def shifted(observations: np.ndarray) -> np.ndarray:
        return observations[:, 0] ** 2 + 0.5

    env = Mixed(0.5)
    env.reset(seed=3)
    cert = certify_uub(Zero(), env, n_episodes=30, eta=0.01, alpha3=0.5, lyapunov_fn=shifted, seed=0, n_bootstrap=300)
    assert cert.n_zero_cost_positive_l > 0
    assert cert.max_l_at_zero_cost == pytest.approx(0.5)
    assert cert.alpha1 is not None and cert.alpha1.estimate > 1.0
    assert cert.decrease_margin.low < cert.decrease_margin.estimate < cert.decrease_margin.high
    assert cert.last_edge_instant.estimate == 3


def test_not_enough_edge_samples_and_bad_input():
    cert = certify_uub(Zero(), Linear(0.5, x0=0.0), n_episodes=3, eta=0.0, alpha3=0.5, lyapunov_fn=squared)
    assert cert.verdict == "not enough edge samples"
    assert cert.alpha1 is None and cert.cost_bound is None and cert.last_edge_instant.estimate == -1
    assert "no edge state" in cert.report()
    with pytest.raises(TypeError, match="lyapunov_value"):
        certify_uub(Zero(), Linear(0.5), n_episodes=2, alpha3=0.5)
    with pytest.raises(ValueError, match="alpha3"):
        certify_uub(Zero(), Linear(0.5), n_episodes=2, lyapunov_fn=squared)
    with pytest.raises(ValueError, match=">= 0"):
        certify_uub(Zero(), Linear(0.5), n_episodes=2, alpha3=0.5, lyapunov_fn=lambda obs: -squared(obs))
    with pytest.raises(ValueError, match="shape"):
        certify_uub(Zero(), Linear(0.5), n_episodes=2, alpha3=0.5, lyapunov_fn=lambda obs: np.zeros(3))
    with pytest.raises(ValueError, match="eta"):
        certify_uub(Zero(), Linear(0.5), n_episodes=2, eta=-1.0, alpha3=0.5, lyapunov_fn=squared)


def test_model_lyapunov_value_and_alpha3_are_used():
    class WithLyapunov(Zero):
        alpha3 = 0.5

        def lyapunov_value(self, observations: np.ndarray) -> np.ndarray:
            return squared(observations)

    cert = certify_uub(WithLyapunov(), Linear(0.5), n_episodes=3, eta=0.01)  # 12 edge states >= min_edge_samples
    assert cert.alpha3 == 0.5 and cert.holds


def test_certificate_callback_logs(tmp_path):
    model = PPO("MlpPolicy", Linear(0.5), n_steps=16, batch_size=16, policy_kwargs={"net_arch": [8]}, seed=0)
    model.set_logger(configure(str(tmp_path), ["csv"]))
    # The system ignores the action, so any policy gives the hand-computed margin of the first test.
    callback = UUBCertificateCallback(Linear(0.5), eval_freq=16, n_episodes=3, eta=0.01, alpha3=0.5, lyapunov_fn=squared)
    model.learn(32, callback=callback)
    assert len(callback.certificates) == 2 and callback.timesteps == [16, 32]
    assert callback.certificates[0].decrease_margin.estimate == pytest.approx(-0.25 + 0.5 * 1.328125 / 4)
    progress = pd.read_csv(tmp_path / "progress.csv")
    assert progress["uub/decrease_margin"].dropna().iloc[-1] == pytest.approx(-0.25 + 0.5 * 1.328125 / 4)
    assert progress["uub/holds"].dropna().iloc[-1] == 1
    with pytest.raises(TypeError, match="lyapunov_value"):
        PPO("MlpPolicy", Linear(0.5), n_steps=16, batch_size=16).learn(16, callback=UUBCertificateCallback(Linear(0.5)))


def test_lsac_lyapunov_value_and_alpha3_are_the_defaults_on_cartpole():
    from sb3_lyapunov.lsac import LSAC

    model = LSAC("MlpPolicy", "CartPoleSafe-v0", policy_kwargs={"net_arch": [16]}, seed=0)
    certificates = []
    for explicit in ({}, {"alpha3": model.alpha3, "lyapunov_fn": model.lyapunov_value}):
        set_random_seed(0)  # lyapunov_value averages L over sampled actions
        env = gym.make("CartPoleSafe-v0")
        env.reset(seed=0)
        certificates.append(certify_uub(model, env, n_episodes=2, n_bootstrap=50, min_edge_samples=1, seed=0, **explicit))
    default, given = certificates
    assert default.alpha3 == model.alpha3
    assert default.report() == given.report()
    np.testing.assert_array_equal(default.expected_cost, given.expected_cost)


def test_start_costs_are_read_through_vec_env_wrappers():
    from stable_baselines3.common.vec_env import DummyVecEnv, VecMonitor

    # VecMonitor keeps its own (empty) reset_infos: the start cost must come from the inner VecEnv.
    env = VecMonitor(DummyVecEnv([lambda: Linear(0.5)]))
    cert = certify_uub(Zero(), env, n_episodes=3, eta=0.01, alpha3=0.5, lyapunov_fn=squared, seed=0)
    assert cert.start_cost_bound.estimate == pytest.approx(1.0)
    assert cert.decrease_lhs.estimate == pytest.approx(-0.25)
