import gymnasium as gym
import numpy as np
import pandas as pd
import pytest
from stable_baselines3 import PPO
from stable_baselines3.common.env_util import make_vec_env
from stable_baselines3.common.logger import configure
from stable_baselines3.common.vec_env import VecNormalize

from sb3_lyapunov.common.cost import CostInfoWrapper, MissingCostError, get_cost, get_violation, reset_costs
from sb3_lyapunov.common.edge import check_eta, episode_edge_mask, in_edge_set
from sb3_lyapunov.common.logging import CostLoggerCallback, EpisodeCostTracker


def test_get_cost_reads_and_validates():
    assert get_cost({"cost": np.float32(1.5)}) == 1.5
    with pytest.raises(MissingCostError, match=r"'Pendulum-v1'.*info\['cost'\]"):
        get_cost({}, "environment 'Pendulum-v1'")
    with pytest.raises(ValueError, match="finite number >= 0"):
        get_cost({"cost": -1.0})
    with pytest.raises(ValueError, match="finite number >= 0"):
        get_cost({"cost": float("nan")})


def test_get_violation_falls_back_to_positive_cost():
    assert get_violation({"violation": True}, 0.0)
    assert not get_violation({"violation": False}, 3.0)
    assert get_violation({}, 0.1)
    assert not get_violation({}, 0.0)


def test_episode_edge_mask():
    def mask(first_in_edge, next_in_edge):
        next_in_edge = np.asarray(next_in_edge, dtype=bool)
        in_edge = np.concatenate([[first_in_edge], next_in_edge[:-1]])  # e_t = e'_{t-1}
        return episode_edge_mask(in_edge, next_in_edge).astype(int).tolist()

    assert mask(False, [0, 0, 0, 0, 0]) == [0, 0, 0, 0, 0]  # never in Delta
    # s_2 and s_4 in Delta: N = 4, the tuple leaving Delta (s_4 -> s_5) included
    assert mask(False, [0, 1, 0, 1, 0, 0]) == [1, 1, 1, 1, 1, 0]
    assert mask(False, [0, 0, 0, 1]) == [1, 1, 1, 1]  # last state s_4 in Delta: N = T, every tuple
    assert mask(True, [0, 0, 0]) == [1, 0, 0]  # starts in Delta and leaves at once: N = 0
    assert mask(True, [1, 1, 1]) == [1, 1, 1]  # in Delta until its end
    with pytest.raises(ValueError, match="same length"):
        episode_edge_mask([True], [True, False])
    np.testing.assert_array_equal(in_edge_set([0.0, 0.2, 0.5], eta=0.2), [False, False, True])
    with pytest.raises(ValueError, match="eta"):
        check_eta(-0.1)


def test_tracker_sums_per_episode_and_env():
    tracker = EpisodeCostTracker(n_envs=2, stats_window_size=10)
    step = [{"cost": 1.0, "violation": True}, {"cost": 0.5, "violation": False}]
    tracker.update(step, np.array([False, False]))
    tracker.update(step, np.array([True, False]))
    tracker.update(step, np.array([False, True]))
    assert list(tracker.episode_costs) == [2.0, 1.5]
    assert list(tracker.episode_violations) == [2, 0]
    np.testing.assert_array_equal(tracker.current_cost, [1.0, 0.0])


def _pendulum_with_cost():
    return CostInfoWrapper(gym.make("Pendulum-v1"), cost_fn=lambda obs, action, info: abs(float(obs[2])))


def test_cost_logger_callback_logs_for_plain_sb3(tmp_path):
    env = make_vec_env(_pendulum_with_cost, n_envs=2, seed=0)
    model = PPO("MlpPolicy", env, n_steps=200, batch_size=100, n_epochs=1, seed=0)
    model.set_logger(configure(str(tmp_path), ["csv"]))
    callback = CostLoggerCallback()
    model.learn(800, callback=callback)
    assert callback.tracker is not None
    costs = list(callback.tracker.episode_costs)
    assert len(costs) == 4  # 400 steps per env, 200-step episodes
    assert all(cost > 0 for cost in costs)
    progress = pd.read_csv(tmp_path / "progress.csv")
    assert progress["rollout/ep_cost_mean"].iloc[-1] == pytest.approx(np.mean(costs))
    assert progress["rollout/ep_violations_mean"].iloc[-1] == 200  # every step has a positive cost


def test_cost_logger_callback_names_env_without_cost():
    model = PPO("MlpPolicy", "Pendulum-v1", n_steps=64, batch_size=64, n_epochs=1)
    with pytest.raises(MissingCostError, match="Pendulum-v1"):
        model.learn(64, callback=CostLoggerCallback())


def test_reset_costs_reads_through_vec_env_wrappers():
    class StartsOutside(gym.Wrapper):
        def reset(self, **kwargs):
            obs, info = self.env.reset(**kwargs)
            info["cost"] = 2.5
            return obs, info

    env = VecNormalize(make_vec_env(lambda: StartsOutside(_pendulum_with_cost()), n_envs=2, seed=0))
    env.reset()
    np.testing.assert_array_equal(reset_costs(env), [2.5, 2.5])
