"""
Steps per second of the five safe environments: one process, random actions, fixed seed.

Usage::

    python benchmarks/env_speed.py                       # all five, 20000 steps each
    python benchmarks/env_speed.py --steps 50000 --env-ids CartPoleSafe-v0 QuadrotorSafe-v0

Two figures per environment: the bare environment (``env.unwrapped``) and the one ``gym.make``
returns (with gymnasium's ``TimeLimit``, ``OrderEnforcing`` and ``PassiveEnvChecker`` wrappers).
The actions are sampled before the clock starts; resets at episode ends are included.
Run it from a temporary directory (MuJoCo envs are constructed here).
"""

from __future__ import annotations

import argparse
import time

import gymnasium as gym

import sb3_lyapunov  # noqa: F401  (registers the environments)
from sb3_lyapunov.envs import SAFE_ENVS


def steps_per_second(env: gym.Env, n_steps: int, seed: int) -> float:
    """
    Time ``n_steps`` steps of random actions.

    :param env: The environment.
    :param n_steps: Number of steps to time.
    :param seed: Seed of the reset and of the action sampling.
    :return: Steps per second.
    """
    env.action_space.seed(seed)
    actions = [env.action_space.sample() for _ in range(n_steps)]
    env.reset(seed=seed)
    start = time.perf_counter()
    for action in actions:
        _, _, terminated, truncated, _ = env.step(action)
        if terminated or truncated:
            env.reset()
    return n_steps / (time.perf_counter() - start)


def main() -> None:
    """Print the steps per second of each environment."""
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--steps", type=int, default=20_000, help="steps timed per environment")
    parser.add_argument("--seed", type=int, default=0)
    parser.add_argument("--env-ids", nargs="+", default=list(SAFE_ENVS), choices=list(SAFE_ENVS))
    args = parser.parse_args()
    if args.steps <= 0:
        parser.error(f"--steps must be positive, got {args.steps}")

    print(f"{'environment':<20} {'bare steps/s':>14} {'gym.make steps/s':>18}")
    for env_id in args.env_ids:
        env = gym.make(env_id)
        bare = steps_per_second(env.unwrapped, args.steps, args.seed)
        wrapped = steps_per_second(env, args.steps, args.seed)
        env.close()
        print(f"{env_id:<20} {bare:>14,.0f} {wrapped:>18,.0f}")


if __name__ == "__main__":
    main()
