"""What LSAC and SSAC share: SAC with a cost-aware replay buffer, a separate actor learning rate and a multiplier.

:class:`SafeSAC` is an SB3 :class:`~stable_baselines3.SAC` whose replay buffer is a
:class:`~sb3_lyapunov.common.replay_buffers.CostReplayBuffer`, whose actor has its own learning rate
(``actor_learning_rate``; SAC's ``learning_rate`` stays the rate of the critic and of the entropy
coefficient), with a :class:`~sb3_lyapunov.common.lagrange.BoundedLagrangeMultiplier` and the steps of
SAC's update as helpers. Subclasses write ``train()`` from these helpers and add their safety term.
"""

from __future__ import annotations

import io
import math
import pathlib
from collections.abc import Callable, Iterable, Iterator
from contextlib import contextmanager
from typing import Any

import numpy as np
import torch as th
from gymnasium import spaces
from stable_baselines3 import SAC
from stable_baselines3.common.type_aliases import GymEnv, MaybeCallback, Schedule
from stable_baselines3.common.utils import polyak_update, update_learning_rate
from stable_baselines3.sac.policies import Actor
from torch import nn
from torch.nn import functional as F

from sb3_lyapunov.common.cost import reset_costs, vec_env_name
from sb3_lyapunov.common.distributions import SquashedDiagGaussianSwitch, StateDependentNoiseSwitch, with_arg_check_switch
from sb3_lyapunov.common.ensemble import foreach_optimizer_kwargs, polyak_update_foreach
from sb3_lyapunov.common.lagrange import LOG_FLOOR_RATIO, BoundedLagrangeMultiplier, LambdaParameterization
from sb3_lyapunov.common.logging import CostLoggingMixin
from sb3_lyapunov.common.replay_buffers import CostReplayBuffer, CostReplayBufferSamples
from sb3_lyapunov.common.snapshot import TrainingSnapshot, restored_error, stopped_error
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
    describe_non_finite_buffer,
)

#: Warm-up actions (``warmup``): uniform random (SAC) or the initial policy's (the authors' code).
WARMUPS = ("random", "policy")
#: When a ``train()`` call checks for NaN/inf (``finite_check``): before every optimizer step (``"step"``), once per call
#: with a copy of the state to restore (``"call"``), or ``"auto"``: ``"step"`` on a CPU, ``"call"`` on other devices.
FINITE_CHECKS = ("auto", "step", "call")


@contextmanager
def frozen(parameters: Iterable[nn.Parameter]) -> Iterator[None]:
    """
    Within the block, the parameters do not require gradients (a loss built there leaves them untouched).

    :param parameters: Parameters to freeze.
    """
    params = list(parameters)
    flags = [param.requires_grad for param in params]
    for param in params:
        param.requires_grad_(False)
    try:
        yield
    finally:
        for param, flag in zip(params, flags, strict=True):
            param.requires_grad_(flag)


def _schedule(value: float | Schedule) -> Schedule:
    """
    :param value: A constant or a schedule of the remaining progress.
    :return: The schedule, returning floats.
    """
    try:  # SB3 >= 2.6
        from stable_baselines3.common.utils import FloatSchedule

        return FloatSchedule(value)
    except ImportError:  # pragma: no cover - older SB3
        from stable_baselines3.common.utils import get_schedule_fn

        return get_schedule_fn(value)


class SafeSAC(CostLoggingMixin, SAC):
    """
    Base of LSAC and SSAC (not meant to be used directly). Arguments as :class:`~stable_baselines3.SAC`, plus:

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
    :param fused_update: The fast update path (default), the same arithmetic as the plain one: Polyak updates of
        all target networks in two ``torch._foreach_*`` calls (bit-identical to SB3's ``polyak_update``),
        ``foreach=True`` for the policy's optimizers unless ``optimizer_kwargs`` choose (bit-identical to the
        for-loop Adam), no argument checks of the actor's distribution in the gradient steps (host
        synchronisations on a GPU; this model's own switch, not torch's global default; non-finite values still
        raise, once per ``train()`` call, see :meth:`_update_loop`), and subclass-specific savings. ``False``:
        SB3's plain loops. On both paths a NaN/inf of a minibatch, a loss or a gradient never reaches the model.
    :param finite_check: How ``train()`` keeps NaN/inf out of the model (both raise ``FloatingPointError`` naming the
        first non-finite quantity). ``"step"``: the minibatch, each loss and each gradient are checked before the
        optimizer step that would apply them (one host read per step, free on a CPU); the failing step is not taken,
        the steps before it are kept. ``"call"``: the trainable state is copied on entry to ``train()`` and restored
        when the single check of the call's logged means and parameters fails (one host read per call, for GPUs; the
        copy costs about 1.5 ms per call on a CPU). ``"auto"`` (default): ``"step"`` on a CPU, ``"call"`` otherwise.
    """

    replay_buffer: CostReplayBuffer  # type: ignore[assignment]
    lagrange: BoundedLagrangeMultiplier

    def __init__(
        self,
        policy: str | type,
        env: GymEnv | str,
        learning_rate: float | Schedule = 3e-4,
        actor_learning_rate: float | Schedule = 1e-4,
        ent_coef_learning_rate: float | Schedule | None = None,
        warmup: str = "random",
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
        eta: float = 0.0,
        lambda_init: float = 0.8,
        lambda_learning_rate: float | Schedule = 3e-4,
        lambda_max: float = 80.0,
        lambda_parameterization: LambdaParameterization = "log",
        fused_update: bool = True,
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
        self.lambda_lr_schedule = _schedule(self.lambda_learning_rate)
        self.lambda_init = lambda_init
        self.lambda_parameterization = lambda_parameterization
        self.fused_update = bool(fused_update)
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
        if self.fused_update:
            self.policy_kwargs = foreach_optimizer_kwargs(self.policy_kwargs)
        super()._setup_model()
        self.actor_lr_schedule = _schedule(self.actor_learning_rate)
        update_learning_rate(self.actor.optimizer, self.actor_lr_schedule(1))
        self.ent_coef_lr_schedule = None if self.ent_coef_learning_rate is None else _schedule(self.ent_coef_learning_rate)
        self.lagrange = BoundedLagrangeMultiplier(
            self.lambda_init, self.lambda_max, self.lambda_lr_schedule(1), self.lambda_parameterization, device=self.device
        )
        self._critic_params = [param for group in self.critic.optimizer.param_groups for param in group["params"]]
        # The fast path switches the argument checks of this actor's distribution off (no process-global flag).
        self.actor.action_dist = with_arg_check_switch(self.actor.action_dist)  # type: ignore[assignment]
        self._training_snapshot = TrainingSnapshot(self)
        # checks_each_step as resolved at the start of the current train() call (read by every step of the call).
        self._step_checks = self.checks_each_step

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

    # --- the steps of SAC's update ---

    def _start_train(self, extra_optimizers: list[th.optim.Optimizer]) -> None:
        """
        Training mode and learning rates (critic, entropy and ``extra_optimizers`` at ``learning_rate``; actor).

        :param extra_optimizers: Further optimizers that follow SAC's ``learning_rate``.
        """
        self.policy.set_training_mode(True)
        optimizers = [self.critic.optimizer, *extra_optimizers]
        if self.ent_coef_optimizer is not None and self.ent_coef_lr_schedule is None:
            optimizers.append(self.ent_coef_optimizer)
        self._update_learning_rate(optimizers)
        if self.ent_coef_optimizer is not None and self.ent_coef_lr_schedule is not None:
            update_learning_rate(self.ent_coef_optimizer, self.ent_coef_lr_schedule(self._current_progress_remaining))
        actor_lr = self.actor_lr_schedule(self._current_progress_remaining)
        update_learning_rate(self.actor.optimizer, actor_lr)
        self.logger.record("train/actor_learning_rate", actor_lr)
        update_learning_rate(self.lagrange.optimizer, self.lambda_lr_schedule(self._current_progress_remaining))

    def _entropy_step(self, log_prob: th.Tensor) -> tuple[th.Tensor, th.Tensor | None]:
        """
        SAC's entropy-coefficient update.

        :param log_prob: Log-probabilities of the actor's actions on the replay minibatch, shape ``(batch, 1)``.
        :return: The coefficient to use in this step (detached) and its loss (``None`` when it is fixed).
        """
        if self.ent_coef_optimizer is None or self.log_ent_coef is None:
            return self.ent_coef_tensor, None
        ent_coef = th.exp(self.log_ent_coef.detach())
        assert isinstance(self.target_entropy, float)
        ent_coef_loss = -(self.log_ent_coef * (log_prob + self.target_entropy).detach()).mean()
        self._optimizer_step(self.ent_coef_optimizer, ent_coef_loss, "entropy coefficient")
        return ent_coef, ent_coef_loss.detach()

    def _critic_step(
        self,
        observations: th.Tensor,
        actions: th.Tensor,
        next_observations: th.Tensor,
        rewards: th.Tensor,
        dones: th.Tensor,
        next_actions: th.Tensor,
        next_log_prob: th.Tensor,
        ent_coef: th.Tensor,
    ) -> th.Tensor:
        """
        SAC's twin-critic TD update.

        :param observations: ``s``.
        :param actions: ``a`` from the buffer.
        :param next_observations: ``s'``.
        :param rewards: ``r``, shape ``(batch, 1)``.
        :param dones: Terminations (not timeouts), shape ``(batch, 1)``.
        :param next_actions: ``a' ~ pi(s')``.
        :param next_log_prob: ``log pi(a'|s')``.
        :param ent_coef: Entropy coefficient.
        :return: The critic loss (detached).
        """
        with th.no_grad():
            next_q_values = th.cat(self.critic_target(next_observations, next_actions), dim=1)
            next_q_values, _ = th.min(next_q_values, dim=1, keepdim=True)
            next_q_values = next_q_values - ent_coef * next_log_prob.reshape(-1, 1)
            target_q_values = rewards + (1 - dones) * self.gamma * next_q_values
        current_q_values = self.critic(observations, actions)
        critic_loss = 0.5 * sum(F.mse_loss(current_q, target_q_values) for current_q in current_q_values)
        assert isinstance(critic_loss, th.Tensor)
        self._optimizer_step(self.critic.optimizer, critic_loss, "critic")
        return critic_loss.detach()

    def _entropy_and_critic_steps(
        self, replay: CostReplayBufferSamples, log_prob: th.Tensor, logs: dict[str, list[th.Tensor]]
    ) -> tuple[th.Tensor, th.Tensor]:
        """
        SAC's entropy-coefficient and twin-critic steps on a replay minibatch, logged into ``logs``.

        :param replay: The replay minibatch.
        :param log_prob: ``log pi(a|s)`` of the actor's actions on it, shape ``(batch, 1)``.
        :param logs: Log key -> tensors of this ``train()`` call.
        :return: The entropy coefficient of this step and the sample ``a' ~ pi(s')`` of the Q target (for further
            targets at ``s'``).
        """
        ent_coef, ent_coef_loss = self._entropy_step(log_prob)
        if ent_coef_loss is not None:
            logs["train/ent_coef_loss"].append(ent_coef_loss)
        logs["train/ent_coef"].append(ent_coef)
        with th.no_grad():
            next_actions, next_log_prob = self._next_action_actor().action_log_prob(replay.next_observations)
        critic_loss = self._critic_step(
            replay.observations,
            replay.actions,
            replay.next_observations,
            replay.rewards,
            replay.dones,
            next_actions,
            next_log_prob,
            ent_coef,
        )
        logs["train/critic_loss"].append(critic_loss)
        return ent_coef, next_actions

    def _next_action_actor(self) -> Actor:
        """
        :return: The actor that samples the next actions ``a' ~ pi(s')`` of the TD targets (SAC: the actor itself).
        """
        return self.actor

    def _sac_actor_loss(
        self, observations: th.Tensor, actions_pi: th.Tensor, log_prob: th.Tensor, ent_coef: th.Tensor
    ) -> th.Tensor:
        """
        SAC's actor loss ``mean(alpha * log pi - min(Q1, Q2))``; the critic's parameters get no gradient from it.

        :param observations: ``s`` of the replay minibatch.
        :param actions_pi: ``a ~ pi(s)`` (with gradient into the actor).
        :param log_prob: ``log pi(a|s)``, shape ``(batch, 1)``.
        :param ent_coef: Entropy coefficient.
        :return: The loss.
        """
        with frozen(self._critic_params):
            q_values_pi = th.cat(self.critic(observations, actions_pi), dim=1)
        min_qf_pi, _ = th.min(q_values_pi, dim=1, keepdim=True)
        return (ent_coef * log_prob - min_qf_pi).mean()

    def _actor_step(self, actor_loss: th.Tensor) -> None:
        """
        :param actor_loss: The actor's loss, minimised with the actor's optimizer.
        """
        self._optimizer_step(self.actor.optimizer, actor_loss, "actor")

    @property
    def checks_each_step(self) -> bool:
        """Whether ``train()`` checks each optimizer step before taking it (``finite_check``, ``"auto"`` resolved)."""
        return self.finite_check == "step" or (self.finite_check == "auto" and self.device.type == "cpu")

    def _optimizer_step(
        self, optimizer: th.optim.Optimizer, loss: th.Tensor, what: str, grad_norm: bool = False
    ) -> th.Tensor | None:
        """
        ``zero_grad``, ``backward`` and ``step`` of one optimizer on ``loss``. With :attr:`checks_each_step`, the loss
        and the gradient are checked first, and the step is not taken when the loss is non-finite or a gradient entry's
        square is (Adam would store it). One host read: the sum of the squared norms of the loss and of each gradient
        tensor; only when that overflows are the parts checked one by one.

        :param optimizer: The optimizer.
        :param loss: Its loss (a scalar tensor).
        :param what: What it trains, for the error message (``"critic"``).
        :param grad_norm: Return the L2 norm of the gradient.
        :return: The gradient's L2 norm over the optimizer's parameters (a device scalar) when asked, else ``None``.
        :raises FloatingPointError: When the checked loss or gradient is non-finite.
        """
        optimizer.zero_grad()
        loss.backward()
        checked = self._step_checks
        if not (checked or grad_norm):
            optimizer.step()  # "call" path: nothing to compute here
            return None
        grads = [param.grad for group in optimizer.param_groups for param in group["params"] if param.grad is not None]
        if checked:  # one norm pass serves the check (with the loss as an extra entry) and the returned norm
            norms = list(th._foreach_norm([*grads, loss.detach().reshape(1)]))
            if not math.isfinite(th.stack(norms).square().sum().item()):
                self._check_step_exactly(optimizer, loss, what)
            norms.pop()
        else:
            norms = list(th._foreach_norm(grads))
        optimizer.step()
        return th.linalg.vector_norm(th.stack(norms)) if grad_norm else None

    def _check_step_exactly(self, optimizer: th.optim.Optimizer, loss: th.Tensor, what: str) -> None:
        """
        The exact check of :meth:`_optimizer_step`, when its one-read test overflowed.

        :param optimizer: An optimizer whose parameters hold gradients.
        :param loss: Its loss.
        :param what: What it trains.
        :raises FloatingPointError: When the loss is non-finite or an entry of a gradient has a non-finite square; the
            message names the data where the replay buffer holds NaN/inf, else the loss or the first such parameter.
        """
        names = {id(param): f"policy.{name}" for name, param in self.policy.named_parameters()}
        params = [param for group in optimizer.param_groups for param in group["params"] if param.grad is not None]
        damaged = [param for param in params if not bool(th.isfinite(param.grad.square()).all())]  # type: ignore[union-attr]
        loss_value = loss.item()
        if math.isfinite(loss_value) and not damaged:
            return  # finite, only large
        first = self._non_finite_replay_data()
        if first is None and not math.isfinite(loss_value):
            first = f"the {what} loss {loss_value}; the networks produced NaN/inf (diverging critic, too large learning rates)"
        if first is None:
            first = f"a non-finite gradient of {names.get(id(damaged[0]), 'a parameter')} (the {what} loss was finite)"
        raise self._training_error(first, f"the {what} step")

    def _check_minibatch(self, data: CostReplayBufferSamples) -> None:
        """
        With :attr:`checks_each_step`, check a sampled minibatch before the gradient step that uses it (one host read).

        :param data: The minibatch.
        :raises FloatingPointError: When it holds a NaN/inf (named by a scan of the replay buffer where it comes from
            there, else the minibatch as sampled, e.g. after ``VecNormalize``).
        """
        if not self._step_checks:
            return
        fields = (data.observations, data.actions, data.next_observations, data.rewards, data.costs)
        if math.isfinite(th.stack([field.sum() for field in fields]).sum().item()):
            return  # one host read; a sum that overflows is checked entry by entry
        if not all(bool(th.isfinite(field).all()) for field in fields):
            first = self._non_finite_replay_data() or "the sampled minibatch (as normalised), not the stored data"
            raise self._training_error(first, "a minibatch")

    def _update_targets(self, gradient_step: int, extra: list[tuple[nn.Module, nn.Module]]) -> None:
        """
        Polyak updates of SAC's critic target and of the ``extra`` ``(network, target)`` pairs.

        :param gradient_step: Index of the gradient step in this ``train()`` call.
        :param extra: Further networks and their targets.
        """
        if gradient_step % self.target_update_interval != 0:
            return
        if self.fused_update:
            nets = [(self.critic, self.critic_target), *extra]
            sources = [param for net, _ in nets for param in net.parameters()]
            polyak_update_foreach(sources, [param for _, target in nets for param in target.parameters()], self.tau)
            polyak_update_foreach(self.batch_norm_stats, self.batch_norm_stats_target, 1.0)
        else:
            polyak_update(self.critic.parameters(), self.critic_target.parameters(), self.tau)
            polyak_update(self.batch_norm_stats, self.batch_norm_stats_target, 1.0)
            for net, target in extra:
                polyak_update(net.parameters(), target.parameters(), self.tau)

    @contextmanager
    def _update_loop(self) -> Iterator[None]:
        """
        The block of a ``train()`` call's gradient steps.

        With ``finite_check="call"``, the model's trainable state (networks, targets, optimizers, lambda, entropy
        coefficient) is copied on entry (:class:`~sb3_lyapunov.common.snapshot.TrainingSnapshot`); when the block
        raises, or when the finite check of :meth:`_record_means` after it fails, the state is restored, so that no
        NaN/inf of a minibatch, a loss or a gradient stays in the model. With ``"step"``, nothing is copied: every
        optimizer step is checked before it is taken (:meth:`_optimizer_step`, :meth:`_check_minibatch`).

        On the fast path (``fused_update``), this actor's distributions skip torch's argument checks within the
        block: each check is a host synchronisation on a GPU (SB3's Gaussian actor does three per call, six per
        gradient step). The finite checks catch what they would. The switch is this model's own
        (:mod:`sb3_lyapunov.common.distributions`): other models and threads keep their checks.
        """
        self._step_checks = self.checks_each_step
        snapshot = not self._step_checks
        if snapshot:
            self._training_snapshot.take()
        distribution = self.actor.action_dist
        switch = distribution if isinstance(distribution, (SquashedDiagGaussianSwitch, StateDependentNoiseSwitch)) else None
        previous = None if switch is None else switch.validate_args
        if switch is not None and self.fused_update:
            switch.validate_args = False
        try:
            yield
        except FloatingPointError:
            if snapshot:
                self._training_snapshot.restore()
            raise  # the checks' own errors, which name the first non-finite quantity
        except Exception as error:
            if snapshot:
                self._training_snapshot.restore()
            data = self._non_finite_replay_data()
            if data is not None:
                raise self._training_error(data) from error
            raise
        finally:
            if switch is not None:
                switch.validate_args = previous

    def _non_finite_replay_data(self) -> str | None:
        """
        :return: Where the replay buffer holds NaN/inf data (a slow scan, for error messages), or ``None``.
        """
        buffer = self.replay_buffer
        found = describe_non_finite_buffer(buffer, buffer.buffer_size if buffer.full else buffer.pos)
        return None if found is None else f"the replay buffer holds {found}: it comes from the data"

    def _training_error(self, first: str, step: str | None = None) -> FloatingPointError:
        """
        :param first: The first non-finite quantity.
        :param step: The step that was not taken (``finite_check="step"``), e.g. ``"the critic step"``.
        :return: The ``FloatingPointError`` of a failed ``train()`` call.
        """
        owner = type(self).__name__
        if self.checks_each_step:
            return stopped_error(owner, f"{step or 'a step'} after update {self._n_updates}", first)
        return restored_error(owner, f"the train() call ending at update {self._n_updates}", first)

    def _record_means(self, values: dict[str, list[th.Tensor]]) -> dict[str, float]:
        """
        Record the mean of each non-empty list of scalar tensors, after the finite check of the ``train()`` call.

        The means, and with ``finite_check="call"`` the sum of the trained parameters' norms (non-finite when any entry
        is), reach the host in one transfer.

        :param values: Log key -> tensors collected over the gradient steps (in the order they were computed).
        :return: Log key -> the recorded mean.
        :raises FloatingPointError: If a mean or a parameter is NaN or infinite (the data holds NaN/inf, or the update
            diverged); with ``finite_check="call"`` the model is then restored to its state before the ``train()``
            call (see :meth:`_update_loop`). The message names the first non-finite quantity.
        """
        keys = [key for key, tensors in values.items() if tensors]
        checks = [th.stack([t.reshape(()) for t in values[key]]).float().mean() for key in keys]
        snapshot = not self._step_checks
        if snapshot:
            checks.append(self._training_snapshot.trained_norm().float())
        read = th.stack(checks).tolist() if checks else []
        means, largest = read[: len(keys)], read[-1] if snapshot else 0.0
        if not math.isfinite(largest) or not all(math.isfinite(mean) for mean in means):
            damaged = None
            if snapshot:
                damaged = self._training_snapshot.first_non_finite()
                self._training_snapshot.restore()
            first = self._non_finite_replay_data()
            if first is None:
                bad = [f"{key}={mean}" for key, mean in zip(keys, means, strict=True) if not math.isfinite(mean)]
                if bad:
                    first = (
                        f"the mean {bad[0]} (all: {', '.join(bad)}); the networks produced NaN/inf "
                        "(diverging critic, too large learning rates)"
                    )
                else:
                    first = f"a non-finite gradient reached {damaged} (the losses were finite)"
            raise self._training_error(first)
        for key, mean in zip(keys, means, strict=True):
            self.logger.record(key, mean)
        return dict(zip(keys, means, strict=True))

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
        return [*super()._excluded_save_params(), "lagrange", "_critic_params", "_training_snapshot", "_step_checks"]

    def _get_torch_save_params(self) -> tuple[list[str], list[str]]:
        state_dicts, variables = super()._get_torch_save_params()
        return [*state_dicts, "lagrange", "lagrange.optimizer"], variables
