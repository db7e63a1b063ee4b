"""Train briefly, evaluate safety, certify UUB, measure recovery and plot, on CartPoleSafe-v0.

.. code-block:: bash

    python examples/train_evaluate_certify.py                    # 3k steps: one to two minutes on one CPU core
    python examples/train_evaluate_certify.py --steps 20000 --out /tmp/lsac_demo

Everything is written under ``--out`` (default: a new temporary folder), in RL Zoo's layout so that
the plot command reads it::

    <out>/lsac/CartPoleSafe-v0_1/0.monitor.csv      CostMonitor: r, l, t, ep_cost, ep_violations
    <out>/lsac/CartPoleSafe-v0_1/evaluations.npz    SafetyEvalCallback: results, costs, violations
    <out>/lsac/CartPoleSafe-v0_1/best_safe_model.zip
    <out>/recovery/lsac/seed<k>.csv                 evaluate_recovery
    <out>/learning_curves.png, <out>/recovery.png

A short budget gives a poorly trained policy: the point is the workflow, not the numbers.
"""

from __future__ import annotations

import argparse
import os
import tempfile

import gymnasium as gym
import torch
from stable_baselines3.common.vec_env import DummyVecEnv

from sb3_lyapunov import LSAC, plot
from sb3_lyapunov.evaluation import CostMonitor, SafetyEvalCallback, certify_uub, evaluate_recovery, evaluate_safety

ENV_ID = "CartPoleSafe-v0"
ALGO = "lsac"


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--steps", type=int, default=3_000, help="training budget in environment steps")
    parser.add_argument("--seed", type=int, default=1)
    parser.add_argument("--out", default=None, help="output folder (default: a new temporary folder)")
    parser.add_argument("--episodes", type=int, default=10, help="episodes of evaluation and certificate")
    args = parser.parse_args()
    torch.set_num_threads(1)
    out = args.out or tempfile.mkdtemp(prefix="sb3_lyapunov_demo_")
    run_dir = os.path.join(out, ALGO, f"{ENV_ID}_{args.seed}")
    os.makedirs(run_dir, exist_ok=True)

    # 1. Train, with the episode cost in the monitor file and a safety-aware evaluation callback.
    train_env = DummyVecEnv([lambda: CostMonitor(gym.make(ENV_ID), os.path.join(run_dir, "0"))])
    eval_callback = SafetyEvalCallback(
        CostMonitor(gym.make(ENV_ID)),
        n_eval_episodes=5,
        eval_freq=max(args.steps // 5, 1),
        log_path=run_dir,
        best_model_save_path=run_dir,
        cost_limit=0.5,
        verbose=0,
    )
    model = LSAC(
        "MlpPolicy",
        train_env,
        learning_starts=min(1_000, args.steps // 2),
        seed=args.seed,
        verbose=0,
        lyapunov_candidate="value",
        alpha3=1.0,
    )
    model.learn(args.steps, callback=eval_callback)

    # 2. Evaluate return and safety.
    eval_env = CostMonitor(gym.make(ENV_ID))
    eval_env.reset(seed=args.seed + 1_000)
    print(f"{ALGO.upper()} on {ENV_ID} after {args.steps} steps:", evaluate_safety(model, eval_env, args.episodes))

    # 3. Certify Theorem 1 with the model's own Lyapunov function.
    certificate = certify_uub(model, eval_env, args.episodes, eta=0.0, alpha3=1.0, seed=0)
    print(certificate)

    # 4. Recovery rate after one-step impulses (the paper's protocol), saved for the plot.
    recovery = evaluate_recovery(model, ENV_ID, [-100.0, -50.0, 50.0, 100.0], n_episodes=args.episodes, seed=args.seed)
    print(recovery)
    recovery_csv = os.path.join(out, "recovery", ALGO, f"seed{args.seed}.csv")
    recovery.save_csv(recovery_csv)

    # 5. Figures.
    plot.main(["learning", "-f", out, "-e", ENV_ID, "--source", "eval", "-o", os.path.join(out, "learning_curves.png")])
    plot.main(["recovery", recovery_csv, "-o", os.path.join(out, "recovery.png")])
    print(f"outputs in {out}")


if __name__ == "__main__":
    main()
