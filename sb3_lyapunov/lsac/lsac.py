"""Lyapunov-based Safe Actor-Critic (LSAC), Algorithm 1 of the paper, on top of SB3's SAC."""

from __future__ import annotations

import warnings
from typing import Any, ClassVar, TypeVar

import numpy as np
import torch as th
from stable_baselines3.common.noise import ActionNoise
from stable_baselines3.common.policies import BasePolicy
from stable_baselines3.common.type_aliases import GymEnv, MaybeCallback, Schedule
from stable_baselines3.common.utils import FloatSchedule, update_learning_rate
from stable_baselines3.sac.policies import Actor
from torch import nn
from torch.nn import functional as F

from sb3_lyapunov.common.lagrange import LambdaParameterization
from sb3_lyapunov.common.replay_buffers import CostReplayBuffer, CostReplayBufferSamples
from sb3_lyapunov.common.safe_sac import SafeSAC, rows
from sb3_lyapunov.common.utils import frozen
from sb3_lyapunov.common.validation import check_choice, check_int, check_learning_rate, check_positive
from sb3_lyapunov.lsac.policies import LYAPUNOV_OUTPUTS, LSACPolicy, LyapunovCritic, MlpPolicy

SelfLSAC = TypeVar("SelfLSAC", bound="LSAC")

LYAPUNOV_CANDIDATES = ("value", "cost")
#: Which rows of an edge minibatch the decrease ``Delta L`` averages over (see :meth:`LSAC.lyapunov_delta`).
DECREASE_ROWS = ("all", "in_edge", "to_edge")
#: Gradient steps with ``lambda`` at ``lambda_max`` (and ``Delta L > 0`` on average over them), after which LSAC warns
#: once that the decrease condition is likely infeasible.
LAMBDA_PINNED_WARN_STEPS = 10_000

#: Environment steps of training after which LSAC warns (once) that D_Delta is still too small for an edge minibatch.
EDGE_WARNING_STEPS = 10_000


class LSAC(SafeSAC):
    """
    Lyapunov-based Safe Actor-Critic (LSAC): SAC whose actor also makes a learned Lyapunov critic decrease
    on the edge set, which gives the closed loop a uniformly-ultimately-bounded cost (Theorem 1 of the paper).

    A Lyapunov critic ``L_c(s, a) >= 0`` is fitted to the candidate's target on replay minibatches; on a minibatch
    of the edge buffer D_Delta the decrease ``Delta L = mean[L_c(s', pi(s')) e' - (L_c(s, a) - alpha3 c) e]`` is
    added to SAC's actor loss with the weight ``lambda``, which rises while ``Delta L > 0`` (clamped to
    ``[0, lambda_max]``). Until D_Delta holds ``edge_batch_size`` transitions, the actor steps as plain SAC. The
    update, the options' choices and the paper's Table 1: docs/lsac.md.

    :param policy: The policy model (``"MlpPolicy"`` or an :class:`~sb3_lyapunov.lsac.policies.LSACPolicy` class).
    :param env: The environment (must report ``info["cost"]``), or its registered id.
    :param learning_rate: Learning rate (or schedule) of the Q critic and of the entropy coefficient.
    :param buffer_size: Replay buffer size.
    :param learning_starts: Number of steps of random actions before learning starts.
    :param batch_size: Minibatch size from the replay buffer.
    :param tau: Polyak coefficient of the target networks.
    :param gamma: Discount factor (of the reward and of the ``"value"`` Lyapunov target).
    :param train_freq: Update the model every ``train_freq`` steps (or ``(n, "episode")``).
    :param gradient_steps: Gradient steps per rollout (``-1``: as many as environment steps).
    :param action_noise: Action noise for exploration.
    :param replay_buffer_class: A :class:`~sb3_lyapunov.common.replay_buffers.CostReplayBuffer` subclass (``None``: it).
    :param replay_buffer_kwargs: Keyword arguments of the replay buffer.
    :param optimize_memory_usage: Not supported (must be ``False``).
    :param n_steps: Not supported (must be ``1``).
    :param ent_coef: Entropy coefficient (``"auto"`` to learn it, as SAC).
    :param target_update_interval: Update the target networks every this many gradient steps.
    :param target_entropy: Target entropy when learning ``ent_coef`` (``"auto"``: ``-dim(A)``).
    :param actor_learning_rate: Learning rate (or schedule) of the actor.
    :param ent_coef_learning_rate: Learning rate (or schedule) of the entropy coefficient (``None``: ``learning_rate``).
    :param warmup: Actions of the first ``learning_starts`` steps: ``"random"`` (SAC) or ``"policy"`` (the initial policy).
    :param lyapunov_learning_rate: Learning rate (or schedule) of the Lyapunov critic.
    :param edge_batch_size: Minibatch size from the edge buffer (``None``: ``batch_size``).
    :param lyapunov_candidate: ``L_c``'s target: ``"value"`` (``c + gamma * (1 - done) * L'_c(s', a')``, ``L'_c`` a Polyak
        copy, ``a'`` the Q target's) or ``"cost"`` (``c``).
    :param lyapunov_output: ``"softplus"`` (default), ``"square"``, ``"relu"`` or ``"linear"`` (the authors' code; not
        constrained to be non-negative), see :class:`LyapunovCritic`.
    :param decrease_rows: Which rows of the edge minibatch ``Delta L`` averages over: ``"all"`` (default, the paper's
        condition over D_Delta), ``"in_edge"`` (only the rows whose state is in Delta, ``e = 1``: the decrease while in
        Delta, feasible for a policy that leaves Delta soon enough) or ``"to_edge"`` (the authors' code: the rows that
        reach Delta, ``e' = 1``). What each sums to over an episode: docs/lsac.md, "Feasibility".
    :param target_actor: Sample the next actions of the Q and Lyapunov targets from a Polyak (``tau``) copy of the
        actor instead of the actor itself (the authors' code).
    :param alpha3: Decrease rate ``alpha3 > 0`` of the UUB condition.
    :param eta: Edge threshold ``eta >= 0``: a state is in Delta when its cost is ``> eta``.
    :param lambda_init: Initial Lagrange multiplier (as the authors).
    :param lambda_learning_rate: Learning rate (or schedule) of the multiplier's optimizer.
    :param lambda_max: Upper bound of the multiplier (as the authors).
    :param lambda_parameterization: ``"log"`` (default, the authors' code: Adam on ``log(lambda)``) or ``"linear"``
        (Algorithm 1's gradient ascent on ``lambda``), see :class:`~sb3_lyapunov.common.lagrange.BoundedLagrangeMultiplier`.
    :param finite_check: How ``train()`` keeps NaN/inf out of the model: ``"step"``, ``"call"`` or ``"auto"`` (default),
        see :mod:`sb3_lyapunov.common.finite_guard`.
    :param use_sde: Whether to use generalized State Dependent Exploration.
    :param sde_sample_freq: Sample a new gSDE noise matrix every n steps (``-1``: only at rollout start).
    :param use_sde_at_warmup: Whether to use gSDE instead of uniform sampling during the warm-up phase.
    :param stats_window_size: Number of episodes averaged in the rollout logs.
    :param tensorboard_log: The log location for tensorboard (``None``: no logging).
    :param policy_kwargs: Additional arguments of the policy (e.g. ``net_arch``, ``lyapunov_net_arch``).
    :param verbose: Verbosity level.
    :param seed: Seed of the pseudo random generators.
    :param device: Device (cpu, cuda, ...) on which the code should be run (``"auto"``: SB3's choice).
    :param _init_setup_model: Whether or not to build the network at the creation of the instance.
    """

    policy_aliases: ClassVar[dict[str, type[BasePolicy]]] = {"MlpPolicy": MlpPolicy}
    policy: LSACPolicy
    lyapunov: LyapunovCritic
    lyapunov_target: LyapunovCritic | None
    actor_target: Actor | None

    def __init__(
        self,
        policy: str | type[LSACPolicy],
        env: GymEnv | str,
        learning_rate: float | Schedule = 3e-4,
        buffer_size: int = 1_000_000,
        learning_starts: int = 100,
        batch_size: int = 256,
        tau: float = 0.005,
        gamma: float = 0.99,
        train_freq: int | tuple[int, str] = 1,
        gradient_steps: int = 1,
        action_noise: ActionNoise | None = None,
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
        lyapunov_learning_rate: float | Schedule = 3e-4,
        edge_batch_size: int | None = None,
        lyapunov_candidate: str = "value",
        lyapunov_output: str = "softplus",
        decrease_rows: str = "all",
        target_actor: bool = False,
        alpha3: float = 1.0,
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
        check_choice(name, "lyapunov_candidate", lyapunov_candidate, LYAPUNOV_CANDIDATES)
        check_choice(name, "lyapunov_output", lyapunov_output, LYAPUNOV_OUTPUTS)
        check_choice(name, "decrease_rows", decrease_rows, DECREASE_ROWS)
        if target_actor and use_sde:
            raise ValueError(
                f"{name}: target_actor=True is not supported with use_sde=True (the copy would keep its own noise)."
            )
        if edge_batch_size is not None:
            edge_batch_size = check_int(name, "edge_batch_size", edge_batch_size)
        super().__init__(
            policy,
            env,
            learning_rate=learning_rate,
            actor_learning_rate=actor_learning_rate,
            ent_coef_learning_rate=ent_coef_learning_rate,
            warmup=warmup,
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
            eta=eta,
            lambda_init=lambda_init,
            lambda_learning_rate=lambda_learning_rate,
            lambda_max=lambda_max,
            lambda_parameterization=lambda_parameterization,
            finite_check=finite_check,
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
        self.lyapunov_learning_rate = check_learning_rate(name, "lyapunov_learning_rate", lyapunov_learning_rate)
        self.edge_batch_size = edge_batch_size
        if self.effective_edge_batch_size > self.buffer_size:
            setting = f"edge_batch_size={edge_batch_size}" if edge_batch_size is not None else f"batch_size={batch_size}"
            hint = "" if edge_batch_size is not None else " (edge_batch_size=None takes batch_size); set edge_batch_size"
            raise ValueError(
                f"{name}: edge_batch_size must be <= buffer_size (D_Delta is part of the replay buffer), got "
                f"{setting} > buffer_size={buffer_size}{hint}"
            )
        self.lyapunov_candidate = lyapunov_candidate
        self.lyapunov_output = lyapunov_output
        self.decrease_rows = decrease_rows
        self.target_actor = bool(target_actor)
        self.alpha3 = check_positive(name, "alpha3", alpha3)
        #: Environment steps of training (past ``learning_starts``) with D_Delta too small for an edge minibatch.
        self.edge_steps_skipped = 0
        # Feasibility diagnostic (host-side counters, updated once per train() call).
        self._lambda_steps = 0  # gradient steps with an edge minibatch
        self._lambda_at_max_steps = 0  # ... of which with lambda at lambda_max
        self._lambda_pinned_steps = 0  # current stretch of steps with lambda at lambda_max ...
        self._lambda_pinned_delta = 0.0  # ... and the sum of Delta L over it
        self._warned_infeasible = False
        if _init_setup_model:
            self._setup_model()

    def _setup_model(self) -> None:
        settings = {
            "lyapunov_output": self.lyapunov_output,
            "use_lyapunov_target": self.lyapunov_candidate == "value",
            "use_target_actor": self.target_actor,
        }
        for key, value in settings.items():
            if key in self.policy_kwargs and self.policy_kwargs[key] != value:
                raise ValueError(
                    f"policy_kwargs[{key!r}]={self.policy_kwargs[key]!r} contradicts the LSAC setting {value!r} "
                    "(set lyapunov_output / lyapunov_candidate / target_actor on LSAC, not in policy_kwargs)."
                )
        self.policy_kwargs = {**self.policy_kwargs, **settings}
        super()._setup_model()
        self.lyapunov_lr_schedule = FloatSchedule(self.lyapunov_learning_rate)
        update_learning_rate(self.lyapunov.optimizer, self.lyapunov_lr_schedule(1))

    def _on_step(self) -> None:
        """
        Count (and log as ``train/edge_steps_skipped``) the environment steps of training during which D_Delta holds
        fewer than ``edge_batch_size`` transitions, the actor trains as plain SAC and lambda is frozen; warn once
        when they reach :data:`EDGE_WARNING_STEPS`.
        """
        super()._on_step()
        edge_batch_size = self.effective_edge_batch_size
        if self.num_timesteps <= self.learning_starts or self.replay_buffer.edge_size >= edge_batch_size:
            return
        before = self.edge_steps_skipped
        self.edge_steps_skipped += self.n_envs
        self.logger.record("train/edge_steps_skipped", self.edge_steps_skipped)
        if before < EDGE_WARNING_STEPS <= self.edge_steps_skipped:
            warnings.warn(
                f"{type(self).__name__}: after {self.edge_steps_skipped} environment steps of training, the edge buffer "
                f"D_Delta holds {self.replay_buffer.edge_size} transitions, fewer than edge_batch_size={edge_batch_size}: "
                f"the actor trains as plain SAC and lambda stays at {self.lagrange.value.item():.4g} until it fills "
                "(lower edge_batch_size, or eta if the costs rarely exceed it).",
                stacklevel=2,
            )

    def _create_aliases(self) -> None:
        super()._create_aliases()
        self.lyapunov = self.policy.lyapunov
        self.lyapunov_target = self.policy.lyapunov_target
        self.actor_target = self.policy.actor_target

    def _next_action_actor(self) -> Actor:
        """:return: The Polyak copy of the actor with ``target_actor``, else the actor."""
        return self.actor if self.actor_target is None else self.actor_target

    @property
    def effective_edge_batch_size(self) -> int:
        """Minibatch size from the edge buffer (``edge_batch_size``, or ``batch_size`` when it is ``None``)."""
        return self.batch_size if self.edge_batch_size is None else self.edge_batch_size

    def lyapunov_targets(
        self, costs: th.Tensor, dones: th.Tensor, next_observations: th.Tensor, next_actions: th.Tensor
    ) -> th.Tensor:
        """
        The regression target of the Lyapunov critic for the chosen candidate (no gradient).

        :param costs: ``c``, shape ``(batch, 1)``.
        :param dones: Terminations (not timeouts), shape ``(batch, 1)``.
        :param next_observations: ``s'``.
        :param next_actions: ``a' ~ pi(s')`` (unused by the ``"cost"`` candidate).
        :return: ``c`` (``"cost"``) or ``c + gamma * (1 - done) * L'_c(s', a')`` (``"value"``), shape ``(batch, 1)``.
        """
        if self.lyapunov_candidate == "cost":
            return costs
        assert self.lyapunov_target is not None
        with th.no_grad():
            return costs + self.gamma * (1 - dones) * self.lyapunov_target(next_observations, next_actions)

    def lyapunov_delta(self, edge: CostReplayBufferSamples, next_actions_pi: th.Tensor) -> th.Tensor:
        """
        The decrease ``Delta L`` on an edge minibatch: the mean of the rows ``L_c(s', pi(s')) e' - (L_c(s, a) - alpha3 c) e``
        over all rows (``decrease_rows="all"``) or those with ``e = 1`` (``"in_edge"``; ``0`` without any); ``"to_edge"``:
        the mean of ``L_c(s', pi(s')) - L_c(s, a) + alpha3 c`` over the rows with ``e' = 1``. The Lyapunov critic is
        frozen: the gradient reaches the actor only, through ``next_actions_pi``.

        :param edge: Edge-buffer transitions (observations, actions, next observations, costs and flags).
        :param next_actions_pi: ``pi(s')`` for them, with gradient into the actor.
        :return: The scalar ``Delta L``.
        """
        # L_c(s, a) carries no gradient: evaluated without a graph, the backward pass skips those rows.
        with th.no_grad():
            value_sa = self.lyapunov(edge.observations, edge.actions)
        with frozen(self.lyapunov.parameters()):
            value_next = self.lyapunov(edge.next_observations, next_actions_pi)
        if self.decrease_rows == "to_edge":
            rows, weights = value_next - value_sa + self.alpha3 * edge.costs, edge.next_in_edge
        else:
            rows = value_next * edge.next_in_edge - (value_sa - self.alpha3 * edge.costs) * edge.in_edge
            if self.decrease_rows == "all":
                return rows.mean()
            weights = edge.in_edge
        return (rows * weights).sum() / weights.sum().clamp(min=1.0)

    def train(self, gradient_steps: int, batch_size: int = 64) -> None:
        """
        :meth:`SafeSAC.train <sb3_lyapunov.common.safe_sac.SafeSAC.train>`, then the feasibility diagnostic.

        :param gradient_steps: Number of gradient steps.
        :param batch_size: Replay minibatch size.
        """
        super().train(gradient_steps, batch_size)
        self.logger.record("train/edge_buffer_size", self.replay_buffer.edge_size)
        self._check_feasibility(self.finite_guard.means, gradient_steps)

    def _update_learning_rates(self) -> None:
        super()._update_learning_rates()
        update_learning_rate(self.lyapunov.optimizer, self.lyapunov_lr_schedule(self._current_progress_remaining))

    def _sample(self, batch_size: int) -> CostReplayBufferSamples:
        """
        :param batch_size: Replay minibatch size.
        :return: ``batch_size`` replay rows, followed by ``edge_batch_size`` rows of D_Delta once it holds that many.
        """
        edge_batch_size = self.effective_edge_batch_size
        edge_active = self.replay_buffer.edge_size >= edge_batch_size
        return self.replay_buffer.sample(
            batch_size, env=self._vec_normalize_env, edge_batch_size=edge_batch_size if edge_active else 0
        )

    def _safety_critic_step(
        self, replay: CostReplayBufferSamples, next_actions: th.Tensor, logs: dict[str, list[th.Tensor]]
    ) -> None:
        """The hook of :meth:`SafeSAC.train`: fit the Lyapunov critic to the candidate's target by least squares."""
        lyapunov_target = self.lyapunov_targets(replay.costs, replay.dones, replay.next_observations, next_actions)
        lyapunov_values = self.lyapunov(replay.observations, replay.actions)
        lyapunov_loss = 0.5 * F.mse_loss(lyapunov_values, lyapunov_target)
        grad_norm = self.finite_guard.step(self.lyapunov.optimizer, lyapunov_loss, "Lyapunov critic", grad_norm=True)
        assert grad_norm is not None
        logs["train/lyapunov_grad_norm"].append(grad_norm)
        logs["train/lyapunov_loss"].append(lyapunov_loss.detach())
        logs["train/lyapunov_value"].append(lyapunov_values.detach().mean())
        logs["train/lyapunov_target"].append(lyapunov_target.mean())

    def _safety_actor_loss(
        self, data: CostReplayBufferSamples, actions: th.Tensor, batch_size: int, logs: dict[str, list[th.Tensor]]
    ) -> tuple[th.Tensor, th.Tensor] | None:
        """
        The hook of :meth:`SafeSAC.train`: ``Delta L`` on the edge rows as both the term and the constraint value
        (``None`` without edge rows, during the cold start).
        """
        if data.observations.shape[0] == batch_size:
            return None
        delta = self.lyapunov_delta(rows(data, slice(batch_size, None)), actions[batch_size:])
        logs["train/lyapunov_delta"].append(delta.detach())
        return delta, delta

    def _safety_targets(self) -> list[tuple[nn.Module, nn.Module]]:
        """:return: The Lyapunov critic's target (``"value"`` candidate) and the actor's (``target_actor``)."""
        pairs: list[tuple[nn.Module, nn.Module]] = []
        if self.lyapunov_target is not None:
            pairs.append((self.lyapunov, self.lyapunov_target))
        if self.actor_target is not None:
            pairs.append((self.actor, self.actor_target))
        return pairs

    def _check_feasibility(self, means: dict[str, float], gradient_steps: int) -> None:
        """
        Log ``train/lambda_at_max`` (the share of all gradient steps so far, among those with an edge minibatch, that
        left ``lambda`` at ``lambda_max``) and warn once when ``lambda`` has stayed at its bound for
        ``LAMBDA_PINNED_WARN_STEPS`` steps while ``Delta L`` was positive on average: the decrease condition is then
        likely infeasible, and ``lambda`` acts as a fixed penalty ``lambda_max`` rather than as a multiplier.

        :param means: This ``train()`` call's means (``train/lambda_at_bound``, ``train/lyapunov_delta``).
        :param gradient_steps: Gradient steps of this call.
        """
        if "train/lambda_at_bound" not in means:
            return
        at_bound = means["train/lambda_at_bound"]
        self._lambda_steps += gradient_steps
        self._lambda_at_max_steps += round(at_bound * gradient_steps)
        self.logger.record("train/lambda_at_max", self._lambda_at_max_steps / self._lambda_steps)
        if at_bound == 1.0:
            self._lambda_pinned_steps += gradient_steps
            self._lambda_pinned_delta += means["train/lyapunov_delta"] * gradient_steps
        else:
            self._lambda_pinned_steps, self._lambda_pinned_delta = 0, 0.0
        pinned = self._lambda_pinned_steps >= LAMBDA_PINNED_WARN_STEPS and self._lambda_pinned_delta > 0.0
        if pinned and not self._warned_infeasible:
            self._warned_infeasible = True
            hint = (
                "decrease_rows='all' with episodes that start outside Delta: their terms sum to "
                "L(s_{N+1}) e_{N+1} - L(s_0) e_0 + alpha3 * sum c e >= 0; try decrease_rows='in_edge'"
                if self.decrease_rows == "all"
                else "the policy stays in Delta too long for this alpha3"
            )
            if self.lyapunov_candidate == "value" and self.alpha3 >= 1.0:
                hint += "; with the 'value' candidate and alpha3 >= 1 a fitted L_c gives Delta L = (1 - gamma) L(s') >= 0 on "
                hint += "every edge-to-edge row: use alpha3 < 1"
            warnings.warn(
                f"LSAC: lambda has stayed at lambda_max={self.lambda_max:g} for {self._lambda_pinned_steps} gradient steps "
                f"while the decrease Delta L stayed > 0 (candidate {self.lyapunov_candidate!r}, alpha3={self.alpha3:g}, "
                f"decrease_rows={self.decrease_rows!r}): the decrease condition is likely infeasible ({hint}); see "
                "docs/lsac.md, 'Feasibility'. lambda now acts as the fixed penalty lambda_max.",
                stacklevel=2,
            )

    def lyapunov_value(self, observation: np.ndarray, n_action_samples: int = 16) -> np.ndarray:
        """
        The Lyapunov function ``L(s) = E_{a ~ pi(s)} L_c(s, a)``, averaged over ``n_action_samples`` sampled actions.

        Observations are taken as the policy sees them (already normalized when training used VecNormalize).

        :param observation: A batch of observations, shape ``(n, *obs_shape)`` (or one observation).
        :param n_action_samples: Number of actions sampled per state.
        :return: ``L(s)``, shape ``(n,)`` (``(1,)`` for one observation).
        """
        return self._expectation_over_policy(self.policy.lyapunov_value, observation, n_action_samples)

    def learn(
        self: SelfLSAC,
        total_timesteps: int,
        callback: MaybeCallback = None,
        log_interval: int = 4,
        tb_log_name: str = "LSAC",
        reset_num_timesteps: bool = True,
        progress_bar: bool = False,
    ) -> SelfLSAC:
        return super().learn(
            total_timesteps=total_timesteps,
            callback=callback,
            log_interval=log_interval,
            tb_log_name=tb_log_name,
            reset_num_timesteps=reset_num_timesteps,
            progress_bar=progress_bar,
        )

    def _excluded_save_params(self) -> list[str]:
        return [*super()._excluded_save_params(), "lyapunov", "lyapunov_target", "actor_target"]

    def _get_torch_save_params(self) -> tuple[list[str], list[str]]:
        state_dicts, variables = super()._get_torch_save_params()
        return [*state_dicts, "lyapunov.optimizer"], variables
