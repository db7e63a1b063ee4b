"""The authors' LSAC configuration as an RL Zoo ``-conf`` file, and the zoo's ``lin_`` schedules for every rate."""

from __future__ import annotations

import os
import subprocess
import sys
from pathlib import Path

import gymnasium as gym
import pytest
import yaml

import sb3_lyapunov  # noqa: F401  (registers the environments)
from sb3_lyapunov import LSAC

AUTHORS_CONF = Path(__file__).resolve().parents[1] / "zoo_hyperparams" / "lsac_authors.yml"


def test_the_authors_file_holds_every_choice_of_their_code():
    config = yaml.safe_load(AUTHORS_CONF.read_text(encoding="utf-8"))["CartPoleSafe-v0"]
    assert config["env_kwargs"] == {"cost_start": 1.0, "force_noise_std": 1.0, "reset_noise": 0.2, "x_min": -1.0}
    expected = {
        "train_freq": 100,
        "gradient_steps": 50,
        "warmup": "policy",
        "target_actor": True,
        "lyapunov_output": "linear",
        "decrease_rows": "to_edge",
        "lambda_learning_rate": "lin_1e-4",
        "ent_coef_learning_rate": "lin_1e-4",
        "actor_learning_rate": "lin_1e-4",
        "n_timesteps": 6e5,
    }
    assert {key: config[key] for key in expected} == expected
    env = gym.make("CartPoleSafe-v0", **config["env_kwargs"]).unwrapped
    assert env.cost(4.0) == 0.0 and env.cost(4.5) > 0.0  # the edge set is the violation region


def test_zoo_trains_lsac_with_the_authors_file(tmp_path):
    env = {key: value for key, value in os.environ.items() if key != "PYTHONPATH"}
    command = [sys.executable, "-m", "rl_zoo3.train", "--algo", "lsac", "--env", "CartPoleSafe-v0", "-conf", str(AUTHORS_CONF)]
    command += ["-n", "150", "--eval-freq", "-1", "--num-threads", "1", "--seed", "0", "-f", "logs"]
    command += ["-params", "learning_starts:100", "train_freq:50", "gradient_steps:2"]
    proc = subprocess.run(command, cwd=tmp_path, env=env, capture_output=True, text=True, timeout=600, check=False)
    assert proc.returncode == 0, proc.stdout[-3000:] + proc.stderr[-3000:]
    model = LSAC.load(tmp_path / "logs" / "lsac" / "CartPoleSafe-v0_1" / "CartPoleSafe-v0.zip")
    assert (model.decrease_rows, model.lyapunov_output, model.target_actor, model.warmup) == (
        "to_edge",
        "linear",
        True,
        "policy",
    )
    assert model.actor_target is not None and model._n_updates == 2
    # lin_<value>: a linear decay to 0 over the run, for the package's own rates too.
    for schedule, initial in ((model.lambda_lr_schedule, 1e-4), (model.ent_coef_lr_schedule, 1e-4), (model.lr_schedule, 3e-4)):
        assert (
            schedule is not None and schedule(1.0) == pytest.approx(initial) and schedule(0.25) == pytest.approx(initial / 4)
        )


def test_other_schedule_strings_are_a_clear_error():
    import rl_zoo3.exp_manager as exp_manager

    from sb3_lyapunov.rl_zoo import apply_patches

    apply_patches()
    with pytest.raises(ValueError, match="lambda_learning_rate: only 'lin_<value>' schedules"):
        exp_manager.ExperimentManager._preprocess_schedules({"lambda_learning_rate": "exp_1e-4"})
