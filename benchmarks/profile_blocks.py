"""Where a gradient step of SAC, LSAC and SSAC spends its time, block by block, on the same machine in the same run.

Each algorithm's real ``train(1, batch_size)`` runs with timers wrapped around the calls every off-policy update
makes (replay sampling, each network's forward pass, ``backward``, each optimizer's ``zero_grad`` and ``step``, the
Polyak update, the finite checks, the logging); a block's figure is its self time (nested timers subtracted), and
"other" is what is left of the step (loss arithmetic and Python). The algorithms take turns, ``--rounds`` times, and
the median of the rounds is printed, in milliseconds per gradient step, beside the operators' matmul time from
``torch.profiler`` (the arithmetic floor of the step). The timers cost about 1 microsecond per call; the "train
(untimed)" row is the step without them, measured in the same rounds.

Run from a temporary directory (MuJoCo may write a log file into the working directory)::

    cd "$(mktemp -d)" && python <repository>/benchmarks/profile_blocks.py --algos sac lsac ssac --rounds 5
"""

from __future__ import annotations

import argparse
import statistics
import time
from collections import defaultdict
from collections.abc import Callable, Iterator
from contextlib import contextmanager
from typing import Any

import gymnasium as gym
import stable_baselines3.sac.sac as sb3_sac
import torch as th
from stable_baselines3 import SAC

import sb3_lyapunov.common.safe_sac as safe_sac
from sb3_lyapunov import LSAC, SSAC

ALGOS: dict[str, type[SAC]] = {"sac": SAC, "lsac": LSAC, "ssac": SSAC}
#: Operators counted as matrix products.
MATMULS = ("aten::mm", "aten::addmm", "aten::bmm", "aten::baddbmm")


class NestedTimer:
    """Self time per block: a block's time minus that of the blocks timed inside it."""

    def __init__(self) -> None:
        self.totals: dict[str, float] = defaultdict(float)
        self._children: list[float] = []
        self.enabled = False

    @contextmanager
    def __call__(self, name: str) -> Iterator[None]:
        if not self.enabled:
            yield
            return
        self._children.append(0.0)
        start = time.perf_counter()
        try:
            yield
        finally:
            elapsed = time.perf_counter() - start
            children = self._children.pop()
            self.totals[name] += elapsed - children
            if self._children:
                self._children[-1] += elapsed

    def wrap(self, owner: Any, attribute: str, name: str) -> None:
        """
        Time every call of ``owner.attribute`` as the block ``name``.

        :param owner: An object, class or module.
        :param attribute: The callable's name.
        :param name: The block.
        """
        function: Callable[..., Any] = getattr(owner, attribute)

        def timed(*args: Any, **kwargs: Any) -> Any:
            with self(name):
                return function(*args, **kwargs)

        setattr(owner, attribute, timed)


def instrument(model: SAC, timer: NestedTimer) -> None:
    """
    :param model: A SAC, LSAC or SSAC model.
    :param timer: Where its blocks' times go.
    """
    timer.wrap(model.replay_buffer, "sample", "replay sample")
    timer.wrap(model.actor, "action_log_prob", "actor forward")
    networks = {"critic": "Q forward", "critic_target": "Q target forward", "lyapunov": "safety forward"}
    networks.update(lyapunov_target="safety target forward", cost_critic="safety forward")
    networks.update(cost_critic_target="safety target forward", actor_target="actor forward")
    for attribute, name in networks.items():
        network = getattr(model, attribute, None)
        if network is not None:
            timer.wrap(network, "forward", name)
    optimizers = [model.actor.optimizer, model.critic.optimizer, model.ent_coef_optimizer]
    optimizers += [getattr(getattr(model, name, None), "optimizer", None) for name in ("lyapunov", "cost_critic")]
    optimizers.append(getattr(getattr(model, "lagrange", None), "optimizer", None))
    for optimizer in optimizers:
        if optimizer is not None:
            timer.wrap(optimizer, "step", "Adam steps")
            timer.wrap(optimizer, "zero_grad", "zero_grad")
    if isinstance(model, safe_sac.SafeSAC):
        timer.wrap(model.finite_guard, "check_minibatch", "finite checks")
        timer.wrap(model.finite_guard, "step", "finite checks")  # what step() adds to zero_grad, backward and Adam
        timer.wrap(model.finite_guard, "_checked_means", "logging")
        timer.wrap(model.lagrange, "step", "lambda step")


@contextmanager
def global_blocks(timer: NestedTimer) -> Iterator[None]:
    """
    Time ``backward``, the Polyak updates and the logger's ``record`` of every model while the block runs.

    :param timer: Where the times go.
    """
    saved = [(th.Tensor, "backward"), (sb3_sac, "polyak_update"), (safe_sac, "polyak_update_foreach")]
    originals = [getattr(owner, attribute) for owner, attribute in saved]
    timer.wrap(th.Tensor, "backward", "backward")
    timer.wrap(sb3_sac, "polyak_update", "Polyak update")
    timer.wrap(safe_sac, "polyak_update_foreach", "Polyak update")
    try:
        yield
    finally:
        for (owner, attribute), original in zip(saved, originals, strict=True):
            setattr(owner, attribute, original)


def matmul_ms(model: SAC, steps: int, batch_size: int) -> float:
    """
    :param model: A model that has started learning.
    :param steps: Gradient steps to profile.
    :param batch_size: Minibatch size.
    :return: Milliseconds of matrix products per gradient step (``torch.profiler``'s self CPU time).
    """
    with th.profiler.profile(activities=[th.profiler.ProfilerActivity.CPU]) as profiler:
        for _ in range(steps):
            model.train(1, batch_size)
    total_us = sum(event.self_cpu_time_total for event in profiler.key_averages() if event.key in MATMULS)
    return total_us / steps / 1e3


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--env", default="HalfCheetahSafe-v0")
    parser.add_argument("--algos", nargs="+", default=list(ALGOS), choices=list(ALGOS))
    parser.add_argument("--steps", type=int, default=100, help="gradient steps per round and variant")
    parser.add_argument("--rounds", type=int, default=5)
    parser.add_argument("--batch-size", type=int, default=256)
    parser.add_argument("--velocity-limit", type=float, default=0.5, help="so that LSAC's edge buffer fills")
    parser.add_argument("--seed", type=int, default=0)
    args = parser.parse_args()
    th.set_num_threads(1)

    env_kwargs = {"velocity_limit": args.velocity_limit} if args.env in ("HalfCheetahSafe-v0", "AntSafe-v0") else {}
    models, timers = {}, {}
    for name in args.algos:
        model = ALGOS[name]("MlpPolicy", gym.make(args.env, **env_kwargs), batch_size=args.batch_size, seed=args.seed)
        model.learn(1100)
        timers[name] = NestedTimer()
        instrument(model, timers[name])
        models[name] = model
    rounds: dict[str, list[dict[str, float]]] = {name: [] for name in args.algos}
    untimed: dict[str, list[float]] = {name: [] for name in args.algos}
    for _ in range(args.rounds):
        for name, model in models.items():
            start = time.perf_counter()
            for _ in range(args.steps):
                model.train(1, args.batch_size)
            untimed[name].append((time.perf_counter() - start) / args.steps * 1e3)
            timer = timers[name]
            timer.totals.clear()
            timer.enabled = True
            with global_blocks(timer):
                start = time.perf_counter()
                for _ in range(args.steps):
                    model.train(1, args.batch_size)
                total = time.perf_counter() - start
            timer.enabled = False
            blocks = {block: 1e3 * value / args.steps for block, value in timer.totals.items()}
            blocks["other (loss arithmetic, Python)"] = 1e3 * total / args.steps - sum(blocks.values())
            rounds[name].append(blocks)
    floors = {name: matmul_ms(model, args.steps, args.batch_size) for name, model in models.items()}

    names = list(dict.fromkeys(block for name in args.algos for blocks in rounds[name] for block in blocks))
    print(f"{args.env}, batch {args.batch_size}, 1 torch thread: ms per gradient step, median of {args.rounds} rounds")
    print(f"{'block':34s}" + "".join(f"{name:>9s}" for name in args.algos))
    for block in names:
        values = [statistics.median(blocks.get(block, 0.0) for blocks in rounds[name]) for name in args.algos]
        print(f"{block:34s}" + "".join(f"{value:9.2f}" for value in values))
    totals = [statistics.median(sum(blocks.values()) for blocks in rounds[name]) for name in args.algos]
    print(f"{'train (timed blocks)':34s}" + "".join(f"{value:9.2f}" for value in totals))
    print(f"{'train (untimed)':34s}" + "".join(f"{statistics.median(untimed[name]):9.2f}" for name in args.algos))
    print(f"{'of which matrix products':34s}" + "".join(f"{floors[name]:9.2f}" for name in args.algos))


if __name__ == "__main__":
    main()
