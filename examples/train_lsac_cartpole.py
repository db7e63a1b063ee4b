"""Train LSAC on CartPoleSafe-v0 and print the evaluation return, safety cost and violations.

This is README's main job::

    python examples/train_lsac_cartpole.py                 # 20k steps, seed 0: about 5-10 minutes on one CPU core
    python examples/train_lsac_cartpole.py --steps 50000 --seed 1

The hyperparameters are the paper's (Table 1, CartPole-Safe column): Lyapunov candidate "value",
alpha3 = 1, target entropy -1, actor lr 1e-4, critic and Lyapunov lr 3e-4, batch 256.
"""

from __future__ import annotations

import argparse

import gymnasium as gym
import torch

from sb3_lyapunov import LSAC
from sb3_lyapunov.evaluation import evaluate_safety


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--steps", type=int, default=20_000, help="environment steps of training")
    parser.add_argument("--seed", type=int, default=0, help="random seed of training and evaluation")
    parser.add_argument("--eval-episodes", type=int, default=10, help="evaluation episodes")
    parser.add_argument("--threads", type=int, default=1, help="torch threads (1 is fastest on small CPUs)")
    args = parser.parse_args()
    torch.set_num_threads(args.threads)

    model = LSAC(
        "MlpPolicy",
        "CartPoleSafe-v0",
        lyapunov_candidate="value",
        alpha3=1.0,
        target_entropy=-1.0,
        learning_starts=1_000,
        seed=args.seed,
        verbose=0,
    )
    model.learn(args.steps, progress_bar=False)

    eval_env = gym.make("CartPoleSafe-v0")
    eval_env.reset(seed=args.seed + 1_000)
    result = evaluate_safety(model, eval_env, n_eval_episodes=args.eval_episodes, deterministic=True, warn=False)
    print(f"LSAC on CartPoleSafe-v0, {args.steps} steps, seed {args.seed}, {result.n_episodes} evaluation episodes:")
    print(f"  return      {result.mean_return:9.2f} +/- {result.std_return:.2f}")
    print(f"  cost        {result.mean_cost:9.3f} +/- {result.std_cost:.3f}")
    print(f"  violations  {result.mean_violations:9.2f} +/- {result.std_violations:.2f}")
    print(f"  length      {result.mean_length:9.1f} / 250")


if __name__ == "__main__":
    main()
