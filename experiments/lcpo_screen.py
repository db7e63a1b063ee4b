"""A short screen of LCPO's constraint formulations against CPO (docs/lcpo.md, "Feasible formulations").

One run per formulation and seed, one after the other; the formulations are the variants of
``experiments/variants/lcpo_screen.yml``. Run it niced, from the repository root (it writes only the CSV you ask for)::

    nice -n 5 python -m experiments.lcpo_screen --env CartPoleSafe-v0 --seeds 0 --n-steps 2048 --iterations 50 \
        --csv /tmp/lcpo_screen.csv

Per run it reports: the share of the updates that took the recovery step (``recovery``; ``last 10``: of the last
10 updates), LCPO's alpha3 at the end (``alpha3``, below the cap while the ramp climbs), the training episodes
(``train eps``) and the share of them with at least one violation (``viol eps``), the mean return of the last 10
training episodes, the deterministic evaluation of the final policy (``evaluate_safety``, ``--eval-episodes``
episodes on an environment seeded ``10000 + seed``: mean return and violating steps per episode) and the wall time.
"""

from __future__ import annotations

import argparse
import csv
import time
from collections.abc import Sequence
from typing import Any

import gymnasium as gym
import numpy as np
import torch as th
from stable_baselines3.common.callbacks import BaseCallback
from stable_baselines3.common.monitor import Monitor

import sb3_lyapunov  # noqa: F401  (registers the environments)
from experiments.jobs import load_variants
from sb3_lyapunov import CPO, LCPO
from sb3_lyapunov.common.safe_trust_region import SafeTrustRegionAlgorithm
from sb3_lyapunov.evaluation import evaluate_safety

#: LCPO's formulations and the CPO baseline by name (``variants/lcpo_screen.yml``).
FORMULATIONS = load_variants("lcpo_screen")
COLUMNS: tuple[str, ...] = ("env", "formulation", "seed", "steps", "recovery", "recovery_last10", "alpha3_end")
COLUMNS += ("train_eps", "viol_eps", "train_return", "eval_return", "eval_violations", "wall_s")


class DualCases(BaseCallback):
    """The dual case of every update (read when the next rollout starts, before SB3 clears the logs)."""

    def __init__(self) -> None:
        super().__init__()
        self.cases: list[int] = []

    def _on_rollout_start(self) -> None:
        case = self.model.logger.name_to_value.get("train/dual_case")
        if self.model._n_updates > len(self.cases) and case is not None:
            self.cases.append(int(case))

    def _on_step(self) -> bool:
        return True


def screen_run(env_id: str, formulation: str, seed: int, n_steps: int, iterations: int, eval_episodes: int) -> dict[str, Any]:
    """
    Train one formulation (or CPO) and evaluate its final policy.

    :param env_id: Environment id.
    :param formulation: A key of ``FORMULATIONS``.
    :param seed: Random seed.
    :param n_steps: Steps per iteration (the batch).
    :param iterations: Number of iterations.
    :param eval_episodes: Deterministic evaluation episodes of the final policy.
    :return: One row (``COLUMNS``).
    """
    # every training episode kept in the cost tracker, for the share of violating episodes
    kwargs: dict[str, Any] = {"n_steps": n_steps, "seed": seed, "device": "cpu", "stats_window_size": 10**6}
    start = time.perf_counter()
    model: SafeTrustRegionAlgorithm
    variant = FORMULATIONS[formulation]
    classes: dict[str, type[SafeTrustRegionAlgorithm]] = {"lcpo": LCPO, "cpo": CPO}
    model = classes[variant.algo]("MlpPolicy", gym.make(env_id), **kwargs, **variant.kwargs)
    cases = DualCases()
    model.learn(n_steps * iterations, callback=cases)
    wall = time.perf_counter() - start
    cases._on_rollout_start()  # the last update's case
    violations = np.array(model.cost_tracker.episode_violations)
    assert model.ep_info_buffer is not None  # set up by learn()
    returns = [info["r"] for info in model.ep_info_buffer][-10:]
    eval_env = Monitor(gym.make(env_id))
    eval_env.reset(seed=10_000 + seed)
    result = evaluate_safety(model, eval_env, n_eval_episodes=eval_episodes, deterministic=True)
    return {
        "env": env_id,
        "formulation": formulation,
        "seed": seed,
        "steps": model.num_timesteps,
        "recovery": model.n_recovery_updates / max(model._n_updates, 1),
        "recovery_last10": float(np.mean([case == 0 for case in cases.cases[-10:]])),
        "alpha3_end": getattr(model, "alpha3_current", float("nan")),
        "train_eps": len(violations),
        "viol_eps": float((violations > 0).mean()) if len(violations) else float("nan"),
        "train_return": float(np.mean(returns)) if returns else float("nan"),
        "eval_return": float(result.episode_returns.mean()),
        "eval_violations": float(result.episode_violations.mean()),
        "wall_s": wall,
    }


def _print_row(row: dict[str, Any]) -> None:
    print(
        f"{row['env']:<16} {row['formulation']:<20} {row['seed']:>4} {row['steps']:>7} {row['recovery']:>8.2f} "
        f"{row['recovery_last10']:>8.2f} {row['alpha3_end']:>9.2g} "
        f"{row['train_eps']:>9} {row['viol_eps']:>8.3f} {row['train_return']:>12.1f} {row['eval_return']:>11.1f} "
        f"{row['eval_violations']:>9.2f} {row['wall_s']:>7.0f}",
        flush=True,
    )


def main(argv: Sequence[str] | None = None) -> None:
    parser = argparse.ArgumentParser(
        prog="python -m experiments.lcpo_screen", description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter
    )
    parser.add_argument("--env", default="CartPoleSafe-v0")
    parser.add_argument("--formulations", nargs="+", default=list(FORMULATIONS), choices=list(FORMULATIONS))
    parser.add_argument("--seeds", nargs="+", type=int, default=[0])
    parser.add_argument("--n-steps", type=int, default=2048, help="steps per iteration (the paper's batch: 10000)")
    parser.add_argument("--iterations", type=int, default=50)
    parser.add_argument("--eval-episodes", type=int, default=10)
    parser.add_argument("--csv", default=None, help="append the rows to this CSV file")
    args = parser.parse_args(argv)
    th.set_num_threads(1)
    print(
        f"{'env':<16} {'formulation':<20} {'seed':>4} {'steps':>7} {'recovery':>8} {'last 10':>8} {'alpha3':>9} "
        f"{'train eps':>9} {'viol eps':>8} "
        f"{'train return':>12} {'eval return':>11} {'eval viol':>9} {'wall s':>7}"
    )
    for seed in args.seeds:
        for formulation in args.formulations:
            row = screen_run(args.env, formulation, seed, args.n_steps, args.iterations, args.eval_episodes)
            _print_row(row)
            if args.csv:
                with open(args.csv, "a", newline="") as handle:
                    writer = csv.DictWriter(handle, fieldnames=COLUMNS)
                    if handle.tell() == 0:
                        writer.writeheader()
                    writer.writerow(row)


if __name__ == "__main__":
    main()
