"""
Which non-negative output for LSAC's Lyapunov critic: ``"relu"`` (paper), ``"square"`` (authors' LAC), ``"softplus"``.

Usage (from the repository root; nothing is written besides the printout)::

    nice python -m experiments.lyapunov_output --transitions 5000 --steps 2000 --seeds 0 1 2

Collects ``--transitions`` CartPoleSafe-v0 transitions with random actions (most have cost 0, the edge
transitions a positive cost), then fits a fresh 256 x 256 Lyapunov critic of each output type to the
``"cost"`` candidate target ``L_target = c`` by least squares (Adam, lr 3e-4, batch 256, as LSAC does).
Printed per output type, mean over seeds: the final loss on all transitions and on the edge transitions
(``c > 0``), and the fraction of edge transitions on which the critic is dead: the derivative of its
output with respect to the last layer's pre-activation is below 1e-3 (exactly 0 for a ReLU below 0,
vanishing for a softplus far below 0), so that no update can correct the value there.
"""

from __future__ import annotations

import argparse

import gymnasium as gym
import numpy as np
import torch as th
from gymnasium import spaces
from stable_baselines3.common.torch_layers import FlattenExtractor

import sb3_lyapunov  # noqa: F401  (registers the environments)
from sb3_lyapunov.lsac.policies import LYAPUNOV_OUTPUTS, LyapunovCritic


def collect(n: int, seed: int) -> tuple[th.Tensor, th.Tensor, th.Tensor]:
    """
    :param n: Number of transitions.
    :param seed: Seed of the environment and of the actions.
    :return: Observations, actions scaled to [-1, 1], and costs ``(n, 1)``.
    """
    env = gym.make("CartPoleSafe-v0")
    assert isinstance(env.action_space, spaces.Box)
    env.action_space.seed(seed)
    obs, _ = env.reset(seed=seed)
    observations, actions, costs = [], [], []
    low, high = env.action_space.low, env.action_space.high
    for _ in range(n):
        action = env.action_space.sample()
        next_obs, _, terminated, truncated, info = env.step(action)
        observations.append(obs)
        actions.append(2.0 * (action - low) / (high - low) - 1.0)
        costs.append(info["cost"])
        obs = env.reset()[0] if terminated or truncated else next_obs
    as_tensor = lambda x: th.as_tensor(np.asarray(x, dtype=np.float32))  # noqa: E731
    return as_tensor(observations), as_tensor(actions), as_tensor(costs).reshape(-1, 1)


def fit(output: str, data: tuple[th.Tensor, th.Tensor, th.Tensor], steps: int, seed: int) -> tuple[float, float, float]:
    """
    :param output: Output type of the critic.
    :param data: Observations, actions and costs.
    :param steps: Gradient steps.
    :param seed: Seed of the initialisation and of the minibatches.
    :return: Final loss on all transitions, on edge transitions, and the dead fraction of edge transitions.
    """
    th.manual_seed(seed)
    rng = np.random.default_rng(seed)
    observations, actions, costs = data
    obs_space = spaces.Box(-np.inf, np.inf, shape=(observations.shape[1],), dtype=np.float32)
    act_space = spaces.Box(-1.0, 1.0, shape=(actions.shape[1],), dtype=np.float32)
    extractor = FlattenExtractor(obs_space)
    critic = LyapunovCritic(obs_space, act_space, [256, 256], extractor, extractor.features_dim, output=output)
    optimizer = th.optim.Adam(critic.parameters(), lr=3e-4)
    for _ in range(steps):
        idx = rng.integers(0, len(costs), size=256)
        loss = 0.5 * ((critic(observations[idx], actions[idx]) - costs[idx]) ** 2).mean()
        optimizer.zero_grad()
        loss.backward()
        optimizer.step()
    edge = (costs > 0).ravel()
    with th.no_grad():
        errors = 0.5 * (critic(observations, actions) - costs) ** 2
        pre = critic.head(critic.net(th.cat([observations, actions], dim=1)))
    # How much a change of the last layer's pre-activation can still move the output: |dL/dpre|.
    if output == "relu":
        sensitivity = (pre > 0).float().sum(dim=1)
    elif output == "square":
        sensitivity = 2.0 * pre.norm(dim=1)
    else:
        sensitivity = th.sigmoid(pre).sum(dim=1)
    dead = (sensitivity[edge] < 1e-3).float().mean().item()
    return errors.mean().item(), errors[edge].mean().item(), dead


def main() -> None:
    parser = argparse.ArgumentParser(
        prog="python -m experiments.lyapunov_output", description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter
    )
    parser.add_argument("--transitions", type=int, default=5000)
    parser.add_argument("--steps", type=int, default=2000)
    parser.add_argument("--seeds", type=int, nargs="+", default=[0, 1, 2])
    args = parser.parse_args()
    th.set_num_threads(1)
    data = collect(args.transitions, seed=0)
    edge_share = (data[2] > 0).float().mean().item()
    print(f"CartPoleSafe-v0, {args.transitions} random transitions ({edge_share:.1%} with cost > 0), {args.steps} steps")
    print(f"{'output':9s} | {'loss (all)':>10s} | {'loss (edge)':>11s} | {'dead on edge':>12s}")
    for output in LYAPUNOV_OUTPUTS:
        rows = np.array([fit(output, data, args.steps, seed) for seed in args.seeds])
        mean = rows.mean(axis=0)
        print(f"{output:9s} | {mean[0]:10.5f} | {mean[1]:11.5f} | {mean[2]:12.1%}", flush=True)


if __name__ == "__main__":
    main()
