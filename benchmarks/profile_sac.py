"""Where does the time of SB3's SAC go? A profile of one training step on one CPU thread.

Three views of the same model (SB3 ``SAC``, ``MlpPolicy`` 256x256, batch 256, one gradient step per env step):

1. **End to end**: ``model.learn`` with ``collect_rollouts`` and ``train`` wrapped by timers, giving env steps/s and the
   split between acting in the environment (policy forward, ``env.step``, replay ``add``) and training.
2. **Phases of the train step**: a line-by-line mirror of ``SAC.train`` (SB3 2.x, one gradient step) with a timer
   around each phase (replay sampling, actor forward, entropy-coefficient step, target computation, critic
   forward/backward/Adam, actor's Q forward, actor backward/Adam, Polyak update, ``.item()`` logging).
   Its total is checked against the real ``model.train(1, 256)`` measured in the same run.
3. **Operators**: ``torch.profiler`` over real ``model.train`` calls, the top operators by self CPU time.

Run from a temporary directory (MuJoCo may write a log file into the working directory)::

    cd "$(mktemp -d)" && python <repository>/benchmarks/profile_sac.py --env HalfCheetah-v5 --steps 1000

``py-spy record -o sac.svg -- python benchmarks/profile_sac.py`` gives a flame graph of the same run.
"""

from __future__ import annotations

import argparse
import time
from collections import defaultdict
from collections.abc import Callable, Iterator
from contextlib import contextmanager
from typing import Any

import gymnasium as gym
import torch as th
import torch.nn.functional as F
from stable_baselines3 import SAC
from stable_baselines3.common.utils import polyak_update

import sb3_lyapunov  # noqa: F401  (registers the safe environments)


class PhaseTimer:
    """Accumulate wall-clock time per named phase."""

    def __init__(self) -> None:
        self.totals: dict[str, float] = defaultdict(float)

    @contextmanager
    def __call__(self, name: str) -> Iterator[None]:
        start = time.perf_counter()
        try:
            yield
        finally:
            self.totals[name] += time.perf_counter() - start

    def table(self, n_steps: int, title: str) -> str:
        """
        :param n_steps: number of steps the totals were accumulated over
        :param title: heading of the table
        :return: a text table, milliseconds per step and share of the total
        """
        total = sum(self.totals.values())
        lines = [title, f"{'phase':<34}{'ms/step':>10}{'share':>9}"]
        for name, value in self.totals.items():
            lines.append(f"{name:<34}{1e3 * value / n_steps:>10.3f}{100 * value / total:>8.1f}%")
        lines.append(f"{'total':<34}{1e3 * total / n_steps:>10.3f}{100.0:>8.1f}%")
        return "\n".join(lines)


def mirrored_sac_train_step(model: SAC, timer: PhaseTimer, batch_size: int) -> None:
    """
    One gradient step of ``SAC.train`` (SB3 2.x, no SDE, no batch norm, target update every step),
    written out with a timer around each phase. Same operations, in the same order, as SB3.

    :param model: a SAC model whose replay buffer holds at least one transition
    :param timer: where the phase times go
    :param batch_size: minibatch size
    """
    actor, critic, critic_target = model.actor, model.critic, model.critic_target
    with timer("replay sample (numpy + to_torch)"):
        data = model.replay_buffer.sample(batch_size, env=model._vec_normalize_env)  # type: ignore[union-attr]
    with timer("actor forward at s (rsample)"):
        actions_pi, log_prob = actor.action_log_prob(data.observations)
        log_prob = log_prob.reshape(-1, 1)
    with timer("ent_coef loss + Adam"):
        assert model.log_ent_coef is not None and model.ent_coef_optimizer is not None
        ent_coef = th.exp(model.log_ent_coef.detach())
        assert isinstance(model.target_entropy, float)
        ent_coef_loss = -(model.log_ent_coef * (log_prob + model.target_entropy).detach()).mean()
        model.ent_coef_optimizer.zero_grad()
        ent_coef_loss.backward()
        model.ent_coef_optimizer.step()
    with timer("target: actor at s' + Q' + min"), th.no_grad():
        next_actions, next_log_prob = actor.action_log_prob(data.next_observations)
        next_q = th.cat(critic_target(data.next_observations, next_actions), dim=1)
        next_q, _ = th.min(next_q, dim=1, keepdim=True)
        next_q = next_q - ent_coef * next_log_prob.reshape(-1, 1)
        target_q = data.rewards + (1 - data.dones) * model.gamma * next_q
    with timer("critic forward + loss"):
        current_q = critic(data.observations, data.actions)
        critic_loss = 0.5 * sum(F.mse_loss(q, target_q) for q in current_q)
        assert isinstance(critic_loss, th.Tensor)
    with timer("critic zero_grad + backward"):
        critic.optimizer.zero_grad()
        critic_loss.backward()
    with timer("critic Adam step"):
        critic.optimizer.step()
    with timer("actor loss: Q(s, pi(s)) forward"):
        q_pi = th.cat(critic(data.observations, actions_pi), dim=1)
        min_q_pi, _ = th.min(q_pi, dim=1, keepdim=True)
        actor_loss = (ent_coef * log_prob - min_q_pi).mean()
    with timer("actor zero_grad + backward"):
        actor.optimizer.zero_grad()
        actor_loss.backward()
    with timer("actor Adam step"):
        actor.optimizer.step()
    with timer("polyak update (critic target)"):
        polyak_update(critic.parameters(), critic_target.parameters(), model.tau)
        polyak_update(model.batch_norm_stats, model.batch_norm_stats_target, 1.0)
    with timer(".item() x4 (logging values)"):
        _ = (ent_coef_loss.item(), ent_coef.item(), critic_loss.item(), actor_loss.item())


def wrap_timed(obj: Any, name: str, timer: PhaseTimer, label: str) -> None:
    """
    Replace the bound method ``obj.name`` by a timed version.

    :param obj: the object
    :param name: method name
    :param timer: where the time goes
    :param label: phase label
    """
    method: Callable[..., Any] = getattr(obj, name)

    def timed(*args: Any, **kwargs: Any) -> Any:
        with timer(label):
            return method(*args, **kwargs)

    setattr(obj, name, timed)


def make_model(env_id: str, batch_size: int, learning_starts: int, seed: int) -> SAC:
    """
    :param env_id: gymnasium id
    :param batch_size: minibatch size
    :param learning_starts: random-action steps before training
    :param seed: seed
    :return: a SB3 SAC with the default 256x256 networks
    """
    return SAC(
        "MlpPolicy",
        gym.make(env_id),
        batch_size=batch_size,
        learning_starts=learning_starts,
        buffer_size=100_000,
        train_freq=1,
        gradient_steps=1,
        seed=seed,
        device="cpu",
        verbose=0,
    )


def main() -> None:
    """Run the profiles and print their tables."""
    parser = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    parser.add_argument("--env", default="HalfCheetah-v5")
    parser.add_argument("--steps", type=int, default=1000, help="timed steps of each view")
    parser.add_argument("--batch-size", type=int, default=256)
    parser.add_argument("--threads", type=int, default=1)
    parser.add_argument("--profiler-steps", type=int, default=200)
    parser.add_argument("--seed", type=int, default=0)
    args = parser.parse_args()
    th.set_num_threads(args.threads)

    warmup = max(args.batch_size, 300)
    model = make_model(args.env, args.batch_size, learning_starts=warmup, seed=args.seed)
    model.learn(warmup + 50)  # fill the buffer, warm up the allocator

    # 1. end to end
    e2e = PhaseTimer()
    wrap_timed(model, "train", e2e, "train (gradient step)")
    wrap_timed(model, "collect_rollouts", e2e, "collect_rollouts (policy + env.step + add)")
    start = time.perf_counter()
    model.learn(args.steps, reset_num_timesteps=False)
    elapsed = time.perf_counter() - start
    print(f"{args.env}: SB3 SAC {args.steps / elapsed:.1f} env steps/s ({args.threads} thread(s), batch {args.batch_size})")
    print(e2e.table(args.steps, "End to end, per env step:"))
    del model.train, model.collect_rollouts  # back to the class methods

    # 2. phases, interleaved with the real train step so that both see the same machine load
    phases, real = PhaseTimer(), PhaseTimer()
    for _ in range(args.steps // 10):
        for _ in range(5):
            with real("SB3 SAC.train(1)"):
                model.train(gradient_steps=1, batch_size=args.batch_size)
        for _ in range(5):
            mirrored_sac_train_step(model, phases, args.batch_size)
    print()
    print(phases.table(5 * (args.steps // 10), "Phases of one SAC gradient step (mirror of SAC.train):"))
    print(real.table(5 * (args.steps // 10), "Real SB3 train step, same run (its logger.record calls included):"))

    # 3. operators
    print()
    with th.profiler.profile(activities=[th.profiler.ProfilerActivity.CPU]) as prof:
        for _ in range(args.profiler_steps):
            model.train(gradient_steps=1, batch_size=args.batch_size)
    print(f"torch.profiler, {args.profiler_steps} real train steps, top operators by self CPU time:")
    print(prof.key_averages().table(sort_by="self_cpu_time_total", row_limit=20))


if __name__ == "__main__":
    main()
