"""CPO: Constrained Policy Optimization (Achiam et al., 2017), the paper's on-policy baseline.

The trust-region core is LCPO's (:class:`~sb3_lyapunov.common.safe_trust_region.SafeTrustRegionAlgorithm`); only the constraint
differs: the expected episode cost ``J_C(pi) <= d`` instead of the Lyapunov decrease condition.
"""

from __future__ import annotations

from typing import Any, ClassVar, TypeVar

import torch as th
from stable_baselines3.common.policies import BasePolicy
from stable_baselines3.common.type_aliases import GymEnv, MaybeCallback, Schedule

from sb3_lyapunov.common.policies import SafeActorCriticPolicy
from sb3_lyapunov.common.rollout_buffers import CostRolloutBufferSamples
from sb3_lyapunov.common.safe_trust_region import Constraint, SafeTrustRegionAlgorithm
from sb3_lyapunov.common.validation import check_non_negative
from sb3_lyapunov.cpo.policies import CPOPolicy

SelfCPO = TypeVar("SelfCPO", bound="CPO")


class CPO(SafeTrustRegionAlgorithm):
    """
    Constrained Policy Optimization with the expected episode cost as the constraint, ``J_C(pi) <= cost_limit``.

    The constraint is expressed per step, so that the linearisation and the line search use the same units::

        h = (J_C(pi_k) - d) / T,      J(theta) = h + mean[(rho_theta - 1) * A_c]

    ``J_C(pi_k)`` and ``T`` are the rollout's mean episode cost and length (:meth:`episode_cost_estimate`), ``A_c``
    the cost GAE against the cost value network; docs/lcpo.md, "The constraints". ``cost_limit``: Table 2's ``d``.

    :param policy: The policy (``"MlpPolicy"``: :class:`~sb3_lyapunov.cpo.policies.CPOPolicy`).
    :param env: The environment (must report ``info["cost"]``).
    :param learning_rate: Learning rate of the value network.
    :param cost_value_learning_rate: Learning rate of the cost value network.
    :param n_steps: Steps per environment and iteration.
    :param batch_size: Minibatch size of the critic updates.
    :param gamma: Discount of the reward.
    :param gae_lambda: GAE lambda of the reward.
    :param cost_limit: The bound ``d`` on the expected episode cost.
    :param cost_gamma: Discount of the cost advantages.
    :param cost_gae_lambda: GAE lambda of the cost advantages.
    :param target_kl: Trust-region size ``delta``.
    :param cg_max_steps: Maximum conjugate-gradient iterations per solve.
    :param cg_damping: Damping of the Fisher-vector product.
    :param line_search_shrinking_factor: Step fraction between two line-search candidates.
    :param line_search_max_iter: Maximum number of line-search candidates.
    :param n_critic_updates: Epochs of critic updates per iteration.
    :param normalize_advantage: Whether to normalise the reward advantages.
    :param eta: Edge-set threshold (only for the edge flags stored in the buffer; CPO does not use them).
    :param stats_window_size: Episodes averaged in the rollout logs.
    :param tensorboard_log: Tensorboard log folder.
    :param policy_kwargs: Keyword arguments of the policy.
    :param verbose: Verbosity (2 prints the dual case of each update).
    :param seed: Random seed.
    :param device: PyTorch device.
    :param _init_setup_model: Whether to build the networks at construction.
    """

    policy_aliases: ClassVar[dict[str, type[BasePolicy]]] = {"MlpPolicy": CPOPolicy}
    _cost_values_per_step: ClassVar[bool] = True
    _safety_loss_key: ClassVar[str] = "train/cost_value_loss"
    _safety_critic_learning_rate_name: ClassVar[str] = "cost_value_learning_rate"

    def __init__(
        self,
        policy: str | type[SafeActorCriticPolicy],
        env: GymEnv | str,
        learning_rate: float | Schedule = 1e-4,
        cost_value_learning_rate: float | Schedule = 1e-4,
        n_steps: int = 10_000,
        batch_size: int = 250,
        gamma: float = 0.99,
        gae_lambda: float = 0.95,
        cost_limit: float = 10.0,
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
        self.cost_limit = check_non_negative(type(self).__name__, "cost_limit", cost_limit)
        super().__init__(
            policy,
            env,
            learning_rate=learning_rate,
            safety_critic_learning_rate=cost_value_learning_rate,
            n_steps=n_steps,
            batch_size=batch_size,
            gamma=gamma,
            gae_lambda=gae_lambda,
            cost_gamma=cost_gamma,
            cost_gae_lambda=cost_gae_lambda,
            target_kl=target_kl,
            cg_max_steps=cg_max_steps,
            cg_damping=cg_damping,
            line_search_shrinking_factor=line_search_shrinking_factor,
            line_search_max_iter=line_search_max_iter,
            n_critic_updates=n_critic_updates,
            normalize_advantage=normalize_advantage,
            eta=eta,
            stats_window_size=stats_window_size,
            tensorboard_log=tensorboard_log,
            policy_kwargs=policy_kwargs,
            verbose=verbose,
            seed=seed,
            device=device,
            _init_setup_model=_init_setup_model,
        )

    @property
    def cost_value_learning_rate(self) -> float | Schedule:
        """Learning rate (or schedule) of the cost value network."""
        return self.safety_critic_learning_rate

    def _safety_critic_targets(self, samples: CostRolloutBufferSamples) -> th.Tensor:
        return samples.cost_returns

    def _constraint(self, samples: CostRolloutBufferSamples) -> Constraint:
        episode_cost, episode_length = self.episode_cost_estimate()
        h = (episode_cost - self.cost_limit) / episode_length
        cost_advantages = samples.cost_advantages
        info = {"episode_cost_estimate": episode_cost, "episode_length_estimate": episode_length}

        def value_fn(ratio: th.Tensor) -> th.Tensor:
            return h + ((ratio - 1.0) * cost_advantages).mean()

        return Constraint(value_fn, info)

    def learn(
        self: SelfCPO,
        total_timesteps: int,
        callback: MaybeCallback = None,
        log_interval: int = 1,
        tb_log_name: str = "CPO",
        reset_num_timesteps: bool = True,
        progress_bar: bool = False,
    ) -> SelfCPO:
        return super().learn(
            total_timesteps=total_timesteps,
            callback=callback,
            log_interval=log_interval,
            tb_log_name=tb_log_name,
            reset_num_timesteps=reset_num_timesteps,
            progress_bar=progress_bar,
        )
