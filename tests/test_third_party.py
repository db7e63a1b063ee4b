"""
Third-party safe suites (docs/environments.md, "Third-party safe suites"): Bullet-Safety-Gym's tasks report
``info["cost"]`` (0 or 1 per step), which reaches LSAC's cost logs, and they run as jobs of ``experiments.run``.

Skipped when Bullet-Safety-Gym is not installed (``python -m pip install --no-deps bullet-safety-gym==1.4.0 pybullet``).
"""

from __future__ import annotations

import contextlib
import json
import os
import sys

import gymnasium as gym
import numpy as np
import pandas as pd
import pytest

pytest.importorskip("bullet_safety_gym")  # importing it registers Safety{Ball,Car,Drone,Ant}{Run,Circle,...}-v0


@contextlib.contextmanager
def process_streams():
    """
    Bullet-Safety-Gym hides pybullet's messages (on import and in every ``gym.make``) by redirecting the C stream that
    ``sys.stdout.name`` / ``sys.stderr.name`` names, which fails under pytest's capture (and leaves the file descriptor
    redirected): make its environments with the process's own streams (pytest still captures their file descriptors).
    """
    with contextlib.redirect_stdout(sys.__stdout__), contextlib.redirect_stderr(sys.__stderr__):
        yield


TASK = "SafetyBallRun-v0"
TINY_LSAC = {"learning_starts": 100, "batch_size": 32, "edge_batch_size": 32, "policy_kwargs": {"net_arch": [16, 16]}}


class EpisodeCosts(gym.Wrapper):
    """Sums ``info["cost"]`` and counts the steps with a cost, per finished episode."""

    def __init__(self, env: gym.Env) -> None:
        super().__init__(env)
        self.costs: list[float] = []
        self.violations: list[int] = []
        self._cost, self._violations = 0.0, 0

    def step(self, action):
        obs, reward, terminated, truncated, info = self.env.step(action)
        self._cost += float(info["cost"])
        self._violations += int(info["cost"] > 0)
        if terminated or truncated:
            self.costs.append(self._cost)
            self.violations.append(self._violations)
            self._cost, self._violations = 0.0, 0
        return obs, reward, terminated, truncated, info


def test_lsac_learns_on_a_bullet_task_with_its_cost_in_the_logs(tmp_path):
    from stable_baselines3.common.logger import configure

    from sb3_lyapunov import LSAC

    with process_streams():
        env = EpisodeCosts(gym.make(TASK))
    assert env.spec.max_episode_steps == 100
    model = LSAC("MlpPolicy", env, seed=0, device="cpu", **TINY_LSAC)
    model.set_logger(configure(str(tmp_path), ["csv"]))
    model.learn(300, log_interval=1)  # three episodes, a log row after each
    progress = pd.read_csv(tmp_path / "progress.csv")
    assert len(env.costs) == 3 and sum(env.costs) > 0, "random early actions leave the safe corridor"
    assert set(np.unique(env.costs)) <= set(range(101)), "0/1 per step"
    last = progress.dropna(subset=["rollout/ep_cost_mean"]).iloc[-1]
    assert last["rollout/ep_cost_mean"] == pytest.approx(np.mean(env.costs))
    assert last["rollout/ep_violations_mean"] == pytest.approx(np.mean(env.violations))
    assert progress["train/lambda"].notna().any() and model.num_timesteps == 300


#: The zoo entry a Bullet task needs in ``zoo_hyperparams/lsac.yml`` (here a separate ``--conf-file``).
ZOO_ENTRY = f"""
{TASK}:
  n_timesteps: !!float 1e5
  policy: MlpPolicy
  learning_starts: 100
  batch_size: 32
  edge_batch_size: 32
  target_entropy: -2
  policy_kwargs: "dict(net_arch=[16, 16])"
  env_wrapper: sb3_lyapunov.rl_zoo.wrappers.monitor_episode_cost
  monitor_kwargs: dict(info_keywords=("ep_cost", "ep_violations"))
"""


def test_a_bullet_task_runs_as_a_job_of_the_experiments_runner(tmp_path, monkeypatch):
    from experiments import run as run_py
    from experiments.jobs import Job

    conf = tmp_path / "lsac_bullet.yml"
    conf.write_text(ZOO_ENTRY)
    zoo_command = run_py.train_command
    monkeypatch.setattr(run_py, "train_command", lambda *args: [*zoo_command(*args), "-conf", str(conf)])
    job = Job("bullet", "lsac", "lsac", TASK, 0, 300)
    status = run_py.run_job(job, str(tmp_path / "runs"), {"eval_episodes": 2, "recovery_episodes": 1, "cert_episodes": 1})
    assert status.startswith("bullet/lsac_seed0: trained in")
    job_dir = tmp_path / "runs" / "bullet" / "lsac_seed0"
    monitor = pd.read_csv(job_dir / "logs" / "lsac" / f"{TASK}_1" / "0.monitor.csv", skiprows=1)
    assert len(monitor) == 3 and (monitor["ep_violations"] == monitor["ep_cost"]).all(), "a cost of 1 is a violation"
    result = json.loads((job_dir / "result.json").read_text())
    assert result["final"]["n_episodes"] == 2 and 0 <= result["final"]["cost_mean"] <= 100
    assert not os.path.exists(job_dir / "logs" / "lsac" / f"{TASK}_1" / "checkpoints")
