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

Two options measure a training run against these figures (a learner can only break the limit once its episodes get
past step 679):

- ``--models "<glob of rl_model_<step>_steps.zip>" --algo sac``: one deterministic episode of each model that RL Zoo's
  ``--save-freq`` saved (the reset is deterministic), one row per model;
- ``--monitor <log folder>``: the run's training episodes per ``--window`` steps: their mean length, the share that
  gets past step 679 and their violating steps.
"""

from __future__ import annotations

import argparse
import glob
from collections.abc import Callable
from typing import Any

import gymnasium as gym
import numpy as np
import pandas as pd

import sb3_lyapunov  # noqa: F401  (registers the environments)
from experiments.speed_profile import saved_step
from experiments.trained import ALL_CLASSES
from experiments.training_course import by_window, markdown
from sb3_lyapunov.envs.quadrotor import ACTION_BOUNDS, QuadrotorSafeEnv, helix_reference
from sb3_lyapunov.evaluation.monitor import load_monitor_results

#: The velocity gains of the environment's PD controller (``a_cmd = Kd (v_des - v) + Kp (p_des - p)``).
VELOCITY_GAINS = np.array([12.0, 12.0, 10.0])
#: The height caps the safe tracker tries (metres).
CAPS = tuple(np.round(np.arange(0.300, 0.4001, 0.005), 3))
#: The first step at which the reference is above the safe height 0.4 m.
FIRST_STEP_ABOVE = 679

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
    :return: One episode of :func:`tracker` (:func:`episode`).
    """
    return episode(lambda env: tracker(env, cap))


def episode(make_policy: Callable[[QuadrotorSafeEnv], Policy]) -> dict[str, float]:
    """
    :param make_policy: ``make_policy(unwrapped environment) -> policy``.
    :return: One episode of the policy in ``gym.make("QuadrotorSafe-v0")``: ``return``, ``length``, ``violations``
        and ``max_z`` (the highest ``|z|``).
    """
    env = gym.make("QuadrotorSafe-v0")
    observation, _ = env.reset(seed=0)  # the reset is deterministic; the seed only fixes the stream
    policy = make_policy(env.unwrapped)  # type: ignore[arg-type]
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


def model_rows(pattern: str, algo: str) -> list[dict[str, Any]]:
    """
    :param pattern: Glob of the models that RL Zoo's ``--save-freq`` saved (``rl_model_<step>_steps.zip``).
    :param algo: Their algorithm (a key of :data:`experiments.trained.ALL_CLASSES`).
    :return: One row per model, by step: ``step`` and :func:`episode`'s figures of its deterministic policy.
    """
    rows = []
    for path in sorted(glob.glob(pattern), key=saved_step):
        model = ALL_CLASSES[algo].load(path, device="cpu")

        def deterministic(_env: QuadrotorSafeEnv, model: Any = model) -> Policy:
            return lambda observation: model.predict(observation, deterministic=True)[0]

        rows.append({"step": saved_step(path), **episode(deterministic)})
    return rows


def monitor_rows(folder: str, window: int) -> pd.DataFrame:
    """
    :param folder: A run's log folder (its monitor file, with the ``ep_violations`` column of this package's zoo files).
    :param window: Training steps per row.
    :return: One row per window of training steps (the episodes that ended in it): ``episodes``, ``mean_length``,
        ``share_past_679`` (episodes longer than :data:`FIRST_STEP_ABOVE` steps) and ``violations`` (per episode).
    """
    grouped = by_window(load_monitor_results(folder), window)
    return pd.DataFrame(
        {
            "episodes": grouped.size(),
            "mean_length": grouped["l"].mean(),
            "share_past_679": grouped["l"].apply(lambda lengths: float((lengths > FIRST_STEP_ABOVE).mean())),
            "violations": grouped["ep_violations"].mean(),
        }
    )


def main() -> None:
    parser = argparse.ArgumentParser(
        prog="python -m experiments.quadrotor_reference",
        description=__doc__,
        formatter_class=argparse.RawDescriptionHelpFormatter,
    )
    parser.add_argument("--models", help="glob of one run's --save-freq models (rl_model_<step>_steps.zip)")
    parser.add_argument("--algo", choices=sorted(ALL_CLASSES), help="with --models: the run's algorithm")
    parser.add_argument("--monitor", help="a run's log folder: its training episodes per --window steps")
    parser.add_argument("--window", type=int, default=50_000, help="with --monitor: training steps per row")
    args = parser.parse_args()
    if args.models is not None and args.algo is None:
        parser.error("--models needs --algo")
    if args.window < 1:
        parser.error(f"--window must be >= 1, got {args.window}")
    if args.models is not None:
        rows = model_rows(args.models, args.algo)
        if not rows:
            parser.error(f"no model matches {args.models}")
        print(markdown(pd.DataFrame(rows).set_index("step")))
    if args.monitor is not None:
        print(markdown(monitor_rows(args.monitor, args.window)))
    if args.models is not None or args.monitor is not None:
        return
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
