"""Critic ensembles as stacked weights: K same-shaped MLPs evaluated with batched matmuls.

SAC evaluates its twin Q critics (and LSAC a third, Lyapunov, critic) as separate ``nn.Sequential`` calls:
one ``addmm`` and one activation per layer and per critic, and one optimizer/Polyak loop over every
weight and bias. :class:`StackedMLP` keeps the K members' weights of each layer in one tensor
``(K, in, out)`` and evaluates all members with one ``baddbmm`` per layer. The members' hidden layers must
have the same sizes; their output layers may differ (members are grouped by output width, e.g. the twin
Q heads ``256 -> 1`` and the Lyapunov head ``256 -> 256`` whose outputs are summed as squares) and each
member has its own output transform (``"identity"``, ``"relu"``, ``"softplus"``, ``"square_sum"``).

Because Adam, the Polyak update and the losses used here are elementwise or per member, a stacked tensor
trained with one optimizer is the same computation as the separate members trained each with its own
optimizer of the same hyperparameters (the tests check outputs, losses and gradients against SB3
modules). Only the matmul kernel differs, hence float32 round-off differences.

:class:`EnsembleContinuousCritic` can stand in for SB3's
:class:`~stable_baselines3.common.policies.ContinuousCritic` (``forward`` returns a tuple of ``(batch, 1)``
tensors, ``q1_forward``); :func:`polyak_update_foreach` is SB3's ``polyak_update`` done with two
``torch._foreach_*`` calls (bit-identical results); :func:`load_members` / :func:`export_members` copy
weights from / to separate SB3-style MLPs.
"""

from __future__ import annotations

import inspect
import itertools
import math
from collections.abc import Iterable, Sequence
from typing import Any

import torch as th
from gymnasium import spaces
from stable_baselines3.common.policies import BaseModel
from stable_baselines3.common.preprocessing import get_action_dim
from stable_baselines3.common.torch_layers import BaseFeaturesExtractor
from torch import nn
from torch.nn import functional as F

#: Output transforms of a member: applied to its output layer's result of shape ``(batch, out_dim)``.
OUTPUT_TRANSFORMS = ("identity", "relu", "softplus", "square_sum")


def _apply_output_transform(name: str, out: th.Tensor) -> th.Tensor:
    """
    :param name: one of :data:`OUTPUT_TRANSFORMS`
    :param out: output layer values, shape ``(members, batch, out_dim)``
    :return: transformed values, shape ``(members, batch, 1)`` for ``"square_sum"``, else unchanged shape
    """
    if name == "identity":
        return out
    if name == "relu":
        return F.relu(out)
    if name == "softplus":
        return F.softplus(out)
    return out.square().sum(dim=-1, keepdim=True)


class StackedMLP(nn.Module):
    """
    ``n_members`` MLPs with the same hidden layers, stored as stacked weights and evaluated together.

    Hidden layer ``i`` of every member is one parameter ``hidden_weights[i]`` of shape ``(K, in, out)`` and a
    bias ``(K, 1, out)``. The output layers are grouped by width: consecutive members with the same
    ``output_dims`` entry share one stacked parameter. Initialisation is that of ``nn.Linear`` (uniform in
    ``+-1/sqrt(fan_in)`` for weights and biases), member by member.

    :param n_members: Number of members K (>= 1).
    :param input_dim: Input size (features + actions for a Q critic).
    :param net_arch: Hidden layer sizes, shared by all members (may be empty).
    :param activation_fn: Activation of the hidden layers.
    :param output_dims: Output width of each member (default: 1 for all).
    :param output_transforms: Output transform of each member, from :data:`OUTPUT_TRANSFORMS`
        (default: ``"identity"`` for all). ``"square_sum"`` maps the member's output to ``(batch, 1)``.
    """

    def __init__(
        self,
        n_members: int,
        input_dim: int,
        net_arch: Sequence[int],
        activation_fn: type[nn.Module] = nn.ReLU,
        output_dims: Sequence[int] | None = None,
        output_transforms: Sequence[str] | None = None,
    ) -> None:
        super().__init__()
        if n_members < 1:
            raise ValueError(f"n_members must be >= 1, got {n_members}")
        if input_dim < 1 or any(int(size) < 1 for size in net_arch):
            raise ValueError(f"input_dim and every net_arch size must be >= 1, got input_dim={input_dim}, net_arch={net_arch}")
        output_dims = [1] * n_members if output_dims is None else [int(dim) for dim in output_dims]
        output_transforms = ["identity"] * n_members if output_transforms is None else list(output_transforms)
        if len(output_dims) != n_members or len(output_transforms) != n_members:
            raise ValueError(
                f"output_dims ({len(output_dims)}) and output_transforms ({len(output_transforms)}) "
                f"need one entry per member ({n_members})"
            )
        for dim, transform in zip(output_dims, output_transforms, strict=True):
            if dim < 1:
                raise ValueError(f"every output dim must be >= 1, got {output_dims}")
            if transform not in OUTPUT_TRANSFORMS:
                raise ValueError(f"output transform must be one of {OUTPUT_TRANSFORMS}, got {transform!r}")
            if transform != "square_sum" and dim != 1:
                raise ValueError(f"output transform {transform!r} needs an output dim of 1, got {dim}")
        self.n_members = n_members
        self.input_dim = input_dim
        self.net_arch = [int(size) for size in net_arch]
        self.output_dims = output_dims
        self.output_transforms = output_transforms
        self.activation = activation_fn()

        dims = [input_dim, *self.net_arch]
        self.hidden_weights = nn.ParameterList([nn.Parameter(th.empty(n_members, i, o)) for i, o in itertools.pairwise(dims)])
        self.hidden_biases = nn.ParameterList([nn.Parameter(th.empty(n_members, 1, o)) for o in dims[1:]])
        # Output groups: runs of consecutive members with the same output width.
        self.groups: list[tuple[int, int]] = []  # (first member, end member) of each group
        start = 0
        for member in range(1, n_members + 1):
            if member == n_members or output_dims[member] != output_dims[start]:
                self.groups.append((start, member))
                start = member
        last = dims[-1]
        self.output_weights = nn.ParameterList([nn.Parameter(th.empty(b - a, last, output_dims[a])) for a, b in self.groups])
        self.output_biases = nn.ParameterList([nn.Parameter(th.empty(b - a, 1, output_dims[a])) for a, b in self.groups])
        self.reset_parameters()

    def reset_parameters(self) -> None:
        """Initialise every member's layers as ``nn.Linear`` does."""
        with th.no_grad():
            for weight, bias in zip(
                [*self.hidden_weights, *self.output_weights], [*self.hidden_biases, *self.output_biases], strict=True
            ):
                bound = 1.0 / math.sqrt(weight.shape[1]) if weight.shape[1] > 0 else 0.0
                weight.uniform_(-bound, bound)
                bias.uniform_(-bound, bound)

    def layer_parameters(self, member: int) -> list[tuple[th.Tensor, th.Tensor]]:
        """
        Views of one member's layers, in the ``nn.Linear`` layout.

        :param member: member index in ``[0, K)``
        :return: ``(weight (out, in), bias (out,))`` per layer, the output layer last; views of the stacked
            parameters (no copy)
        """
        if not 0 <= member < self.n_members:
            raise IndexError(f"member {member} out of range for an ensemble of {self.n_members}")
        layers = [(w[member].t(), b[member, 0]) for w, b in zip(self.hidden_weights, self.hidden_biases, strict=True)]
        group = next(g for g, (a, b) in enumerate(self.groups) if a <= member < b)
        index = member - self.groups[group][0]
        layers.append((self.output_weights[group][index].t(), self.output_biases[group][index, 0]))
        return layers

    def forward(self, inputs: th.Tensor, detach_params: bool = False) -> th.Tensor:
        """
        Evaluate all members.

        :param inputs: ``(batch, input_dim)`` (the same input for every member) or ``(K, batch, input_dim)``
            (one input per member)
        :param detach_params: Use detached weights: gradients then flow to ``inputs`` only, which skips the
            weight-gradient matmuls (for an actor loss through a critic whose gradient is discarded)
        :return: ``(K, batch, 1)``
        """
        if inputs.dim() == 2:
            inputs = inputs.unsqueeze(0).expand(self.n_members, -1, -1)
        if inputs.dim() != 3 or inputs.shape[0] != self.n_members or inputs.shape[2] != self.input_dim:
            raise ValueError(
                f"inputs must have shape (batch, {self.input_dim}) or ({self.n_members}, batch, {self.input_dim}), "
                f"got {tuple(inputs.shape)}"
            )
        hidden = inputs
        for weight, bias in zip(self.hidden_weights, self.hidden_biases, strict=True):
            if detach_params:
                weight, bias = weight.detach(), bias.detach()
            hidden = self.activation(th.baddbmm(bias, hidden, weight))
        outputs = []
        for (start, end), weight, bias in zip(self.groups, self.output_weights, self.output_biases, strict=True):
            if detach_params:
                weight, bias = weight.detach(), bias.detach()
            out = th.baddbmm(bias, hidden[start:end], weight)
            # consecutive members of a group with the same transform are transformed in one call
            first = start
            for member in range(start + 1, end + 1):
                if member == end or self.output_transforms[member] != self.output_transforms[first]:
                    outputs.append(_apply_output_transform(self.output_transforms[first], out[first - start : member - start]))
                    first = member
        return outputs[0] if len(outputs) == 1 else th.cat(outputs, dim=0)


class EnsembleContinuousCritic(BaseModel):
    """
    Stand-in for SB3's :class:`~stable_baselines3.common.policies.ContinuousCritic` whose ``n_critics`` MLPs are
    one :class:`StackedMLP`: ``forward`` returns the same tuple of ``(batch, 1)`` tensors, ``q1_forward`` the
    first member, and :meth:`forward_stacked` the ``(K, batch, 1)`` tensor without splitting it.

    The features extractor is handled as by ``ContinuousCritic`` (no gradient through it when it is shared
    with the actor).

    :param observation_space: Observation space.
    :param action_space: Action space.
    :param net_arch: Hidden layer sizes of every member.
    :param features_extractor: Network to extract features (``FlattenExtractor`` for flat Box observations).
    :param features_dim: Number of features.
    :param activation_fn: Activation function.
    :param normalize_images: Whether to divide images by 255.
    :param n_critics: Number of members K.
    :param share_features_extractor: Whether the features extractor is shared with the actor.
    :param output_dims: Output width of each member (default 1).
    :param output_transforms: Output transform of each member (default ``"identity"``), see :class:`StackedMLP`.
    """

    features_extractor: BaseFeaturesExtractor

    def __init__(
        self,
        observation_space: spaces.Space,
        action_space: spaces.Box,
        net_arch: list[int],
        features_extractor: BaseFeaturesExtractor,
        features_dim: int,
        activation_fn: type[nn.Module] = nn.ReLU,
        normalize_images: bool = True,
        n_critics: int = 2,
        share_features_extractor: bool = True,
        output_dims: Sequence[int] | None = None,
        output_transforms: Sequence[str] | None = None,
    ) -> None:
        super().__init__(
            observation_space, action_space, features_extractor=features_extractor, normalize_images=normalize_images
        )
        self.share_features_extractor = share_features_extractor
        self.n_critics = n_critics
        self.q_net = StackedMLP(
            n_critics,
            features_dim + get_action_dim(action_space),
            net_arch,
            activation_fn,
            output_dims=output_dims,
            output_transforms=output_transforms,
        )

    def critic_input(self, obs: th.Tensor, actions: th.Tensor) -> th.Tensor:
        """
        :param obs: Observations ``(batch, *obs_shape)``
        :param actions: Actions ``(batch, action_dim)``
        :return: ``[features(obs), actions]``, ``(batch, features_dim + action_dim)``
        """
        with th.set_grad_enabled(th.is_grad_enabled() and not self.share_features_extractor):
            features = self.extract_features(obs, self.features_extractor)
        return th.cat([features, actions], dim=1)

    def forward_stacked(self, obs: th.Tensor, actions: th.Tensor, detach_params: bool = False) -> th.Tensor:
        """
        :param obs: Observations ``(batch, *obs_shape)``
        :param actions: Actions ``(batch, action_dim)``
        :param detach_params: Let gradients reach the actions only (see :meth:`StackedMLP.forward`)
        :return: all members' values, ``(K, batch, 1)``
        """
        return self.q_net(self.critic_input(obs, actions), detach_params=detach_params)

    def forward(self, obs: th.Tensor, actions: th.Tensor) -> tuple[th.Tensor, ...]:
        """
        :param obs: Observations ``(batch, *obs_shape)``
        :param actions: Actions ``(batch, action_dim)``
        :return: one ``(batch, 1)`` tensor per member, as ``ContinuousCritic.forward``
        """
        return tuple(self.forward_stacked(obs, actions).unbind(0))

    def q1_forward(self, obs: th.Tensor, actions: th.Tensor) -> th.Tensor:
        """
        Value of the first member only (gradients reach the actions and the first member's weights).

        :param obs: Observations ``(batch, *obs_shape)``
        :param actions: Actions ``(batch, action_dim)``
        :return: ``(batch, 1)``
        """
        with th.no_grad():
            features = self.extract_features(obs, self.features_extractor)
        hidden = th.cat([features, actions], dim=1)
        layers = self.q_net.layer_parameters(0)
        for weight, bias in layers[:-1]:
            hidden = self.q_net.activation(F.linear(hidden, weight, bias))
        out = F.linear(hidden, *layers[-1]).unsqueeze(0)
        return _apply_output_transform(self.q_net.output_transforms[0], out)[0]

    def _get_constructor_parameters(self) -> dict[str, object]:
        data = super()._get_constructor_parameters()
        data.update(
            net_arch=self.q_net.net_arch,
            n_critics=self.n_critics,
            share_features_extractor=self.share_features_extractor,
            output_dims=self.q_net.output_dims,
            output_transforms=self.q_net.output_transforms,
        )
        return data


def linear_layers(module: nn.Module) -> list[nn.Linear]:
    """
    :param module: an MLP (an SB3 ``q_net`` ``nn.Sequential``, or a module holding its layers in order)
    :return: its ``nn.Linear`` layers in registration order
    """
    return [layer for layer in module.modules() if isinstance(layer, nn.Linear)]


def _check_member_layers(stacked: StackedMLP, members: Sequence[nn.Module]) -> list[list[nn.Linear]]:
    if len(members) != stacked.n_members:
        raise ValueError(f"expected {stacked.n_members} member MLPs, got {len(members)}")
    all_layers = []
    for index, module in enumerate(members):
        layers = linear_layers(module)
        views = stacked.layer_parameters(index)
        shapes = [tuple(layer.weight.shape) for layer in layers]
        expected = [tuple(weight.shape) for weight, _ in views]
        if shapes != expected or any(layer.bias is None for layer in layers):
            raise ValueError(
                f"member {index}: Linear weight shapes {shapes} (with biases) do not match the ensemble's {expected}"
            )
        all_layers.append(layers)
    return all_layers


def load_members(stacked: StackedMLP, members: Sequence[nn.Module]) -> None:
    """
    Copy the weights of separate MLPs (e.g. the ``q_networks`` of an SB3 ``ContinuousCritic``) into the ensemble.

    :param stacked: the ensemble, modified in place
    :param members: one MLP per member, with ``nn.Linear`` layers of the ensemble's shapes
    """
    with th.no_grad():
        for index, layers in enumerate(_check_member_layers(stacked, members)):
            for layer, (weight, bias) in zip(layers, stacked.layer_parameters(index), strict=True):
                weight.copy_(layer.weight)
                bias.copy_(layer.bias)


def export_members(stacked: StackedMLP, members: Sequence[nn.Module]) -> None:
    """
    Copy the ensemble's weights into separate MLPs (the inverse of :func:`load_members`).

    :param stacked: the ensemble
    :param members: one MLP per member, modified in place
    """
    with th.no_grad():
        for index, layers in enumerate(_check_member_layers(stacked, members)):
            for layer, (weight, bias) in zip(layers, stacked.layer_parameters(index), strict=True):
                layer.weight.copy_(weight)
                layer.bias.copy_(bias)  # type: ignore[union-attr]


def polyak_update_foreach(params: Iterable[th.Tensor], target_params: Iterable[th.Tensor], tau: float) -> None:
    """
    SB3's :func:`~stable_baselines3.common.utils.polyak_update` (``target = (1 - tau) * target + tau * param``)
    with one ``torch._foreach_mul_`` and one ``torch._foreach_add_`` over all tensors: the same two
    floating-point operations per element, hence bit-identical results, without a Python loop.

    :param params: source parameters
    :param target_params: target parameters, updated in place
    :param tau: soft update coefficient in ``[0, 1]``
    """
    if not 0.0 <= tau <= 1.0:
        raise ValueError(f"tau must be in [0, 1], got {tau}")
    sources, targets = list(params), list(target_params)
    if len(sources) != len(targets):
        raise ValueError(f"params ({len(sources)} tensors) and target_params ({len(targets)} tensors) differ in length")
    for source, target in zip(sources, targets, strict=True):
        if source.shape != target.shape:
            raise ValueError(f"param of shape {tuple(source.shape)} cannot update a target of shape {tuple(target.shape)}")
    if not sources:
        return
    with th.no_grad():
        target_data = [target.data for target in targets]
        th._foreach_mul_(target_data, 1.0 - tau)
        th._foreach_add_(target_data, [source.data for source in sources], alpha=tau)


def foreach_optimizer_kwargs(policy_kwargs: dict[str, Any]) -> dict[str, Any]:
    """
    ``policy_kwargs`` with ``optimizer_kwargs["foreach"] = True`` added when the optimizer class accepts it and
    neither ``foreach`` nor ``fused`` is set. For Adam the foreach implementation gives bit-identical results to
    the default for-loop one, with one kernel per operation over all tensors instead of one per tensor.

    :param policy_kwargs: an algorithm's ``policy_kwargs`` (not modified)
    :return: a new dict
    """
    optimizer_class = policy_kwargs.get("optimizer_class", th.optim.Adam)
    optimizer_kwargs = dict(policy_kwargs.get("optimizer_kwargs") or {})
    if "foreach" in optimizer_kwargs or "fused" in optimizer_kwargs:
        return dict(policy_kwargs)
    try:
        accepts_foreach = "foreach" in inspect.signature(optimizer_class).parameters
    except (TypeError, ValueError):
        accepts_foreach = False
    if not accepts_foreach:
        return dict(policy_kwargs)
    optimizer_kwargs["foreach"] = True
    return {**policy_kwargs, "optimizer_kwargs": optimizer_kwargs}


def fused_adam_available(device: th.device | str) -> bool:
    """
    :param device: a torch device
    :return: whether ``torch.optim.Adam(..., fused=True)`` runs on that device with this torch version
        (CPU support arrived in torch 2.4)
    """
    if "fused" not in inspect.signature(th.optim.Adam).parameters:
        return False
    try:
        param = nn.Parameter(th.zeros(1, device=device))
        param.grad = th.zeros(1, device=device)
        th.optim.Adam([param], lr=1e-3, fused=True).step()
    except (RuntimeError, ValueError):
        return False
    return True


__all__ = [
    "OUTPUT_TRANSFORMS",
    "EnsembleContinuousCritic",
    "StackedMLP",
    "export_members",
    "foreach_optimizer_kwargs",
    "fused_adam_available",
    "linear_layers",
    "load_members",
    "polyak_update_foreach",
]
