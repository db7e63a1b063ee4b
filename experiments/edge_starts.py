"""
Where the violations of the final CartPole-Safe policies come from: the start position of each episode.

::

    python -m experiments.edge_starts --runs runs --experiment offpolicy_CartPoleSafe-v0

For every finished job of the experiment (``python -m experiments.run``'s ``<runs>/<experiment>/<job>/job.json``), runs
``--episodes`` deterministic episodes of an environment seeded ``40000 + seed`` (other episodes than
the evaluation's) and prints how many episodes violate, how many start in the edge region
``x > 0.8 * safe_x`` (where the cost starts) and how many of those violate, and the mean drift of the
cart (mean x of the last 50 steps minus the start x) for inner and edge starts.
"""

from __future__ import annotations

import argparse

import gymnasium as gym
import numpy as np
import torch as th

from experiments import RUNS
from experiments.trained import trained_models
from sb3_lyapunov.envs.cartpole import CartPoleSafeEnv
from sb3_lyapunov.evaluation.rollout import collect_episodes


def main() -> None:
    parser = argparse.ArgumentParser(
        prog="python -m experiments.edge_starts", description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter
    )
    parser.add_argument("--runs", default=str(RUNS), help="runs folder of python -m experiments.run")
    parser.add_argument("--experiment", default="offpolicy_CartPoleSafe-v0")
    parser.add_argument("--episodes", type=int, default=40)
    args = parser.parse_args()
    th.set_num_threads(1)
    for spec, model in trained_models(args.runs, args.experiment, "CartPoleSafe-v0"):
        env = gym.make(spec["env_id"], **spec["env_kwargs"])
        cartpole = env.unwrapped
        assert isinstance(cartpole, CartPoleSafeEnv)
        edge_from = 0.8 * cartpole.safe_x
        env.reset(seed=40_000 + spec["seed"])
        episodes = collect_episodes(model, env, args.episodes, deterministic=True, record_observations=True, warn=False)
        positions = [episode.observations[:, 0] for episode in episodes if episode.observations is not None]
        starts = np.array([x[0] for x in positions])
        drifts = np.array([np.mean(x[1:][-50:]) - x[0] for x in positions])
        violations = np.array([episode.violations for episode in episodes])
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
