"""The trust-region core of LCPO and CPO on SB3's ``OnPolicyAlgorithm`` (the on-policy twin of :mod:`.safe_sac`).

:class:`SafeTrustRegionAlgorithm` is shared by LCPO (:mod:`sb3_lyapunov.lcpo`) and CPO (:mod:`sb3_lyapunov.cpo`): rollout
collection with costs and edge flags, critic fitting, the objective gradient, Fisher-vector products, conjugate
gradient, the analytic dual (:mod:`sb3_lyapunov.common.trust_region`) and the line search. A subclass only says
what the constraint is (:meth:`SafeTrustRegionAlgorithm._constraint`) and what its safety critic learns.
"""

from __future__ import annotations

import copy
import math
import warnings
from collections.abc import Callable
from dataclasses import dataclass
from typing import Any, ClassVar, TypeVar

import numpy as np
import torch as th
from gymnasium import spaces
from sb3_contrib.common.utils import flat_grad
from stable_baselines3.common.buffers import RolloutBuffer
from stable_baselines3.common.callbacks import BaseCallback
from stable_baselines3.common.distributions import kl_divergence
from stable_baselines3.common.on_policy_algorithm import OnPolicyAlgorithm
from stable_baselines3.common.type_aliases import GymEnv, MaybeCallback, Schedule
from stable_baselines3.common.utils import FloatSchedule, explained_variance, obs_as_tensor, update_learning_rate
from stable_baselines3.common.vec_env import VecEnv
from torch.nn import functional as F
from torch.nn.utils import parameters_to_vector

from sb3_lyapunov.common.cost import get_cost, get_violation, reset_costs, vec_env_name
from sb3_lyapunov.common.edge import in_edge_set
from sb3_lyapunov.common.logging import CostLoggingMixin
from sb3_lyapunov.common.policies import SafeActorCriticPolicy
from sb3_lyapunov.common.rollout_buffers import CostRolloutBuffer, CostRolloutBufferSamples
from sb3_lyapunov.common.snapshot import TrainingSnapshot, restored_error
from sb3_lyapunov.common.trust_region import (
    DualCase,
    LineSearchPoint,
    assign_flat_parameters,
    backtracking_line_search,
    fisher_vector_product_fn,
    line_search_acceptance,
    solve_fisher_system,
    solve_trust_region_dual,
)
from sb3_lyapunov.common.utils import fast_optimizer_kwargs
from sb3_lyapunov.common.validation import (
    check_finite_data,
    check_int,
    check_interval,
    check_learning_rate,
    check_non_negative,
    check_positive,
    check_unit_interval,
    describe_non_finite_buffer,
)

SelfSafeTrustRegion = TypeVar("SelfSafeTrustRegion", bound="SafeTrustRegionAlgorithm")

#: Squared norm under which a constraint gradient counts as zero: only an exactly zero one (empty edge set, a
#: constant Lyapunov function), not CPO's 1e-8 (docs/lcpo.md, "Notes": constraints in small units).
ZERO_GRADIENT_EPS = 0.0

#: Consecutive recovery updates after which a warning says the constraint is likely infeasible (once per model).
RECOVERY_WARNING_UPDATES = 10


@dataclass
class Constraint:
    """
    The constraint of one update as a function of the probability ratios of the whole rollout batch.

    :param value_fn: Maps the ratios ``pi_theta(a|s) / pi_k(a|s)`` (shape ``(batch,)``) to the sample constraint
        value (``<= 0``: satisfied), differentiable in the ratios.
    :param info: Extra figures to log under ``train/`` (e.g. the size of the edge set).
    :param zero_gradient: Whether the constraint does not depend on the policy (empty edge set): the solver then
        takes the TRPO step and no conjugate-gradient solve is spent on it.
    """

    value_fn: Callable[[th.Tensor], th.Tensor]
    info: dict[str, float]
    zero_gradient: bool = False


class SafeTrustRegionAlgorithm(CostLoggingMixin, OnPolicyAlgorithm):
    """
    The trust-region core of LCPO and CPO (Achiam et al., 2017) on SB3's ``OnPolicyAlgorithm``.

    One iteration (rollout, critics, linearisation, dual, line search) is described in docs/lcpo.md, "One iteration".

    :param policy: The policy (``"MlpPolicy"`` or a :class:`~sb3_lyapunov.common.policies.SafeActorCriticPolicy` subclass).
    :param env: The environment (must report ``info["cost"]`` on every step).
    :param learning_rate: Learning rate of the value network (float or schedule).
    :param safety_critic_learning_rate: Learning rate of the safety critic (float or schedule).
    :param n_steps: Steps per environment and iteration (the batch is ``n_steps * n_envs``).
    :param batch_size: Minibatch size of the critic updates.
    :param gamma: Discount of the reward.
    :param gae_lambda: GAE lambda of the reward.
    :param cost_gamma: Discount of the cost returns of the rollout buffer.
    :param cost_gae_lambda: GAE lambda of the cost.
    :param target_kl: Trust-region size ``delta`` (the step size of Table 2).
    :param cg_max_steps: Maximum conjugate-gradient iterations per solve.
    :param cg_damping: Damping of the Fisher-vector product.
    :param line_search_shrinking_factor: Step fraction between two line-search candidates.
    :param line_search_max_iter: Maximum number of line-search candidates.
    :param n_critic_updates: Epochs of critic updates per iteration.
    :param normalize_advantage: Whether to normalise the reward advantages.
    :param eta: Edge-set threshold: ``s`` is in Delta when its cost is ``> eta``.
    :param stats_window_size: Episodes averaged in the rollout logs.
    :param tensorboard_log: Tensorboard log folder (None: no tensorboard).
    :param policy_kwargs: Keyword arguments of the policy.
    :param verbose: 0 silent, 1 info, 2 debug (prints the dual case of each update).
    :param seed: Random seed.
    :param device: PyTorch device.
    :param _init_setup_model: Whether to build the networks at construction.
    """

    policy: SafeActorCriticPolicy  # type: ignore[assignment]
    rollout_buffer: CostRolloutBuffer  # type: ignore[assignment]
    #: Whether the safety critic's value at every step is needed for the cost GAE (CPO's cost value function).
    _cost_values_per_step: ClassVar[bool] = False
    #: Log key of the safety critic's loss.
    _safety_loss_key: ClassVar[str] = "train/safety_critic_loss"
    #: The name of the safety critic's learning rate among the subclass's arguments (for error messages).
    _safety_critic_learning_rate_name: ClassVar[str] = "safety_critic_learning_rate"

    def __init__(
        self,
        policy: str | type[SafeActorCriticPolicy],
        env: GymEnv | str,
        learning_rate: float | Schedule = 1e-4,
        safety_critic_learning_rate: float | Schedule = 1e-4,
        n_steps: int = 10_000,
        batch_size: int = 250,
        gamma: float = 0.99,
        gae_lambda: float = 0.95,
        cost_gamma: float = 0.99,
        cost_gae_lambda: float = 0.95,
        target_kl: float = 0.01,
        cg_max_steps: int = 15,
        cg_damping: float = 0.1,
        line_search_shrinking_factor: float = 0.8,
        line_search_max_iter: int = 10,
        n_critic_updates: int = 10,
        normalize_advantage: bool = True,
        eta: float = 0.0,
        stats_window_size: int = 100,
        tensorboard_log: str | None = None,
        policy_kwargs: dict[str, Any] | None = None,
        verbose: int = 0,
        seed: int | None = None,
        device: th.device | str = "auto",
        _init_setup_model: bool = True,
    ) -> None:
        name = type(self).__name__
        learning_rate = check_learning_rate(name, "learning_rate", learning_rate)
        self.safety_critic_learning_rate = check_learning_rate(
            name, self._safety_critic_learning_rate_name, safety_critic_learning_rate
        )
        n_steps = check_int(name, "n_steps", n_steps)
        self.batch_size = check_int(name, "batch_size", batch_size)
        gamma = check_unit_interval(name, "gamma", gamma)
        gae_lambda = check_unit_interval(name, "gae_lambda", gae_lambda)
        self.cost_gamma = check_unit_interval(name, "cost_gamma", cost_gamma)
        self.cost_gae_lambda = check_unit_interval(name, "cost_gae_lambda", cost_gae_lambda)
        self.target_kl = check_positive(name, "target_kl", target_kl)
        self.cg_max_steps = check_int(name, "cg_max_steps", cg_max_steps)
        self.cg_damping = check_non_negative(name, "cg_damping", cg_damping)
        self.line_search_shrinking_factor = check_interval(
            name, "line_search_shrinking_factor", line_search_shrinking_factor, 0.0, 1.0, open_low=True, open_high=True
        )
        self.line_search_max_iter = check_int(name, "line_search_max_iter", line_search_max_iter)
        self.n_critic_updates = check_int(name, "n_critic_updates", n_critic_updates, minimum=0)
        stats_window_size = check_int(name, "stats_window_size", stats_window_size)
        self.normalize_advantage = bool(normalize_advantage)
        self.eta = check_non_negative(name, "eta", eta)
        self._last_in_edge: np.ndarray | None = None
        #: ``c(s_t)`` of each environment's current state (``reset``'s cost after a reset).
        self._last_state_cost: np.ndarray | None = None
        self._episode_cost_acc: np.ndarray | None = None
        self._episode_len_acc: np.ndarray | None = None
        self._rollout_episode_costs: list[float] = []
        self._rollout_episode_lengths: list[int] = []
        #: Updates that took the recovery case (dual case 0): in all, in a row up to the last update; warned yet.
        self.n_recovery_updates = 0
        self.consecutive_recovery_updates = 0
        self.recovery_warned = False

        super().__init__(
            policy,
            env,
            learning_rate=learning_rate,
            n_steps=n_steps,
            gamma=gamma,
            gae_lambda=gae_lambda,
            ent_coef=0.0,
            vf_coef=0.0,
            max_grad_norm=0.0,
            use_sde=False,
            sde_sample_freq=-1,
            stats_window_size=stats_window_size,
            tensorboard_log=tensorboard_log,
            policy_kwargs=policy_kwargs,
            verbose=verbose,
            seed=seed,
            device=device,
            _init_setup_model=False,
            supported_action_spaces=(spaces.Box,),
        )
        if self.env is not None and self.normalize_advantage and self.n_steps * self.env.num_envs < 2:
            raise ValueError(
                f"n_steps * n_envs must be > 1 to normalise advantages, got n_steps={self.n_steps}, n_envs={self.env.num_envs}"
            )
        if _init_setup_model:
            self._setup_model()

    # ------------------------------------------------------------------ setup
    def _setup_model(self) -> None:
        self.rollout_buffer_class = CostRolloutBuffer
        self.rollout_buffer_kwargs = {"cost_gamma": self.cost_gamma, "cost_gae_lambda": self.cost_gae_lambda}
        self.policy_kwargs = fast_optimizer_kwargs(self.policy_kwargs, self.device, adam_defaults={"eps": 1e-5})
        super()._setup_model()
        if not isinstance(self.policy, SafeActorCriticPolicy):
            raise TypeError(
                f"{type(self).__name__} needs a policy derived from SafeActorCriticPolicy (e.g. 'MlpPolicy'), "
                f"got {type(self.policy).__name__}"
            )
        self.safety_critic_lr_schedule = FloatSchedule(self.safety_critic_learning_rate)
        self._training_snapshot = TrainingSnapshot(self)

    def _setup_learn(
        self,
        total_timesteps: int,
        callback: MaybeCallback = None,
        reset_num_timesteps: bool = True,
        tb_log_name: str = "run",
        progress_bar: bool = False,
    ) -> tuple[int, BaseCallback]:
        will_reset = reset_num_timesteps or self._last_obs is None
        if self.env is not None and total_timesteps < self.n_steps * self.env.num_envs:
            batch = self.n_steps * self.env.num_envs
            warnings.warn(
                f"total_timesteps={total_timesteps} is less than one iteration of {type(self).__name__} "
                f"(n_steps * n_envs = {batch}): one full iteration of {batch} steps will run. "
                "Lower n_steps for a shorter run.",
                UserWarning,
                stacklevel=3,
            )
        result = super()._setup_learn(total_timesteps, callback, reset_num_timesteps, tb_log_name, progress_bar)
        assert self.env is not None
        n_envs = self.env.num_envs
        if will_reset:
            check_finite_data(type(self).__name__, "at reset", observations=self._last_obs)
        stale = self._last_in_edge is None or self._last_in_edge.shape != (n_envs,) or self._last_state_cost is None
        if will_reset or stale:
            # e of each episode's first step: the reset state's cost
            self._last_state_cost = reset_costs(self.env).astype(np.float32)
            self._last_in_edge = in_edge_set(self._last_state_cost, self.eta).astype(np.float32)
            self._episode_cost_acc = np.zeros(n_envs, dtype=np.float64)
            self._episode_len_acc = np.zeros(n_envs, dtype=np.int64)
        return result

    def _excluded_save_params(self) -> list[str]:
        return [*super()._excluded_save_params(), "safety_critic_lr_schedule", "_training_snapshot"]

    def _get_torch_save_params(self) -> tuple[list[str], list[str]]:
        return ["policy", "policy.optimizer", "policy.safety_critic_optimizer"], []

    # -------------------------------------------------------------- rollouts
    def _safety_critic_numpy(self, obs: np.ndarray) -> np.ndarray:
        with th.no_grad():
            return self.policy.predict_safety_critic(obs_as_tensor(obs, self.device)).cpu().numpy()  # type: ignore[arg-type]

    def collect_rollouts(
        self,
        env: VecEnv,
        callback: BaseCallback,
        rollout_buffer: RolloutBuffer,
        n_rollout_steps: int,
    ) -> bool:
        """
        Collect ``n_rollout_steps`` per environment into the cost rollout buffer: SB3's loop plus the cost, its
        truncation bootstrap and the edge flags (docs/lcpo.md, "One iteration"). A missing ``info["cost"]`` raises
        a ``MissingCostError``; NaN/inf rewards and observations are refused by
        :func:`~sb3_lyapunov.common.validation.check_finite_data`, naming the field, the environment and the step.

        :param env: The training environment.
        :param callback: Callback called at every step.
        :param rollout_buffer: A :class:`~sb3_lyapunov.common.rollout_buffers.CostRolloutBuffer`.
        :param n_rollout_steps: Steps per environment.
        :return: False if the callback stopped training.
        """
        assert self._last_obs is not None, "No previous observation was provided"
        assert self._last_in_edge is not None and self._episode_cost_acc is not None and self._episode_len_acc is not None
        assert self._last_state_cost is not None
        if not isinstance(rollout_buffer, CostRolloutBuffer):
            raise TypeError(f"{type(self).__name__} needs a CostRolloutBuffer, got {type(rollout_buffer).__name__}")
        self.policy.set_training_mode(False)
        env_name = vec_env_name(env)
        n_steps = 0
        n_violations = 0
        needs_cost_values = self._needs_cost_values()
        rollout_buffer.reset()
        self._rollout_episode_costs = []
        self._rollout_episode_lengths = []
        callback.on_rollout_start()

        while n_steps < n_rollout_steps:
            with th.no_grad():
                obs_tensor = obs_as_tensor(self._last_obs, self.device)  # type: ignore[arg-type]
                actions, values, log_probs = self.policy(obs_tensor)
                cost_values = self.policy.predict_safety_critic(obs_tensor) if needs_cost_values else None
            actions = actions.cpu().numpy()
            clipped_actions = np.clip(actions, self.action_space.low, self.action_space.high)  # type: ignore[attr-defined]

            new_obs, rewards, dones, infos = env.step(clipped_actions)
            self.num_timesteps += env.num_envs
            callback.update_locals(locals())
            if not callback.on_step():
                return False
            self._update_info_buffer(infos, dones)
            n_steps += 1

            when = f"at step {self.num_timesteps}"
            check_finite_data(type(self).__name__, when, rewards=rewards)
            costs = np.array([get_cost(info, env_name) for info in infos], dtype=np.float32)
            n_violations += sum(get_violation(info, float(cost)) for info, cost in zip(infos, costs, strict=True))
            next_in_edge = in_edge_set(costs, self.eta).astype(np.float32)
            next_obs = np.array(new_obs, copy=True)
            cost_bootstraps = np.zeros(env.num_envs, dtype=np.float32)
            terminations = np.zeros(env.num_envs, dtype=np.float32)
            for idx in np.flatnonzero(dones):
                truncated = bool(infos[idx].get("TimeLimit.truncated", False))
                terminations[idx] = float(not truncated)
                terminal_obs = infos[idx].get("terminal_observation")
                if terminal_obs is None:
                    continue
                next_obs[idx] = terminal_obs
                if truncated:
                    terminal_tensor = self.policy.obs_to_tensor(terminal_obs)[0]
                    with th.no_grad():
                        rewards[idx] += self.gamma * self.policy.predict_values(terminal_tensor)[0].item()  # type: ignore[arg-type]
                        terminal_critic = self.policy.predict_safety_critic(terminal_tensor)[0].item()  # type: ignore[arg-type]
                    cost_bootstraps[idx] = self.cost_gamma * terminal_critic
            # new_obs is the next episode's first observation where an episode ended
            check_finite_data(type(self).__name__, when, next_observations=next_obs, observations=new_obs)

            rollout_buffer.add(
                self._last_obs,  # type: ignore[arg-type]
                actions,
                rewards,
                self._last_episode_starts,  # type: ignore[arg-type]
                values,
                log_probs,
                next_obs=next_obs,
                cost=costs,
                in_edge=self._last_in_edge,
                next_in_edge=next_in_edge,
                cost_value=cost_values,
                cost_bootstrap=cost_bootstraps,
                state_cost=self._last_state_cost,
                termination=terminations,
            )
            self._episode_cost_acc += costs
            self._episode_len_acc += 1
            in_edge = next_in_edge.copy()
            state_cost = costs.copy()  # c(s_{t+1}) = c_t
            done_idx = np.flatnonzero(dones)
            if done_idx.size > 0:
                self._rollout_episode_costs += self._episode_cost_acc[done_idx].tolist()
                self._rollout_episode_lengths += self._episode_len_acc[done_idx].tolist()
                self._episode_cost_acc[done_idx] = 0.0
                self._episode_len_acc[done_idx] = 0
                state_cost[done_idx] = reset_costs(env)[done_idx]
                in_edge[done_idx] = in_edge_set(state_cost[done_idx], self.eta)
            self._last_in_edge = in_edge
            self._last_state_cost = state_cost
            self._last_obs = new_obs  # type: ignore[assignment]
            self._last_episode_starts = dones

        with th.no_grad():
            last_tensor = obs_as_tensor(new_obs, self.device)  # type: ignore[arg-type]
            values = self.policy.predict_values(last_tensor)  # type: ignore[arg-type]
            last_cost_values = self.policy.predict_safety_critic(last_tensor)  # type: ignore[arg-type]
        rollout_buffer.compute_returns_and_advantage(last_values=values, dones=dones)
        signal = self._cost_signal(rollout_buffer, dones)
        rollout_buffer.compute_cost_returns_and_advantage(last_cost_values, dones, signal)
        # violating steps per 1000 training steps of this rollout (beside SB3's rollout/ keys)
        self.logger.record("rollout/violations_per_1000_steps", 1000.0 * n_violations / max(n_steps * env.num_envs, 1))
        callback.update_locals(locals())
        callback.on_rollout_end()
        return True

    def _needs_cost_values(self) -> bool:
        """:return: Whether the safety critic's value at every step of the rollout is needed (the cost GAE's baseline)."""
        return self._cost_values_per_step

    def _cost_signal(self, rollout_buffer: CostRolloutBuffer, dones: np.ndarray) -> np.ndarray | None:
        """
        The per-step cost whose GAE and returns the buffer computes (called once the rollout is collected).

        :param rollout_buffer: The filled buffer (arrays of shape ``(n_steps, n_envs)``).
        :param dones: Whether the rollout's last step ended its episode, shape ``(n_envs,)``.
        :return: The signal, or ``None`` for the raw cost ``c_t`` (the default).
        """
        return None

    def episode_cost_estimate(self) -> tuple[float, float]:
        """
        The rollout's estimate of the current policy's expected episode cost and episode length.

        :return: ``(J_C, T)``: mean cost and length of the episodes that ended during the last rollout, or, when none
            did, of the running episodes so far.
        """
        if self._rollout_episode_costs:
            return float(np.mean(self._rollout_episode_costs)), float(np.mean(self._rollout_episode_lengths))
        assert self._episode_cost_acc is not None and self._episode_len_acc is not None
        return float(np.mean(self._episode_cost_acc)), max(float(np.mean(self._episode_len_acc)), 1.0)

    # ----------------------------------------------------------------- train
    def _safety_critic_targets(self, samples: CostRolloutBufferSamples) -> th.Tensor:
        """
        :param samples: A minibatch of the rollout.
        :return: The regression targets of the safety critic.
        """
        raise NotImplementedError

    def _constraint(self, samples: CostRolloutBufferSamples) -> Constraint:
        """
        The constraint of this update (after the critics were fitted).

        :param samples: The whole rollout batch.
        :return: The constraint as a function of the probability ratios.
        """
        raise NotImplementedError

    def _after_update(self) -> None:
        """Called at the end of each update, after its logs (e.g. LCPO's alpha3 schedule). Nothing by default."""

    def _recovery_hint(self) -> str:
        """:return: The likely cause of a long series of recovery steps and what to change (for the warning)."""
        return (
            "the linearised constraint has no feasible point in the trust region (h > 0 and h^2 / (b^T H^-1 b) >= "
            "2 target_kl); only recovery steps are taken and the return is ignored. Check the constraint's limit."
        )

    def _count_recovery(self, case: DualCase) -> None:
        """
        Count the recovery updates; warn once after ``RECOVERY_WARNING_UPDATES`` in a row.

        :param case: The dual case of this update.
        """
        if case == DualCase.RECOVERY:
            self.n_recovery_updates += 1
            self.consecutive_recovery_updates += 1
        else:
            self.consecutive_recovery_updates = 0
        if self.consecutive_recovery_updates >= RECOVERY_WARNING_UPDATES and not self.recovery_warned:
            self.recovery_warned = True
            warnings.warn(
                f"{type(self).__name__}: the last {self.consecutive_recovery_updates} updates all took the recovery "
                f"step (dual case 0). {self._recovery_hint()}",
                stacklevel=2,
            )

    def _fit_critics(self, samples: CostRolloutBufferSamples, actor_params: list[th.nn.Parameter]) -> tuple[float, float]:
        """
        ``n_critic_updates`` epochs of minibatch updates of the value network and of the safety critic.

        :param samples: The whole rollout batch.
        :param actor_params: The actor's parameters (their gradients are dropped: the trust-region step moves them).
        :return: The mean value loss and the mean safety-critic loss (NaN without any update).
        """
        # Minibatches are drawn by indexing the whole batch's tensors (no per-minibatch conversion of every field);
        # the losses stay on the device and reach the host once, after the last minibatch.
        returns, targets = samples.returns, self._safety_critic_targets(samples)
        n_samples = returns.shape[0]
        value_losses: list[th.Tensor] = []
        safety_losses: list[th.Tensor] = []
        for _ in range(self.n_critic_updates):
            permutation = th.randperm(n_samples, device=returns.device)
            for start in range(0, n_samples, self.batch_size):
                idx = permutation[start : start + self.batch_size]
                observations = samples.observations[idx]
                value_loss = F.mse_loss(self.policy.predict_values(observations).flatten(), returns[idx])
                safety_loss = F.mse_loss(self.policy.predict_safety_critic(observations), targets[idx])
                self.policy.optimizer.zero_grad()
                self.policy.safety_critic_optimizer.zero_grad()
                (value_loss + safety_loss).backward()
                for param in actor_params:  # the actor moves only by the trust-region step
                    param.grad = None
                self.policy.optimizer.step()
                self.policy.safety_critic_optimizer.step()
                value_losses.append(value_loss.detach())
                safety_losses.append(safety_loss.detach())
        if not value_losses:
            return math.nan, math.nan
        value_mean, safety_mean = th.stack([th.stack(value_losses).mean(), th.stack(safety_losses).mean()]).tolist()
        return value_mean, safety_mean

    def train(self) -> None:
        """
        Fit the critics, then take one constrained trust-region step of the policy on the collected rollout.

        The trainable state (networks and optimizers) is copied first
        (:class:`~sb3_lyapunov.common.snapshot.TrainingSnapshot`) and restored when the update raises or leaves a
        NaN/inf in a parameter, so that no non-finite loss, gradient or step stays in the model.

        :raises FloatingPointError: If the critics' losses or the parameters became non-finite, or the update failed
            on NaN/inf data in the rollout buffer (the model is then as before the call).
        """
        self._training_snapshot.take()
        try:
            self._update()
            if not math.isfinite(self._training_snapshot.trained_norm().item()):
                damaged = self._training_snapshot.first_non_finite() or "the optimizers' parameters"
                raise self._training_error(f"a non-finite gradient or step reached {damaged}")
        except Exception as error:
            self._training_snapshot.restore()
            data = describe_non_finite_buffer(self.rollout_buffer, len(self.rollout_buffer.observations))
            if data is not None:
                raise self._training_error(f"the rollout buffer holds {data}: it comes from the data") from error
            raise

    def _training_error(self, first: str) -> FloatingPointError:
        """
        :param first: The first non-finite quantity.
        :return: The ``FloatingPointError`` of a failed update.
        """
        return restored_error(type(self).__name__, f"update {self._n_updates + 1}", first)

    def _update(self) -> None:
        """The body of :meth:`train`: critics, objective and constraint, dual, line search, logs."""
        self.policy.set_training_mode(True)
        self._update_learning_rate(self.policy.optimizer)
        update_learning_rate(
            self.policy.safety_critic_optimizer, self.safety_critic_lr_schedule(self._current_progress_remaining)
        )
        actor_params = self.policy.actor_parameters()

        samples: CostRolloutBufferSamples = next(self.rollout_buffer.get(batch_size=None))  # the whole batch
        # 1. Critics first: the constraint uses the freshly fitted safety critic (Lyapunov function).
        value_loss, safety_loss = self._fit_critics(samples, actor_params)
        losses = {"train/value_loss": value_loss, self._safety_loss_key: safety_loss}
        bad = [f"{key}={loss}" for key, loss in losses.items() if self.n_critic_updates > 0 and not math.isfinite(loss)]
        if bad:
            raise self._training_error(f"the mean {', '.join(bad)} (diverging critics, too large learning rates)")

        # 2. Objective, constraint and their gradients on the whole batch.
        actions = samples.actions
        with th.no_grad():
            old_distribution = copy.copy(self.policy.get_distribution(samples.observations))
        distribution = self.policy.get_distribution(samples.observations)
        advantages = samples.advantages
        if self.normalize_advantage:
            advantages = (advantages - advantages.mean()) / (advantages.std() + 1e-8)
        ratio = th.exp(distribution.log_prob(actions) - samples.old_log_prob)
        objective = (advantages * ratio).mean()
        constraint = self._constraint(samples)
        constraint_value = constraint.value_fn(ratio)
        h = float(constraint_value.item())
        kl = kl_divergence(distribution, old_distribution).mean()

        g = flat_grad(objective, actor_params, retain_graph=True)
        b = th.zeros_like(g) if constraint.zero_gradient else flat_grad(constraint_value, actor_params, retain_graph=True)
        fvp = fisher_vector_product_fn(kl, actor_params, self.cg_damping)
        hinv_g = solve_fisher_system(fvp, g, self.cg_max_steps)
        hinv_b = solve_fisher_system(fvp, b, self.cg_max_steps)  # no CG iteration at all when b = 0
        solution = solve_trust_region_dual(g, b, h, hinv_g, hinv_b, self.target_kl, zero_gradient_eps=ZERO_GRADIENT_EPS)

        # 3. Backtracking line search on the sample KL, constraint and objective.
        objective_before = float(objective.item())
        theta_k = parameters_to_vector(actor_params).detach()
        old_log_prob = samples.old_log_prob

        def evaluate(coefficient: float) -> LineSearchPoint:
            with th.no_grad():
                assign_flat_parameters(actor_params, theta_k + coefficient * solution.step)
                new_distribution = self.policy.get_distribution(samples.observations)
                new_ratio = th.exp(new_distribution.log_prob(actions) - old_log_prob)
                return LineSearchPoint(
                    objective=float((advantages * new_ratio).mean().item()),
                    kl=float(kl_divergence(new_distribution, old_distribution).mean().item()),
                    constraint=float(constraint.value_fn(new_ratio).item()),
                )

        accept = line_search_acceptance(solution.case, objective_before, h, self.target_kl)
        result = backtracking_line_search(evaluate, accept, self.line_search_shrinking_factor, self.line_search_max_iter)
        if not result.success:
            assign_flat_parameters(actor_params, theta_k)

        self._n_updates += 1
        self._count_recovery(solution.case)
        explained_var = explained_variance(self.rollout_buffer.values.flatten(), self.rollout_buffer.returns.flatten())
        point = result.point if result.success else None
        self.logger.record("train/dual_case", int(solution.case))
        self.logger.record("train/dual_case_name", solution.case.name.lower(), exclude="tensorboard")
        self.logger.record("train/recovery_fraction", self.n_recovery_updates / max(self._n_updates, 1))
        self.logger.record("train/constraint_value", h)
        self.logger.record("train/constraint_value_after", point.constraint if point is not None else h)
        self.logger.record("train/kl", point.kl if point is not None else 0.0)
        self.logger.record("train/policy_objective", point.objective if point is not None else objective_before)
        self.logger.record("train/line_search_steps", result.n_steps)
        self.logger.record("train/line_search_success", float(result.success))
        if solution.case != DualCase.RECOVERY:  # a recovery step has no multipliers (NaN in the solution): not logged
            self.logger.record("train/kl_multiplier", solution.kl_multiplier)
            self.logger.record("train/constraint_multiplier", solution.constraint_multiplier)
        self.logger.record("train/value_loss", value_loss)
        self.logger.record(self._safety_loss_key, safety_loss)
        self.logger.record("train/explained_variance", explained_var)
        self.logger.record("train/std", th.exp(self.policy.log_std).mean().item())
        for key, value in constraint.info.items():
            self.logger.record(f"train/{key}", value)
        self.logger.record("train/n_updates", self._n_updates, exclude="tensorboard")
        if self.verbose >= 2:
            print(
                f"{type(self).__name__} update {self._n_updates}: dual case {int(solution.case)} ({solution.case.name}), "
                f"h={h:.4g}, line search {'accepted' if result.success else 'rejected'} after {result.n_steps} step(s)"
            )
        self._after_update()
