"""The policy base of LCPO and CPO: an actor-critic whose actor and critic use different activations, plus a safety critic.

SB3's :class:`~stable_baselines3.common.policies.ActorCriticPolicy` builds the actor and the value
MLP with one activation function. The paper's on-policy networks differ (policy (64, 32) tanh, value
(256, 128) ReLU), so :class:`SplitActivationMlpExtractor` takes one activation per network and
:class:`SafeActorCriticPolicy` plugs it in through ``_build_mlp_extractor``. The policy also holds a
*safety critic* of the observation with its own optimizer: the Lyapunov function ``L(s)`` of LCPO
(non-negative output) or the cost value function ``V_c(s)`` of CPO (linear output).
"""

from __future__ import annotations

from typing import Any

import torch as th
from gymnasium import spaces
from stable_baselines3.common.policies import ActorCriticPolicy
from stable_baselines3.common.torch_layers import BaseFeaturesExtractor, FlattenExtractor, create_mlp
from stable_baselines3.common.type_aliases import PyTorchObs, Schedule
from stable_baselines3.common.utils import get_device
from torch import nn

#: Output transforms of the safety critic. ``"relu"``: a ReLU on a linear output (the paper's Lyapunov function);
#: ``"softplus"``: a softplus on a linear output (non-negative and never dead, LCPO's default);
#: ``"linear"``: an unconstrained linear output (the cost value function of CPO).
SAFETY_CRITIC_OUTPUTS = ("relu", "softplus", "linear")


class SplitActivationMlpExtractor(nn.Module):
    """
    The actor and value MLPs of an actor-critic policy, each with its own activation function.

    Same interface as SB3's :class:`~stable_baselines3.common.torch_layers.MlpExtractor`
    (``latent_dim_pi``, ``latent_dim_vf``, ``forward_actor``, ``forward_critic``).

    :param feature_dim: Dimension of the features (the flattened observation by default).
    :param net_arch: ``dict(pi=[...], vf=[...])`` (or one list used for both) of hidden layer sizes.
    :param activation_fn: Activation of the actor's hidden layers.
    :param vf_activation_fn: Activation of the value network's hidden layers.
    :param device: PyTorch device.
    """

    def __init__(
        self,
        feature_dim: int,
        net_arch: list[int] | dict[str, list[int]],
        activation_fn: type[nn.Module],
        vf_activation_fn: type[nn.Module],
        device: th.device | str = "auto",
    ) -> None:
        super().__init__()
        device = get_device(device)
        if isinstance(net_arch, dict):
            unknown = set(net_arch) - {"pi", "vf"}
            if unknown:
                raise ValueError(f"net_arch keys must be 'pi' and 'vf', got unknown keys {sorted(unknown)}")
            pi_layers, vf_layers = list(net_arch.get("pi", [])), list(net_arch.get("vf", []))
        else:
            pi_layers = vf_layers = list(net_arch)
        self.policy_net = nn.Sequential(*create_mlp(feature_dim, -1, pi_layers, activation_fn)).to(device)
        self.value_net = nn.Sequential(*create_mlp(feature_dim, -1, vf_layers, vf_activation_fn)).to(device)
        self.latent_dim_pi = pi_layers[-1] if pi_layers else feature_dim
        self.latent_dim_vf = vf_layers[-1] if vf_layers else feature_dim

    def forward(self, features: th.Tensor) -> tuple[th.Tensor, th.Tensor]:
        """
        :param features: Features of a batch of observations.
        :return: The latent codes of the actor and of the value network.
        """
        return self.forward_actor(features), self.forward_critic(features)

    def forward_actor(self, features: th.Tensor) -> th.Tensor:
        """
        :param features: Features of a batch of observations.
        :return: The actor's latent code.
        """
        return self.policy_net(features)

    def forward_critic(self, features: th.Tensor) -> th.Tensor:
        """
        :param features: Features of a batch of observations.
        :return: The value network's latent code.
        """
        return self.value_net(features)


class SafetyCritic(nn.Module):
    """
    A critic of the observation alone: the Lyapunov function ``L(s)`` or the cost value ``V_c(s)``.

    :param features_extractor: Its own features extractor (not shared with the actor).
    :param net_arch: Hidden layer sizes.
    :param activation_fn: Activation of the hidden layers.
    :param output: Output transform, one of :data:`SAFETY_CRITIC_OUTPUTS`.
    """

    def __init__(
        self,
        features_extractor: BaseFeaturesExtractor,
        net_arch: list[int],
        activation_fn: type[nn.Module],
        output: str,
    ) -> None:
        super().__init__()
        if output not in SAFETY_CRITIC_OUTPUTS:
            raise ValueError(f"safety critic output must be one of {SAFETY_CRITIC_OUTPUTS}, got {output!r}")
        self.output = output
        self.features_extractor = features_extractor
        self.net = nn.Sequential(*create_mlp(features_extractor.features_dim, 1, list(net_arch), activation_fn))

    def forward(self, features: th.Tensor) -> th.Tensor:
        """
        :param features: Preprocessed observations (see ``BasePolicy.extract_features``).
        :return: The critic's values, shape ``(batch,)``.
        """
        out = self.net(features).squeeze(-1)
        if self.output == "relu":
            return th.relu(out)
        if self.output == "softplus":
            return nn.functional.softplus(out)
        return out


class SafeActorCriticPolicy(ActorCriticPolicy):
    """
    Gaussian actor-critic policy with separate actor/critic activations and a safety critic.

    ``optimizer`` (SB3's) trains the value network (the actor is moved by the trust-region step);
    ``safety_critic_optimizer`` trains the safety critic. Only Box action spaces are supported.

    :param observation_space: Observation space.
    :param action_space: Action space (``Box``).
    :param lr_schedule: Learning-rate schedule of the value network (and the initial rate of the safety critic).
    :param net_arch: Hidden layers of the actor (``pi``) and value network (``vf``).
    :param activation_fn: Activation of the actor.
    :param vf_activation_fn: Activation of the value network.
    :param safety_net_arch: Hidden layers of the safety critic.
    :param safety_activation_fn: Activation of the safety critic.
    :param safety_output: Output transform of the safety critic, one of :data:`SAFETY_CRITIC_OUTPUTS`.
    :param ortho_init: Orthogonal initialisation of the actor and value network (SB3's scheme).
    :param log_std_init: Initial log standard deviation of the Gaussian.
    :param features_extractor_class: Features extractor of the actor and value network.
    :param features_extractor_kwargs: Its keyword arguments.
    :param share_features_extractor: Whether actor and value network share the features extractor.
    :param normalize_images: Whether to divide image observations by 255.
    :param optimizer_class: Optimizer of the value network and of the safety critic.
    :param optimizer_kwargs: Its keyword arguments.
    :param use_sde: Not supported (must be False); present for SB3's constructor call.
    """

    def __init__(
        self,
        observation_space: spaces.Space,
        action_space: spaces.Space,
        lr_schedule: Schedule,
        net_arch: list[int] | dict[str, list[int]] | None = None,
        activation_fn: type[nn.Module] = nn.Tanh,
        vf_activation_fn: type[nn.Module] = nn.ReLU,
        safety_net_arch: list[int] | None = None,
        safety_activation_fn: type[nn.Module] = nn.ReLU,
        safety_output: str = "relu",
        ortho_init: bool = True,
        log_std_init: float = 0.0,
        features_extractor_class: type[BaseFeaturesExtractor] = FlattenExtractor,
        features_extractor_kwargs: dict[str, Any] | None = None,
        share_features_extractor: bool = True,
        normalize_images: bool = True,
        optimizer_class: type[th.optim.Optimizer] = th.optim.Adam,
        optimizer_kwargs: dict[str, Any] | None = None,
        use_sde: bool = False,
    ) -> None:
        if not isinstance(action_space, spaces.Box):
            raise TypeError(f"{type(self).__name__} supports Box action spaces only, got {action_space}")
        if use_sde:
            raise ValueError(f"{type(self).__name__} does not support gSDE (use_sde=True)")
        if safety_output not in SAFETY_CRITIC_OUTPUTS:
            raise ValueError(f"safety_output must be one of {SAFETY_CRITIC_OUTPUTS}, got {safety_output!r}")
        self.vf_activation_fn = vf_activation_fn
        self.safety_net_arch = [256, 256] if safety_net_arch is None else list(safety_net_arch)
        self.safety_activation_fn = safety_activation_fn
        self.safety_output = safety_output
        super().__init__(
            observation_space,
            action_space,
            lr_schedule,
            net_arch={"pi": [64, 32], "vf": [256, 128]} if net_arch is None else net_arch,
            activation_fn=activation_fn,
            ortho_init=ortho_init,
            use_sde=False,
            log_std_init=log_std_init,
            features_extractor_class=features_extractor_class,
            features_extractor_kwargs=features_extractor_kwargs,
            share_features_extractor=share_features_extractor,
            normalize_images=normalize_images,
            optimizer_class=optimizer_class,
            optimizer_kwargs=optimizer_kwargs,
        )

    def _build_mlp_extractor(self) -> None:
        self.mlp_extractor = SplitActivationMlpExtractor(  # type: ignore[assignment]
            self.features_dim,
            net_arch=self.net_arch,
            activation_fn=self.activation_fn,
            vf_activation_fn=self.vf_activation_fn,
            device=self.device,
        )

    def _build(self, lr_schedule: Schedule) -> None:
        # SB3 builds the actor, the value network and ``optimizer`` over them; the safety critic comes after,
        # with its own optimizer, so that the two optimizers never share parameters.
        super()._build(lr_schedule)
        self.safety_critic = SafetyCritic(
            self.make_features_extractor(), self.safety_net_arch, self.safety_activation_fn, self.safety_output
        )
        self.safety_critic_optimizer = self.optimizer_class(
            self.safety_critic.parameters(),
            lr=lr_schedule(1),  # type: ignore[call-arg]
            **self.optimizer_kwargs,
        )

    def _get_constructor_parameters(self) -> dict[str, Any]:
        data = super()._get_constructor_parameters()
        for key in ("use_sde", "squash_output", "full_std", "use_expln"):
            data.pop(key, None)
        data.update(
            vf_activation_fn=self.vf_activation_fn,
            safety_net_arch=self.safety_net_arch,
            safety_activation_fn=self.safety_activation_fn,
            safety_output=self.safety_output,
            share_features_extractor=self.share_features_extractor,
            normalize_images=self.normalize_images,
        )
        return data

    def actor_parameters(self) -> list[nn.Parameter]:
        """
        The parameters the trust-region step moves: those of the action distribution.

        :return: The actor's parameters (features extractor when shared, actor MLP, mean layer, log std).
        """
        params: list[nn.Parameter] = []
        if self.share_features_extractor:
            params += list(self.features_extractor.parameters())
        else:
            params += list(self.pi_features_extractor.parameters())
        params += list(self.mlp_extractor.policy_net.parameters())
        params += list(self.action_net.parameters())
        params.append(self.log_std)
        return params

    def predict_safety_critic(self, obs: PyTorchObs) -> th.Tensor:
        """
        The safety critic (``L(s)`` for LCPO, ``V_c(s)`` for CPO) on a batch of observations.

        :param obs: Observations as a tensor.
        :return: Values of shape ``(batch,)``.
        """
        features = super(ActorCriticPolicy, self).extract_features(obs, self.safety_critic.features_extractor)
        return self.safety_critic(features)
