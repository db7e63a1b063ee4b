"""
Time of one gradient step (``train(1, batch)``) of off-policy variants, interleaved finely: a lever's own cost.

Usage (from a temporary directory; ``<repository>`` is the checkout)::

    python <repository>/benchmarks/train_step.py --algos sac lsac-foreach lsac ssac-foreach ssac --steps 50 --rounds 20

The variants are ``throughput.py``'s (``ALGOS``). Each model first learns ``--learning-starts`` random steps and 100
training steps, then the variants take turns, ``--rounds`` times, timing ``--steps`` gradient steps each (no
environment step in between, so that only the update is timed). Short turns spread a shared CPU's slow spells over
all variants; the median over the rounds of each variant's time over the first variant's is printed.
"""

from __future__ import annotations

import argparse
import statistics
import time

import torch as th
from throughput import ALGOS, make_env  # this folder's off-policy benchmark


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--env-id", default="HalfCheetahSafe-v0")
    default = ["sac", "lsac-foreach", "lsac", "ssac-foreach", "ssac"]
    parser.add_argument("--algos", nargs="+", default=default, choices=sorted(ALGOS))
    parser.add_argument("--steps", type=int, default=50, help="gradient steps per turn")
    parser.add_argument("--rounds", type=int, default=20)
    parser.add_argument("--learning-starts", type=int, default=1000)
    parser.add_argument("--velocity-limit", type=float, default=0.5, help="so that LSAC's edge buffer fills")
    parser.add_argument("--seed", type=int, default=0)
    args = parser.parse_args()
    th.set_num_threads(1)

    models = {}
    for name in args.algos:
        algo, extra = ALGOS[name]
        env = make_env(args.env_id, args.velocity_limit)
        model = algo("MlpPolicy", env, learning_starts=args.learning_starts, batch_size=256, seed=args.seed, **extra)
        model.learn(args.learning_starts + 100)
        models[name] = model
    times: dict[str, list[float]] = {name: [] for name in args.algos}
    for _ in range(args.rounds):
        for name, model in models.items():
            start = time.perf_counter()
            for _ in range(args.steps):
                model.train(gradient_steps=1, batch_size=256)
            times[name].append((time.perf_counter() - start) / args.steps * 1e3)
    first = args.algos[0]
    print(f"{args.env_id}: {args.rounds} rounds x {args.steps} gradient steps, 1 torch thread")
    for name in args.algos:
        ratios = [value / reference for value, reference in zip(times[name], times[first], strict=True)]
        print(
            f"  {name:14s} {statistics.median(times[name]):6.2f} ms per step   /{first} = {statistics.median(ratios):.3f} "
            f"[{min(ratios):.3f}, {max(ratios):.3f}]"
        )


if __name__ == "__main__":
    main()
