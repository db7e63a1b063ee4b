"""Safe SAC (SSAC): SAC with a cost critic and a Lagrangian constraint, the paper's off-policy baseline."""

from __future__ import annotations

from typing import Any, ClassVar, TypeVar

import numpy as np
import torch as th
from stable_baselines3.common.noise import ActionNoise
from stable_baselines3.common.policies import BasePolicy, ContinuousCritic
from stable_baselines3.common.type_aliases import GymEnv, MaybeCallback, Schedule
from stable_baselines3.common.utils import update_learning_rate
from torch import nn
from torch.nn import functional as F

from sb3_lyapunov.common.lagrange import LambdaParameterization
from sb3_lyapunov.common.replay_buffers import CostReplayBuffer, CostReplayBufferSamples
from sb3_lyapunov.common.safe_sac import SafeSAC
from sb3_lyapunov.common.utils import frozen
from sb3_lyapunov.common.validation import check_non_negative, check_unit_interval
from sb3_lyapunov.ssac.policies import MlpPolicy, SSACPolicy

SelfSSAC = TypeVar("SelfSSAC", bound="SSAC")


class SSAC(SafeSAC):
    """
    Safe Soft Actor-Critic: SAC under the constraint ``E_D[Q_c(s, pi(s))] <= d`` by Lagrangian relaxation.

    A cost critic ``Q_c`` learns ``c + cost_gamma * (1 - done) * Q'_c(s', a')`` (``a' ~ pi(s')``, the same
    sample as the Q target; ``Q'_c`` a Polyak copy). The actor minimises SAC's loss plus
    ``lambda * mean Q_c(s, pi(s))`` (``Q_c`` frozen there) and ``lambda >= 0`` rises by gradient ascent while
    ``mean Q_c(s, pi(s)) > cost_limit``, clamped to ``[0, lambda_max]``. The authors' baseline used a safety
    discount of 0.5 and ``d = 0.5``, the defaults here.

    :param policy: The policy model (``"MlpPolicy"`` or an :class:`~sb3_lyapunov.ssac.policies.SSACPolicy` class).
    :param env: The environment (must report ``info["cost"]``), or its registered id.
    :param learning_rate: Learning rate (or schedule) of the Q critic, the cost critic and the entropy coefficient.
    :param buffer_size: Replay buffer size.
    :param learning_starts: Number of steps of random actions before learning starts.
    :param batch_size: Minibatch size.
    :param tau: Polyak coefficient of the target networks.
    :param gamma: Discount factor of the reward.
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
    :param cost_limit: The constraint's bound ``d`` on the expected discounted cost.
    :param cost_gamma: Discount of the cost critic, in ``[0, 1)``.
    :param lambda_init: Initial Lagrange multiplier.
    :param lambda_learning_rate: Learning rate (or schedule) of the multiplier's optimizer.
    :param lambda_max: Upper bound of the multiplier.
    :param lambda_parameterization: ``"log"`` (default, the authors' code: Adam on ``log(lambda)``) or ``"linear"``
        (Algorithm 1's gradient ascent on ``lambda``), see :class:`~sb3_lyapunov.common.lagrange.BoundedLagrangeMultiplier`.
    :param finite_check: How ``train()`` keeps NaN/inf out of the model: ``"step"``, ``"call"`` or ``"auto"`` (default),
        see :mod:`sb3_lyapunov.common.finite_guard`.
    :param use_sde: Whether to use generalized State Dependent Exploration.
    :param sde_sample_freq: Sample a new gSDE noise matrix every n steps (``-1``: only at rollout start).
    :param use_sde_at_warmup: Whether to use gSDE instead of uniform sampling during the warm-up phase.
    :param stats_window_size: Number of episodes averaged in the rollout logs.
    :param tensorboard_log: The log location for tensorboard (``None``: no logging).
    :param policy_kwargs: Additional arguments of the policy.
    :param verbose: Verbosity level.
    :param seed: Seed of the pseudo random generators.
    :param device: Device (cpu, cuda, ...) on which the code should be run (``"auto"``: SB3's choice).
    :param _init_setup_model: Whether or not to build the network at the creation of the instance.
    """

    policy_aliases: ClassVar[dict[str, type[BasePolicy]]] = {"MlpPolicy": MlpPolicy}
    policy: SSACPolicy
    cost_critic: ContinuousCritic
    cost_critic_target: ContinuousCritic

    def __init__(
        self,
        policy: str | type[SSACPolicy],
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
        cost_limit: float = 0.5,
        cost_gamma: float = 0.5,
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
        cost_limit = check_non_negative(type(self).__name__, "cost_limit", cost_limit)
        cost_gamma = check_unit_interval(type(self).__name__, "cost_gamma", cost_gamma, open_high=True)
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
        self.cost_limit = cost_limit
        self.cost_gamma = cost_gamma
        if _init_setup_model:
            self._setup_model()

    def _create_aliases(self) -> None:
        super()._create_aliases()
        self.cost_critic = self.policy.cost_critic
        self.cost_critic_target = self.policy.cost_critic_target

    def cost_targets(
        self, costs: th.Tensor, dones: th.Tensor, next_observations: th.Tensor, next_actions: th.Tensor
    ) -> th.Tensor:
        """
        The TD target of the cost critic (no gradient).

        :param costs: ``c``, shape ``(batch, 1)``.
        :param dones: Terminations (not timeouts), shape ``(batch, 1)``.
        :param next_observations: ``s'``.
        :param next_actions: ``a' ~ pi(s')``.
        :return: ``c + cost_gamma * (1 - done) * Q'_c(s', a')``, shape ``(batch, 1)``.
        """
        with th.no_grad():
            return costs + self.cost_gamma * (1 - dones) * self.cost_critic_target(next_observations, next_actions)[0]

    def _update_learning_rates(self) -> None:
        super()._update_learning_rates()
        update_learning_rate(self.cost_critic.optimizer, self.lr_schedule(self._current_progress_remaining))

    def _safety_critic_step(
        self, replay: CostReplayBufferSamples, next_actions: th.Tensor, logs: dict[str, list[th.Tensor]]
    ) -> None:
        """The hook of :meth:`SafeSAC.train`: the TD step of the cost critic on the replay rows."""
        cost_target = self.cost_targets(replay.costs, replay.dones, replay.next_observations, next_actions)
        cost_critic_loss = 0.5 * F.mse_loss(self.cost_critic(replay.observations, replay.actions)[0], cost_target)
        self.finite_guard.step(self.cost_critic.optimizer, cost_critic_loss, "cost critic")
        logs["train/cost_critic_loss"].append(cost_critic_loss.detach())

    def _safety_actor_loss(
        self, data: CostReplayBufferSamples, actions: th.Tensor, batch_size: int, logs: dict[str, list[th.Tensor]]
    ) -> tuple[th.Tensor, th.Tensor]:
        """
        The hook of :meth:`SafeSAC.train`: ``mean Q_c(s, pi(s))`` and the constraint value ``mean Q_c(s, pi(s)) - cost_limit``.
        """
        with frozen(self.cost_critic.parameters()):
            cost_value = self.cost_critic(data.observations, actions)[0].mean()
        logs["train/cost_value"].append(cost_value.detach())
        return cost_value, cost_value - self.cost_limit

    def _safety_targets(self) -> list[tuple[nn.Module, nn.Module]]:
        """:return: The cost critic's Polyak target."""
        return [(self.cost_critic, self.cost_critic_target)]

    def cost_value(self, observation: np.ndarray, n_action_samples: int = 16) -> np.ndarray:
        """
        The expected discounted cost ``E_{a ~ pi(s)} Q_c(s, a)``, averaged over ``n_action_samples`` sampled actions.

        :param observation: A batch of observations, shape ``(n, *obs_shape)`` (or one observation).
        :param n_action_samples: Number of actions sampled per state.
        :return: Shape ``(n,)`` (``(1,)`` for one observation).
        """
        return self._expectation_over_policy(self.policy.cost_value, observation, n_action_samples)

    def learn(
        self: SelfSSAC,
        total_timesteps: int,
        callback: MaybeCallback = None,
        log_interval: int = 4,
        tb_log_name: str = "SSAC",
        reset_num_timesteps: bool = True,
        progress_bar: bool = False,
    ) -> SelfSSAC:
        return super().learn(
            total_timesteps=total_timesteps,
            callback=callback,
            log_interval=log_interval,
            tb_log_name=tb_log_name,
            reset_num_timesteps=reset_num_timesteps,
            progress_bar=progress_bar,
        )

    def _excluded_save_params(self) -> list[str]:
        return [*super()._excluded_save_params(), "cost_critic", "cost_critic_target"]

    def _get_torch_save_params(self) -> tuple[list[str], list[str]]:
        state_dicts, variables = super()._get_torch_save_params()
        return [*state_dicts, "cost_critic.optimizer"], variables
