"""
How fast do the final policies of a speed-limited MuJoCo task run, step by step? From the runs folder's models.

HalfCheetah-Safe and Ant-Safe charge ``max(|v| - 2.7, 0)**2`` and count a violation on every step whose forward
velocity ``v`` (``info["x_velocity"]``) exceeds the limit. A running gait does not hold ``v`` constant: it rises and
falls within each stride. A policy can keep its mean speed below the limit and its cost near zero and still cross the
limit on many steps. This script shows how a policy's speed is spread over its steps. It rolls out each finished run's
final policy, deterministic, on the episodes of the evaluation (environment seeded ``10000 + seed``), and prints one
row per run as a markdown table::

    python -m experiments.speed_profile --runs runs --experiment offpolicy_HalfCheetahSafe-v0

With ``--models`` it profiles the models that RL Zoo's ``--save-freq`` saved during one run instead
(``rl_model_<step>_steps.zip``, one row per step): how a learner's speed grows with its budget, e.g. whether SAC
runs faster than the limit by a given budget::

    python -m experiments.speed_profile --models "logs/sac/AntSafe-v0_1/rl_model_*_steps.zip" --algo sac \\
        --env AntSafe-v0 --seed 0

The columns are the return, the mean and standard deviation of ``v`` over all steps, its 99.5th percentile (the
speed that one step in 200 exceeds: at most one violating step per 200-step episode puts it at the limit), the share
of steps above the violation speed (what ``final violations`` counts, divided by the episode length), the share above
3.0 m/s (the authors' code's count) and the mean cost per step.
"""

from __future__ import annotations

import argparse
import glob
import json
import os
import re
from typing import Any

import gymnasium as gym
import numpy as np

import sb3_lyapunov  # noqa: F401  (registers the environments)
from experiments.trained import ALL_CLASSES

#: The violation speed of the authors' code (``violation_velocity=3.0``).
AUTHORS_VIOLATION_SPEED = 3.0


def speed_profile(model: Any, env: gym.Env, n_episodes: int, seed: int) -> dict[str, float]:
    """
    Roll out a policy and summarise the forward velocity of its steps.

    :param model: Anything with SB3's ``predict(observation, deterministic=True)``.
    :param env: A HalfCheetah-Safe or Ant-Safe environment (its info has ``x_velocity``, ``cost`` and ``violation``).
    :param n_episodes: Episodes to roll out.
    :param seed: Seed of the environment's random stream (a seeded reset before the episodes, as the evaluation's).
    :return: ``return`` (mean over episodes), ``speed_mean``, ``speed_sd``, ``speed_p995``, ``share_violating``
        (steps with ``info["violation"]``), ``share_above_3`` and ``cost_per_step``.
    :raises ValueError: If ``n_episodes < 1`` or the environment's info has no ``x_velocity``.
    """
    if n_episodes < 1:
        raise ValueError(f"n_episodes must be >= 1, got {n_episodes}")
    speeds, costs, violations, returns = [], [], [], []
    env.reset(seed=seed)  # as experiments.run's evaluation: seed the stream, then reset before every episode
    for _ in range(n_episodes):
        observation, _ = env.reset()
        done, episode_return = False, 0.0
        while not done:
            action, _ = model.predict(observation, deterministic=True)
            observation, reward, terminated, truncated, info = env.step(action)
            if "x_velocity" not in info:
                raise ValueError(f"{env.spec.id if env.spec else env}: its info has no 'x_velocity' (a MuJoCo speed task?)")
            speeds.append(info["x_velocity"])
            costs.append(info["cost"])
            violations.append(info["violation"])
            episode_return += float(reward)
            done = terminated or truncated
        returns.append(episode_return)
    speed = np.abs(np.asarray(speeds))
    return {
        "return": float(np.mean(returns)),
        "speed_mean": float(speed.mean()),
        "speed_sd": float(speed.std()),
        "speed_p995": float(np.percentile(speed, 99.5)),
        "share_violating": float(np.mean(violations)),
        "share_above_3": float(np.mean(speed > AUTHORS_VIOLATION_SPEED)),
        "cost_per_step": float(np.mean(costs)),
    }


def markdown(rows: list[dict[str, Any]], sort: bool = True) -> str:
    """
    :param rows: One dict per run: ``run`` and the keys of :func:`speed_profile`.
    :param sort: Sort the rows by run (else keep their order).
    :return: The rows as a markdown table.
    """
    header = ["run", "return", "speed mean", "speed SD", "speed p99.5", "share violating", "share > 3.0", "cost / step"]
    keys = ["return", "speed_mean", "speed_sd", "speed_p995", "share_violating", "share_above_3", "cost_per_step"]
    formats = ["{:.0f}", "{:.2f}", "{:.2f}", "{:.2f}", "{:.3f}", "{:.3f}", "{:.4f}"]
    lines = ["| " + " | ".join(header) + " |", "| --- |" + " ---: |" * len(keys)]
    for row in sorted(rows, key=lambda row: row["run"]) if sort else rows:
        lines.append(f"| {row['run']} | " + " | ".join(f.format(row[k]) for f, k in zip(formats, keys, strict=True)) + " |")
    return "\n".join(lines)


def saved_step(path: str) -> int:
    """
    :param path: A model saved by RL Zoo's ``--save-freq`` (SB3's ``CheckpointCallback``): ``rl_model_<step>_steps.zip``.
    :return: Its training step.
    :raises ValueError: If the file name is not of that form.
    """
    match = re.fullmatch(r"rl_model_(\d+)_steps\.zip", os.path.basename(path))
    if match is None:
        raise ValueError(f"{path}: not a model saved by --save-freq (rl_model_<step>_steps.zip)")
    return int(match.group(1))


def main() -> None:
    parser = argparse.ArgumentParser(
        prog="python -m experiments.speed_profile", description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter
    )
    parser.add_argument("--runs", default="runs", help="runs directory of python -m experiments.run (with the models)")
    source = parser.add_mutually_exclusive_group(required=True)
    source.add_argument("--experiment", help="experiment folder, e.g. offpolicy_HalfCheetahSafe-v0")
    source.add_argument("--models", help="glob of one run's --save-freq models (rl_model_<step>_steps.zip)")
    parser.add_argument("--algo", choices=sorted(ALL_CLASSES), help="with --models: the run's algorithm")
    parser.add_argument("--env", help="with --models: the run's task, e.g. AntSafe-v0")
    parser.add_argument("--seed", type=int, help="with --models: the run's seed (evaluated as experiments.run does)")
    parser.add_argument("--episodes", type=int, default=20, help="episodes per policy (the evaluation's 20)")
    args = parser.parse_args()
    if args.models is not None and None in (args.algo, args.env, args.seed):
        parser.error("--models needs --algo, --env and --seed")

    import torch as th

    th.set_num_threads(1)
    rows = []
    if args.models is not None:
        for path in sorted(glob.glob(args.models), key=saved_step):
            model = ALL_CLASSES[args.algo].load(path, device="cpu")
            profile = speed_profile(model, gym.make(args.env), args.episodes, seed=10_000 + args.seed)
            rows.append({"run": f"step {saved_step(path)}", **profile})
        if not rows:
            parser.error(f"no model matches {args.models}")
        print(markdown(rows, sort=False))
        return
    for path in sorted(glob.glob(os.path.join(args.runs, args.experiment, "*", "job.json"))):
        with open(path) as file:
            job = json.load(file)  # written when the run's training is done, with its final model's path
        model = ALL_CLASSES[job["algo"]].load(job["model_path"], device="cpu")
        env = gym.make(job["env_id"], **job["env_kwargs"])
        profile = speed_profile(model, env, args.episodes, seed=10_000 + job["seed"])
        rows.append({"run": f"{job['group']} seed {job['seed']}", **profile})
    if not rows:
        parser.error(f"no trained run (job.json) under {os.path.join(args.runs, args.experiment)}")
    print(markdown(rows))


if __name__ == "__main__":
    main()
