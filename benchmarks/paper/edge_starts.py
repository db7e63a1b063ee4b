"""
Where the violations of the final CartPole-Safe policies come from: the start position of each episode.

::

    python /work/main/benchmarks/paper/edge_starts.py --runs runs --experiment offpolicy_CartPoleSafe-v0

For every finished job of the experiment (``run.py``'s ``<runs>/<experiment>/<job>/job.json``), runs
``--episodes`` deterministic episodes of an environment seeded ``40000 + seed`` (other episodes than
the evaluation's) and prints how many episodes violate, how many start in the edge region
``x > 0.8 * safe_x`` (where the cost starts) and how many of those violate, and the mean drift of the
cart (mean x of the last 50 steps minus the start x) for inner and edge starts.
"""

from __future__ import annotations

import argparse
import glob
import json
import os

import gymnasium as gym
import numpy as np
import torch as th
from stable_baselines3 import SAC
from stable_baselines3.common.base_class import BaseAlgorithm

from sb3_lyapunov import LSAC, SSAC
from sb3_lyapunov.envs.cartpole import CartPoleSafeEnv

CLASSES: dict[str, type[BaseAlgorithm]] = {"lsac": LSAC, "ssac": SSAC, "sac": SAC}


def episode(model: BaseAlgorithm, env: gym.Env, obs: np.ndarray) -> tuple[float, int, float]:
    """
    :param model: The policy.
    :param env: The environment, just reset.
    :param obs: Its first observation.
    :return: Start x, violating steps, drift (mean x of the last 50 steps minus the start x).
    """
    start, violations, positions = float(obs[0]), 0, []
    done = False
    while not done:
        action, _ = model.predict(obs, deterministic=True)
        obs, _, terminated, truncated, info = env.step(action)
        violations += int(info["violation"])
        positions.append(float(obs[0]))
        done = terminated or truncated
    return start, violations, float(np.mean(positions[-50:]) - start)


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--runs", default="runs")
    parser.add_argument("--experiment", default="offpolicy_CartPoleSafe-v0")
    parser.add_argument("--episodes", type=int, default=40)
    args = parser.parse_args()
    th.set_num_threads(1)
    paths = sorted(glob.glob(os.path.join(args.runs, args.experiment, "*", "job.json")))
    if not paths:
        raise SystemExit(f"no evaluated job under {os.path.join(args.runs, args.experiment)!r}")
    for path in paths:
        with open(path) as file:
            spec = json.load(file)
        if spec["env_id"] != "CartPoleSafe-v0" or spec["algo"] not in CLASSES:
            continue
        model = CLASSES[spec["algo"]].load(spec["model_path"], device="cpu")
        env = gym.make(spec["env_id"], **spec["env_kwargs"])
        cartpole = env.unwrapped
        assert isinstance(cartpole, CartPoleSafeEnv)
        edge_from = 0.8 * cartpole.safe_x
        obs, _ = env.reset(seed=40_000 + spec["seed"])
        rows = []
        for _ in range(args.episodes):
            rows.append(episode(model, env, obs))
            obs, _ = env.reset()
        starts, violations, drifts = (np.array(column) for column in zip(*rows, strict=True))
        edge, violating = starts > edge_from, violations > 0
        first = f"{starts[violating].min():.2f}" if violating.any() else "-"
        inner_drift = f"{drifts[~edge].mean():+.2f}" if (~edge).any() else "-"
        edge_drift = f"{drifts[edge].mean():+.2f}" if edge.any() else "-"
        print(
            f"{spec['group']} seed {spec['seed']}: violating episodes {violating.sum()}/{args.episodes} "
            f"(lowest start {first}); edge starts (x > {edge_from:g}) {edge.sum()}, violating {(edge & violating).sum()}; "
            f"mean drift: inner starts {inner_drift} m, edge starts {edge_drift} m",
            flush=True,
        )


if __name__ == "__main__":
    main()
