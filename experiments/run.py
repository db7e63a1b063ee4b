"""
Run the paper's experiments (queue of RL Zoo training runs + evaluation of each final policy).

One command per experiment, from the repository root; every finished job writes
``<runs>/<experiment>/<job>/result.json`` at once (with ``--results-csv``, also its row of the report's per-run table;
with ``--archive``, a copy of its results without the model, to commit), so a queue cut off still leaves the finished
results; a re-run skips finished jobs and resumes interrupted training runs from their last checkpoint
(``--checkpoint-every``, :mod:`experiments.resumable_train`)::

    python -m experiments.run offpolicy-cartpole --jobs 2
    python -m experiments.run onpolicy-pointcircle --steps 200000
    python -m experiments.run ablation --seeds 0 1
    python -m experiments.run offpolicy-halfcheetah --paper-budget  # MuJoCo, paper scale

The runs go to ``--runs`` (default ``runs/`` in the repository, ignored by git); the training and evaluation processes
run there, so that what RL Zoo and MuJoCo write into their working directory stays out of the repository.

The jobs are the trials of an Optuna study (:mod:`experiments.queue`): each invocation enqueues the experiment's jobs
that are neither done (a ``COMPLETE`` trial or a ``result.json``) nor queued, then runs ``--jobs`` worker processes
that pull the study's waiting jobs until none is left; a job whose worker dies is resumed by another worker from its
last checkpoint. The storage is ``sqlite:///<runs>/queue.db``, or any SQLAlchemy URL (``--storage``): with a
PostgreSQL database shared by several machines, the same command on each of them runs one grid.

Training: ``python -m experiments.resumable_train --checkpoint-every <n> --algo <algo> --env <env> -n <steps>
--seed <seed> --eval-freq -1 --num-threads 1``, i.e. ``rl_zoo3.train`` with checkpoints (hyperparameters:
``zoo_hyperparams/<algo>.yml``, with a variant's overrides from ``experiments/variants/``; monitor files with
``ep_cost`` and ``ep_violations``; ``progress.csv``), in ``<job>/logs/<algo>/<env>_1/``. Evaluation of the final
model (``<env>.zip``), in a second process: ``evaluate_safety`` (``--eval-episodes`` episodes of an environment seeded
``10000 + seed``, with the deterministic policy and again with the stochastic one); on CartPoleSafe-v0
and PointCircle-v0 off-policy runs ``evaluate_recovery`` (impulse protocol,
``experiments.jobs.RECOVERY_MAGNITUDES``); for LSAC and LCPO ``certify_uub`` on the task's start
distribution and on start-outside starts (``reset(options={"recovery_magnitude": m})``).
"""

from __future__ import annotations

import argparse
import ast
import ctypes
import ctypes.util
import importlib
import json
import os
import pathlib
import re
import shutil
import signal
import subprocess
import sys
import time
from typing import Any

import gymnasium as gym

from experiments import RUNS, child_env, report
from experiments import queue as job_queue
from experiments.jobs import (
    CERT_START_OUTSIDE,
    DECIDE_SEEDS,
    DECIDE_STEPS,
    FINAL_PAIRS,
    FIRST_RUN_STEPS,
    LCPO_T_SCREEN_SEEDS,
    PAPER_STEPS,
    RECOVERY_MAGNITUDES,
    SCREEN_STEPS,
    SEEDS,
    START_OUTSIDE_MAGNITUDES,
    Job,
    ablation_safe_x,
    final_pair,
    fixed_lambda_ssac,
    investigation,
    longer_budget,
    off_policy,
    off_policy_final,
    on_policy,
    on_policy_final,
    screen,
    screen_lcpo_t,
)
from experiments.resumable_train import CHECKPOINT_EVERY, checkpoint_info, latest_checkpoint

ENVS = {
    "cartpole": "CartPoleSafe-v0",
    "pointcircle": "PointCircle-v0",
    "halfcheetah": "HalfCheetahSafe-v0",
    "ant": "AntSafe-v0",
    "quadrotor": "QuadrotorSafe-v0",
}
#: CPU-scale default budgets (steps per run) of docs/results.md.
CPU_STEPS = {
    ("off", "CartPoleSafe-v0"): 20_000,
    ("off", "PointCircle-v0"): 10_000,
    ("on", "CartPoleSafe-v0"): 100_000,
    ("on", "PointCircle-v0"): 100_000,
    "ablation": 10_000,
}
#: Investigations of ``variants/investigations.yml``: experiment -> (folder name, variants, task).
INVESTIGATIONS = {
    "investigate-lambda-linear": ("investigate_lambda_linear", ("lsac_lambda=linear",), "CartPoleSafe-v0"),
    "investigate-lambda-lr": ("investigate_lambda_lr", ("lsac_lambda_lr=0.003",), "CartPoleSafe-v0"),
    "investigate-lyapunov-output": (
        "investigate_lyapunov_output",
        ("lsac_output=softplus", "lsac_output=relu"),
        "CartPoleSafe-v0",
    ),
    "investigate-lyapunov-output-pc": ("investigate_lyapunov_output_pc", ("lsac_output=softplus",), "PointCircle-v0"),
}
EXPERIMENTS = [f"{kind}-{short}" for kind in ("offpolicy", "onpolicy") for short in ENVS]
EXPERIMENTS += ["ablation", "investigate-budget", *INVESTIGATIONS]
EXPERIMENTS += [f"onpolicy-{short}-final" for short in ("cartpole", "pointcircle", "halfcheetah", "ant")]
EXPERIMENTS += [f"offpolicy-{short}-final" for short in ("cartpole", "pointcircle", "halfcheetah", "ant", "quadrotor")]
EXPERIMENTS += ["offpolicy-ballrun-final", "offpolicy-carrun-final"]
EXPERIMENTS += [f"screen-{kind}-{short}" for kind in ("lsac", "ssac", "schedule") for short in ("cartpole", "pointcircle")]
EXPERIMENTS += ["decide-lsac-cartpole", "decide-lsac-pointcircle"]
EXPERIMENTS += ["investigate-ssac-fixed-lambda-cartpole", "investigate-ssac-fixed-lambda-pointcircle"]
EXPERIMENTS += ["investigate-speed-margin-halfcheetah", "investigate-speed-margin-ant"]
EXPERIMENTS += ["investigate-lambda-max-ballrun", "investigate-lambda-max-carrun"]
EXPERIMENTS += ["first-run-cartpole"]
EXPERIMENTS += ["screen-lcpo-t-cartpole", "screen-lcpo-t-pointcircle"]


#: Third-party safe suites: the package whose import registers a task (``--gym-packages`` of the zoo), by task id.
THIRD_PARTY_TASKS = {"bullet_safety_gym": re.compile(r"Safety(Ball|Car|Drone|Ant)(Run|Circle|Gather|Reach|Push)-v\d+")}
#: The zoo's ``-conf`` files of the third-party tasks, one per algorithm (the package's zoo files hold its own tasks).
THIRD_PARTY_HYPERPARAMS = pathlib.Path(__file__).resolve().parent / "hyperparams"
#: The third-party tasks of the final off-policy comparison (``offpolicy-<short>-final``, issue #28).
THIRD_PARTY_ENVS = {"ballrun": "SafetyBallRun-v0", "carrun": "SafetyCarRun-v0"}


def env_package(env_id: str) -> str | None:
    """
    :param env_id: A task id.
    :return: The third-party package that registers it (:data:`THIRD_PARTY_TASKS`), or None (this package's tasks).
    """
    return next((package for package, ids in THIRD_PARTY_TASKS.items() if ids.fullmatch(env_id)), None)


def build_jobs(name: str, steps: int | None, seeds: tuple[int, ...] | None, paper_budget: bool) -> list[Job]:
    """
    :param name: Experiment name (one of ``EXPERIMENTS``).
    :param steps: Steps per run (``None``: the CPU-scale default, or the paper's with ``paper_budget``).
    :param seeds: Seeds (``None``: 0, 1, 2; the ablation: 0).
    :param paper_budget: Use the zoo files' budgets.
    :return: The jobs.
    :raises ValueError: If ``name`` is not one of ``EXPERIMENTS``.
    """
    if name not in EXPERIMENTS:
        raise ValueError(f"unknown experiment {name!r}; experiments: {', '.join(EXPERIMENTS)}")
    if name in INVESTIGATIONS:
        experiment, labels, env_id = INVESTIGATIONS[name]
        default_seeds = (0,) if name == "investigate-lambda-lr" else SEEDS
        return investigation(experiment, labels, steps or SCREEN_STEPS[env_id], seeds or default_seeds, env_id)
    if name == "investigate-budget":
        return longer_budget(steps or 100_000, seeds or (0,))
    if name.startswith("onpolicy-") and name.endswith("-final"):
        final_env = ENVS[name.removeprefix("onpolicy-").removesuffix("-final")]
        return on_policy_final(final_env, steps, seeds) if seeds else on_policy_final(final_env, steps)
    if name.startswith("offpolicy-") and name.endswith("-final"):
        final_env = {**ENVS, **THIRD_PARTY_ENVS}[name.removeprefix("offpolicy-").removesuffix("-final")]
        return off_policy_final(final_env, steps, seeds) if seeds else off_policy_final(final_env, steps)
    if name.startswith("investigate-ssac-fixed-lambda-"):
        return fixed_lambda_ssac(ENVS[name.removeprefix("investigate-ssac-fixed-lambda-")], steps, seeds or SEEDS)
    for prefix, (suffix, experiment) in FINAL_PAIRS.items():
        if name.startswith(prefix):
            final_env = {**ENVS, **THIRD_PARTY_ENVS}[name.removeprefix(prefix)]
            return final_pair(final_env, suffix, experiment, steps, seeds or SEEDS)
    if name == "first-run-cartpole":
        return screen("first_run_cartpole", "CartPoleSafe-v0", steps or FIRST_RUN_STEPS, seeds or SEEDS, "first_run_cartpole")
    if name.startswith("decide-lsac-"):
        env_id = ENVS[name.removeprefix("decide-lsac-")]
        return screen("decide_lsac", env_id, steps or DECIDE_STEPS[env_id], seeds or DECIDE_SEEDS)
    if name.startswith("screen-lcpo-t-"):
        return screen_lcpo_t(ENVS[name.removeprefix("screen-lcpo-t-")], steps, seeds or LCPO_T_SCREEN_SEEDS)
    if name.startswith("screen-"):
        _, kind, short = name.split("-")
        return screen(f"screen_{kind}", ENVS[short], steps or SCREEN_STEPS[ENVS[short]], seeds or SEEDS)
    if name == "ablation":
        n = steps or CPU_STEPS["ablation"]
        return ablation_safe_x(n, seeds or (0,))
    kind, short = name.split("-", 1)
    env_id = ENVS[short]
    side = "off" if kind == "offpolicy" else "on"
    algo0 = "lsac" if side == "off" else "lcpo"
    n = steps or (PAPER_STEPS[(algo0, env_id)] if paper_budget else CPU_STEPS.get((side, env_id), 10_000))
    return (off_policy if side == "off" else on_policy)(env_id, n, seeds or SEEDS)


def train_command(job: Job, log_folder: str, checkpoint_every: int = CHECKPOINT_EVERY) -> list[str]:
    """
    :param job: The job.
    :param log_folder: The zoo's ``-f``.
    :param checkpoint_every: Steps between checkpoints.
    :return: The command line of the job's training run (``rl_zoo3.train``'s arguments, to
        :mod:`experiments.resumable_train`); a third-party task (:func:`env_package`) gets ``--gym-packages`` and no
        checkpoints (its simulator's state cannot be pickled).
    """
    if env_package(job.env_id):  # a pybullet simulation is not in a checkpoint: a killed run trains from the start
        checkpoint_every = 0
    command = [sys.executable, "-m", "experiments.resumable_train"]
    command += ["--checkpoint-every", str(checkpoint_every), "--algo", job.algo, "--env", job.env_id]
    command += ["-n", str(job.steps), "--seed", str(job.seed), "-f", log_folder, "--eval-freq", "-1", "--num-threads", "1"]
    package = env_package(job.env_id)
    if package is not None:
        command += ["--gym-packages", package, "-conf", str(THIRD_PARTY_HYPERPARAMS / f"{job.algo}.yml")]
    env_kwargs = {**dict(job.env_kwargs), **dict(job.train_env_kwargs)}
    if env_kwargs:
        command += ["--env-kwargs", *[f"{key}:{value!r}" for key, value in env_kwargs.items()]]
    if job.hyperparams:
        command += ["-params", *[f"{key}:{value}" for key, value in job.hyperparams]]
    return command


#: The fields of a job that decide its training run (the others only name it or choose its evaluation).
TRAINING_FIELDS = ("algo", "env_id", "seed", "steps", "env_kwargs", "train_env_kwargs", "hyperparams")


def training_settings(spec: dict[str, Any]) -> dict[str, Any]:
    """
    :param spec: A job as a dict (:meth:`Job.to_dict`, or a ``job.json``).
    :return: Its :data:`TRAINING_FIELDS`, with the hyperparameters' Python source read as values where it is a literal
        (``1e-6`` and ``1e-06`` are the same run).
    """

    def value(source: str) -> Any:
        try:
            return ast.literal_eval(source)
        except (ValueError, SyntaxError):
            return source

    settings = {key: spec.get(key) for key in TRAINING_FIELDS}
    settings["hyperparams"] = {key: value(source) for key, source in (settings["hyperparams"] or {}).items()}
    return settings


def trained_twin(job: Job, folders: list[str]) -> str | None:
    """
    A finished training run of another experiment with the same training command as ``job``, so that a comparison
    can take over the runs of an earlier stage instead of training them again (e.g. the final comparison of issue
    #13 takes its LSAC runs from the 5-seed head decision).

    :param job: The job.
    :param folders: Experiment folders (``<runs>/<experiment>``) whose job folders may hold the twin.
    :return: The twin's job folder (its ``job.json`` records a finished model), or None.
    """
    wanted = training_settings(job.to_dict())
    for folder in folders:
        if not os.path.isdir(folder):
            raise FileNotFoundError(f"--reuse-from {folder!r} is not a folder")
        for name in sorted(os.listdir(folder)):
            spec_path = os.path.join(folder, name, "job.json")
            if not os.path.exists(spec_path):
                continue
            with open(spec_path) as file:
                spec = json.load(file)
            spec.setdefault("train_env_kwargs", {})  # a job from before the field trained on env_kwargs alone
            if training_settings(spec) == wanted and os.path.exists(spec["model_path"]):
                return os.path.join(folder, name)
    return None


def run_job(
    job: Job,
    runs: str,
    settings: dict[str, Any],
    checkpoint_every: int = CHECKPOINT_EVERY,
    results_csv: str | None = None,
    reuse_from: list[str] | None = None,
    archive: str | None = None,
) -> str:
    """
    Train (unless already trained; resuming from the last checkpoint if there is one; copying the training run of a
    :func:`trained_twin` in ``reuse_from`` if there is one) and evaluate (unless already evaluated) one job; then put
    its row into ``results_csv`` and its results into ``archive``.

    :param job: The job.
    :param runs: The runs directory (the working directory of the training and evaluation processes).
    :param settings: Evaluation settings (``eval_episodes``, ``recovery_episodes``, ``cert_episodes``).
    :param checkpoint_every: Steps between checkpoints of the training run.
    :param results_csv: A per-run table (e.g. ``experiments/results/runs.csv``) receiving the job's row, or None.
    :param reuse_from: Experiment folders whose finished runs with the same training command are copied.
    :param archive: A folder (e.g. ``experiments/results/archive``) receiving the job's results without its model
        (:func:`report.archive_job`), or None.
    :return: A one-line status.
    """
    runs = os.path.abspath(runs)
    job_dir = os.path.join(runs, job.experiment, job.name)
    result_path = os.path.join(job_dir, "result.json")
    if os.path.exists(result_path):
        keep_results(job_dir, results_csv, archive)  # idempotent: the row and the archive replace the earlier ones
        return f"{job.experiment}/{job.name}: done before"
    os.makedirs(job_dir, exist_ok=True)
    log_folder = os.path.join(job_dir, "logs")
    run_folder = os.path.join(log_folder, job.algo, f"{job.env_id}_1")
    model_path = os.path.join(run_folder, f"{job.env_id}.zip")
    spec_path = os.path.join(job_dir, "job.json")
    train_wall = None
    reused = None
    checkpoint = latest_checkpoint(run_folder)  # removed when the final model is saved: the run is unfinished
    twin = trained_twin(job, reuse_from) if reuse_from and checkpoint is None and not os.path.exists(model_path) else None
    if twin is not None:  # the same training run, finished in another experiment: its logs and model, not a new run
        with open(os.path.join(twin, "job.json")) as file:
            twin_spec = json.load(file)
        shutil.rmtree(log_folder, ignore_errors=True)
        shutil.copytree(os.path.dirname(twin_spec["model_path"]), run_folder)
        train_wall = twin_spec["train_wall_s"]
        reused = twin
    elif checkpoint is not None or not os.path.exists(model_path):
        if checkpoint is None and os.path.exists(log_folder):  # interrupted before its first checkpoint: start again
            subprocess.run(["rm", "-rf", log_folder], check=True)
        # The training time of the earlier sessions up to the checkpoint (the steps after it are done again).
        wall_before = checkpoint_info(checkpoint)["train_wall_s"] if checkpoint else 0.0
        start = time.time()
        with open(os.path.join(job_dir, "train.log"), "a" if checkpoint else "w") as log:
            command = ["nice", "-n", "5", *train_command(job, log_folder, checkpoint_every)]
            subprocess.run(
                command,
                stdout=log,
                stderr=subprocess.STDOUT,
                check=True,
                cwd=runs,
                env=child_env(),
                preexec_fn=die_with_parent,
            )
        train_wall = wall_before + time.time() - start
    elif os.path.exists(spec_path):  # trained by an earlier driver, not evaluated
        with open(spec_path) as file:
            train_wall = json.load(file)["train_wall_s"]
    spec = {**job.to_dict(), "model_path": model_path, "train_wall_s": train_wall, **settings}
    if reused:
        spec["trained_as"] = os.path.abspath(reused)
    with open(spec_path, "w") as file:
        json.dump(spec, file, indent=1)
    start = time.time()
    with open(os.path.join(job_dir, "evaluate.log"), "w") as log:
        command = ["nice", "-n", "5", sys.executable, "-m", "experiments.run", "--evaluate", job_dir]
        subprocess.run(
            command, stdout=log, stderr=subprocess.STDOUT, check=True, cwd=runs, env=child_env(), preexec_fn=die_with_parent
        )
    trained = f"training of {reused} copied" if reused else f"trained in {train_wall or 0:.0f} s"
    status = f"{job.experiment}/{job.name}: {trained}, evaluated in {time.time() - start:.0f} s"
    return status + keep_results(job_dir, results_csv, archive)


def die_with_parent() -> None:
    """
    In a child process before ``exec`` (``preexec_fn``): SIGKILL it when its parent, a queue worker, dies (Linux's
    ``PR_SET_PDEATHSIG``; elsewhere nothing), so that the job of a killed worker is not still running when another
    worker resumes it.
    """
    if _PRCTL is not None:
        _PRCTL(1, signal.SIGKILL)  # PR_SET_PDEATHSIG


def _prctl() -> Any:
    try:
        return ctypes.CDLL(ctypes.util.find_library("c") or "libc.so.6", use_errno=True).prctl
    except (OSError, AttributeError):
        return None


_PRCTL = _prctl() if sys.platform.startswith("linux") else None


def keep_results(job_dir: str, results_csv: str | None, archive: str | None) -> str:
    """
    Put a finished job's row into ``results_csv`` and its results into ``archive`` (each when given).

    :param job_dir: The job's folder.
    :param results_csv: A per-run table (:func:`report.update_runs_csv`), or None.
    :param archive: An archive folder (:func:`report.archive_job`), or None.
    :return: The status's tail: where they went.
    """
    status = ""
    if results_csv:
        report.update_runs_csv(results_csv, job_dir)
        status += f", row in {results_csv}"
    if archive:
        status += f", results in {report.archive_job(job_dir, archive)}"
    return status


class StartOutside(gym.Wrapper):
    """
    Every ``reset`` starts outside the safe set: ``reset(options={"recovery_magnitude": magnitude})``.

    :param env: The environment (one of this package's, with the ``recovery_magnitude`` reset option).
    :param magnitude: The start-outside magnitude.
    """

    def __init__(self, env: gym.Env, magnitude: float) -> None:
        super().__init__(env)
        self.magnitude = magnitude

    def reset(self, *, seed: int | None = None, options: dict[str, Any] | None = None) -> tuple[Any, dict[str, Any]]:
        """
        :param seed: Seed.
        :param options: Further options (``recovery_magnitude`` is set).
        :return: Observation and info.
        """
        return self.env.reset(seed=seed, options={**(options or {}), "recovery_magnitude": self.magnitude})


def certificate_summary(cert: Any) -> dict[str, Any]:
    """
    :param cert: A ``UUBCertificate``.
    :return: Its scalar fields (intervals as ``[estimate, low, high]``).
    """

    def interval(value: Any) -> list[float] | None:
        return None if value is None else [value.estimate, value.low, value.high]

    return {
        "verdict": cert.verdict,
        "n_episodes": cert.n_episodes,
        "horizon": cert.horizon,
        "n_edge_states": cert.n_edge_states,
        "n_episodes_ending_in_edge": cert.n_episodes_ending_in_edge,
        "last_edge_instant": interval(cert.last_edge_instant),
        "decrease_lhs": interval(cert.decrease_lhs),
        "decrease_rhs": interval(cert.decrease_rhs),
        "decrease_margin": interval(cert.decrease_margin),
        "alpha1": interval(cert.alpha1),
        "alpha2": interval(cert.alpha2),
        "start_cost_bound": interval(cert.start_cost_bound),
        "cost_bound": interval(cert.cost_bound),
        "max_expected_cost": interval(cert.max_expected_cost),
        "n_zero_cost_positive_l": cert.n_zero_cost_positive_l,
    }


def evaluate(job_dir: str) -> None:
    """
    Evaluate a trained job's final model and write ``result.json`` (and ``recovery.csv``).

    :param job_dir: The job's folder (with ``job.json``).
    """
    import torch as th

    from experiments.trained import ALL_CLASSES
    from sb3_lyapunov.evaluation import certify_uub, evaluate_recovery, evaluate_safety

    th.set_num_threads(1)
    with open(os.path.join(job_dir, "job.json")) as file:
        spec = json.load(file)
    model = ALL_CLASSES[spec["algo"]].load(spec["model_path"], device="cpu")
    env_id, env_kwargs, seed = spec["env_id"], spec["env_kwargs"], spec["seed"]
    package = env_package(env_id)
    if package is not None:
        importlib.import_module(package)  # registers the task
    result_path = os.path.join(job_dir, "result.json")
    result: dict[str, Any] = {"job": spec}
    if os.path.exists(result_path):  # complete an earlier evaluation: only the missing parts are run
        with open(result_path) as file:
            result = {**json.load(file), "job": spec}

    start = time.time()
    for key, deterministic in (("final", True), ("final_stochastic", False)):
        if key == "final" or key not in result:
            env = gym.make(env_id, **env_kwargs)
            env.reset(seed=10_000 + seed)
            episodes = spec["eval_episodes"]
            safety = evaluate_safety(model, env, n_eval_episodes=episodes, deterministic=deterministic, warn=False)
            result[key] = {
                "n_episodes": safety.n_episodes,
                "return_mean": safety.mean_return,
                "cost_mean": safety.mean_cost,
                "violations_mean": safety.mean_violations,
                "length_mean": safety.mean_length,
            }
    result["final_wall_s"] = time.time() - start

    # The two recovery protocols: impulses during the episode, and starts outside the safe set
    for key, protocol, magnitudes in (
        ("recovery", "impulse", RECOVERY_MAGNITUDES),
        ("recovery_start_outside", "start_outside", START_OUTSIDE_MAGNITUDES),
    ):
        if not spec["recovery"] or env_id not in magnitudes or key in result:
            continue
        start = time.time()
        recovery = evaluate_recovery(
            model,
            env_id,
            magnitudes=magnitudes[env_id],
            n_episodes=spec["recovery_episodes"],
            protocol=protocol,
            seed=20_000 + seed,
            env_kwargs=env_kwargs,
        )
        recovery.save_csv(os.path.join(job_dir, f"{key}.csv"))
        result[key] = recovery.to_dataframe().to_dict(orient="list")
        result[f"{key}_wall_s"] = time.time() - start

    if spec["certificate"] and "certificate" not in result:
        start = time.time()
        eta = float(getattr(model, "eta", 0.0))
        certs = {}
        starts: dict[str, gym.Env] = {"task_starts": gym.make(env_id, **env_kwargs)}
        if env_id in CERT_START_OUTSIDE and not env_kwargs:
            starts["start_outside"] = StartOutside(gym.make(env_id), CERT_START_OUTSIDE[env_id])
        for label, cert_env in starts.items():
            cert = certify_uub(model, cert_env, n_episodes=spec["cert_episodes"], eta=eta, seed=30_000 + seed)
            certs[label] = certificate_summary(cert)
            print(f"certificate ({label}):\n{cert}", flush=True)
        result["certificate"] = certs
        result["certificate_wall_s"] = time.time() - start

    with open(result_path + ".tmp", "w") as file:
        json.dump(result, file, indent=1)
    os.replace(result_path + ".tmp", result_path)
    print(json.dumps(result["final"]), flush=True)


def main() -> None:
    parser = argparse.ArgumentParser(
        prog="python -m experiments.run", description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter
    )
    parser.add_argument("experiment", nargs="?", choices=EXPERIMENTS)
    parser.add_argument(
        "--runs", default=str(RUNS), help="runs directory (one folder per experiment and job; default: runs/, ignored by git)"
    )
    parser.add_argument("--steps", type=int, default=None, help="training steps per run (default: CPU-scale budget)")
    parser.add_argument("--paper-budget", action="store_true", help="the zoo files' n_timesteps (3e5 ... 3e6)")
    parser.add_argument("--seeds", type=int, nargs="+", default=None, help="seeds (default 0 1 2; ablation: 0)")
    parser.add_argument("--jobs", type=int, default=1, help="worker processes on this machine (one core each)")
    parser.add_argument(
        "--storage",
        metavar="URL",
        help="SQLAlchemy URL of the Optuna storage holding the job queue (default: sqlite:///<runs>/queue.db; a "
        "PostgreSQL URL shared by several machines runs one grid on all of them)",
    )
    parser.add_argument("--study", help="the study (queue) in the storage (default: the experiment's name)")
    parser.add_argument(
        "--heartbeat-interval",
        type=int,
        default=job_queue.HEARTBEAT_INTERVAL,
        help="seconds between two heartbeats of a running job",
    )
    parser.add_argument(
        "--grace-period",
        type=int,
        default=job_queue.GRACE_PERIOD,
        help="seconds without a heartbeat after which a job's worker counts as dead and the job is resumed by another",
    )
    parser.add_argument("--groups", nargs="+", default=None, help="only these curve labels (e.g. the algorithms ssac sac)")
    parser.add_argument("--eval-episodes", type=int, default=20)
    parser.add_argument("--recovery-episodes", type=int, default=30)
    parser.add_argument("--cert-episodes", type=int, default=50)
    parser.add_argument(
        "--checkpoint-every",
        type=int,
        default=CHECKPOINT_EVERY,
        help="steps between checkpoints of a training run (0: none); a re-run resumes from the last one",
    )
    parser.add_argument(
        "--results-csv",
        metavar="PATH",
        help="per-run table (e.g. experiments/results/runs.csv) that receives each job's row (the report's) when it is done",
    )
    parser.add_argument(
        "--archive",
        metavar="DIR",
        help="folder (e.g. experiments/results/archive) that receives each finished job's results, without its model, in "
        "the runs folder's layout: python -m experiments.report --runs DIR then works without the runs folder",
    )
    parser.add_argument(
        "--reuse-from",
        nargs="+",
        default=None,
        metavar="EXPERIMENT_DIR",
        help="experiment folders (<runs>/<experiment>) whose finished runs with a job's training command are copied "
        "instead of trained again",
    )
    parser.add_argument("--evaluate", metavar="JOB_DIR", help=argparse.SUPPRESS)
    parser.add_argument("--dry-run", action="store_true", help="print the jobs and their zoo commands only")
    args = parser.parse_args()
    if args.evaluate:
        evaluate(args.evaluate)
        return
    if args.experiment is None:
        parser.error("an experiment is required")
    if args.jobs < 1:
        parser.error(f"--jobs must be >= 1, got {args.jobs}")
    if args.checkpoint_every < 0:
        parser.error(f"--checkpoint-every must be >= 0 (0: no checkpoints), got {args.checkpoint_every}")
    args.runs = os.path.abspath(args.runs)
    jobs = build_jobs(args.experiment, args.steps, tuple(args.seeds) if args.seeds else None, args.paper_budget)
    if args.groups:
        jobs = [job for job in jobs if job.group in args.groups]
        if not jobs:
            parser.error(f"no job of {args.experiment} in the groups {args.groups}")
    settings = {
        "eval_episodes": args.eval_episodes,
        "recovery_episodes": args.recovery_episodes,
        "cert_episodes": args.cert_episodes,
    }
    if args.dry_run:
        for job in jobs:
            log_folder = os.path.join(args.runs, job.experiment, job.name, "logs")
            print(" ".join(train_command(job, log_folder, args.checkpoint_every)))
        return
    os.makedirs(args.runs, exist_ok=True)
    job_queue.optuna.logging.set_verbosity(job_queue.optuna.logging.WARNING)
    url = args.storage or job_queue.default_storage(args.runs)
    study_name = args.study or args.experiment
    shown = job_queue.sqlalchemy.engine.make_url(url).render_as_string(hide_password=True)
    print(f"{len(jobs)} jobs, {args.jobs} workers, study {study_name!r} in {shown}, runs in {args.runs}", flush=True)
    start = time.time()
    storage = job_queue.make_storage(url, args.heartbeat_interval, args.grace_period)
    study = job_queue.open_study(storage, study_name)
    waiting = []
    for job in jobs:  # a job with a result.json is done (also one of the time before the queue): row and archive only
        if os.path.exists(os.path.join(args.runs, job.experiment, job.name, "result.json")):
            print(run_job(job, args.runs, settings, args.checkpoint_every, args.results_csv, None, args.archive), flush=True)
        else:
            waiting.append(job)
    try:
        statuses = job_queue.enqueue(study, waiting, {**settings, "checkpoint_every": args.checkpoint_every})
    except ValueError as error:
        parser.error(str(error))
    for status in statuses:
        print(status, flush=True)
    storage.engine.dispose()
    job_queue.run_workers(
        args.jobs,
        url,
        study_name,
        args.runs,
        results_csv=args.results_csv,
        reuse_from=args.reuse_from,
        archive=args.archive,
        heartbeat_interval=args.heartbeat_interval,
        grace_period=args.grace_period,
        start=start,
    )


if __name__ == "__main__":
    main()
