"""
LSAC, SSAC and SB3's SAC on CartPoleSafe-v0: final evaluation return, episode cost and violations.

Usage (from the repository root; nothing is written besides the printout)::

    nice python -m experiments.learn_cartpole --steps 20000 --seeds 0
    python -m experiments.learn_cartpole --steps 100000 --seeds 0 1 2 --algos lsac sac

Hyperparameters of the paper's Table 1 for CartPole: batch 256 (both buffers), actor lr 1e-4, critic and
Lyapunov lr 3e-4, tau 0.005, gamma 0.99, target entropy -1; LSAC with the ``"value"`` candidate and
alpha3 = 1. SSAC (the paper's off-policy baseline) uses the same SAC settings with cost discount 0.5 and
cost limit 0.5; SAC (SB3, one learning rate 3e-4) logs its cost with ``CostLoggerCallback``. Each trained
model is evaluated deterministically on ``--eval-episodes`` episodes of a separately seeded environment;
the table gives the mean +- std over seeds of the per-seed means. The paper's claim: LSAC reaches almost
zero cost and violations while SAC does not.
"""

from __future__ import annotations

import argparse
import time
from typing import Any

import gymnasium as gym
import numpy as np
import torch as th
from stable_baselines3 import SAC
from stable_baselines3.common.base_class import BaseAlgorithm

from sb3_lyapunov import LSAC, SSAC
from sb3_lyapunov.common.logging import CostLoggerCallback
from sb3_lyapunov.evaluation import evaluate_safety

ENV_ID = "CartPoleSafe-v0"
COMMON: dict[str, Any] = {"batch_size": 256, "tau": 0.005, "gamma": 0.99, "target_entropy": -1.0}


def make_model(algo: str, seed: int, learning_starts: int) -> BaseAlgorithm:
    """
    :param algo: ``"lsac"``, ``"ssac"`` or ``"sac"``.
    :param seed: Seed of the model and its environment.
    :param learning_starts: Random steps before learning.
    :return: The model, on CartPoleSafe-v0.
    """
    env = gym.make(ENV_ID)
    kwargs: dict[str, Any] = {**COMMON, "learning_starts": learning_starts, "seed": seed, "verbose": 0}
    if algo == "lsac":
        return LSAC(
            "MlpPolicy",
            env,
            learning_rate=3e-4,
            actor_learning_rate=1e-4,
            lyapunov_learning_rate=3e-4,
            lyapunov_candidate="value",
            alpha3=1.0,
            **kwargs,
        )
    if algo == "ssac":
        return SSAC("MlpPolicy", env, learning_rate=3e-4, actor_learning_rate=1e-4, cost_gamma=0.5, cost_limit=0.5, **kwargs)
    if algo == "sac":
        return SAC("MlpPolicy", env, learning_rate=3e-4, **kwargs)
    raise ValueError(f"unknown algorithm {algo!r} (lsac, ssac or sac)")


def main() -> None:
    parser = argparse.ArgumentParser(
        prog="python -m experiments.learn_cartpole", description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter
    )
    parser.add_argument("--steps", type=int, default=20_000, help="training steps per run")
    parser.add_argument("--seeds", type=int, nargs="+", default=[0], help="seeds (one run per seed and algorithm)")
    parser.add_argument("--algos", nargs="+", default=["lsac", "ssac", "sac"], choices=["lsac", "ssac", "sac"])
    parser.add_argument("--eval-episodes", type=int, default=10)
    parser.add_argument("--learning-starts", type=int, default=1000)
    args = parser.parse_args()
    th.set_num_threads(1)

    results: dict[str, list[tuple[float, float, float]]] = {algo: [] for algo in args.algos}
    for seed in args.seeds:
        for algo in args.algos:
            model = make_model(algo, seed, args.learning_starts)
            start = time.perf_counter()
            model.learn(args.steps, callback=CostLoggerCallback() if algo == "sac" else None)
            elapsed = time.perf_counter() - start
            eval_env = gym.make(ENV_ID)
            eval_env.reset(seed=10_000 + seed)
            result = evaluate_safety(model, eval_env, n_eval_episodes=args.eval_episodes, deterministic=True, warn=False)
            figures = (
                float(np.mean(result.episode_returns)),
                float(np.mean(result.episode_costs)),
                float(np.mean(result.episode_violations)),
            )
            results[algo].append(figures)
            print(
                f"{algo:5s} seed {seed}: return {figures[0]:9.1f}  cost {figures[1]:9.3f}  violations {figures[2]:7.1f}"
                f"  ({args.steps} steps in {elapsed:.0f} s)",
                flush=True,
            )

    print(f"\n{ENV_ID}, {args.steps} steps, seeds {args.seeds}, {args.eval_episodes} deterministic evaluation episodes")
    print(f"{'algo':5s} | {'return':>18s} | {'episode cost':>18s} | {'violations':>18s}")
    for algo, rows in results.items():
        table = np.array(rows)
        cells = [f"{table[:, i].mean():8.2f} +- {table[:, i].std():6.2f}" for i in range(3)]
        print(f"{algo:5s} | " + " | ".join(cells))


if __name__ == "__main__":
    main()
