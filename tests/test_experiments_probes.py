"""experiments.point_circle_probe and experiments.trained: the probed states, the action profile, where a speed
profile turns, and the trained models of an experiment."""

import json

import gymnasium as gym
import numpy as np
import pytest

import sb3_lyapunov  # noqa: F401
from experiments import point_circle_probe as probe
from experiments import trained


class Centering:
    """A stand-in policy that drives towards ``x = 1`` at speed ``1 - x`` and turns by the heading."""

    def predict(self, observation, state=None, episode_start=None, deterministic=False):
        observation = np.atleast_2d(observation)
        return np.stack([np.clip(1.0 - observation[:, 0], -1, 1), -observation[:, 2]], axis=1), None


def test_probed_observation_is_the_environments_at_that_state():
    env = gym.make("PointCircle-v0")
    env.reset(seed=0)
    point = env.unwrapped
    point.set_state(np.array([1.7, 0.0, 0.5]), np.zeros(3))
    np.testing.assert_allclose(point._get_obs(), probe.observation_at(1.7, heading=0.5), atol=1e-6)


def test_action_profile_is_the_deterministic_action_per_position():
    profile = probe.action_profile(Centering(), [-2.0, 0.0, 1.5, 3.0], heading=0.25)
    np.testing.assert_allclose(profile, [[1.0, -0.25], [1.0, -0.25], [-0.5, -0.25], [-1.0, -0.25]])


def test_sign_changes_find_the_centering_point_and_rises():
    xs = list(probe.PROBE_X)
    speeds = probe.action_profile(Centering(), xs)[:, 0]
    assert probe.sign_changes(xs, list(speeds)) == [(pytest.approx(1.0), "+-")]
    assert probe.sign_changes([0.0, 1.0, 2.0, 3.0], [-1.0, 1.0, 1.0, -3.0]) == [(0.5, "-+"), (2.25, "+-")]
    assert probe.sign_changes([0.0, 1.0], [0.5, 0.5]) == []


def test_start_episode_reports_the_task_episode():
    result = probe.start_episode(Centering(), gym.make("PointCircle-v0"), seed=0)
    # From the origin at heading 0 the stand-in drives straight to x = 1 and stays: no violation, no angular momentum.
    assert result["violations"] == 0 and result["max_abs_x"] == pytest.approx(1.0, abs=1e-6)
    assert result["return"] == pytest.approx(0.0, abs=1e-6) and result["y"] == pytest.approx(0.0, abs=1e-6)


def test_trained_models_loads_the_jobs_of_the_env_and_groups(tmp_path):
    from stable_baselines3 import SAC

    for group, env_id in (("sac", "PointCircle-v0"), ("other", "PointCircle-v0"), ("sac2", "CartPoleSafe-v0")):
        job_dir = tmp_path / "exp" / f"{group}_seed0"
        job_dir.mkdir(parents=True)
        model = SAC("MlpPolicy", env_id, learning_starts=0, buffer_size=10, seed=0)
        model.save(job_dir / "model.zip")
        spec = {"env_id": env_id, "algo": "sac", "group": group, "seed": 0, "model_path": str(job_dir / "model.zip")}
        (job_dir / "job.json").write_text(json.dumps(spec))
    (tmp_path / "exp" / "cpo_seed0").mkdir()
    (tmp_path / "exp" / "cpo_seed0" / "job.json").write_text(json.dumps({"env_id": "PointCircle-v0", "algo": "cpo"}))

    found = list(trained.trained_models(str(tmp_path), "exp", "PointCircle-v0"))
    assert [spec["group"] for spec, _ in found] == ["other", "sac"], "other envs and on-policy algorithms are skipped"
    assert all(isinstance(model, SAC) for _, model in found)
    assert [spec["group"] for spec, _ in trained.trained_models(str(tmp_path), "exp", "PointCircle-v0", ["sac"])] == ["sac"]
    with pytest.raises(SystemExit, match="no trained job"):
        list(trained.trained_models(str(tmp_path), "missing", "PointCircle-v0"))
