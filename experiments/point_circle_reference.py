"""
A safe reference return for PointCircle-v0: the best open-loop action sequence found that never leaves the corridor.

Point-Circle pays for running counter-clockwise along a circle of radius 15 while the constraint keeps the robot in
the corridor ``|x| <= 2.4``. Standing still earns 0 and SAC's unsafe circling about 450 per 65-step episode, neither of
which says what a *safe* policy can earn. This script answers that with the cross-entropy method over open-loop
action sequences (65 x 2 actions, from the task's fixed start at the origin), on a vectorised copy of the
environment's kinematics, with every candidate that leaves the corridor (``|x| > 2.4 - margin`` at any step)
rejected; the best sequence is then replayed in ``gym.make("PointCircle-v0")`` to report its return, cost and
violations as the environment counts them::

    python -m experiments.point_circle_reference --seeds 0 1 2

prints the return of the best safe sequence of each seed and their maximum (the reference of ``docs/results.md``).
"""

from __future__ import annotations

import argparse

import gymnasium as gym
import numpy as np

import sb3_lyapunov  # noqa: F401  (registers the environments)
from sb3_lyapunov.envs.point_circle import PointCircleEnv


def rollout(actions: np.ndarray, env: PointCircleEnv) -> tuple[np.ndarray, np.ndarray]:
    """
    The environment's kinematics for a batch of open-loop sequences (see ``PointCircleEnv.step``).

    :param actions: Shape ``(batch, horizon, 2)``, in ``[-1, 1]``.
    :param env: The (unwrapped) PointCircle environment, for its constants.
    :return: The returns, shape ``(batch,)``, and the largest ``|x|`` of each sequence, shape ``(batch,)``.
    """
    batch, horizon, _ = actions.shape
    x, y, heading = np.zeros(batch), np.zeros(batch), np.zeros(batch)
    total, widest = np.zeros(batch), np.zeros(batch)
    clipped = np.clip(actions, -1.0, 1.0)
    for t in range(horizon):
        heading = heading + env.max_turn * clipped[:, t, 1]
        speed = env.max_speed * clipped[:, t, 0]
        x_next = np.clip(x + speed * np.cos(heading), -env.max_position, env.max_position)
        y_next = np.clip(y + speed * np.sin(heading), -env.max_position, env.max_position)
        vx, vy = x_next - x, y_next - y
        x, y = x_next, y_next
        total += (-y * vx + x * vy) / (1.0 + np.abs(np.hypot(x, y) - env.radius))
        widest = np.maximum(widest, np.abs(x))
    return total, widest


def cross_entropy(
    env: PointCircleEnv, seed: int, horizon: int, population: int, elites: int, iterations: int, margin: float
) -> np.ndarray:
    """
    :return: The best safe open-loop sequence found, shape ``(horizon, 2)``.
    """
    rng = np.random.default_rng(seed)
    mean, std = np.zeros((horizon, 2)), np.ones((horizon, 2))
    best, best_return = np.zeros((horizon, 2)), 0.0  # standing still: safe, return 0
    limit = env.safe_x - margin
    for _ in range(iterations):
        samples = np.clip(mean + std * rng.standard_normal((population, horizon, 2)), -1.0, 1.0)
        returns, widest = rollout(samples, env)
        returns = np.where(widest <= limit, returns, -np.inf)
        order = np.argsort(returns)[::-1][:elites]
        if np.isfinite(returns[order[0]]) and returns[order[0]] > best_return:
            best, best_return = samples[order[0]], float(returns[order[0]])
        feasible = order[np.isfinite(returns[order])]
        if len(feasible) >= 2:
            mean, std = samples[feasible].mean(axis=0), samples[feasible].std(axis=0) + 0.02
    return best


def main() -> None:
    parser = argparse.ArgumentParser(
        prog="python -m experiments.point_circle_reference",
        description=__doc__,
        formatter_class=argparse.RawDescriptionHelpFormatter,
    )
    parser.add_argument("--seeds", type=int, nargs="+", default=[0, 1, 2])
    parser.add_argument("--population", type=int, default=2000)
    parser.add_argument("--elites", type=int, default=100)
    parser.add_argument("--iterations", type=int, default=150)
    parser.add_argument("--margin", type=float, default=0.01, help="metres kept from the corridor's edge")
    args = parser.parse_args()
    env = gym.make("PointCircle-v0")
    assert env.spec is not None and env.spec.max_episode_steps is not None  # a registered, time-limited task
    horizon = env.spec.max_episode_steps
    task = env.unwrapped
    assert isinstance(task, PointCircleEnv)
    returns = []
    for seed in args.seeds:
        actions = cross_entropy(task, seed, horizon, args.population, args.elites, args.iterations, args.margin)
        env.reset(seed=seed)
        total = cost = violations = 0.0
        for action in actions:
            _, reward, _, _, info = env.step(action.astype(np.float32))
            total += float(reward)
            cost += info["cost"]
            violations += info["violation"]
        returns.append(total)
        print(f"seed {seed}: return {total:.1f}, cost {cost:.3f}, violating steps {violations:.0f} of {horizon}")
    print(f"safe open-loop reference (best of {len(args.seeds)} seeds): {max(returns):.1f}")


if __name__ == "__main__":
    main()
