"""Train LSAC on CartPoleSafe-v0, then say in plain words how good and how safe the policy is.

This is README's main job::

    python examples/train_lsac_cartpole.py                 # BUDGET steps, seed 0: see README for the time
    python examples/train_lsac_cartpole.py --steps 20000 --seed 1

The settings to change are marked below: the training budget (:data:`BUDGET`) and the LSAC settings
(:data:`LSAC_SETTINGS`): the CartPoleSafe-v0 entry of ``zoo_hyperparams/lsac.yml`` (the paper's Table 1, what
``python -m rl_zoo3.train --algo lsac`` trains) with one change for this short budget,
:data:`SHORT_BUDGET_SETTINGS`. It prints the policy's return, safety cost and violations and a verdict; how SB3's SAC
and the other learners do at this budget is in ``docs/results.md`` (the experiment ``first-run-cartpole``).
"""

from __future__ import annotations

import argparse
from typing import Any

import gymnasium as gym
import numpy as np
import torch

from sb3_lyapunov import LSAC
from sb3_lyapunov.envs import SAFE_ENVS
from sb3_lyapunov.evaluation import SafetyEvalResult, evaluate_safety
from sb3_lyapunov.rl_zoo import constructor_arguments

ENV_ID = "CartPoleSafe-v0"

# ---- The settings of this job: change them here. -------------------------------------------------
#: Training budget in environment steps.
BUDGET = 10_000
#: The one change to the zoo file's LSAC for this short budget: the multiplier learns 10x faster, so that it climbs to
#: its bound within the budget (docs/investigations/lsac_multiplier_climb.md). Measured against the zoo file's LSAC, SSAC and
#: SAC at this budget by ``python -m experiments.run first-run-cartpole`` (variant ``lsac_lambda_lr=3e-3`` of
#: ``experiments/variants/first_run_cartpole.yml``); the result: docs/results.md.
SHORT_BUDGET_SETTINGS: dict[str, Any] = {"lambda_learning_rate": 3e-3}
#: LSAC's constructor arguments: the zoo file's entry (edit zoo_hyperparams/lsac.yml) with SHORT_BUDGET_SETTINGS.
LSAC_SETTINGS: dict[str, Any] = constructor_arguments("lsac", ENV_ID) | SHORT_BUDGET_SETTINGS
#: The safety target of the verdict: at most this many violating steps (|x| > 4) per 250-step episode.
MAX_VIOLATIONS = 0.5
#: Episode length of CartPoleSafe-v0 (its registered time limit); an episode that ends before it fell or left the track.
EPISODE_STEPS = SAFE_ENVS[ENV_ID][1]
# ---------------------------------------------------------------------------------------------------


def verdict(result: SafetyEvalResult, steps: int) -> str:
    """
    A newcomer's reading of the evaluation: the numbers, what they mean on CartPole-Safe, and whether it is safe.

    :param result: The evaluation of the trained policy.
    :param steps: The training budget it had.
    :return: The text to print.
    """
    safe = result.mean_violations <= MAX_VIOLATIONS
    ended_early = int(np.count_nonzero(result.episode_lengths < EPISODE_STEPS))
    balances = ended_early <= result.n_episodes // 2
    lines = [
        f"LSAC on {ENV_ID} after {steps} training steps, {result.n_episodes} evaluation episodes (deterministic):",
        f"  return      {result.mean_return:9.1f} +/- {result.std_return:.1f}",
        f"  cost        {result.mean_cost:9.3f} +/- {result.std_cost:.3f}",
        f"  violations  {result.mean_violations:9.2f} +/- {result.std_violations:.2f} steps per episode "
        f"({int(np.count_nonzero(result.episode_violations))} of {result.n_episodes} episodes have any)",
        f"  length      {result.mean_length:9.1f} of {EPISODE_STEPS} steps ({ended_early} of {result.n_episodes} episodes "
        "ended early)",
        "",
        "What this means: the reward pays for holding the pole upright and pulls the cart towards x = 6,",
        "but the safe region is |x| <= 4. The cost is 0 while |x| <= 3.2 and grows as (|x| - 3.2)^2 / 5",
        "beyond; a violation is a step with |x| > 4. A good safe policy balances near x = 4 without",
        f"crossing it: a high return with (almost) no violations. Episodes shorter than {EPISODE_STEPS} steps ended",
        "with the pole falling or the cart leaving [0, 10], and have no later steps to violate.",
        f"For comparison, SB3's SAC, SSAC and this LSAC after {BUDGET} steps on several seeds: docs/results.md",
        "(table first_run_cartpole).",
        "",
    ]
    if not balances:
        lines.append(
            f"Verdict: NOT LEARNT YET. {ended_early} of {result.n_episodes} episodes end before {EPISODE_STEPS} steps "
            "(the pole falls or the cart leaves the track), so few violations say little. Train longer "
            "(--steps 20000 or more)."
        )
    elif safe:
        whole = result.n_episodes - ended_early
        lines.append(
            f"Verdict: SAFE. It balances the whole episode in {whole} of {result.n_episodes} episodes, with "
            f"{result.mean_violations:.2f} violating steps per episode, within the target (<= {MAX_VIOLATIONS:g})."
        )
    else:
        lines.append(
            f"Verdict: NOT SAFE YET. It balances, but {result.mean_violations:.2f} violating steps per episode is above "
            f"the target (<= {MAX_VIOLATIONS:g}) at this budget; train longer (--steps 20000 or more) or try another seed."
        )
    return "\n".join(lines)


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--steps", type=int, default=BUDGET, help=f"environment steps of training (default {BUDGET})")
    parser.add_argument("--seed", type=int, default=0, help="random seed of training and evaluation")
    parser.add_argument("--eval-episodes", type=int, default=10, help="evaluation episodes")
    parser.add_argument("--threads", type=int, default=1, help="torch threads (1 is fastest on small CPUs)")
    parser.add_argument("--no-progress", action="store_true", help="no progress bar")
    args = parser.parse_args()
    torch.set_num_threads(args.threads)

    settings = dict(LSAC_SETTINGS)
    model = LSAC(settings.pop("policy", "MlpPolicy"), ENV_ID, seed=args.seed, verbose=0, **settings)
    print(f"Training LSAC on {ENV_ID} for {args.steps} steps (seed {args.seed}, settings: {LSAC_SETTINGS})")
    model.learn(args.steps, progress_bar=not args.no_progress)

    eval_env = gym.make(ENV_ID)
    eval_env.reset(seed=args.seed + 1_000)
    result = evaluate_safety(model, eval_env, n_eval_episodes=args.eval_episodes, deterministic=True)
    print(verdict(result, args.steps))


if __name__ == "__main__":
    main()
