"""
Off-policy throughput: environment steps per second of LSAC and SSAC against SB3's SAC, in the same run.

Usage (from a temporary directory: MuJoCo envs are constructed here; ``<repository>`` is the checkout)::

    nice python <repository>/benchmarks/throughput.py          # HalfCheetahSafe-v0 and CartPoleSafe-v0
    python <repository>/benchmarks/throughput.py --steps 1500 --rounds 3 --env-ids HalfCheetahSafe-v0

Every algorithm does one gradient step per environment step (``train_freq=1``, ``gradient_steps=1``) with
the paper's networks (256 x 256, batch 256; LSAC's edge minibatch also 256), on one torch thread.
Each model first collects ``--learning-starts`` random steps and trains ``--warmup`` steps (untimed), then
the algorithms take turns, ``--rounds`` times, timing ``--steps`` training steps each; the median of its
rounds is an algorithm's figure, and the ratios to SAC are printed. Taking turns spreads the noise of a
shared CPU over all algorithms. On HalfCheetahSafe-v0 the cost threshold is lowered (``velocity_limit``,
default 0.5) so that random exploration reaches the edge set and LSAC runs its full update (its edge
buffer size is printed; with an empty edge buffer LSAC would step as plain SAC).
"""

from __future__ import annotations

import argparse
import statistics
import time
from collections.abc import Iterator
from contextlib import contextmanager
from typing import Any

import gymnasium as gym
import torch as th
from stable_baselines3 import SAC
from stable_baselines3.common.base_class import BaseAlgorithm
from stable_baselines3.common.off_policy_algorithm import OffPolicyAlgorithm

from sb3_lyapunov import LSAC, SSAC
from sb3_lyapunov.common.logging import CostLoggerCallback

#: name -> (algorithm, extra constructor keywords). ``sac-fusedadam``: SAC with ``torch.optim.Adam(fused=True)``, the
#: package's default Adam; ``-foreach``: the package's algorithms with the ``foreach`` Adam (the default before issue
#: #29); ``lsac-square``: the 256-wide sum-of-squares Lyapunov output instead of the one-unit softplus; ``-call``: the
#: finite check of a GPU (the state copied per ``train()`` call, one host read) instead of a CPU's check of each step.
#: A name ending in ``-bf16`` runs the same algorithm under ``torch.set_float32_matmul_precision("medium")`` (see ``BF16``).
ALGOS: dict[str, tuple[type[OffPolicyAlgorithm], dict[str, Any]]] = {
    "sac": (SAC, {}),
    "sac-fusedadam": (SAC, {"policy_kwargs": {"optimizer_kwargs": {"fused": True}}}),
    "lsac": (LSAC, {}),
    "lsac-foreach": (LSAC, {"policy_kwargs": {"optimizer_kwargs": {"foreach": True}}}),
    "lsac-square": (LSAC, {"lyapunov_output": "square"}),
    "ssac": (SSAC, {}),
    "ssac-foreach": (SSAC, {"policy_kwargs": {"optimizer_kwargs": {"foreach": True}}}),
    "lsac-call": (LSAC, {"finite_check": "call"}),
    "ssac-call": (SSAC, {"finite_check": "call"}),
}
#: Suffix of the variants timed with float32 matmuls computed in bfloat16 (``"medium"`` precision: oneDNN's AMX/AVX512-BF16
#: kernels on CPUs that have them, bf16 or TF32 on CUDA), accumulating in float32. Not the same arithmetic as float32.
BF16 = "-bf16"
ALGOS.update({f"{name}{BF16}": spec for name, spec in list(ALGOS.items())})


@contextmanager
def matmul_precision(name: str) -> Iterator[None]:
    """
    Within the block, float32 matmuls run at the precision a benchmark variant's name asks for.

    :param name: A variant's name (``"medium"`` precision when it ends in ``-bf16``, else ``"highest"``).
    """
    previous = th.get_float32_matmul_precision()
    th.set_float32_matmul_precision("medium" if name.endswith(BF16) else "highest")
    try:
        yield
    finally:
        th.set_float32_matmul_precision(previous)


def make_env(env_id: str, velocity_limit: float) -> gym.Env:
    """
    :param env_id: Environment id.
    :param velocity_limit: Cost threshold of the MuJoCo velocity tasks.
    :return: The environment.
    """
    if env_id in ("HalfCheetahSafe-v0", "AntSafe-v0"):
        return gym.make(env_id, velocity_limit=velocity_limit)
    return gym.make(env_id)


def timed_learn(model: BaseAlgorithm, steps: int, name: str) -> float:
    """
    :param model: A model that has already started learning.
    :param steps: Environment steps to time.
    :param name: The algorithm's name (SB3's SAC gets the cost logger, as ours log costs themselves).
    :return: Environment steps per second.
    """
    callback = CostLoggerCallback() if name.startswith("sac") else None
    with matmul_precision(name):
        start = time.perf_counter()
        model.learn(steps, reset_num_timesteps=False, callback=callback)
        return steps / (time.perf_counter() - start)


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--env-ids", nargs="+", default=["HalfCheetahSafe-v0", "CartPoleSafe-v0"])
    parser.add_argument("--algos", nargs="+", default=["sac", "lsac", "ssac"], choices=sorted(ALGOS))
    parser.add_argument("--steps", type=int, default=500, help="timed steps per round")
    parser.add_argument("--rounds", type=int, default=3)
    parser.add_argument("--learning-starts", type=int, default=1000)
    parser.add_argument("--warmup", type=int, default=100, help="untimed training steps before timing")
    parser.add_argument("--velocity-limit", type=float, default=0.5)
    parser.add_argument("--seed", type=int, default=0)
    parser.add_argument("--device", default="cpu", help="torch device of every model (cpu, cuda)")
    args = parser.parse_args()
    th.set_num_threads(1)

    for env_id in args.env_ids:
        models: dict[str, OffPolicyAlgorithm] = {}
        for name in args.algos:
            algo, extra = ALGOS[name]
            model = algo(
                "MlpPolicy",
                make_env(env_id, args.velocity_limit),
                learning_starts=args.learning_starts,
                batch_size=256,
                train_freq=1,
                gradient_steps=1,
                seed=args.seed,
                verbose=0,
                device=args.device,
                **extra,
            )
            callback = CostLoggerCallback() if name.startswith("sac") else None
            with matmul_precision(name):
                model.learn(args.learning_starts + args.warmup, callback=callback)
            models[name] = model
        speeds: dict[str, list[float]] = {name: [] for name in args.algos}
        for _ in range(args.rounds):
            for name, model in models.items():
                speeds[name].append(timed_learn(model, args.steps, name))
        medians = {name: statistics.median(values) for name, values in speeds.items()}
        print(f"{env_id}: {args.rounds} rounds x {args.steps} steps, 1 gradient step per env step, 1 torch thread")
        for name in args.algos:
            rounds = ", ".join(f"{value:.1f}" for value in speeds[name])
            note = ""
            model = models[name]
            if isinstance(model, LSAC):
                note = f"  (edge buffer {model.replay_buffer.edge_size} transitions)"
            print(f"  {name:14s} {medians[name]:7.1f} steps/s  [rounds: {rounds}]{note}")
        if "sac" in medians:
            print("  ratio to sac in the same round: median [min, max]")
            for name in args.algos:
                if name != "sac":
                    per_round = [value / ref for value, ref in zip(speeds[name], speeds["sac"], strict=True)]
                    print(
                        f"    {name}/sac = {statistics.median(per_round):.3f} [{min(per_round):.3f}, {max(per_round):.3f}]"
                        f"  (ratio of medians {medians[name] / medians['sac']:.3f})",
                        flush=True,
                    )


if __name__ == "__main__":
    main()
