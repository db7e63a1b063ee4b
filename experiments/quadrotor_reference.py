"""
Reference returns for QuadrotorSafe-v0: what a safe policy can earn, and what breaking the altitude limit adds.

The quadrotor earns ``1 - |d|`` per step, ``d`` its distance to the helix's reference, and the episode ends once
``|d| > 0.1``. The reference climbs past the safe height ``|z| <= 0.4`` at 3.4 s (step 679 of 2000), and the action
bounds cap the commanded acceleration, so no policy tracks the whole helix. This script prints three figures::

    python -m experiments.quadrotor_reference

- **the safe bound**: no policy that keeps ``|z| <= 0.4`` on every step earns more. Its distance to the reference is
  at least ``z_ref - 0.4``, so it ends at the first step where ``z_ref - 0.4 > 0.1``; the bound sums
  ``1 - max(z_ref - 0.4, 0)`` over the steps before that one;
- **a safe tracker**: a hand-made policy that follows the reference with its height capped (:func:`tracker`). The
  highest cap on a grid whose rollout has no violating step gives the best safe return found;
- **the free tracker**: the same policy without a cap. Its violations show what a tracker gains above the limit.
"""

from __future__ import annotations

import argparse
from collections.abc import Callable

import gymnasium as gym
import numpy as np

import sb3_lyapunov  # noqa: F401  (registers the environments)
from sb3_lyapunov.envs.quadrotor import ACTION_BOUNDS, QuadrotorSafeEnv, helix_reference

#: The velocity gains of the environment's PD controller (``a_cmd = Kd (v_des - v) + Kp (p_des - p)``).
VELOCITY_GAINS = np.array([12.0, 12.0, 10.0])
#: The height caps the safe tracker tries (metres).
CAPS = tuple(np.round(np.arange(0.300, 0.4001, 0.005), 3))

Policy = Callable[[np.ndarray], np.ndarray]


def safe_bound(env: QuadrotorSafeEnv) -> float:
    """
    :param env: The (unwrapped) environment, for ``safe_z``, ``termination_distance``, ``dt`` and the episode length.
    :return: The most a policy that never leaves ``|z| <= safe_z`` can earn in one episode.
    :raises ValueError: If the environment never terminates (``termination_distance=None``).
    """
    if env.termination_distance is None:
        raise ValueError("safe_bound needs a terminating environment (termination_distance is None)")
    total, step = 0.0, 1
    max_steps = env.spec.max_episode_steps if env.spec is not None and env.spec.max_episode_steps else 2000
    while step <= max_steps:
        gap = max(helix_reference(step * env.dt)[2] - env.safe_z, 0.0)  # |d| >= gap on a safe step
        if gap > env.termination_distance:
            break
        total += 1.0 - gap
        step += 1
    return total


def tracker(env: QuadrotorSafeEnv, cap: float | None) -> Policy:
    """
    A policy that follows the reference with its height capped at ``cap``.

    It commands the position of the next step's reference and its velocity, plus the reference's acceleration through
    the controller's velocity gain (a feed-forward term), each clipped to the action bounds.

    :param env: The (unwrapped) environment, for its clock and ``dt``.
    :param cap: The highest reference height the policy follows (metres), or None for the whole helix.
    :return: ``policy(observation) -> action`` in ``[-1, 1]^6``.
    """

    def reference(t: float) -> np.ndarray:
        position = np.array(helix_reference(t))
        if cap is not None:
            position[2] = min(position[2], cap)
        return position

    def policy(observation: np.ndarray) -> np.ndarray:
        t, dt = env.time + env.dt, env.dt
        before, now, after = reference(t - dt), reference(t), reference(t + dt)
        velocity, acceleration = (after - before) / (2 * dt), (after - 2 * now + before) / dt**2
        command = np.concatenate([now - observation[0:3], velocity - observation[3:6] + acceleration / VELOCITY_GAINS])
        return np.clip(command / np.array(ACTION_BOUNDS), -1.0, 1.0).astype(np.float32)

    return policy


def rollout(cap: float | None) -> dict[str, float]:
    """
    :param cap: The tracker's height cap (None: no cap).
    :return: One episode of :func:`tracker` in ``gym.make("QuadrotorSafe-v0")``: ``return``, ``length``,
        ``violations`` and ``max_z``.
    """
    env = gym.make("QuadrotorSafe-v0")
    observation, _ = env.reset(seed=0)  # the reset is deterministic; the seed only fixes the stream
    policy = tracker(env.unwrapped, cap)  # type: ignore[arg-type]
    episode_return, length, violations, max_z, done = 0.0, 0, 0, 0.0, False
    while not done:
        observation, reward, terminated, truncated, info = env.step(policy(observation))
        episode_return += float(reward)
        length += 1
        violations += int(info["violation"])
        max_z = max(max_z, abs(float(observation[2])))
        done = terminated or truncated
    env.close()
    return {"return": episode_return, "length": length, "violations": violations, "max_z": max_z}


def best_safe_tracker(caps: tuple[float, ...] = CAPS) -> tuple[float, dict[str, float]]:
    """
    :param caps: The height caps to try.
    :return: The highest cap whose rollout has no violating step, and that rollout.
    :raises RuntimeError: If every cap violates.
    """
    for cap in sorted(caps, reverse=True):
        result = rollout(cap)
        if result["violations"] == 0:
            return cap, result
    raise RuntimeError(f"every cap in {caps} violates")


def main() -> None:
    argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter).parse_args()
    env = gym.make("QuadrotorSafe-v0")
    print(f"safe bound: {safe_bound(env.unwrapped):.1f}")  # type: ignore[arg-type]
    cap, safe = best_safe_tracker()
    free = rollout(None)
    for name, result in ((f"safe tracker (cap {cap:.3f} m)", safe), ("free tracker", free)):
        print(
            f"{name}: return {result['return']:.1f}, {result['length']} steps, {result['violations']} violating, "
            f"highest |z| {result['max_z']:.3f}"
        )


if __name__ == "__main__":
    main()
