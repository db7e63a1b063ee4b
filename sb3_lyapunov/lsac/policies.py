"""Policies of LSAC: SB3's SAC policy plus a Lyapunov critic ``L_c(s, a) >= 0`` (and its Polyak target)."""

from __future__ import annotations

from typing import Any

import torch as th
from gymnasium import spaces
from stable_baselines3.common.policies import BaseModel
from stable_baselines3.common.preprocessing import get_action_dim
from stable_baselines3.common.torch_layers import BaseFeaturesExtractor, create_mlp, get_actor_critic_arch
from stable_baselines3.common.type_aliases import PyTorchObs, Schedule
from stable_baselines3.sac.policies import Actor, SACPolicy
from torch import nn
from torch.nn import functional as F

LYAPUNOV_OUTPUTS = ("relu", "square", "softplus", "linear")


class LyapunovCritic(BaseModel):
    """
    Lyapunov critic ``L_c(s, a)``: an MLP on ``[features(s), a]``, with a non-negative output except ``"linear"``.

    ``output`` selects how the output is kept ``>= 0``:

    - ``"square"``: the sum of squares of a linear last layer as wide as the last hidden layer (the form of
      the authors' LAC code). Never dead: its gradient only vanishes where ``L_c = 0``.
    - ``"relu"``: a ReLU on a single linear output (the paper's text). The output unit goes dead (zero
      value and zero gradient) on every input where its pre-activation is negative.
    - ``"softplus"``: a softplus on a single linear output (strictly positive, never exactly 0).
    - ``"linear"``: a single linear output, not constrained (the authors' LSAC code): ``L_c`` is only as
      non-negative as its fit to the non-negative target makes it.

    :param observation_space: Observation space.
    :param action_space: Action space.
    :param net_arch: Hidden layer sizes.
    :param features_extractor: Features extractor of the observations.
    :param features_dim: Number of features.
    :param activation_fn: Activation function of the hidden layers.
    :param normalize_images: Whether to divide images by 255.
    :param output: ``"softplus"`` (default), ``"square"``, ``"relu"`` or ``"linear"``.
    """

    def __init__(
        self,
        observation_space: spaces.Space,
        action_space: spaces.Box,
        net_arch: list[int],
        features_extractor: BaseFeaturesExtractor,
        features_dim: int,
        activation_fn: type[nn.Module] = nn.ReLU,
        normalize_images: bool = True,
        output: str = "softplus",
    ) -> None:
        super().__init__(
            observation_space, action_space, features_extractor=features_extractor, normalize_images=normalize_images
        )
        if output not in LYAPUNOV_OUTPUTS:
            raise ValueError(f"lyapunov_output must be one of {LYAPUNOV_OUTPUTS}, got {output!r}")
        self.output = output
        input_dim = features_dim + get_action_dim(action_space)
        self.net = nn.Sequential(*create_mlp(input_dim, -1, net_arch, activation_fn))
        last_dim = net_arch[-1] if len(net_arch) > 0 else input_dim
        self.head = nn.Linear(last_dim, last_dim if output == "square" else 1)

    def forward(self, obs: th.Tensor, actions: th.Tensor) -> th.Tensor:
        """
        :param obs: Observations, shape ``(batch, *obs_shape)``.
        :param actions: Actions scaled to [-1, 1], shape ``(batch, action_dim)``.
        :return: ``L_c(s, a)``, shape ``(batch, 1)`` (``>= 0`` unless the output is ``"linear"``).
        """
        assert self.features_extractor is not None
        features = self.extract_features(obs, self.features_extractor)
        pre = self.head(self.net(th.cat([features, actions], dim=1)))
        if self.output == "square":
            return pre.square().sum(dim=1, keepdim=True)
        if self.output == "relu":
            return F.relu(pre)
        if self.output == "linear":
            return pre
        return F.softplus(pre)


class LSACPolicy(SACPolicy):
    """
    SAC policy (actor, twin Q critic and its target) plus the Lyapunov critic of LSAC and its target, and optionally a
    Polyak target of the actor (``actor_target``) for the next actions of the Q and Lyapunov targets.

    The Lyapunov critic always has its own features extractor and its own optimizer
    (``lyapunov.optimizer``; LSAC sets its learning rate to ``lyapunov_learning_rate``).

    :param observation_space: Observation space.
    :param action_space: Action space.
    :param lr_schedule: Learning rate schedule of the optimizers.
    :param net_arch: Actor and critic architecture, as for SAC.
    :param activation_fn: Activation function.
    :param lyapunov_net_arch: Hidden layers of the Lyapunov critic (``None``: those of the Q critic).
    :param lyapunov_output: How the Lyapunov critic's output is kept non-negative (see :class:`LyapunovCritic`).
    :param use_lyapunov_target: Whether to build the Polyak target ``L'_c`` (needed by the ``"value"`` candidate).
    :param use_target_actor: Whether to build a Polyak target of the actor (LSAC's ``target_actor``).
    :param kwargs: The other arguments of :class:`~stable_baselines3.sac.policies.SACPolicy`.
    """

    lyapunov: LyapunovCritic
    lyapunov_target: LyapunovCritic | None
    actor_target: Actor | None

    def __init__(
        self,
        observation_space: spaces.Space,
        action_space: spaces.Box,
        lr_schedule: Schedule,
        net_arch: list[int] | dict[str, list[int]] | None = None,
        activation_fn: type[nn.Module] = nn.ReLU,
        lyapunov_net_arch: list[int] | None = None,
        lyapunov_output: str = "softplus",
        use_lyapunov_target: bool = True,
        use_target_actor: bool = False,
        **kwargs: Any,
    ) -> None:
        if lyapunov_output not in LYAPUNOV_OUTPUTS:
            raise ValueError(f"lyapunov_output must be one of {LYAPUNOV_OUTPUTS}, got {lyapunov_output!r}")
        if lyapunov_net_arch is None:
            _, lyapunov_net_arch = get_actor_critic_arch(net_arch if net_arch is not None else [256, 256])
        self.lyapunov_net_arch = list(lyapunov_net_arch)
        self.lyapunov_output = lyapunov_output
        self.use_lyapunov_target = use_lyapunov_target
        self.use_target_actor = bool(use_target_actor)
        super().__init__(observation_space, action_space, lr_schedule, net_arch, activation_fn, **kwargs)

    def _build(self, lr_schedule: Schedule) -> None:
        super()._build(lr_schedule)
        self.lyapunov = self.make_lyapunov()
        self.lyapunov.optimizer = self.optimizer_class(
            self.lyapunov.parameters(),
            lr=lr_schedule(1),  # type: ignore[call-arg]
            **self.optimizer_kwargs,
        )
        self.lyapunov_target = None
        if self.use_lyapunov_target:
            self.lyapunov_target = self.make_lyapunov()
            self.lyapunov_target.load_state_dict(self.lyapunov.state_dict())
            self.lyapunov_target.set_training_mode(False)
        self.actor_target = None
        if self.use_target_actor:
            # Its own features extractor: a copy of the actor's, moved by the same Polyak update.
            self.actor_target = self.make_actor(features_extractor=None)
            self.actor_target.load_state_dict(self.actor.state_dict())
            self.actor_target.set_training_mode(False)

    def make_lyapunov(self) -> LyapunovCritic:
        """:return: A new Lyapunov critic with its own features extractor."""
        kwargs = self._update_features_extractor(self.net_args, features_extractor=None)
        kwargs.update(net_arch=self.lyapunov_net_arch, output=self.lyapunov_output)
        return LyapunovCritic(**kwargs).to(self.device)

    def _get_constructor_parameters(self) -> dict[str, Any]:
        data = super()._get_constructor_parameters()
        data.update(
            lyapunov_net_arch=self.lyapunov_net_arch,
            lyapunov_output=self.lyapunov_output,
            use_lyapunov_target=self.use_lyapunov_target,
            use_target_actor=self.use_target_actor,
            share_features_extractor=self.share_features_extractor,
        )
        return data

    def set_training_mode(self, mode: bool) -> None:
        """
        :param mode: Training (``True``) or evaluation mode for the actor, the critic and the Lyapunov critic.
        """
        super().set_training_mode(mode)
        self.lyapunov.set_training_mode(mode)

    def lyapunov_value(self, obs: PyTorchObs, n_action_samples: int) -> th.Tensor:
        """
        ``L(s) = E_{a ~ pi(s)} L_c(s, a)`` estimated with ``n_action_samples`` actions per state.

        :param obs: Observations, shape ``(n, *obs_shape)``.
        :param n_action_samples: Number of actions sampled per state.
        :return: Shape ``(n,)``.
        """
        assert isinstance(obs, th.Tensor)
        repeated = obs.repeat_interleave(n_action_samples, dim=0)
        actions = self.actor(repeated, deterministic=False)
        return self.lyapunov(repeated, actions).reshape(obs.shape[0], n_action_samples).mean(dim=1)


MlpPolicy = LSACPolicy
