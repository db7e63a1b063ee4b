"""Time per update of LCPO and CPO against sb3-contrib's TRPO at the same batch and policy size, in one run.

Each algorithm collects one rollout of ``--batch`` steps with its initial policy; then ``train()`` (one update:
critic epochs, gradients, conjugate gradient, line search) is timed ``--repeats`` times on that rollout, after
``--warmup`` untimed updates, the algorithms taking turns. TRPO gets the same actor (64, 32) tanh and value
(256, 128) network, critic epochs, minibatch size, conjugate-gradient and line-search settings.
``--policy-step-only`` sets ``n_critic_updates=0`` to time the trust-region step alone (LCPO and CPO also fit
a second critic, TRPO does not). ``--foreach`` adds LCPO and CPO with the ``foreach`` Adam (the default is fused).
``--bf16`` adds a ``-bf16`` variant of each, timed with float32 matmuls computed
in bfloat16 (``torch.set_float32_matmul_precision("medium")``).

::

    nice python <repository>/benchmarks/throughput_onpolicy.py --env CartPoleSafe-v0 --batch 2048 --repeats 10
"""

from __future__ import annotations

import argparse
import statistics
import time
from collections.abc import Sequence
from typing import Any

import gymnasium as gym
import torch as th
from sb3_contrib import TRPO
from stable_baselines3.common.on_policy_algorithm import OnPolicyAlgorithm
from throughput import BF16, matmul_precision  # this folder's off-policy benchmark
from torch import nn

import sb3_lyapunov  # noqa: F401  (registers the environments)
from sb3_lyapunov import CPO, LCPO


def _prepare(model: OnPolicyAlgorithm, batch: int, warmup: int) -> None:
    _, callback = model._setup_learn(batch)
    callback.init_callback(model)
    assert model.env is not None
    model.collect_rollouts(model.env, callback, model.rollout_buffer, n_rollout_steps=model.n_steps)
    for _ in range(warmup):
        model.train()


def _time_update(model: OnPolicyAlgorithm) -> float:
    start = time.perf_counter()
    model.train()
    return time.perf_counter() - start


def main(argv: Sequence[str] | None = None) -> None:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--env", default="CartPoleSafe-v0")
    parser.add_argument("--batch", type=int, default=2048, help="steps per update (one environment)")
    parser.add_argument("--repeats", type=int, default=10)
    parser.add_argument("--warmup", type=int, default=2)
    parser.add_argument("--batch-size", type=int, default=256, help="critic minibatch size")
    parser.add_argument("--n-critic-updates", type=int, default=10)
    parser.add_argument("--policy-step-only", action="store_true", help="n_critic_updates=0: time the trust-region step")
    parser.add_argument("--bf16", action="store_true", help="also time every algorithm with bf16 matmuls ('-bf16')")
    parser.add_argument("--foreach", action="store_true", help="also time LCPO and CPO with the foreach Adam ('-foreach')")
    parser.add_argument("--seed", type=int, default=0)
    args = parser.parse_args(argv)
    th.set_num_threads(1)
    n_critic = 0 if args.policy_step_only else args.n_critic_updates

    common: dict[str, Any] = {
        "n_steps": args.batch,
        "batch_size": args.batch_size,
        "n_critic_updates": n_critic,
        "target_kl": 0.01,
        "cg_max_steps": 15,
        "cg_damping": 0.1,
        "line_search_shrinking_factor": 0.8,
        "line_search_max_iter": 10,
        "seed": args.seed,
        "device": "cpu",
        "learning_rate": 1e-4,
    }
    trpo_policy = {"net_arch": {"pi": [64, 32], "vf": [256, 128]}, "activation_fn": nn.Tanh}
    models: dict[str, OnPolicyAlgorithm] = {}
    for suffix in ("", BF16) if args.bf16 else ("",):
        models[f"TRPO{suffix}"] = TRPO("MlpPolicy", gym.make(args.env), policy_kwargs=trpo_policy, **common)
        models[f"LCPO{suffix}"] = LCPO("MlpPolicy", gym.make(args.env), **common)
        models[f"CPO{suffix}"] = CPO("MlpPolicy", gym.make(args.env), **common)
    if args.foreach:  # the Adam of the package before issue #29 (its default is fused)
        foreach = {"optimizer_kwargs": {"eps": 1e-5, "foreach": True}}
        models["LCPO-foreach"] = LCPO("MlpPolicy", gym.make(args.env), policy_kwargs=foreach, **common)
        models["CPO-foreach"] = CPO("MlpPolicy", gym.make(args.env), policy_kwargs=foreach, **common)
    for name, model in models.items():
        with matmul_precision(name):
            _prepare(model, args.batch, args.warmup)
    results: dict[str, list[float]] = {name: [] for name in models}
    for _ in range(args.repeats):  # interleaved, so that a change of machine load affects all alike
        for name, model in models.items():
            with matmul_precision(name):
                results[name].append(_time_update(model))
    base = statistics.median(results["TRPO"])
    what = "trust-region step only (n_critic_updates=0)" if args.policy_step_only else f"{n_critic} critic epochs"
    print(f"{args.env}, batch {args.batch}, {what}, median of {args.repeats} updates")
    print(f"{'algo':<10} {'median s':>9} {'min s':>8} {'ratio':>6}")
    for name, times in results.items():
        print(f"{name:<10} {statistics.median(times):>9.4f} {min(times):>8.4f} {statistics.median(times) / base:>6.2f}")
    lcpo_logs = models["LCPO"].logger.name_to_value
    print(f"LCPO's last update: dual case {lcpo_logs.get('train/dual_case')}, edge set {lcpo_logs.get('train/edge_set_size')}")


if __name__ == "__main__":
    main()
