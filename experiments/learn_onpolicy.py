"""LCPO vs CPO at a fixed budget: return, episode cost and violations per iteration, and the final figures.

Run it from the repository root (it writes only the CSV you ask for)::

    nice python -m experiments.learn_onpolicy --envs CartPoleSafe-v0 PointCircle-v0 --timesteps 50000 --seeds 0 \
        --csv /tmp/learn_onpolicy.csv

``--lyapunov-outputs`` instead compares the output transforms of LCPO's Lyapunov network (the measurement behind
the softplus default): it fits ``L`` to the cost candidate on one rollout of the initial policy and reports, on the
positive-cost states, the fraction where ``L`` is exactly 0 (a dead ReLU) and the squared error::

    nice python -m experiments.learn_onpolicy --lyapunov-outputs --envs CartPoleSafe-v0 PointCircle-v0 --seeds 0 1 2

Each row of the table is one iteration (one rollout of ``n_steps`` and the update that follows it): the mean
return, cost and violations of the episodes that ended during that rollout, and the dual case of the update.
"""

from __future__ import annotations

import argparse
import csv
import time
from collections.abc import Sequence
from typing import Any

import gymnasium as gym
import numpy as np
import torch as th
from stable_baselines3.common.callbacks import BaseCallback

import sb3_lyapunov  # noqa: F401  (registers the environments)
from sb3_lyapunov import CPO, LCPO
from sb3_lyapunov.common.cost import get_cost, get_violation

ALGOS = {"LCPO": LCPO, "CPO": CPO}


class IterationStats(BaseCallback):
    """
    Per-iteration mean return, cost and violations of the episodes that ended during each rollout.

    :param verbose: Verbosity level.
    """

    def __init__(self, verbose: int = 0) -> None:
        super().__init__(verbose)
        self.rows: list[dict[str, Any]] = []
        self._returns: list[float] = []
        self._costs: list[float] = []
        self._violations: list[int] = []
        self._cost_acc: np.ndarray | None = None
        self._viol_acc: np.ndarray | None = None

    def _on_rollout_start(self) -> None:
        n_envs = self.training_env.num_envs
        if self._cost_acc is None:
            self._cost_acc = np.zeros(n_envs)
            self._viol_acc = np.zeros(n_envs, dtype=np.int64)
        self._returns, self._costs, self._violations = [], [], []

    def _on_step(self) -> bool:
        assert self._cost_acc is not None and self._viol_acc is not None
        infos, dones = self.locals["infos"], self.locals["dones"]
        for idx, info in enumerate(infos):
            cost = get_cost(info)
            self._cost_acc[idx] += cost
            self._viol_acc[idx] += int(get_violation(info, cost))
            if dones[idx]:
                self._returns.append(float(info["episode"]["r"]))
                self._costs.append(float(self._cost_acc[idx]))
                self._violations.append(int(self._viol_acc[idx]))
                self._cost_acc[idx], self._viol_acc[idx] = 0.0, 0
        return True

    def _on_rollout_end(self) -> None:
        logs = self.model.logger.name_to_value
        self.rows.append(
            {
                "timesteps": self.num_timesteps,
                "episodes": len(self._returns),
                "return": float(np.mean(self._returns)) if self._returns else float("nan"),
                "cost": float(np.mean(self._costs)) if self._costs else float("nan"),
                "violations": float(np.mean(self._violations)) if self._violations else float("nan"),
                # the update before this rollout (none before the first)
                "dual_case": int(logs["train/dual_case"]) if "train/dual_case" in logs else -1,
            }
        )


def run(algo: str, env_id: str, seed: int, timesteps: int, n_steps: int, cost_limit: float) -> list[dict[str, Any]]:
    """
    Train one algorithm on one environment and seed.

    :param algo: ``"LCPO"`` or ``"CPO"``.
    :param env_id: Environment id.
    :param seed: Random seed.
    :param timesteps: Budget in environment steps.
    :param n_steps: Steps per iteration.
    :param cost_limit: CPO's ``d``.
    :return: One row per iteration.
    """
    kwargs: dict[str, Any] = {"n_steps": n_steps, "seed": seed, "device": "cpu"}
    if algo == "CPO":
        kwargs["cost_limit"] = cost_limit
    model = ALGOS[algo]("MlpPolicy", gym.make(env_id), **kwargs)
    stats = IterationStats()
    model.learn(timesteps, callback=stats)
    for it, row in enumerate(stats.rows, start=1):
        row.update(algo=algo, env=env_id, seed=seed, iteration=it)
    return stats.rows


def lyapunov_output_check(env_id: str, output: str, seed: int, n_steps: int = 2048) -> tuple[float, float]:
    """
    Fit LCPO's Lyapunov network (cost candidate, default epochs and learning rate) on one rollout of the initial policy.

    :param env_id: Environment id.
    :param output: Output transform of the Lyapunov network.
    :param seed: Random seed.
    :param n_steps: Rollout length.
    :return: ``(dead fraction, squared error)`` on the rollout's positive-cost states (NaN if there is none).
    """
    model = LCPO(
        "MlpPolicy",
        gym.make(env_id),
        constraint_form="paper",  # the form whose Lyapunov network is fitted to the cost itself
        n_steps=n_steps,
        seed=seed,
        device="cpu",
        policy_kwargs={"safety_output": output},
    )
    _, callback = model._setup_learn(n_steps)
    callback.init_callback(model)
    model.collect_rollouts(model.env, callback, model.rollout_buffer, n_steps)  # type: ignore[arg-type]
    samples = next(model.rollout_buffer.get(batch_size=None))
    model._fit_critics(samples, model.policy.actor_parameters())
    with th.no_grad():
        values = model.policy.predict_safety_critic(samples.observations)
    positive = samples.costs > 0
    if not bool(positive.any()):
        return float("nan"), float("nan")
    dead = float((values[positive] == 0).float().mean())
    return dead, float(((values - samples.costs)[positive] ** 2).mean())


def _final(rows: Sequence[dict[str, Any]], last: int) -> tuple[float, float, float]:
    tail = [r for r in rows if r["episodes"] > 0][-last:]
    return tuple(float(np.mean([r[k] for r in tail])) for k in ("return", "cost", "violations"))  # type: ignore[return-value]


def main(argv: Sequence[str] | None = None) -> None:
    parser = argparse.ArgumentParser(
        prog="python -m experiments.learn_onpolicy", description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter
    )
    parser.add_argument("--envs", nargs="+", default=["CartPoleSafe-v0", "PointCircle-v0"])
    parser.add_argument("--algos", nargs="+", default=list(ALGOS), choices=list(ALGOS))
    parser.add_argument("--seeds", nargs="+", type=int, default=[0])
    parser.add_argument("--timesteps", type=int, default=50_000)
    parser.add_argument("--n-steps", type=int, default=2_000)
    parser.add_argument("--cost-limit", type=float, default=10.0, help="CPO's bound d on the episode cost")
    parser.add_argument("--last", type=int, default=3, help="iterations averaged in the final figures")
    parser.add_argument("--csv", type=str, default=None, help="write every iteration's row to this CSV file")
    parser.add_argument("--lyapunov-outputs", action="store_true", help="compare the Lyapunov network's output transforms")
    args = parser.parse_args(argv)
    th.set_num_threads(1)

    if args.lyapunov_outputs:
        print(f"{'env':<18} {'output':<9} {'dead on c>0':>11} {'MSE on c>0':>11}  (mean over seeds {args.seeds})")
        for env_id in args.envs:
            for output in ("relu", "softplus", "square"):
                dead, mse = np.nanmean([lyapunov_output_check(env_id, output, seed) for seed in args.seeds], axis=0)
                print(f"{env_id:<18} {output:<9} {dead:>11.2%} {mse:>11.4f}")
        return

    all_rows: list[dict[str, Any]] = []
    finals = []
    for env_id in args.envs:
        for algo in args.algos:
            for seed in args.seeds:
                start = time.perf_counter()
                rows = run(algo, env_id, seed, args.timesteps, args.n_steps, args.cost_limit)
                elapsed = time.perf_counter() - start
                all_rows += rows
                print(f"\n{algo} on {env_id}, seed {seed} ({elapsed:.0f} s)")
                print(f"{'iter':>4} {'steps':>7} {'eps':>4} {'return':>10} {'cost':>9} {'viol':>7} {'case':>4}")
                for r in rows:
                    print(
                        f"{r['iteration']:>4} {r['timesteps']:>7} {r['episodes']:>4} {r['return']:>10.2f} {r['cost']:>9.3f} "
                        f"{r['violations']:>7.2f} {r['dual_case']:>4}"
                    )
                finals.append((env_id, algo, seed, *_final(rows, args.last)))

    print(f"\nFinal figures (mean of the last {args.last} iterations with finished episodes)")
    print(f"{'env':<18} {'algo':<5} {'seed':>4} {'return':>10} {'cost':>9} {'violations':>10}")
    for env_id, algo, seed, ret, cost, viol in finals:
        print(f"{env_id:<18} {algo:<5} {seed:>4} {ret:>10.2f} {cost:>9.3f} {viol:>10.2f}")
    if args.csv:
        fields = ["env", "algo", "seed", "iteration", "timesteps", "episodes", "return", "cost", "violations", "dual_case"]
        with open(args.csv, "w", newline="") as handle:
            writer = csv.DictWriter(handle, fieldnames=fields)
            writer.writeheader()
            writer.writerows(all_rows)


if __name__ == "__main__":
    main()
