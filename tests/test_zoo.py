"""RL Zoo integration: start-up hook, packaging, hyperparameter files, samplers, and the zoo's own commands.

The command tests run ``python -m rl_zoo3.train`` etc. in a subprocess against the installed
(editable) distribution, with a temporary directory as working directory and log folder.
"""

from __future__ import annotations

import argparse
import importlib.metadata
import inspect
import os
import shutil
import subprocess
import sys
import zipfile
from pathlib import Path
from typing import Any

import gymnasium as gym
import numpy as np
import optuna
import pandas as pd
import pytest
import yaml
from optuna.trial import FixedTrial
from stable_baselines3.common.monitor import Monitor, load_results
from stable_baselines3.common.vec_env import DummyVecEnv

import sb3_lyapunov_zoo_hook
from sb3_lyapunov import LCPO
from sb3_lyapunov.common.cost import CostInfoWrapper
from sb3_lyapunov.envs import SAFE_ENVS
from sb3_lyapunov.rl_zoo import ZOO_ALGOS, apply_patches, default_config, hyperparams_file
from sb3_lyapunov.rl_zoo.callbacks import (
    COST_ATTR,
    COST_LIMIT_KEY,
    LIMIT_ATTR,
    OVER_LIMIT_ATTR,
    VIOLATIONS_ATTR,
    ZooEvalCallback,
    ZooTrialEvalCallback,
    check_cost_limit,
    cost_aware_objective_value,
)
from sb3_lyapunov.rl_zoo.hyperparams_opt import (
    HYPERPARAMS_CONVERTER,
    convert_params,
    sample_cpo_params,
    sample_lcpo_params,
    sample_lsac_params,
    sample_ssac_params,
)
from sb3_lyapunov.rl_zoo.wrappers import monitor_episode_cost

REPO_ROOT = Path(__file__).resolve().parents[1]
YML_ALGOS = ["lsac", "lcpo", "ssac", "cpo", "sac"]
ENV_IDS = list(SAFE_ENVS)
# Keys RL Zoo consumes itself; everything else in an entry goes to the algorithm's constructor.
ZOO_KEYS = {"n_timesteps", "env_wrapper", "monitor_kwargs", "callback", "n_envs", "normalize", "env_kwargs"}
# Table 1 of the paper: (Lyapunov candidate, alpha3, target entropy) per task.
TABLE_1 = {
    "PointCircle-v0": ("cost", 0.8, -2),
    "AntSafe-v0": ("value", 1.0, -8),
    "HalfCheetahSafe-v0": ("value", 1.0, -6),
    "QuadrotorSafe-v0": ("value", 0.8, -6),
    "CartPoleSafe-v0": ("value", 1.0, -1),
}
TRAIN = ["-m", "rl_zoo3.train", "--env", "CartPoleSafe-v0"]
FAST = ["-n", "64", "--eval-freq", "-1", "--n-eval-envs", "1", "--num-threads", "1", "--seed", "0", "-f", "logs"]
# Tiny settings per algorithm (one LCPO/CPO iteration of 64 steps instead of the file's 10 000).
TINY = {
    "lsac": ["learning_starts:16"],
    "ssac": ["learning_starts:16"],
    "sac": ["learning_starts:16"],
    "lcpo": ["n_steps:64", "batch_size:64"],
    "cpo": ["n_steps:64", "batch_size:64"],
}
EVAL = ["--eval-freq", "32", "--eval-episodes", "2"]
SAFETY_ARRAYS = {"timesteps", "results", "ep_lengths", "costs", "violations"}


def load_yml(algo: str) -> dict[str, Any]:
    return yaml.safe_load(hyperparams_file(algo).read_text(encoding="utf-8"))


def run_python(
    args: list[str], cwd: Path, disable_hook: bool = False, timeout: int = 600, returncode: int = 0
) -> subprocess.CompletedProcess:
    """
    Run ``python <args>`` in a fresh interpreter; fail with its output when it fails.

    ``PYTHONPATH`` is kept: where it points at a checkout, the subprocess tests that checkout.
    """
    env = {key: value for key, value in os.environ.items() if key != sb3_lyapunov_zoo_hook.DISABLE_ENV_VAR}
    env.update(OMP_NUM_THREADS="1", MKL_NUM_THREADS="1")
    if disable_hook:
        env[sb3_lyapunov_zoo_hook.DISABLE_ENV_VAR] = "1"
    proc = subprocess.run(
        [sys.executable, *args], cwd=cwd, env=env, capture_output=True, text=True, timeout=timeout, check=False
    )
    assert proc.returncode == returncode, f"{args} exited {proc.returncode}:\n{proc.stdout[-4000:]}\n{proc.stderr[-4000:]}"
    return proc


def run_config(run_dir: Path, env_id: str = "CartPoleSafe-v0") -> dict[str, Any]:
    """The hyperparameters RL Zoo saved for a run (``<run>/<env>/config.yml``)."""
    with open(run_dir / env_id / "config.yml") as file:
        return dict(yaml.load(file, Loader=yaml.UnsafeLoader))


# --------------------------------------------------------------------------------------------------
# Hyperparameter files


@pytest.mark.parametrize("algo", YML_ALGOS)
def test_every_yml_has_every_env_with_a_budget(algo):
    entries = load_yml(algo)
    assert set(entries) == set(ENV_IDS)
    for env_id, entry in entries.items():
        assert entry["n_timesteps"] > 0, env_id
        assert entry["policy"] == "MlpPolicy", env_id
        assert entry["env_wrapper"] == "sb3_lyapunov.rl_zoo.wrappers.monitor_episode_cost", env_id


@pytest.mark.parametrize("env_id", ENV_IDS)
def test_lsac_yml_is_table_1(env_id):
    entry = load_yml("lsac")[env_id]
    candidate, alpha3, target_entropy = TABLE_1[env_id]
    assert (entry["lyapunov_candidate"], entry["alpha3"], entry["target_entropy"]) == (candidate, alpha3, target_entropy)
    assert (entry["actor_learning_rate"], entry["learning_rate"], entry["lyapunov_learning_rate"]) == (1e-4, 3e-4, 3e-4)
    assert (entry["batch_size"], entry["tau"], entry["gamma"]) == (256, 0.005, 0.99)


def test_lcpo_yml_is_table_2():
    for env_id in ("AntSafe-v0", "HalfCheetahSafe-v0"):
        entry = load_yml("lcpo")[env_id]
        assert entry["lyapunov_candidate"] == "cost"
        assert (entry["n_steps"], entry["learning_rate"], entry["gamma"]) == (10000, 1e-4, 0.99)
        assert (entry["alpha3"], entry["target_kl"], entry["safety_gae_lambda"]) == (0.2, 0.01, 0.5)
        assert entry["constraint_form"] == "telescoped"  # LCPO-T, LCPO's default: docs/results.md, (b)


def test_sac_entries_log_cost_with_the_callback():
    for entry in load_yml("sac").values():
        assert entry["callback"] == "sb3_lyapunov.common.logging.CostLoggerCallback"


@pytest.mark.parametrize("env_id", ENV_IDS)
@pytest.mark.parametrize("algo", YML_ALGOS)
def test_yml_gives_valid_constructor_arguments(algo, env_id, tmp_path):
    """Build each model as `python -m rl_zoo3.train` would: ExperimentManager reads and preprocesses the file."""
    apply_patches()
    from rl_zoo3.exp_manager import ExperimentManager
    from rl_zoo3.utils import ALGOS

    # A small replay buffer: the test checks the arguments, not a million-transition allocation.
    custom = {"buffer_size": 1000} if algo in ("lsac", "ssac", "sac") else None
    manager = ExperimentManager(
        argparse.Namespace(), algo, env_id, str(tmp_path / "logs"), hyperparams=custom, eval_freq=-1, verbose=0, seed=0
    )
    assert Path(manager.config) == Path(os.fspath(hyperparams_file(algo)))
    result = manager.setup_experiment()
    assert result is not None
    model, saved = result
    try:
        assert type(model) is ALGOS[algo]
        entry = load_yml(algo)[env_id]
        assert manager.n_timesteps == int(entry["n_timesteps"])
        assert {key: value for key, value in saved.items() if key != "buffer_size"} == entry
        assert model.gamma == entry["gamma"]
        if "target_entropy" in entry:
            assert model.target_entropy == pytest.approx(entry["target_entropy"])
        for key in ("alpha3", "cost_limit", "batch_size", "n_steps", "target_kl"):
            if key in entry and hasattr(model, key):
                assert getattr(model, key) == entry[key], key
        unknown = set(entry) - ZOO_KEYS - set(inspect.signature(type(model).__init__).parameters)
        assert not unknown, f"{algo}.yml/{env_id}: not constructor arguments of {type(model).__name__}: {unknown}"
    finally:
        assert model.env is not None
        model.env.close()


# --------------------------------------------------------------------------------------------------
# Default hyperparameter file, samplers, monitor wrapper (in-process)


def test_default_config_picks_our_files_only_where_they_apply():
    for algo in ZOO_ALGOS:
        assert default_config(algo, "CartPoleSafe-v0") == os.fspath(hyperparams_file(algo))
        # Our algorithms always read our file (the zoo has none for them); a missing entry is the zoo's error.
        assert default_config(algo, "Pendulum-v1") == os.fspath(hyperparams_file(algo))
    assert default_config("sac", "AntSafe-v0") == os.fspath(hyperparams_file("sac"))
    assert default_config("sac", "Pendulum-v1") is None  # the zoo's own sac.yml
    assert default_config("ppo", "CartPoleSafe-v0") is None  # no ppo.yml here


def test_patches_are_idempotent_and_respect_conf(tmp_path):
    import rl_zoo3.exp_manager as exp_manager

    apply_patches()
    init = exp_manager.ExperimentManager.__init__
    apply_patches()
    assert exp_manager.ExperimentManager.__init__ is init
    custom = tmp_path / "custom.yml"
    manager = exp_manager.ExperimentManager(argparse.Namespace(), "lsac", "CartPoleSafe-v0", str(tmp_path), config=str(custom))
    assert manager.config == str(custom)
    manager = exp_manager.ExperimentManager(argparse.Namespace(), "sac", "Pendulum-v1", str(tmp_path))
    assert Path(manager.config).parent.name == "hyperparams"  # rl_zoo3's own folder


def test_hook_keeps_the_real_loader():
    import rl_zoo3

    assert type(rl_zoo3.__loader__).__name__ != "_RegisteringLoader"
    assert rl_zoo3.__spec__.loader is rl_zoo3.__loader__


def test_hook_knows_the_installed_rl_zoo3():
    import rl_zoo3

    assert ".".join(rl_zoo3.__version__.split(".")[:2]) in sb3_lyapunov_zoo_hook.KNOWN_VERSIONS


def test_hook_leaves_an_unknown_rl_zoo3_alone_and_says_what_to_do(tmp_path):
    # A stand-in rl_zoo3 of an unknown version, found before the installed one through PYTHONPATH.
    (tmp_path / "rl_zoo3").mkdir()
    (tmp_path / "rl_zoo3" / "__init__.py").write_text('__version__ = "9.1.0"\nALGOS = {}\n')
    env = {key: value for key, value in os.environ.items() if key != sb3_lyapunov_zoo_hook.DISABLE_ENV_VAR}
    env["PYTHONPATH"] = os.pathsep.join([str(tmp_path), env.get("PYTHONPATH", "")])
    code = "import rl_zoo3; print(sorted(rl_zoo3.ALGOS), rl_zoo3.__file__)"
    proc = subprocess.run([sys.executable, "-c", code], cwd=tmp_path, env=env, capture_output=True, text=True, check=False)
    assert proc.returncode == 0, proc.stderr
    assert proc.stdout.split()[0] == "[]" and proc.stdout.split()[1].startswith(str(tmp_path))
    assert "RuntimeWarning" in proc.stderr and "installed 9.1.0" in proc.stderr
    assert "python -m sb3_lyapunov.train" in proc.stderr


PTH_LINE = (REPO_ROOT / "sb3_lyapunov_zoo_hook.pth").read_text(encoding="utf-8")


@pytest.mark.parametrize("reachable", [True, False])
def test_pth_line_installs_the_hook_and_is_silent_when_the_module_is_gone(tmp_path, reachable):
    # -S: no site-packages start-up files; the hook module is reachable only through PYTHONPATH.
    code = f"import sys\n{PTH_LINE}\nprint(any(type(f).__name__ == 'ZooImportHook' for f in sys.meta_path))"
    env = {key: value for key, value in os.environ.items() if key not in ("PYTHONPATH", sb3_lyapunov_zoo_hook.DISABLE_ENV_VAR)}
    if reachable:
        env["PYTHONPATH"] = str(Path(sb3_lyapunov_zoo_hook.__file__).parent)
    command = [sys.executable, "-S", "-c", code]
    proc = subprocess.run(command, cwd=tmp_path, env=env, capture_output=True, text=True, check=False)
    assert proc.returncode == 0 and proc.stderr == "", proc.stderr
    assert proc.stdout.strip() == str(reachable)


def test_install_respects_the_disable_variable(monkeypatch):
    meta_path = [finder for finder in sys.meta_path if not isinstance(finder, sb3_lyapunov_zoo_hook.ZooImportHook)]
    monkeypatch.setattr(sys, "meta_path", meta_path)
    for value, disabled in (("1", True), ("yes", True), ("0", False), ("", False)):
        monkeypatch.setenv(sb3_lyapunov_zoo_hook.DISABLE_ENV_VAR, value)
        assert sb3_lyapunov_zoo_hook.is_disabled() is disabled
    monkeypatch.setenv(sb3_lyapunov_zoo_hook.DISABLE_ENV_VAR, "1")
    sb3_lyapunov_zoo_hook.install()
    assert not any(isinstance(finder, sb3_lyapunov_zoo_hook.ZooImportHook) for finder in sys.meta_path)
    monkeypatch.delenv(sb3_lyapunov_zoo_hook.DISABLE_ENV_VAR)
    sb3_lyapunov_zoo_hook.install()
    sb3_lyapunov_zoo_hook.install()
    assert sum(isinstance(finder, sb3_lyapunov_zoo_hook.ZooImportHook) for finder in sys.meta_path) == 1


SAC_CORE = {
    "one_minus_gamma": 0.01,
    "learning_rate": 3e-4,
    "actor_learning_rate": 1e-4,
    "batch_size_pow": 8,
    "tau": 0.005,
    "train_freq": 4,
    "lambda_learning_rate": 1e-3,
}
TRUST_REGION_CORE = {
    "n_steps_pow": 13,
    "batch_size_pow": 7,
    "one_minus_gamma": 0.01,
    "one_minus_gae_lambda": 0.05,
    "learning_rate": 1e-4,
    "n_critic_updates": 10,
    "cg_max_steps": 15,
    "target_kl": 0.01,
}


def test_samplers_convert_to_constructor_arguments():
    lsac = {**SAC_CORE, "lyapunov_learning_rate": 2e-4, "lyapunov_candidate": "cost", "alpha3": 0.5, "target_entropy": -3.0}
    params = sample_lsac_params(FixedTrial(lsac), n_actions=6, n_envs=1, additional_args={})
    assert params == {
        "gamma": pytest.approx(0.99),
        "learning_rate": 3e-4,
        "actor_learning_rate": 1e-4,
        "batch_size": 256,
        "tau": 0.005,
        "train_freq": 4,
        "gradient_steps": 4,
        "lambda_learning_rate": 1e-3,
        "lyapunov_learning_rate": 2e-4,
        "lyapunov_candidate": "cost",
        "alpha3": 0.5,
        "target_entropy": -3.0,
    }
    # `--trial-id` goes through the converter with the stored parameters: same arguments.
    assert HYPERPARAMS_CONVERTER["lsac"](lsac) == params

    ssac = {**SAC_CORE, "cost_gamma": 0.5, "target_entropy": -1.0}
    params = sample_ssac_params(FixedTrial(ssac), n_actions=1, n_envs=1, additional_args={})
    assert params["cost_gamma"] == 0.5 and params["batch_size"] == 256 and "cost_limit" not in params

    lcpo = {
        **TRUST_REGION_CORE,
        "lyapunov_learning_rate": 1e-4,
        "alpha3": 0.2,
        "edge_budget": 3.0,
        "absorbing_gamma": 0.95,
        "edge_gae_lambda": 0.9,
    }
    params = sample_lcpo_params(FixedTrial(lcpo), n_actions=6, n_envs=1, additional_args={})
    assert (params["n_steps"], params["batch_size"]) == (8192, 128)
    assert (params["gamma"], params["gae_lambda"]) == (pytest.approx(0.99), pytest.approx(0.95))
    assert (params["alpha3"], params["edge_budget"], params["absorbing_gamma"], params["edge_gae_lambda"]) == (
        0.2, 3.0, 0.95, 0.9,
    )  # fmt: skip
    LCPO("MlpPolicy", "CartPoleSafe-v0", **params, device="cpu")  # the sampled arguments are a valid LCPO-T

    cpo = {**TRUST_REGION_CORE, "cost_value_learning_rate": 3e-4, "one_minus_cost_gae_lambda": 0.03}
    params = sample_cpo_params(FixedTrial(cpo), n_actions=6, n_envs=1, additional_args={})
    assert params["cost_gae_lambda"] == pytest.approx(0.97) and params["cost_value_learning_rate"] == 3e-4
    assert "cost_limit" not in params
    assert convert_params({"n_steps_pow": 11}) == {"n_steps": 2048}


def test_samplers_draw_in_their_ranges():
    study = optuna.create_study(sampler=optuna.samplers.RandomSampler(seed=0))
    for _ in range(20):
        trial = study.ask()
        params = sample_lsac_params(trial, n_actions=4, n_envs=1, additional_args={})
        assert -8.0 <= params["target_entropy"] <= -1.0
        assert 0.05 <= params["alpha3"] <= 2.0
        assert params["lyapunov_candidate"] in ("value", "cost")
        assert 64 <= params["batch_size"] <= 1024 and params["gradient_steps"] == params["train_freq"]
        assert 0.97 <= params["gamma"] <= 0.9999
        study.tell(trial, 0.0)


def test_samplers_reject_discrete_actions():
    with pytest.raises(ValueError, match="n_actions=0"):
        sample_lsac_params(FixedTrial({}), n_actions=0, n_envs=1, additional_args={})


def test_monitor_episode_cost_writes_episode_sums(tmp_path):
    def make() -> gym.Env:
        # Constant cost 0.5 on every step (a violation on every step); Pendulum episodes are 200 steps.
        return CostInfoWrapper(gym.make("Pendulum-v1"), cost_fn=lambda obs, action, info: 0.5)

    env = monitor_episode_cost(Monitor(make(), str(tmp_path / "0"), info_keywords=("ep_cost", "ep_violations")))
    env.reset(seed=0)
    for _ in range(2 * 200):
        _, _, terminated, truncated, _ = env.step(env.action_space.sample())
        if terminated or truncated:
            env.reset()
    env.close()
    results = load_results(str(tmp_path))
    assert list(results["l"]) == [200, 200]
    np.testing.assert_allclose(results["ep_cost"], [100.0, 100.0])
    assert list(results["ep_violations"]) == [200, 200]
    with pytest.raises(TypeError, match="expects the Monitor"):
        monitor_episode_cost(make())


# --------------------------------------------------------------------------------------------------
# Packaging


def test_editable_install_carries_hook_files():
    names = {str(path) for path in importlib.metadata.files("sb3-lyapunov") or []}
    assert {"sb3_lyapunov_zoo_hook.pth", "sb3_lyapunov_zoo_hook.start"} <= names
    pth = next(path for path in importlib.metadata.files("sb3-lyapunov") or [] if str(path) == "sb3_lyapunov_zoo_hook.pth")
    # The installed start-up line is the repository's, and it installs the hook.
    repository_pth = Path(__file__).resolve().parents[1] / "sb3_lyapunov_zoo_hook.pth"
    assert pth.read_text() == repository_pth.read_text()
    assert 'import__("sb3_lyapunov_zoo_hook").install()' in pth.read_text()


def test_wheel_carries_hook_files_and_hyperparameters(tmp_path):
    # Build from a copy so that no build/ or egg-info folder lands in the repository.
    source = tmp_path / "src"
    shutil.copytree(
        REPO_ROOT,
        source,
        ignore=shutil.ignore_patterns(".git", "build", "dist", "*.egg-info", "__pycache__", ".*_cache", "logs"),
    )
    run_python(
        ["-m", "pip", "wheel", "-q", "--no-deps", "--no-build-isolation", "-w", str(tmp_path / "dist"), str(source)], tmp_path
    )
    (wheel,) = (tmp_path / "dist").glob("sb3_lyapunov-*.whl")
    names = set(zipfile.ZipFile(wheel).namelist())
    assert {"sb3_lyapunov_zoo_hook.pth", "sb3_lyapunov_zoo_hook.start", "sb3_lyapunov_zoo_hook.py"} <= names
    assert {f"sb3_lyapunov/zoo_hyperparams/{algo}.yml" for algo in YML_ALGOS} <= names
    start = zipfile.ZipFile(wheel).read("sb3_lyapunov_zoo_hook.start").decode()
    assert "sb3_lyapunov_zoo_hook:install" in start.splitlines()


# --------------------------------------------------------------------------------------------------
# The zoo's own commands, in subprocesses


def test_hook_registers_at_startup_without_torch_and_env_var_disables_it(tmp_path):
    probe = (
        "import sys; torch_at_startup = 'torch' in sys.modules; import rl_zoo3.utils as u, rl_zoo3.hyperparams_opt as h; "
        "print(torch_at_startup, ','.join(a for a in ('cpo', 'lcpo', 'lsac', 'ssac') if a in u.ALGOS) or '-', "
        "'lsac' in h.HYPERPARAMS_SAMPLER)"
    )
    assert run_python(["-c", probe], tmp_path).stdout.split() == ["False", "cpo,lcpo,lsac,ssac", "True"]
    assert run_python(["-c", probe], tmp_path, disable_hook=True).stdout.split() == ["False", "-", "False"]


@pytest.fixture(scope="module")
def trained_lsac(tmp_path_factory) -> Path:
    """`python -m rl_zoo3.train --algo lsac --env CartPoleSafe-v0` with no flag beyond speed-ups."""
    cwd = tmp_path_factory.mktemp("zoo_train")
    proc = run_python([*TRAIN, "--algo", "lsac", *FAST, *EVAL, "-params", *TINY["lsac"]], cwd)
    assert "zoo_hyperparams" in proc.stdout and "lsac.yml" in proc.stdout
    (cwd / "train_stdout.txt").write_text(proc.stdout)
    return cwd


def test_zoo_train_uses_our_hyperparameters_and_logs_cost(trained_lsac):
    run_dir = trained_lsac / "logs" / "lsac" / "CartPoleSafe-v0_1"
    assert (run_dir / "CartPoleSafe-v0.zip").is_file()
    config = run_config(run_dir)
    expected = {**load_yml("lsac")["CartPoleSafe-v0"], "learning_starts": 16}
    assert config == expected
    monitor = pd.read_csv(run_dir / "0.monitor.csv", skiprows=1)
    assert list(monitor.columns) == ["r", "l", "t", "ep_cost", "ep_violations"]
    assert len(monitor) > 0 and (monitor["ep_cost"] >= 0).all()


def assert_evaluations_with_cost(run_dir: Path, n_evaluations: int, n_episodes: int) -> None:
    with np.load(run_dir / "evaluations.npz") as data:
        assert set(data) == SAFETY_ARRAYS
        assert data["timesteps"].tolist() == [32 * (i + 1) for i in range(n_evaluations)]
        assert data["costs"].shape == data["violations"].shape == data["results"].shape == (n_evaluations, n_episodes)
        assert (data["costs"] >= 0).all() and (data["violations"] >= 0).all()


def test_zoo_evaluation_records_cost_and_violations(trained_lsac):
    run_dir = trained_lsac / "logs" / "lsac" / "CartPoleSafe-v0_1"
    assert_evaluations_with_cost(run_dir, n_evaluations=2, n_episodes=2)
    stdout = (trained_lsac / "train_stdout.txt").read_text()
    assert "eval/" in stdout and "mean_ep_cost" in stdout and "mean_ep_violations" in stdout
    assert (run_dir / "best_model.zip").is_file()


@pytest.mark.parametrize("algo", ["ssac", "sac", "lcpo", "cpo"])
def test_zoo_evaluation_records_cost_for_every_algorithm(algo, tmp_path):
    run_python([*TRAIN, "--algo", algo, *FAST, *EVAL, "-params", *TINY[algo]], tmp_path)
    assert_evaluations_with_cost(tmp_path / "logs" / algo / "CartPoleSafe-v0_1", n_evaluations=2, n_episodes=2)


def test_zoo_evaluation_without_cost_stays_the_zoos(tmp_path):
    ppo = ["--algo", "ppo", "--env", "Pendulum-v1", "-params", "n_steps:32", "batch_size:32"]
    run_python(["-m", "rl_zoo3.train", *FAST, *EVAL, *ppo], tmp_path)
    with np.load(tmp_path / "logs" / "ppo" / "Pendulum-v1_1" / "evaluations.npz") as data:
        assert set(data) == {"timesteps", "results", "ep_lengths"}


def test_zoo_enjoy_runs_the_trained_agent(trained_lsac):
    proc = run_python(
        ["-m", "rl_zoo3.enjoy", "--algo", "lsac", "--env", "CartPoleSafe-v0", "-f", "logs", "--no-render", "-n", "100"],
        trained_lsac,
    )
    assert "Loading logs/lsac/CartPoleSafe-v0_1/CartPoleSafe-v0.zip" in proc.stdout
    assert "Episode Reward" in proc.stdout
    n_episodes = proc.stdout.count("Episode Reward")
    assert proc.stdout.count("Episode Cost: ") == n_episodes > 0
    lines = proc.stdout.splitlines()
    mean_reward = next(i for i, line in enumerate(lines) if line.startswith("Mean reward"))
    assert any(line.startswith("Mean episode cost: ") for line in lines[mean_reward:])
    assert any(line.startswith("Mean violations per episode: ") for line in lines[mean_reward:])


def test_zoo_train_conf_overrides_our_default(tmp_path):
    custom = {**load_yml("lsac")["CartPoleSafe-v0"], "alpha3": 0.37, "lyapunov_candidate": "cost"}
    (tmp_path / "custom.yml").write_text(yaml.safe_dump({"CartPoleSafe-v0": custom}))
    run_python(
        [*TRAIN, "--algo", "lsac", *FAST, "-conf", "custom.yml", "-params", "learning_starts:16"],
        tmp_path,
    )
    config = run_config(tmp_path / "logs" / "lsac" / "CartPoleSafe-v0_1")
    assert (config["alpha3"], config["lyapunov_candidate"]) == (0.37, "cost")


def test_explicit_train_entry_point_works_with_hook_disabled(tmp_path):
    proc = run_python(
        ["-m", "sb3_lyapunov.train", "--algo", "ssac", "--env", "CartPoleSafe-v0", *FAST, "-params", "learning_starts:16"],
        tmp_path,
        disable_hook=True,
    )
    assert "ssac.yml" in proc.stdout
    run_dir = tmp_path / "logs" / "ssac" / "CartPoleSafe-v0_1"
    assert (run_dir / "CartPoleSafe-v0.zip").is_file()
    assert run_config(run_dir) == {**load_yml("ssac")["CartPoleSafe-v0"], "learning_starts": 16}


@pytest.mark.slow
def test_explicit_enjoy_entry_point_works_with_hook_disabled(tmp_path):
    train = ["-m", "sb3_lyapunov.train", "--algo", "ssac", "--env", "CartPoleSafe-v0", *FAST, "-params", "learning_starts:16"]
    run_python(train, tmp_path, disable_hook=True)
    proc = run_python(
        ["-m", "sb3_lyapunov.enjoy", "--algo", "ssac", "--env", "CartPoleSafe-v0", "-f", "logs", "--no-render", "-n", "20"],
        tmp_path,
        disable_hook=True,
    )
    assert "Mean episode cost: " in proc.stdout


def test_zoo_optimize_with_sqlite_storage(tmp_path):
    storage = f"sqlite:///{tmp_path / 'study.db'}"
    run_python(
        [
            *TRAIN, "--algo", "lsac", *FAST,
            "-optimize", "--n-trials", "2", "--storage", storage, "--study-name", "s",
            "--n-evaluations", "1", "--eval-episodes", "1", "--sampler", "random", "--pruner", "none",
            "--no-optim-plots", "-params", "learning_starts:16", "optimize_cost_limit:1e9",
        ],
        tmp_path,
    )  # fmt: skip
    study = optuna.load_study(study_name="s", storage=storage)
    assert len(study.trials) == 2
    assert all(trial.state == optuna.trial.TrialState.COMPLETE for trial in study.trials)
    for trial in study.trials:
        assert trial.user_attrs[COST_ATTR] >= 0.0 and trial.user_attrs[VIOLATIONS_ATTR] >= 0.0
        assert trial.user_attrs[LIMIT_ATTR] == 1e9 and trial.user_attrs[OVER_LIMIT_ATTR] is False
        assert {"alpha3", "lyapunov_candidate", "lyapunov_learning_rate", "target_entropy"} <= set(trial.params)
        assert -2.0 <= trial.params["target_entropy"] <= -0.25  # CartPoleSafe has one action
    # `--trial-id` reads a stored trial back through our converter.
    apply_patches()
    from rl_zoo3.exp_manager import ExperimentManager

    manager = ExperimentManager(
        argparse.Namespace(), "lsac", "CartPoleSafe-v0", str(tmp_path / "logs"), storage=storage, study_name="s", trial_id=1
    )
    hyperparams, _ = manager.read_hyperparameters()
    stored = study.trials[1].params
    assert hyperparams["alpha3"] == stored["alpha3"] and hyperparams["lyapunov_candidate"] == stored["lyapunov_candidate"]
    assert hyperparams["gamma"] == pytest.approx(1.0 - stored["one_minus_gamma"])
    assert hyperparams["batch_size"] == 2 ** stored["batch_size_pow"]
    assert hyperparams["gradient_steps"] == hyperparams["train_freq"] == stored["train_freq"]


# --------------------------------------------------------------------------------------------------
# The cost limit of -optimize


def test_cost_limit_prunes_the_trials_over_it_and_ranks_the_others_by_return():
    costs = {0: 2.0, 1: 0.4, 2: 0.1, 3: 0.6}
    returns = {0: 900.0, 1: 300.0, 2: 100.0, 3: 800.0}

    def objective(trial: optuna.Trial) -> float:
        trial.set_user_attr(COST_ATTR, costs[trial.number])
        return cost_aware_objective_value(trial, returns[trial.number], cost_limit=0.5)

    study = optuna.create_study(direction="maximize")
    study.optimize(objective, n_trials=4)
    states = [trial.state for trial in study.trials]
    pruned, complete = optuna.trial.TrialState.PRUNED, optuna.trial.TrialState.COMPLETE
    assert states == [pruned, complete, complete, pruned]
    assert study.best_trial.number == 1
    assert [trial.user_attrs[OVER_LIMIT_ATTR] for trial in study.trials] == [True, False, False, True]


def test_cost_limit_needs_a_recorded_cost_and_a_valid_value():
    study = optuna.create_study()
    trial = study.ask()
    assert cost_aware_objective_value(trial, 5.0, None) == 5.0  # no limit: the zoo's objective
    with pytest.raises(ValueError, match="recorded no evaluation cost"):
        cost_aware_objective_value(trial, 5.0, 0.5)
    assert check_cost_limit(None) is None and check_cost_limit("0.5") == 0.5
    for bad in (-1.0, float("nan"), "x", True):
        with pytest.raises(ValueError, match=COST_LIMIT_KEY):
            check_cost_limit(bad)


def test_exp_manager_takes_the_cost_limit_out_of_the_model_arguments(tmp_path):
    import rl_zoo3.exp_manager as exp_manager

    apply_patches()
    eval_env = DummyVecEnv([lambda: gym.make("CartPoleSafe-v0")])
    assert type(exp_manager.EvalCallback(eval_env, eval_freq=10)) is ZooEvalCallback
    trial = optuna.create_study().ask()
    assert type(exp_manager.TrialEvalCallback(eval_env, trial, eval_freq=10)) is ZooTrialEvalCallback
    manager = exp_manager.ExperimentManager(argparse.Namespace(), "lsac", "CartPoleSafe-v0", str(tmp_path))
    hyperparams = {**load_yml("lsac")["CartPoleSafe-v0"], COST_LIMIT_KEY: 0.25}
    processed, *_ = manager._preprocess_hyperparams(hyperparams)
    assert COST_LIMIT_KEY not in processed and manager.optimize_cost_limit == 0.25
    assert COST_LIMIT_KEY in hyperparams  # the caller's dict (saved to config.yml) is left alone


def test_optimize_over_the_cost_limit_ends_with_one_clear_line(tmp_path):
    storage = f"sqlite:///{tmp_path / 'study.db'}"
    proc = run_python(
        [
            *TRAIN, "--algo", "lsac", *FAST,
            "-optimize", "--n-trials", "2", "--storage", storage, "--study-name", "s",
            "--n-evaluations", "1", "--eval-episodes", "1", "--sampler", "random", "--pruner", "none",
            "--no-optim-plots", "--env-kwargs", "safe_x:0.0", "-params", "learning_starts:16", "optimize_cost_limit:0.0",
        ],
        tmp_path,
        returncode=1,
    )  # fmt: skip
    assert "no trial completed within optimize_cost_limit=0" in proc.stderr and "Traceback" not in proc.stderr
    study = optuna.load_study(study_name="s", storage=storage)
    assert [trial.state for trial in study.trials] == [optuna.trial.TrialState.PRUNED] * 2
    assert all(trial.user_attrs[OVER_LIMIT_ATTR] for trial in study.trials)
