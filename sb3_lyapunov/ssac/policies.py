"""Policies of SSAC: SB3's SAC policy plus a cost critic ``Q_c(s, a)`` and its Polyak target."""

from __future__ import annotations

from typing import Any

import torch as th
from gymnasium import spaces
from stable_baselines3.common.policies import ContinuousCritic
from stable_baselines3.common.type_aliases import PyTorchObs, Schedule
from stable_baselines3.sac.policies import SACPolicy
from torch import nn


class SSACPolicy(SACPolicy):
    """
    SAC policy (actor, twin Q critic and its target) plus a single cost critic ``Q_c`` and its target.

    The cost critic has the Q critic's architecture, its own features extractor and its own optimizer
    (``cost_critic.optimizer``, at SAC's critic learning rate). A single critic, not a twin: the
    minimum of twin critics fights the over-estimation of a maximised value, whereas the cost is
    minimised; with the short safety discount (0.5) the cost value spans a few steps only.

    :param observation_space: Observation space.
    :param action_space: Action space.
    :param lr_schedule: Learning rate schedule of the optimizers.
    :param net_arch: Actor and critic architecture, as for SAC.
    :param activation_fn: Activation function.
    :param kwargs: The other arguments of :class:`~stable_baselines3.sac.policies.SACPolicy`.
    """

    cost_critic: ContinuousCritic
    cost_critic_target: ContinuousCritic

    def __init__(
        self,
        observation_space: spaces.Space,
        action_space: spaces.Box,
        lr_schedule: Schedule,
        net_arch: list[int] | dict[str, list[int]] | None = None,
        activation_fn: type[nn.Module] = nn.ReLU,
        **kwargs: Any,
    ) -> None:
        super().__init__(observation_space, action_space, lr_schedule, net_arch, activation_fn, **kwargs)

    def _build(self, lr_schedule: Schedule) -> None:
        super()._build(lr_schedule)
        self.cost_critic = self.make_cost_critic()
        self.cost_critic.optimizer = self.optimizer_class(
            self.cost_critic.parameters(),
            lr=lr_schedule(1),  # type: ignore[call-arg]
            **self.optimizer_kwargs,
        )
        self.cost_critic_target = self.make_cost_critic()
        self.cost_critic_target.load_state_dict(self.cost_critic.state_dict())
        self.cost_critic_target.set_training_mode(False)

    def make_cost_critic(self) -> ContinuousCritic:
        """
        :return: A new single cost critic with its own features extractor.
        """
        kwargs = self._update_features_extractor(self.critic_kwargs, features_extractor=None)
        kwargs.update(n_critics=1, share_features_extractor=False)
        return ContinuousCritic(**kwargs).to(self.device)

    def _get_constructor_parameters(self) -> dict[str, Any]:
        data = super()._get_constructor_parameters()
        data.update(share_features_extractor=self.share_features_extractor)
        return data

    def set_training_mode(self, mode: bool) -> None:
        """
        :param mode: Training (``True``) or evaluation mode for the actor, the critic and the cost critic.
        """
        super().set_training_mode(mode)
        self.cost_critic.set_training_mode(mode)

    def cost_value(self, obs: PyTorchObs, n_action_samples: int) -> th.Tensor:
        """
        ``E_{a ~ pi(s)} Q_c(s, a)`` estimated with ``n_action_samples`` actions per state.

        :param obs: Observations, shape ``(n, *obs_shape)``.
        :param n_action_samples: Number of actions sampled per state.
        :return: Shape ``(n,)``.
        """
        assert isinstance(obs, th.Tensor)
        repeated = obs.repeat_interleave(n_action_samples, dim=0)
        actions = self.actor(repeated, deterministic=False)
        return self.cost_critic(repeated, actions)[0].reshape(obs.shape[0], n_action_samples).mean(dim=1)


MlpPolicy = SSACPolicy
