"""
experiments.run and experiments.resumable_train: the jobs of the experiments, their training commands, reusing and
keeping finished runs; a run killed after a checkpoint and resumed ends exactly as an uninterrupted one.

Each resume case trains three times in subprocesses (RL Zoo, tiny networks and budgets): once straight through without
checkpoints, once with checkpoints and SIGKILLed between two of them, then resumed with the same arguments. The
final models must have equal tensors (every state dict: policy with actor, critics, Lyapunov critic; every
optimizer; the multiplier; the entropy coefficient), equal replay buffers, and equal monitor rows.
"""

from __future__ import annotations

import json
import os
import pathlib
import pickle
import signal
import subprocess
import sys
from typing import Any

import numpy as np
import pandas as pd
import pytest
import torch as th

from experiments import child_env, resumable_train
from experiments import run as run_py
from experiments.jobs import Job, load_variants
from sb3_lyapunov import LCPO

REPO_ROOT = pathlib.Path(__file__).resolve().parents[1]

#: Child process: the entry point, with a callback that SIGKILLs the process at a given step.
CHILD = """
import os, signal, sys
from stable_baselines3.common.callbacks import BaseCallback
from experiments import resumable_train

class Kill(BaseCallback):
    def _on_step(self):
        if self.num_timesteps == {kill_at}:
            os.kill(os.getpid(), signal.SIGKILL)
        return True

resumable_train.main(sys.argv[1:], extra_callbacks=[Kill()] if {kill_at} > 0 else [])
"""

CASES = {
    # name: (zoo arguments, -params, --checkpoint-every, step of the kill, step of the last checkpoint before it)
    # Off-policy: checkpoints every 150 steps, killed at 380 (after the checkpoint of step 300), 500 steps.
    "lsac-cartpole": (
        ["--algo", "lsac", "--env", "CartPoleSafe-v0", "-n", "500"],
        ["learning_starts:100", "batch_size:32", "edge_batch_size:32", "policy_kwargs:dict(net_arch=[16, 16])"],
        150,
        380,
        300,
    ),
    # On-policy: iterations of 64 steps, a checkpoint every second one, killed in the fifth iteration.
    "lcpo-cartpole": (
        ["--algo", "lcpo", "--env", "CartPoleSafe-v0", "-n", "448"],
        ["n_steps:64", "batch_size:64", "policy_kwargs:dict(net_arch=[16, 16])"],
        128,
        300,
        256,
    ),
}


def train(
    folder: pathlib.Path, case: str, checkpoint_every: int, kill_at: int = 0, extra: tuple[str, ...] = ()
) -> subprocess.CompletedProcess:
    """
    :param folder: Working directory (the zoo's ``-f logs`` goes there).
    :param case: A key of ``CASES``.
    :param checkpoint_every: ``--checkpoint-every``.
    :param kill_at: SIGKILL the run at this step (0: never).
    :param extra: More arguments of ``rl_zoo3.train``.
    :return: The finished process.
    """
    zoo_args, params = CASES[case][:2]
    args = [*zoo_args, "--seed", "3", "-f", "logs", "--eval-freq", "-1", "--num-threads", "1", "--save-replay-buffer"]
    args += list(extra)
    args += ["--checkpoint-every", str(checkpoint_every), "-params", *params]
    code = CHILD.format(kill_at=kill_at)
    folder.mkdir(exist_ok=True)
    command = [sys.executable, "-c", code, *args]
    return subprocess.run(command, cwd=folder, env=child_env(), capture_output=True, text=True, timeout=600)


def run_folder(folder: pathlib.Path, case: str) -> pathlib.Path:
    """:return: The zoo run folder of ``case`` under ``folder``."""
    zoo_args = CASES[case][0]
    return folder / "logs" / zoo_args[1] / f"{zoo_args[3]}_1"


def tensors_equal(a: Any, b: Any, where: str) -> None:
    """Assert that two (nested) state dicts hold equal tensors and values."""
    if isinstance(a, dict):
        assert a.keys() == b.keys(), where
        for key in a:
            tensors_equal(a[key], b[key], f"{where}.{key}")
    elif isinstance(a, (list, tuple)):
        assert len(a) == len(b), where
        for i, (x, y) in enumerate(zip(a, b, strict=True)):
            tensors_equal(x, y, f"{where}[{i}]")
    elif isinstance(a, th.Tensor):
        assert th.equal(a, b), f"{where} differs"
    else:
        assert a == b, f"{where}: {a!r} != {b!r}"


def final_state(folder: pathlib.Path, case: str) -> tuple[dict[str, Any], Any, pd.DataFrame, int, int]:
    """:return: The final model's state dicts, its replay buffer, the monitor rows, num_timesteps and _n_updates."""
    from sb3_lyapunov.rl_zoo import apply_patches

    apply_patches()
    from rl_zoo3.utils import ALGOS

    run = run_folder(folder, case)
    algo, env_id = CASES[case][0][1], CASES[case][0][3]
    model = ALGOS[algo].load(run / f"{env_id}.zip", device="cpu")
    names, _ = model._get_torch_save_params()
    states = {name: model.get_parameters()[name] for name in names}
    buffer = None
    if (run / "replay_buffer.pkl").exists():
        with open(run / "replay_buffer.pkl", "rb") as file:
            buffer = pickle.load(file)
    monitor = pd.read_csv(run / "0.monitor.csv", skiprows=1).drop(columns="t")
    return states, buffer, monitor, model.num_timesteps, model._n_updates


@pytest.mark.parametrize("case", sorted(CASES))
def test_killed_and_resumed_run_equals_uninterrupted_run(case, tmp_path):
    every, kill_at, last = CASES[case][2:]
    straight = train(tmp_path / "straight", case, checkpoint_every=0)
    assert straight.returncode == 0, straight.stderr[-3000:]

    killed = train(tmp_path / "resumed", case, every, kill_at=kill_at)
    assert killed.returncode == -signal.SIGKILL, killed.stderr[-3000:]
    run = run_folder(tmp_path / "resumed", case)
    checkpoints = sorted(os.listdir(run / "checkpoints"))
    assert checkpoints == [f"step_{last}"], "only the last complete checkpoint is kept"
    rows_at_kill = len(pd.read_csv(run / "0.monitor.csv", skiprows=1))

    resumed = train(tmp_path / "resumed", case, every)
    assert resumed.returncode == 0, resumed.stderr[-3000:]
    assert f"checkpoints/step_{last} (step {last})" in resumed.stdout
    assert not (run / "checkpoints").exists(), "the checkpoints are removed once the final model is saved"
    assert not (tmp_path / "resumed" / "logs" / CASES[case][0][1] / f"{CASES[case][0][3]}_2").exists()

    states_a, buffer_a, monitor_a, steps_a, updates_a = final_state(tmp_path / "straight", case)
    states_b, buffer_b, monitor_b, steps_b, updates_b = final_state(tmp_path / "resumed", case)
    assert (steps_a, updates_a) == (steps_b, updates_b)
    tensors_equal(states_a, states_b, "state dicts")
    if buffer_a is not None:  # every array and counter (transitions, costs, edge flags and edge set, position)
        for name, value in vars(buffer_a).items():
            if isinstance(value, np.ndarray):
                assert np.array_equal(value, getattr(buffer_b, name)), f"replay buffer {name}"
            elif isinstance(value, (bool, int, float)):
                assert value == getattr(buffer_b, name), f"replay buffer {name}"
    assert len(monitor_a) > rows_at_kill > 0
    pd.testing.assert_frame_equal(monitor_a, monitor_b)

    # progress.csv: every training value logged by the straight run is logged by the resumed one, in the same rows.
    progress_a = pd.read_csv(run_folder(tmp_path / "straight", case) / "progress.csv")
    progress_b = pd.read_csv(run / "progress.csv")
    train_columns = [c for c in progress_a.columns if c.startswith(("train/", "rollout/")) and "learning_rate" not in c]
    assert train_columns
    pd.testing.assert_frame_equal(progress_a[train_columns], progress_b[train_columns])


def test_a_resumed_run_saves_the_zoos_save_freq_models_of_the_uninterrupted_run(tmp_path):
    # Killed at 380 after the checkpoint of step 300; RL Zoo's --save-freq 200 saves at 200, then at 400 after the resume.
    every, kill_at, _ = CASES["lsac-cartpole"][2:]
    extra = ("--save-freq", "200")
    assert train(tmp_path / "straight", "lsac-cartpole", 0, extra=extra).returncode == 0
    assert train(tmp_path / "resumed", "lsac-cartpole", every, kill_at=kill_at, extra=extra).returncode == -signal.SIGKILL
    resumed = train(tmp_path / "resumed", "lsac-cartpole", every, extra=extra)
    assert resumed.returncode == 0, resumed.stderr[-3000:]
    names = {
        folder: sorted(p.name for p in run_folder(tmp_path / folder, "lsac-cartpole").glob("rl_model_*"))
        for folder in ("straight", "resumed")
    }
    assert names["straight"] == names["resumed"] == ["rl_model_200_steps.zip", "rl_model_400_steps.zip"]
    from sb3_lyapunov import LSAC

    saved = [LSAC.load(run_folder(tmp_path / f, "lsac-cartpole") / "rl_model_400_steps.zip", device="cpu") for f in names]
    assert saved[0].num_timesteps == saved[1].num_timesteps == 400
    assert "learn" not in vars(saved[1]) and "_excluded_save_params" not in vars(saved[1]), "the resume's patches"
    tensors_equal(saved[0].get_parameters(), saved[1].get_parameters(), "the model of step 400")


def test_resume_with_other_arguments_is_an_error(tmp_path):
    killed = train(tmp_path / "run", "lsac-cartpole", 150, kill_at=200)
    assert killed.returncode == -signal.SIGKILL
    CASES["other"] = (["--algo", "lsac", "--env", "CartPoleSafe-v0", "-n", "600"], *CASES["lsac-cartpole"][1:])
    try:
        other = train(tmp_path / "run", "other", 150)
    finally:
        del CASES["other"]
    assert other.returncode != 0
    assert "cannot resume" in other.stderr and "n_timesteps" in other.stderr


@pytest.mark.parametrize("env_id", ["PointCircle-v0", "AntSafe-v0"])
def test_mujoco_env_snapshot_continues_exactly(env_id, tmp_path):
    """
    A MuJoCo task: the pickled training environment steps on exactly as the original, rewards included. Ant-Safe's
    first reward after the snapshot reads the torso position that the last step computed before it integrated.
    """
    import io

    from stable_baselines3.common.env_util import make_vec_env

    import sb3_lyapunov  # noqa: F401  (registers the environments)
    from sb3_lyapunov.rl_zoo.wrappers import monitor_episode_cost

    env = make_vec_env(env_id, seed=1, monitor_dir=str(tmp_path), wrapper_class=monitor_episode_cost)
    env.reset()
    rng = np.random.default_rng(0)
    n_actions = env.action_space.shape[0]
    for _ in range(100):  # into the second episode (Point-Circle: 65 steps each; the ant falls within 100)
        env.step(rng.uniform(-1, 1, (1, n_actions)))
    buffer = io.BytesIO()
    resumable_train._EnvPickler(buffer).dump(env)
    buffer.seek(0)
    writers = {os.path.realpath(writer.file_handler.name): writer for writer in resumable_train.results_writers(env)}
    copy = resumable_train._EnvUnpickler(buffer, writers).load()
    assert copy.envs[0].unwrapped is not env.envs[0].unwrapped
    episodes = 0
    for _ in range(200):
        action = rng.uniform(-1, 1, (1, n_actions))
        (obs_a, reward_a, done_a, (info_a,)), (obs_b, reward_b, done_b, (info_b,)) = env.step(action), copy.step(action)
        assert np.array_equal(obs_a, obs_b) and np.array_equal(reward_a, reward_b) and np.array_equal(done_a, done_b)
        for info in (info_a, info_b):
            info.get("episode", {}).pop("t", None)  # wall-clock time
        np.testing.assert_equal(info_a, info_b)
        episodes += int(done_a[0])
    assert episodes >= 2


def test_a_checkpoint_holding_the_integration_state_alone_still_restores():
    """Checkpoints written before the whole ``MjData`` was kept hold ``mj_getState(..., mjSTATE_INTEGRATION)``."""
    import gymnasium as gym
    import mujoco

    import sb3_lyapunov  # noqa: F401  (registers the environments)

    env = gym.make("HalfCheetahSafe-v0").unwrapped
    env.reset(seed=0)
    for _ in range(10):
        env.step(env.action_space.sample())
    state = np.empty(mujoco.mj_stateSize(env.model, mujoco.mjtState.mjSTATE_INTEGRATION))
    mujoco.mj_getState(env.model, env.data, state, mujoco.mjtState.mjSTATE_INTEGRATION)
    attributes = {k: v for k, v in env.__dict__.items() if k not in ("model", "data", "mujoco_renderer")}
    copy = resumable_train._restore_mujoco_env(type(env), env._ezpickle_args, env._ezpickle_kwargs, attributes, state)
    assert np.array_equal(copy.data.qpos, env.data.qpos) and np.array_equal(copy.data.qvel, env.data.qvel)
    assert copy.data.time == env.data.time


def finished_run(runs: pathlib.Path, job: Any, wall: float) -> pathlib.Path:
    """A job folder as ``run_job`` leaves it after training (a model file, monitor rows, ``job.json``)."""
    job_dir = runs / job.experiment / job.name
    run = job_dir / "logs" / job.algo / f"{job.env_id}_1"
    run.mkdir(parents=True)
    (run / f"{job.env_id}.zip").write_bytes(b"model of " + job.name.encode())
    (run / "0.monitor.csv").write_text("#\nr,l,t\n1.0,10,0.1\n")
    spec = {**job.to_dict(), "model_path": str(run / f"{job.env_id}.zip"), "train_wall_s": wall}
    (job_dir / "job.json").write_text(json.dumps(spec))
    return job_dir


def test_trained_twin_is_the_run_with_the_same_training_command(tmp_path):
    softplus = (("lyapunov_output", "'softplus'"),)
    decided = finished_run(
        tmp_path, Job("decide", "lsac_output=softplus", "lsac", "CartPoleSafe-v0", 1, 500, hyperparams=softplus), 7.0
    )
    finished_run(tmp_path, Job("decide", "lsac", "lsac", "CartPoleSafe-v0", 1, 500), 5.0)
    unfinished = tmp_path / "decide" / "lsac_output=softplus_seed2"
    unfinished.mkdir()  # training still under way: no job.json yet
    folders = [str(tmp_path / "decide")]

    final = Job("final", "lsac", "lsac", "CartPoleSafe-v0", 1, 500, hyperparams=softplus, recovery=True, certificate=True)
    assert run_py.trained_twin(final, folders) == str(decided)  # name, recovery and certificate do not matter
    for other in (
        Job("final", "lsac", "lsac", "CartPoleSafe-v0", 2, 500, hyperparams=softplus),  # seed
        Job("final", "lsac", "lsac", "CartPoleSafe-v0", 1, 600, hyperparams=softplus),  # steps
        Job("final", "lsac", "lsac", "CartPoleSafe-v0", 1, 500, hyperparams=(("lyapunov_output", "'relu'"),)),
        Job("final", "ssac", "ssac", "CartPoleSafe-v0", 1, 500, hyperparams=softplus),  # algorithm
        Job("final", "lsac", "lsac", "CartPoleSafe-v0", 1, 500, env_kwargs=(("safe_x", 2.0),), hyperparams=softplus),
    ):
        assert run_py.trained_twin(other, folders) is None, other
    with pytest.raises(FileNotFoundError, match="--reuse-from"):
        run_py.trained_twin(final, [str(tmp_path / "missing")])


def test_run_job_copies_the_twin_instead_of_training(tmp_path, monkeypatch):
    softplus = (("lyapunov_output", "'softplus'"),)
    twin = finished_run(
        tmp_path, Job("decide", "lsac_output=softplus", "lsac", "CartPoleSafe-v0", 0, 500, hyperparams=softplus), 7.0
    )
    commands = []

    def fake_run(command, **kwargs):  # the evaluation subprocess writes result.json; training must not be started
        commands.append(command)
        assert "experiments.resumable_train" not in command, "the twin's run is copied, not trained again"
        job_dir = command[command.index("--evaluate") + 1]
        with open(os.path.join(job_dir, "job.json")) as file:
            spec = json.load(file)
        with open(os.path.join(job_dir, "result.json"), "w") as file:
            json.dump({"job": spec}, file)
        return subprocess.CompletedProcess(command, 0)

    monkeypatch.setattr(run_py.subprocess, "run", fake_run)
    final = Job("final", "lsac", "lsac", "CartPoleSafe-v0", 0, 500, hyperparams=softplus, recovery=True, certificate=True)
    status = run_py.run_job(final, str(tmp_path), {"eval_episodes": 2}, reuse_from=[str(tmp_path / "decide")])
    assert f"training of {twin} copied" in status and len(commands) == 1
    run = tmp_path / "final" / "lsac_seed0" / "logs" / "lsac" / "CartPoleSafe-v0_1"
    assert (run / "CartPoleSafe-v0.zip").read_bytes() == b"model of lsac_output=softplus_seed0"
    assert (run / "0.monitor.csv").exists()
    with open(tmp_path / "final" / "lsac_seed0" / "job.json") as file:
        spec = json.load(file)
    assert spec["model_path"] == str(run / "CartPoleSafe-v0.zip")  # the copy is evaluated, with this job's settings
    assert spec["train_wall_s"] == 7.0 and spec["trained_as"] == str(twin) and spec["recovery"] is True


def test_run_job_of_a_finished_job_puts_its_row_and_archive_in_place(tmp_path):
    job = Job("final", "sac", "sac", "CartPoleSafe-v0", 2, 500)
    job_dir = finished_run(tmp_path / "runs", job, 9.0)
    (job_dir / "logs" / "sac" / "CartPoleSafe-v0_1" / "0.monitor.csv").write_text(
        '#{"t_start": 0}\nr,l,t,ep_cost,ep_violations\n1.0,10,0.1,0.5,2\n'
    )
    spec = json.loads((job_dir / "job.json").read_text())
    final = {"return_mean": 1.0, "cost_mean": 0.5, "violations_mean": 2.0, "length_mean": 10.0, "n_episodes": 1}
    (job_dir / "result.json").write_text(json.dumps({"job": spec, "final": final}))
    csv, archive = tmp_path / "docs" / "runs.csv", tmp_path / "docs" / "archive"

    status = run_py.run_job(job, str(tmp_path / "runs"), {}, results_csv=str(csv), archive=str(archive))

    assert status.startswith("final/sac_seed2: done before")
    assert pd.read_csv(csv)[["experiment", "group", "seed", "final_violations"]].values.tolist() == [["final", "sac", 2, 2.0]]
    archived = archive / "final" / "sac_seed2"
    assert json.loads((archived / "result.json").read_text())["final"] == final
    assert (archived / "logs" / "sac" / "CartPoleSafe-v0_1" / "0.monitor.csv.gz").exists()
    assert not (archived / "logs" / "sac" / "CartPoleSafe-v0_1" / "CartPoleSafe-v0.zip").exists(), "no model"


def test_train_env_kwargs_reach_the_training_run_only(tmp_path):
    (job,) = [j for j in run_py.build_jobs("screen-lsac-pointcircle", 100, (0,), False) if "authors_starts" in j.group]
    assert job.train_env_kwargs == (("reset_x_range", 2.4), ("reset_y_range", 10.0)) and job.env_kwargs == ()
    command = run_py.train_command(job, "logs")
    assert command[command.index("--env-kwargs") + 1 :][:2] == ["reset_x_range:2.4", "reset_y_range:10.0"]
    both = Job("e", "g", "lsac", "PointCircle-v0", 0, 100, env_kwargs=(("safe_x", 2.0),), train_env_kwargs=(("safe_x", 3.0),))
    command = run_py.train_command(both, "logs")
    assert command[command.index("--env-kwargs") + 1] == "safe_x:3.0", "the training keywords win"
    assert "--env-kwargs" not in run_py.train_command(Job("e", "g", "lsac", "PointCircle-v0", 0, 100), "logs")
    final = run_py.build_jobs("offpolicy-pointcircle-final", None, (0,), False)
    assert {j.group: j.train_env_kwargs for j in final} == dict.fromkeys(("lsac", "ssac", "sac"), job.train_env_kwargs)
    assert all(j.env_kwargs == () for j in final), "evaluated on the task"
    assert all(j.train_env_kwargs == () for j in run_py.build_jobs("offpolicy-cartpole-final", None, (0,), False))
    # The screen's LSAC runs are the final comparison's own (same training command), as --reuse-from needs.
    (lsac,) = [j for j in final if j.group == "lsac"]
    screen = [j for j in run_py.build_jobs("screen-lsac-pointcircle", lsac.steps, (0,), False) if j.group == job.group]
    assert [{k: j.to_dict()[k] for k in run_py.TRAINING_FIELDS} for j in screen] == [
        {k: lsac.to_dict()[k] for k in run_py.TRAINING_FIELDS}
    ]

    # A twin must have trained on the same starts; a job.json written before the field counts as none.
    plain = Job("decide", "lsac", "lsac", "PointCircle-v0", 0, 100)
    twin = finished_run(tmp_path, plain, 1.0)
    spec = json.loads((twin / "job.json").read_text())
    del spec["train_env_kwargs"]
    (twin / "job.json").write_text(json.dumps(spec))
    folders = [str(tmp_path / "decide")]
    assert run_py.trained_twin(Job("final", "lsac", "lsac", "PointCircle-v0", 0, 100), folders) == str(twin)
    starts = Job("final", "lsac", "lsac", "PointCircle-v0", 0, 100, train_env_kwargs=(("reset_x_range", 2.4),))
    assert run_py.trained_twin(starts, folders) is None


def test_fixed_lambda_ssac_is_the_final_comparisons_ssac_with_its_multiplier_held_at_80():
    final = {j.group: j for j in run_py.build_jobs("offpolicy-pointcircle-final", None, (0, 1), False)}
    jobs = run_py.build_jobs("investigate-ssac-fixed-lambda-pointcircle", None, None, False)
    assert [j.seed for j in jobs] == [0, 1, 2] and {j.group for j in jobs} == {"ssac_lambda=80"}
    job = jobs[0]
    ssac = final["ssac"]
    # Trained and evaluated as the final comparison's SSAC, with only the multiplier's two settings added.
    same = ("algo", "env_id", "steps", "env_kwargs", "train_env_kwargs", "recovery")
    assert {k: job.to_dict()[k] for k in same} == {k: ssac.to_dict()[k] for k in same}
    assert job.hyperparams == (*ssac.hyperparams, ("lambda_init", "80.0"), ("lambda_learning_rate", "1e-12"))
    assert job.experiment == "investigate_ssac_fixed_lambda" and not job.certificate


def test_speed_margin_trains_the_final_lsac_and_ssac_against_a_lower_limit_and_evaluates_on_the_task():
    final = {j.group: j for j in run_py.build_jobs("offpolicy-halfcheetah-final", None, (0,), False)}
    jobs = run_py.build_jobs("investigate-speed-margin-halfcheetah", None, None, False)
    assert [(j.group, j.seed) for j in jobs] == [
        (f"{algo}_speed_margin=0.4", seed) for seed in (0, 1, 2) for algo in ("lsac", "ssac")
    ]
    for job in jobs[:2]:
        base = final[job.algo]
        same = ("algo", "env_id", "steps", "env_kwargs", "hyperparams", "recovery", "certificate")
        assert {k: job.to_dict()[k] for k in same} == {k: base.to_dict()[k] for k in same}
        assert job.train_env_kwargs == (("velocity_limit", 2.3),) and job.env_kwargs == ()  # evaluated at the task's 2.7
        command = run_py.train_command(job, "logs")
        assert command[command.index("--env-kwargs") + 1] == "velocity_limit:2.3"


def test_lambda_max_raises_only_the_bound_of_the_final_lsac_and_ssac_on_the_bullet_task():
    final = {j.group: j for j in run_py.build_jobs("offpolicy-ballrun-final", None, (0,), False)}
    jobs = run_py.build_jobs("investigate-lambda-max-ballrun", None, (0, 1), False)
    assert [(j.group, j.seed) for j in jobs] == [
        (f"{algo}_lambda_max=800", seed) for seed in (0, 1) for algo in ("lsac", "ssac")
    ]
    for job in jobs[:2]:
        base = final[job.algo]
        same = ("algo", "env_id", "steps", "env_kwargs", "train_env_kwargs", "recovery", "certificate")
        assert {k: job.to_dict()[k] for k in same} == {k: base.to_dict()[k] for k in same}
        assert job.hyperparams == (*base.hyperparams, ("lambda_max", "800.0"))
        assert job.experiment == "investigate_lambda_max" and job.steps == 50_000
        command = run_py.train_command(job, "logs")
        assert "--gym-packages" in command and "lambda_max:800.0" in command


def test_final_on_policy_comparison_runs_lcpos_default_its_control_and_cpo_on_every_seed():
    jobs = run_py.build_jobs("onpolicy-halfcheetah-final", None, (0, 1), False)
    groups = {seed: {j.group for j in jobs if j.seed == seed} for seed in (0, 1)}
    every_seed = {"lcpo", "lcpo_control", "cpo", "lcpo_end_credit"}
    assert groups == {0: every_seed | {"lcpo_paper", "lcpo_in_edge"}, 1: every_seed}
    forms = {j.group: dict(j.hyperparams).get("constraint_form") for j in jobs if j.seed == 0}
    assert forms == {
        "lcpo": "'telescoped'",
        "lcpo_control": "'edge_cost'",
        "cpo": None,
        "lcpo_paper": "'paper'",
        "lcpo_in_edge": "'paper'",
        "lcpo_end_credit": "'telescoped'",
    }
    # the group `lcpo` is LCPO's default form with its defaults spelled out, as the zoo file gives it
    default = LCPO("MlpPolicy", "HalfCheetahSafe-v0", device="cpu")
    lcpo = dict(next(j for j in jobs if j.group == "lcpo").hyperparams)
    assert {key: eval(value) for key, value in lcpo.items()} == {
        key: getattr(default, key)
        for key in ("constraint_form", "edge_budget", "absorbing_gamma", "edge_gamma", "edge_gae_lambda")
    }
    assert all(j.steps == 1_000_000 and j.experiment == "onpolicy_HalfCheetahSafe-v0" for j in jobs)


def test_first_run_experiment_measures_the_main_jobs_setting_beside_ssac_and_sac(load_script):
    jobs = run_py.build_jobs("first-run-cartpole", None, None, False)
    main_job = load_script(REPO_ROOT / "examples" / "train_lsac_cartpole.py", "train_lsac_cartpole")
    # Every learner on the same seeds and the main job's budget, on the task itself.
    settings = {(j.steps, j.env_id, j.env_kwargs, j.train_env_kwargs) for j in jobs}
    assert settings == {(main_job.BUDGET, "CartPoleSafe-v0", (), ())}
    by_group = {group: sorted(j.seed for j in jobs if j.group == group) for group in {j.group for j in jobs}}
    assert by_group == {group: [0, 1, 2] for group in ("lsac", "lsac_lambda_init=80", "lsac_lambda_lr=3e-3", "ssac", "sac")}
    groups = {j.group: j for j in jobs if j.seed == 0}
    assert groups["lsac"].hyperparams == () and groups["sac"].hyperparams == () and groups["sac"].algo == "sac"
    assert groups["ssac"].hyperparams == load_variants("screen_ssac")["ssac_cg=0.99_d=0.1"].hyperparams, "the tuned SSAC"
    # The main job's one change to the zoo file's LSAC is the setting this experiment measured.
    measured = {name: eval(value) for name, value in groups["lsac_lambda_lr=3e-3"].hyperparams}
    assert measured == main_job.SHORT_BUDGET_SETTINGS
    assert "lambda_learning_rate:0.003" in run_py.train_command(groups["lsac_lambda_lr=3e-3"], "logs")


def test_trained_twin_reads_the_hyperparameters_as_values(tmp_path):
    # A job.json written with another spelling of the same value (``1e-6``, the Python source before the YAML files).
    no_penalty = Job("screen", "g", "lsac", "PointCircle-v0", 0, 100, hyperparams=(("lambda_max", "1e-6"),))
    twin = finished_run(tmp_path, no_penalty, 1.0)
    again = Job("final", "g", "lsac", "PointCircle-v0", 0, 100, hyperparams=(("lambda_max", repr(1e-6)),))
    assert repr(1e-6) != "1e-6" and run_py.trained_twin(again, [str(tmp_path / "screen")]) == str(twin)
    other = Job("final", "g", "lsac", "PointCircle-v0", 0, 100, hyperparams=(("lambda_max", "1e-5"),))
    assert run_py.trained_twin(other, [str(tmp_path / "screen")]) is None


def test_run_job_trains_and_evaluates_in_the_runs_folder_with_the_package_importable(tmp_path, monkeypatch):
    calls = []

    def fake_run(command, **kwargs):
        calls.append((command, kwargs))
        if "--evaluate" in command:
            job_dir = command[command.index("--evaluate") + 1]
            spec = json.loads(pathlib.Path(job_dir, "job.json").read_text())
            pathlib.Path(job_dir, "result.json").write_text(json.dumps({"job": spec}))
        else:  # the training run leaves its model
            log_folder = pathlib.Path(command[command.index("-f") + 1])
            (log_folder / "sac" / "CartPoleSafe-v0_1").mkdir(parents=True)
            (log_folder / "sac" / "CartPoleSafe-v0_1" / "CartPoleSafe-v0.zip").write_bytes(b"model")
        return subprocess.CompletedProcess(command, 0)

    monkeypatch.setattr(run_py.subprocess, "run", fake_run)
    monkeypatch.chdir(tmp_path)
    status = run_py.run_job(Job("e", "sac", "sac", "CartPoleSafe-v0", 0, 100), "runs", {"eval_episodes": 1})
    assert status.startswith("e/sac_seed0: trained in")
    (train, train_kwargs), (evaluate, evaluate_kwargs) = calls
    assert train[train.index("-m") + 1] == "experiments.resumable_train"
    assert evaluate[evaluate.index("-m") + 1 :][:2] == ["experiments.run", "--evaluate"]
    for kwargs in (train_kwargs, evaluate_kwargs):
        assert kwargs["cwd"] == str(tmp_path / "runs"), "RL Zoo and MuJoCo write into the runs folder"
        assert kwargs["env"]["PYTHONPATH"].split(os.pathsep)[0] == str(REPO_ROOT)
        assert kwargs["preexec_fn"] is run_py.die_with_parent, "a queue worker's processes die with it"
    assert pathlib.Path(train[train.index("-f") + 1]).is_absolute()


def test_every_experiment_builds_jobs_with_distinct_folders():
    for name in run_py.EXPERIMENTS:
        jobs = run_py.build_jobs(name, 1000, None, False)
        assert jobs, name
        assert len({(job.experiment, job.name) for job in jobs}) == len(jobs), name
    with pytest.raises(ValueError, match="unknown experiment 'cpu-queue'; experiments: offpolicy-cartpole"):
        run_py.build_jobs("cpu-queue", None, None, False)


def test_third_party_tasks_name_the_package_that_registers_them_and_train_without_checkpoints():
    assert run_py.env_package("SafetyBallRun-v0") == run_py.env_package("SafetyCarRun-v0") == "bullet_safety_gym"
    assert run_py.env_package("CartPoleSafe-v0") is None and run_py.env_package("SafetyPointGoal1-v0") is None
    command = run_py.train_command(Job("e", "lsac", "lsac", "SafetyBallRun-v0", 0, 100), "logs", 50)
    assert command[command.index("--gym-packages") + 1] == "bullet_safety_gym"
    assert command[command.index("--checkpoint-every") + 1] == "0", "a pybullet simulation cannot be checkpointed"
    command = run_py.train_command(Job("e", "lsac", "lsac", "CartPoleSafe-v0", 0, 100), "logs", 50)
    assert "--gym-packages" not in command and command[command.index("--checkpoint-every") + 1] == "50"


def test_third_party_tasks_train_with_their_own_zoo_file_and_the_final_comparisons_variants():
    import yaml

    jobs = run_py.build_jobs("offpolicy-ballrun-final", None, (0,), paper_budget=False)
    assert [(job.group, job.steps) for job in jobs] == [("lsac", 50_000), ("ssac", 50_000), ("sac", 50_000)]
    assert dict(jobs[1].hyperparams) == {"cost_gamma": "0.99", "cost_limit": "0.1"}, "the tuned SSAC of results.md (a)"
    for job in jobs:
        command = run_py.train_command(job, "logs")
        conf = pathlib.Path(command[command.index("-conf") + 1])
        assert conf == run_py.THIRD_PARTY_HYPERPARAMS / f"{job.algo}.yml"
        entries = yaml.safe_load(conf.read_text())
        assert set(entries) == set(run_py.THIRD_PARTY_ENVS.values())
        assert all(entry["env_wrapper"] == "sb3_lyapunov.rl_zoo.wrappers.monitor_episode_cost" for entry in entries.values())
        assert all(entry["n_timesteps"] == job.steps for entry in entries.values()), "the zoo file's budget is the job's"
        assert command[command.index("--gym-packages") + 1] == "bullet_safety_gym"
        assert command[command.index("--checkpoint-every") + 1] == "0", "a pybullet simulation cannot be checkpointed"
    package_task = run_py.train_command(run_py.build_jobs("offpolicy-halfcheetah-final", None, (0,), False)[0], "logs")
    assert "-conf" not in package_task and "--gym-packages" not in package_task
