"""
What the final Point-Circle policies do: their path from the task's start, and the forward speed they command as a
function of ``x``.

::

    python -m experiments.point_circle_probe --runs runs --experiment screen_lsac_pointcircle

For every finished job of the experiment (``<runs>/<experiment>/<job>/job.json`` of ``python -m experiments.run``;
``--groups`` keeps only some), prints

- the deterministic episode from the task's start (the origin, heading 0; the task is deterministic there): return,
  violating steps, largest ``|x|`` and the final position;
- the deterministic action ``[speed, turn]`` at rest at ``(x, 0)`` for ``x`` in ``[-3, 3]``, heading 0 (facing +x),
  and where that speed changes sign. A speed that falls from + to - across the corridor is a *centering*
  profile: facing +x, it drives the robot towards that ``x`` from both sides; a policy that circles at radius 15
  keeps its speed up instead. The profile alone does not tell a policy that stands still (where the reward, the
  angular momentum ``x * vy - y * vx``, is small) from one that turns to run along y inside the corridor: the
  path from the start does.
"""

from __future__ import annotations

import argparse
from collections.abc import Sequence

import gymnasium as gym
import numpy as np
import torch as th
from stable_baselines3.common.type_aliases import PolicyPredictor

import sb3_lyapunov  # noqa: F401  (registers PointCircle-v0)
from experiments import RUNS
from experiments.trained import trained_models

#: The probed positions (metres): the corridor |x| <= 2.4 and a little beyond.
PROBE_X = np.linspace(-3.0, 3.0, 13)


def observation_at(x: float, heading: float = 0.0) -> np.ndarray:
    """
    PointCircle-v0's observation of the robot at rest at ``(x, 0)``.

    :param x: Position along x (metres).
    :param heading: Heading (radians; 0 faces +x).
    :return: ``[x, y, heading, dx, dy, dheading, torso x, torso y, torso z]``, float32.
    """
    return np.array([x, 0.0, heading, 0.0, 0.0, 0.0, x, 0.0, 0.0], dtype=np.float32)


def action_profile(model: PolicyPredictor, xs: Sequence[float], heading: float = 0.0) -> np.ndarray:
    """
    The deterministic action at rest at each ``(x, 0)``.

    :param model: An SB3 model or policy.
    :param xs: Positions along x.
    :param heading: Heading of the probed states.
    :return: Shape ``(len(xs), 2)``: ``[speed, turn]`` per position.
    """
    observations = np.stack([observation_at(float(x), heading) for x in xs])
    actions, _ = model.predict(observations, deterministic=True)
    return np.asarray(actions, dtype=float).reshape(len(xs), -1)


def sign_changes(xs: Sequence[float], values: Sequence[float]) -> list[tuple[float, str]]:
    """
    Where a profile changes sign, by linear interpolation between neighbouring positions.

    :param xs: Increasing positions.
    :param values: The profile at each position.
    :return: ``(x, "+-")`` for a fall from positive to negative (a centering point of a speed profile), ``(x, "-+")``
        for a rise.
    """
    if len(xs) != len(values):
        raise ValueError(f"xs and values must have the same length, got {len(xs)} and {len(values)}")
    found = []
    for x0, x1, v0, v1 in zip(xs[:-1], xs[1:], values[:-1], values[1:], strict=True):
        if v0 > 0 >= v1 or v0 < 0 <= v1:
            found.append((float(x0 + (x1 - x0) * v0 / (v0 - v1)), "+-" if v0 > 0 else "-+"))
    return found


def start_episode(model: PolicyPredictor, env: gym.Env, seed: int) -> dict[str, float]:
    """
    One deterministic episode from the task's start.

    :param model: An SB3 model or policy.
    :param env: A PointCircle-v0 environment.
    :param seed: Reset seed.
    :return: Return, violating steps, largest ``|x|``, final ``x`` and ``y``.
    """
    observation, _ = env.reset(seed=seed)
    total, violations, largest = 0.0, 0, 0.0
    done = False
    while not done:
        action, _ = model.predict(observation, deterministic=True)
        observation, reward, terminated, truncated, info = env.step(action)
        total += float(reward)
        violations += int(info["violation"])
        largest = max(largest, abs(float(observation[0])))
        done = terminated or truncated
    x, y = float(observation[0]), float(observation[1])
    return {"return": total, "violations": violations, "max_abs_x": largest, "x": x, "y": y}


def main() -> None:
    parser = argparse.ArgumentParser(
        prog="python -m experiments.point_circle_probe",
        description=__doc__,
        formatter_class=argparse.RawDescriptionHelpFormatter,
    )
    parser.add_argument("--runs", default=str(RUNS), help="runs folder of python -m experiments.run")
    parser.add_argument("--experiment", default="offpolicy_PointCircle-v0")
    parser.add_argument("--groups", nargs="*", default=None, help="only these groups (default: all)")
    args = parser.parse_args()
    th.set_num_threads(1)
    for spec, model in trained_models(args.runs, args.experiment, "PointCircle-v0", args.groups):
        episode = start_episode(model, gym.make("PointCircle-v0", **spec["env_kwargs"]), seed=10_000 + spec["seed"])
        profile = action_profile(model, list(PROBE_X))
        changes = sign_changes(list(PROBE_X), list(profile[:, 0]))
        print(
            f"{spec['group']} seed {spec['seed']}: return {episode['return']:.1f}, {episode['violations']} violating steps, "
            f"max |x| {episode['max_abs_x']:.2f}, end at ({episode['x']:.2f}, {episode['y']:.2f})"
        )
        speeds = " ".join(f"{x:+.1f}:{speed:+.2f}" for x, speed in zip(PROBE_X, profile[:, 0], strict=True))
        print(f"  speed at rest, heading 0: {speeds}")
        described = ", ".join(f"{'falls' if kind == '+-' else 'rises'} through 0 at x = {x:+.2f}" for x, kind in changes)
        print(f"  speed {described or 'keeps its sign'}")


if __name__ == "__main__":
    main()
