"""What LSAC and SSAC share: SAC with a cost-aware replay buffer, a separate actor learning rate, a multiplier and
one ``train()``.

:class:`SafeSAC` is an SB3 :class:`~stable_baselines3.SAC` whose replay buffer is a
:class:`~sb3_lyapunov.common.replay_buffers.CostReplayBuffer`, whose actor has its own learning rate
(``actor_learning_rate``; SAC's ``learning_rate`` stays the rate of the critic and of the entropy
coefficient), with a :class:`~sb3_lyapunov.common.lagrange.BoundedLagrangeMultiplier` and the NaN/inf guard of
:mod:`sb3_lyapunov.common.finite_guard`. Its :meth:`SafeSAC.train` is SAC's update step by step; a subclass adds its
safety critic and its actor term through the hooks :meth:`SafeSAC._safety_critic_step`,
:meth:`SafeSAC._safety_actor_loss` and :meth:`SafeSAC._safety_targets`.
"""

from __future__ import annotations

import io
import pathlib
from collections.abc import Callable
from typing import Any

import numpy as np
import torch as th
from gymnasium import spaces
from stable_baselines3 import SAC
from stable_baselines3.common.type_aliases import GymEnv, MaybeCallback, Schedule
from stable_baselines3.common.utils import FloatSchedule, update_learning_rate
from stable_baselines3.sac.policies import Actor
from torch import nn
from torch.nn import functional as F

from sb3_lyapunov.common.cost import reset_costs, vec_env_name
from sb3_lyapunov.common.finite_guard import FINITE_CHECKS, FiniteGuard
from sb3_lyapunov.common.lagrange import LOG_FLOOR_RATIO, BoundedLagrangeMultiplier, LambdaParameterization
from sb3_lyapunov.common.logging import CostLoggingMixin
from sb3_lyapunov.common.replay_buffers import CostReplayBuffer, CostReplayBufferSamples
from sb3_lyapunov.common.utils import fast_optimizer_kwargs, frozen, polyak_update_foreach
from sb3_lyapunov.common.validation import (
    check_choice,
    check_finite,
    check_finite_data,
    check_gradient_steps,
    check_int,
    check_interval,
    check_learning_rate,
    check_non_negative,
    check_positive,
    check_train_freq,
    check_unit_interval,
)

#: Warm-up actions (``warmup``): uniform random (SAC) or the initial policy's (the authors' code).
WARMUPS = ("random", "policy")


def rows(data: CostReplayBufferSamples, index: slice) -> CostReplayBufferSamples:
    """
    :param data: A minibatch.
    :param index: Which rows.
    :return: Those rows of every field.
    """
    return CostReplayBufferSamples(*(field[index] for field in data[:-1]))


class SafeSAC(CostLoggingMixin, SAC):
    """
    Base of LSAC and SSAC (not meant to be used directly). Arguments as :class:`~stable_baselines3.SAC` (in SAC's
    order), plus, after ``target_entropy``:

    :param actor_learning_rate: Learning rate (or schedule) of the actor; ``learning_rate`` is the critic's.
    :param ent_coef_learning_rate: Learning rate (or schedule) of the entropy coefficient (``None``: ``learning_rate``,
        as SAC; the authors' code: ``1e-4``).
    :param warmup: The actions of the first ``learning_starts`` steps: ``"random"`` (SAC: uniform over the action
        space) or ``"policy"`` (sampled from the initial policy, as the authors' code).
    :param eta: Edge-set threshold of the replay buffer's edge flags (a state is in Delta when ``c > eta``).
    :param lambda_init: Initial Lagrange multiplier.
    :param lambda_learning_rate: Learning rate (or schedule of the remaining progress) of the multiplier.
    :param lambda_max: Upper bound of the multiplier.
    :param lambda_parameterization: ``"log"`` (Adam on ``log(lambda)``) or ``"linear"`` (SGD on ``lambda``), see
        :class:`~sb3_lyapunov.common.lagrange.BoundedLagrangeMultiplier`.
    :param finite_check: How ``train()`` keeps NaN/inf out of the model: ``"step"`` (each optimizer step checked before
        it is taken), ``"call"`` (the state copied per call, restored on failure) or ``"auto"`` (default: ``"step"`` on
        a CPU, ``"call"`` otherwise); see :mod:`sb3_lyapunov.common.finite_guard`.
    """

    replay_buffer: CostReplayBuffer  # type: ignore[assignment]
    lagrange: BoundedLagrangeMultiplier
    finite_guard: FiniteGuard

    def __init__(
        self,
        policy: str | type,
        env: GymEnv | str,
        learning_rate: float | Schedule = 3e-4,
        buffer_size: int = 1_000_000,
        learning_starts: int = 100,
        batch_size: int = 256,
        tau: float = 0.005,
        gamma: float = 0.99,
        train_freq: int | tuple[int, str] = 1,
        gradient_steps: int = 1,
        action_noise: Any = None,
        replay_buffer_class: type[CostReplayBuffer] | None = None,
        replay_buffer_kwargs: dict[str, Any] | None = None,
        optimize_memory_usage: bool = False,
        n_steps: int = 1,
        ent_coef: str | float = "auto",
        target_update_interval: int = 1,
        target_entropy: str | float = "auto",
        actor_learning_rate: float | Schedule = 1e-4,
        ent_coef_learning_rate: float | Schedule | None = None,
        warmup: str = "random",
        eta: float = 0.0,
        lambda_init: float = 0.8,
        lambda_learning_rate: float | Schedule = 3e-4,
        lambda_max: float = 80.0,
        lambda_parameterization: LambdaParameterization = "log",
        finite_check: str = "auto",
        use_sde: bool = False,
        sde_sample_freq: int = -1,
        use_sde_at_warmup: bool = False,
        stats_window_size: int = 100,
        tensorboard_log: str | None = None,
        policy_kwargs: dict[str, Any] | None = None,
        verbose: int = 0,
        seed: int | None = None,
        device: th.device | str = "auto",
        _init_setup_model: bool = True,
    ) -> None:
        name = type(self).__name__
        if n_steps != 1:
            raise ValueError(f"{name} does not support n-step returns (n_steps={n_steps}); use n_steps=1.")
        if optimize_memory_usage:
            raise ValueError(f"{name} does not support optimize_memory_usage=True (the edge buffer needs next observations).")
        if replay_buffer_class is not None and not (
            isinstance(replay_buffer_class, type) and issubclass(replay_buffer_class, CostReplayBuffer)
        ):
            raise TypeError(
                f"{name} needs a cost-aware replay buffer: replay_buffer_class must be a subclass of "
                f"sb3_lyapunov.common.replay_buffers.CostReplayBuffer, got {replay_buffer_class!r}"
            )
        learning_rate = check_learning_rate(name, "learning_rate", learning_rate)
        buffer_size = check_int(name, "buffer_size", buffer_size)
        learning_starts = check_int(name, "learning_starts", learning_starts, minimum=0)
        batch_size = check_int(name, "batch_size", batch_size)
        tau = check_interval(name, "tau", tau, 0.0, 1.0, open_low=True)
        gamma = check_unit_interval(name, "gamma", gamma)
        train_freq = check_train_freq(name, train_freq)
        gradient_steps = check_gradient_steps(name, gradient_steps)
        target_update_interval = check_int(name, "target_update_interval", target_update_interval)
        if isinstance(ent_coef, str):
            if not ent_coef.startswith("auto"):
                raise ValueError(f"{name}: ent_coef must be 'auto', 'auto_<initial value>' or a number >= 0, got {ent_coef!r}")
        else:
            ent_coef = check_non_negative(name, "ent_coef", ent_coef)
        if not (isinstance(target_entropy, str) and target_entropy == "auto"):
            target_entropy = check_finite(name, "target_entropy", target_entropy)
        sde_sample_freq = check_int(name, "sde_sample_freq", sde_sample_freq, minimum=-1)
        stats_window_size = check_int(name, "stats_window_size", stats_window_size)
        lambda_parameterization = check_choice(name, "lambda_parameterization", lambda_parameterization, ("log", "linear"))
        lambda_max = check_positive(name, "lambda_max", lambda_max)
        lambda_low = LOG_FLOOR_RATIO * lambda_max if lambda_parameterization == "log" else 0.0
        lambda_init = check_interval(name, "lambda_init", lambda_init, lambda_low, lambda_max)
        super().__init__(
            policy,
            env,
            learning_rate=learning_rate,
            buffer_size=buffer_size,
            learning_starts=learning_starts,
            batch_size=batch_size,
            tau=tau,
            gamma=gamma,
            train_freq=train_freq,
            gradient_steps=gradient_steps,
            action_noise=action_noise,
            replay_buffer_class=replay_buffer_class,
            replay_buffer_kwargs=replay_buffer_kwargs,
            optimize_memory_usage=optimize_memory_usage,
            n_steps=n_steps,
            ent_coef=ent_coef,
            target_update_interval=target_update_interval,
            target_entropy=target_entropy,
            use_sde=use_sde,
            sde_sample_freq=sde_sample_freq,
            use_sde_at_warmup=use_sde_at_warmup,
            stats_window_size=stats_window_size,
            tensorboard_log=tensorboard_log,
            policy_kwargs=policy_kwargs,
            verbose=verbose,
            seed=seed,
            device=device,
            _init_setup_model=False,
        )
        self.actor_learning_rate = check_learning_rate(name, "actor_learning_rate", actor_learning_rate)
        self.ent_coef_learning_rate = (
            None
            if ent_coef_learning_rate is None
            else check_learning_rate(name, "ent_coef_learning_rate", ent_coef_learning_rate)
        )
        self.warmup = check_choice(name, "warmup", warmup, WARMUPS)
        self.eta = check_non_negative(name, "eta", eta)
        self.lambda_max = lambda_max
        self.lambda_learning_rate = check_learning_rate(name, "lambda_learning_rate", lambda_learning_rate)
        self.lambda_lr_schedule = FloatSchedule(self.lambda_learning_rate)
        self.lambda_init = lambda_init
        self.lambda_parameterization = lambda_parameterization
        self.finite_check = check_choice(name, "finite_check", finite_check, FINITE_CHECKS)
        if _init_setup_model:
            self._setup_model()

    def _setup_model(self) -> None:
        if isinstance(self.observation_space, spaces.Dict):
            raise ValueError(f"{type(self).__name__} does not support Dict observation spaces yet (use MlpPolicy on Box).")
        if self.replay_buffer_class is None:
            self.replay_buffer_class = CostReplayBuffer
        kwargs = dict(self.replay_buffer_kwargs)
        if "eta" in kwargs and float(kwargs["eta"]) != self.eta:
            raise ValueError(f"replay_buffer_kwargs['eta']={kwargs['eta']} differs from eta={self.eta}; set eta only.")
        kwargs.update(eta=self.eta, env_name=vec_env_name(self.env))
        self.replay_buffer_kwargs = kwargs
        self.policy_kwargs = fast_optimizer_kwargs(self.policy_kwargs, self.device)
        super()._setup_model()
        self.actor_lr_schedule = FloatSchedule(self.actor_learning_rate)
        update_learning_rate(self.actor.optimizer, self.actor_lr_schedule(1))
        self.ent_coef_lr_schedule = None if self.ent_coef_learning_rate is None else FloatSchedule(self.ent_coef_learning_rate)
        self.lagrange = BoundedLagrangeMultiplier(
            self.lambda_init, self.lambda_max, self.lambda_lr_schedule(1), self.lambda_parameterization, device=self.device
        )
        self._critic_params = [param for group in self.critic.optimizer.param_groups for param in group["params"]]
        self.finite_guard = FiniteGuard(self, self.finite_check)

    @property
    def checks_each_step(self) -> bool:
        """Whether ``train()`` checks each optimizer step before taking it (``finite_check``, ``"auto"`` resolved)."""
        return self.finite_guard.checks_each_step

    # --- episode boundaries: the edge flag of an episode's first state comes from reset's cost ---

    def _setup_learn(
        self,
        total_timesteps: int,
        callback: MaybeCallback = None,
        reset_num_timesteps: bool = True,
        tb_log_name: str = "run",
        progress_bar: bool = False,
    ) -> tuple[int, Any]:
        resets_env = reset_num_timesteps or self._last_obs is None
        result = super()._setup_learn(total_timesteps, callback, reset_num_timesteps, tb_log_name, progress_bar)
        if resets_env:
            assert self.env is not None
            check_finite_data(type(self).__name__, "at reset", observations=self._last_obs)
            # Episodes cut by this reset end here (as truncations); the new ones start from reset's cost.
            self.replay_buffer.end_episodes()
            self.replay_buffer.start_episodes(reset_costs(self.env))
        return result

    def _store_transition(
        self,
        replay_buffer: Any,
        buffer_action: np.ndarray,
        new_obs: np.ndarray | dict[str, np.ndarray],
        reward: np.ndarray,
        dones: np.ndarray,
        infos: list[dict[str, Any]],
    ) -> None:
        next_obs = new_obs
        if np.any(dones):
            next_obs = np.array(new_obs, copy=True)
            for idx in np.flatnonzero(dones):
                if infos[idx].get("terminal_observation") is not None:
                    next_obs[idx] = infos[idx]["terminal_observation"]
        # new_obs is the next episode's first observation where an episode ended
        check_finite_data(
            type(self).__name__,
            f"at step {self.num_timesteps}",
            next_observations=next_obs,
            rewards=reward,
            observations=new_obs,
        )
        super()._store_transition(replay_buffer, buffer_action, new_obs, reward, dones, infos)
        if np.any(dones):
            assert self.env is not None
            replay_buffer.start_episodes(reset_costs(self.env), dones)

    def load_replay_buffer(self, path: str | pathlib.Path | io.BufferedIOBase, truncate_last_traj: bool = True) -> None:
        """
        Load a replay buffer saved with ``save_replay_buffer`` (costs and edge buffer included).

        :param path: Path to the pickled replay buffer.
        :param truncate_last_traj: As SB3 (only used with HER).
        :raises TypeError: If the buffer is not a :class:`CostReplayBuffer`.
        :raises ValueError: If its ``eta`` differs from the model's.
        """
        super().load_replay_buffer(path, truncate_last_traj)
        if not isinstance(self.replay_buffer, CostReplayBuffer):
            raise TypeError(
                f"{type(self).__name__} needs a CostReplayBuffer, the file holds a {type(self.replay_buffer).__name__}"
            )
        if self.replay_buffer.eta != self.eta:
            raise ValueError(f"The loaded replay buffer has eta={self.replay_buffer.eta}, the model eta={self.eta}.")

    def _sample_action(self, learning_starts: int, action_noise: Any = None, n_envs: int = 1) -> tuple[np.ndarray, np.ndarray]:
        # warmup="policy": the initial policy acts from the first step (training still waits for learning_starts).
        return super()._sample_action(0 if self.warmup == "policy" else learning_starts, action_noise, n_envs)

    # --- the update: SAC's train() with the hooks of the safety critic and the actor's safety term ---

    def train(self, gradient_steps: int, batch_size: int = 64) -> None:
        """
        ``gradient_steps`` updates of the entropy coefficient, the critics, the safety critic, the actor and lambda.

        :param gradient_steps: Number of gradient steps.
        :param batch_size: Replay minibatch size.
        """
        # Switch to train mode (this affects batch norm / dropout) and update the learning rates
        self.policy.set_training_mode(True)
        self._update_learning_rates()
        targets = [(self.critic, self.critic_target), *self._safety_targets()]
        sources = [param for net, _ in targets for param in net.parameters()]
        target_params = [param for _, target in targets for param in target.parameters()]
        lambda_bound = self.lagrange.max_value * (1.0 - 1e-6)
        n = batch_size

        # The guard checks minibatches and steps ("step") or copies the state and checks the call once ("call")
        with self.finite_guard.train_call() as logs:
            for gradient_step in range(gradient_steps):
                # Sample the replay buffer (then the edge rows a subclass asks for) and check the minibatch
                data = self._sample(batch_size)
                self.finite_guard.check_minibatch(data)
                replay = rows(data, slice(0, n))
                # We need to sample because `log_std` may have changed between two gradient steps
                if self.use_sde:
                    self.actor.reset_noise()

                # Action by the current actor for the sampled states (and in the same pass pi(s') on the edge rows)
                if data.observations.shape[0] > n:
                    actions, log_prob = self.actor.action_log_prob(th.cat([replay.observations, data.next_observations[n:]]))
                    actions_pi, log_prob = actions[:n], log_prob[:n].reshape(-1, 1)
                else:
                    actions, log_prob = self.actor.action_log_prob(replay.observations)
                    actions_pi, log_prob = actions, log_prob.reshape(-1, 1)

                # Optimize the entropy coefficient (alpha), unless it is fixed
                if self.ent_coef_optimizer is not None and self.log_ent_coef is not None:
                    ent_coef = th.exp(self.log_ent_coef.detach())
                    assert isinstance(self.target_entropy, float)
                    ent_coef_loss = -(self.log_ent_coef * (log_prob + self.target_entropy).detach()).mean()
                    self.finite_guard.step(self.ent_coef_optimizer, ent_coef_loss, "entropy coefficient")
                    logs["train/ent_coef_loss"].append(ent_coef_loss.detach())
                else:
                    ent_coef = self.ent_coef_tensor
                logs["train/ent_coef"].append(ent_coef)

                # Optimize the twin Q critic on its TD target (min over the target critics, plus the entropy term)
                with th.no_grad():
                    next_actions, next_log_prob = self._next_action_actor().action_log_prob(replay.next_observations)
                    next_q_values = th.cat(self.critic_target(replay.next_observations, next_actions), dim=1)
                    next_q_values, _ = th.min(next_q_values, dim=1, keepdim=True)
                    next_q_values = next_q_values - ent_coef * next_log_prob.reshape(-1, 1)
                    target_q_values = replay.rewards + (1 - replay.dones) * self.gamma * next_q_values
                current_q_values = self.critic(replay.observations, replay.actions)
                critic_loss = 0.5 * sum(F.mse_loss(current_q, target_q_values) for current_q in current_q_values)
                assert isinstance(critic_loss, th.Tensor)
                self.finite_guard.step(self.critic.optimizer, critic_loss, "critic")
                logs["train/critic_loss"].append(critic_loss.detach())

                # Optimize the safety critic (LSAC: the Lyapunov critic, SSAC: the cost critic), with the same a'
                self._safety_critic_step(replay, next_actions, logs)

                # Optimize the actor: SAC's loss (the critic frozen) plus lambda times the safety term
                with frozen(self._critic_params):
                    q_values_pi = th.cat(self.critic(replay.observations, actions_pi), dim=1)
                min_qf_pi, _ = th.min(q_values_pi, dim=1, keepdim=True)
                actor_loss = (ent_coef * log_prob - min_qf_pi).mean()
                safety = self._safety_actor_loss(data, actions, n, logs)
                if safety is not None:
                    actor_loss = actor_loss + self.lagrange.value * safety[0]
                self.finite_guard.step(self.actor.optimizer, actor_loss, "actor")
                logs["train/actor_loss"].append(actor_loss.detach())

                # Gradient ascent of lambda on the constraint value (it rises while the constraint is broken)
                if safety is not None:
                    self.lagrange.step(safety[1])
                    logs["train/lambda_at_bound"].append((self.lagrange.value >= lambda_bound).float())
                logs["train/lambda"].append(self.lagrange.value)

                # Update the target networks (and copy the running stats of batch norm, SB3's GH issue #996)
                if gradient_step % self.target_update_interval == 0:
                    polyak_update_foreach(sources, target_params, self.tau)
                    polyak_update_foreach(self.batch_norm_stats, self.batch_norm_stats_target, 1.0)

            self._n_updates += gradient_steps
            self.logger.record("train/n_updates", self._n_updates, exclude="tensorboard")

    def _update_learning_rates(self) -> None:
        """
        The learning rates of this call: the critic (and the entropy coefficient without its own rate) at
        ``learning_rate``; the entropy coefficient, the actor and the multiplier at their own.
        """
        optimizers = [self.critic.optimizer]
        if self.ent_coef_optimizer is not None and self.ent_coef_lr_schedule is None:
            optimizers.append(self.ent_coef_optimizer)
        self._update_learning_rate(optimizers)
        if self.ent_coef_optimizer is not None and self.ent_coef_lr_schedule is not None:
            update_learning_rate(self.ent_coef_optimizer, self.ent_coef_lr_schedule(self._current_progress_remaining))
        actor_lr = self.actor_lr_schedule(self._current_progress_remaining)
        update_learning_rate(self.actor.optimizer, actor_lr)
        self.logger.record("train/actor_learning_rate", actor_lr)
        update_learning_rate(self.lagrange.optimizer, self.lambda_lr_schedule(self._current_progress_remaining))

    def _sample(self, batch_size: int) -> CostReplayBufferSamples:
        """
        :param batch_size: Replay minibatch size.
        :return: The minibatch of a gradient step: ``batch_size`` replay rows (LSAC: followed by edge rows).
        """
        return self.replay_buffer.sample(batch_size, env=self._vec_normalize_env)

    def _next_action_actor(self) -> Actor:
        """:return: The actor that samples the next actions ``a' ~ pi(s')`` of the TD targets (SAC: the actor itself)."""
        return self.actor

    # --- the hooks of LSAC and SSAC ---

    def _safety_critic_step(
        self, replay: CostReplayBufferSamples, next_actions: th.Tensor, logs: dict[str, list[th.Tensor]]
    ) -> None:
        """
        One optimizer step of the subclass's safety critic (with :meth:`FiniteGuard.step`), logged into ``logs``.

        :param replay: The replay rows of the minibatch.
        :param next_actions: ``a' ~ pi(s')`` of the Q target, for the safety critic's target.
        :param logs: Log key -> tensors of this ``train()`` call.
        """
        raise NotImplementedError

    def _safety_actor_loss(
        self, data: CostReplayBufferSamples, actions: th.Tensor, batch_size: int, logs: dict[str, list[th.Tensor]]
    ) -> tuple[th.Tensor, th.Tensor] | None:
        """
        The safety term of the actor's loss (the safety critic frozen: its gradient reaches the actor only).

        :param data: The minibatch: ``batch_size`` replay rows, then the edge rows, if any.
        :param actions: ``pi(s)`` on the replay rows, followed by ``pi(s')`` on the edge rows, with gradient.
        :param batch_size: Number of replay rows.
        :param logs: Log key -> tensors of this ``train()`` call.
        :return: The term that ``lambda`` weighs in the actor's loss and the constraint value ``g`` (``lambda`` rises
            while ``g > 0``), or ``None`` for no term this step (the actor steps as SAC's and ``lambda`` stays).
        """
        raise NotImplementedError

    def _safety_targets(self) -> list[tuple[nn.Module, nn.Module]]:
        """:return: The ``(network, Polyak target)`` pairs of the subclass, updated with SAC's critic target."""
        return []

    def _expectation_over_policy(
        self, fn: Callable[[th.Tensor, int], th.Tensor], observation: np.ndarray, n_action_samples: int
    ) -> np.ndarray:
        if isinstance(n_action_samples, bool) or not isinstance(n_action_samples, (int, np.integer)) or n_action_samples < 1:
            raise ValueError(f"n_action_samples must be an integer >= 1, got {n_action_samples!r}")
        self.policy.set_training_mode(False)
        obs_tensor, _ = self.policy.obs_to_tensor(observation)
        with th.no_grad():
            values = fn(obs_tensor, int(n_action_samples))  # type: ignore[arg-type]
        return values.cpu().numpy()

    # --- save / load ---

    def _excluded_save_params(self) -> list[str]:
        return [*super()._excluded_save_params(), "lagrange", "_critic_params", "finite_guard"]

    def _get_torch_save_params(self) -> tuple[list[str], list[str]]:
        state_dicts, variables = super()._get_torch_save_params()
        return [*state_dicts, "lagrange", "lagrange.optimizer"], variables
