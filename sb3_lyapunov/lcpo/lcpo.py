"""LCPO: Lyapunov-based Constrained Policy Optimization (the paper's on-policy algorithm, Algorithm 2).

The trust-region core shared with CPO is :class:`~sb3_lyapunov.common.safe_trust_region.SafeTrustRegionAlgorithm`;
LCPO says what its constraint is (the UUB decrease condition on the rollout's edge set) and what its Lyapunov
network learns.
"""

from __future__ import annotations

from typing import Any, ClassVar, TypeVar

import numpy as np
import torch as th
from stable_baselines3.common.policies import BasePolicy
from stable_baselines3.common.type_aliases import GymEnv, MaybeCallback, Schedule

from sb3_lyapunov.common.rollout_buffers import CostRolloutBufferSamples
from sb3_lyapunov.common.safe_trust_region import Constraint, SafeTrustRegionAlgorithm
from sb3_lyapunov.common.validation import check_choice, check_positive, check_unit_interval
from sb3_lyapunov.lcpo.policies import LCPOPolicy, SafeActorCriticPolicy

SelfLCPO = TypeVar("SelfLCPO", bound="LCPO")


class LCPO(SafeTrustRegionAlgorithm):
    """
    Lyapunov-based Constrained Policy Optimization (LCPO), the on-policy algorithm of the paper.

    The constraint is the data-based UUB decrease condition on the edge buffer D_Delta of the rollout::

        J_L(theta) = mean_{D_Delta}[ rho_theta * L(s') * e' - (L(s) - alpha3 * c) * e ] <= 0

    with ``rho_theta = pi_theta(a|s) / pi_k(a|s)``, ``e = [s in Delta]``, ``e' = [s' in Delta]``, ``c`` the step's cost
    and ``L`` the Lyapunov network, fitted before the constraint is computed, to its candidate: ``"cost"`` (target
    ``c``) or ``"value"`` (target: the discounted cost-to-go with ``safety_gamma``, bootstrapped with ``L`` at
    truncations and at the rollout's end). An empty D_Delta makes the constraint trivially satisfied (``h = 0``,
    ``g_L = 0``): the update is then a plain TRPO step (dual case 4).

    Defaults follow Table 2 of the paper (step size 0.01, alpha3 0.2, gamma 0.99, critic and Lyapunov learning rates
    1e-4, batch of 10 000 steps, safety discount 0.5, cost candidate).

    :param policy: The policy (``"MlpPolicy"``: :class:`~sb3_lyapunov.lcpo.policies.LCPOPolicy`).
    :param env: The environment (must report ``info["cost"]``).
    :param learning_rate: Learning rate of the value network.
    :param lyapunov_learning_rate: Learning rate of the Lyapunov network.
    :param n_steps: Steps per environment and iteration.
    :param batch_size: Minibatch size of the critic updates.
    :param gamma: Discount of the reward.
    :param gae_lambda: GAE lambda of the reward.
    :param alpha3: ``alpha3 > 0`` of the decrease condition.
    :param lyapunov_candidate: ``"cost"`` or ``"value"``.
    :param safety_gamma: Discount of the ``"value"`` candidate, in ``[0, 1)``.
    :param eta: Edge-set threshold ``eta >= 0``.
    :param target_kl: Trust-region size ``delta``.
    :param cg_max_steps: Maximum conjugate-gradient iterations per solve.
    :param cg_damping: Damping of the Fisher-vector product.
    :param line_search_shrinking_factor: Step fraction between two line-search candidates.
    :param line_search_max_iter: Maximum number of line-search candidates.
    :param n_critic_updates: Epochs of critic updates per iteration.
    :param normalize_advantage: Whether to normalise the reward advantages.
    :param fused_update: ``foreach=True`` Adam for the critics unless ``optimizer_kwargs`` choose (default; bit-identical
        to SB3's for-loop Adam), see :class:`~sb3_lyapunov.lcpo.lcpo.SafeTrustRegionAlgorithm`.
    :param stats_window_size: Episodes averaged in the rollout logs.
    :param tensorboard_log: Tensorboard log folder.
    :param policy_kwargs: Keyword arguments of the policy.
    :param verbose: Verbosity (2 prints the dual case of each update).
    :param seed: Random seed.
    :param device: PyTorch device.
    :param _init_setup_model: Whether to build the networks at construction.
    """

    policy_aliases: ClassVar[dict[str, type[BasePolicy]]] = {"MlpPolicy": LCPOPolicy}
    _safety_loss_key: ClassVar[str] = "train/lyapunov_loss"
    _safety_critic_learning_rate_name: ClassVar[str] = "lyapunov_learning_rate"

    def __init__(
        self,
        policy: str | type[SafeActorCriticPolicy],
        env: GymEnv | str,
        learning_rate: float | Schedule = 1e-4,
        lyapunov_learning_rate: float | Schedule = 1e-4,
        n_steps: int = 10_000,
        batch_size: int = 250,
        gamma: float = 0.99,
        gae_lambda: float = 0.95,
        alpha3: float = 0.2,
        lyapunov_candidate: str = "cost",
        safety_gamma: float = 0.5,
        eta: float = 0.0,
        target_kl: float = 0.01,
        cg_max_steps: int = 15,
        cg_damping: float = 0.1,
        line_search_shrinking_factor: float = 0.8,
        line_search_max_iter: int = 10,
        n_critic_updates: int = 10,
        normalize_advantage: bool = True,
        fused_update: bool = True,
        stats_window_size: int = 100,
        tensorboard_log: str | None = None,
        policy_kwargs: dict[str, Any] | None = None,
        verbose: int = 0,
        seed: int | None = None,
        device: th.device | str = "auto",
        _init_setup_model: bool = True,
    ) -> None:
        name = type(self).__name__
        self.alpha3 = check_positive(name, "alpha3", alpha3)
        self.lyapunov_candidate = check_choice(name, "lyapunov_candidate", lyapunov_candidate, ("cost", "value"))
        self.safety_gamma = check_unit_interval(name, "safety_gamma", safety_gamma, open_high=True)
        super().__init__(
            policy,
            env,
            learning_rate=learning_rate,
            safety_critic_learning_rate=lyapunov_learning_rate,
            n_steps=n_steps,
            batch_size=batch_size,
            gamma=gamma,
            gae_lambda=gae_lambda,
            # The buffer's cost returns are the "value" candidate's targets: discounted cost-to-go (lambda = 1)
            cost_gamma=self.safety_gamma,
            cost_gae_lambda=1.0,
            target_kl=target_kl,
            cg_max_steps=cg_max_steps,
            cg_damping=cg_damping,
            line_search_shrinking_factor=line_search_shrinking_factor,
            line_search_max_iter=line_search_max_iter,
            n_critic_updates=n_critic_updates,
            normalize_advantage=normalize_advantage,
            eta=eta,
            fused_update=fused_update,
            stats_window_size=stats_window_size,
            tensorboard_log=tensorboard_log,
            policy_kwargs=policy_kwargs,
            verbose=verbose,
            seed=seed,
            device=device,
            _init_setup_model=_init_setup_model,
        )

    @property
    def lyapunov_learning_rate(self) -> float | Schedule:
        """Learning rate (or schedule) of the Lyapunov network."""
        return self.safety_critic_learning_rate

    def _safety_critic_targets(self, samples: CostRolloutBufferSamples) -> th.Tensor:
        return samples.costs if self.lyapunov_candidate == "cost" else samples.cost_returns

    def _constraint(self, samples: CostRolloutBufferSamples) -> Constraint:
        in_set = samples.edge_mask > 0.5
        n_edge = int(in_set.sum().item())
        info = {"edge_set_size": float(n_edge), "edge_set_fraction": n_edge / max(len(in_set), 1)}
        if n_edge == 0:
            # Empty D_Delta: the decrease condition holds trivially (h = 0, g_L = 0).
            return Constraint(lambda ratio: th.zeros((), device=ratio.device), info, zero_gradient=True)
        with th.no_grad():
            lyapunov_next = self.policy.predict_safety_critic(samples.next_observations[in_set])
            lyapunov_now = self.policy.predict_safety_critic(samples.observations[in_set])
        weight_next = lyapunov_next * samples.next_in_edge[in_set]
        baseline = ((lyapunov_now - self.alpha3 * samples.costs[in_set]) * samples.in_edge[in_set]).mean()
        info["lyapunov_edge_mean"] = float(lyapunov_now.mean().item())

        def value_fn(ratio: th.Tensor) -> th.Tensor:
            return (ratio[in_set] * weight_next).mean() - baseline

        return Constraint(value_fn, info)

    def lyapunov_value(self, observation: np.ndarray) -> np.ndarray:
        """
        The learned Lyapunov function ``L(s)`` on a batch of observations (for the UUB certificate).

        Observations are used as given: when training used ``VecNormalize``, pass normalised observations.

        :param observation: Shape ``(n, *obs_shape)``.
        :return: ``L(s) >= 0``, shape ``(n,)``.
        """
        observation = np.asarray(observation)
        obs_shape = tuple(self.observation_space.shape or ())
        if observation.ndim != len(obs_shape) + 1 or observation.shape[1:] != obs_shape:
            raise ValueError(
                f"lyapunov_value expects a batch of shape (n, {', '.join(map(str, obs_shape))}), got {observation.shape}"
            )
        if not np.isfinite(observation).all():
            raise ValueError("lyapunov_value got observations with NaN or infinite entries")
        self.policy.set_training_mode(False)
        return self._safety_critic_numpy(observation.astype(np.float32, copy=False))

    def learn(
        self: SelfLCPO,
        total_timesteps: int,
        callback: MaybeCallback = None,
        log_interval: int = 1,
        tb_log_name: str = "LCPO",
        reset_num_timesteps: bool = True,
        progress_bar: bool = False,
    ) -> SelfLCPO:
        return super().learn(
            total_timesteps=total_timesteps,
            callback=callback,
            log_interval=log_interval,
            tb_log_name=tb_log_name,
            reset_num_timesteps=reset_num_timesteps,
            progress_bar=progress_bar,
        )
