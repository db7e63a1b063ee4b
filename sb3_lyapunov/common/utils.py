"""Small torch helpers shared by the off-policy and the on-policy algorithms."""

from __future__ import annotations

import inspect
from collections.abc import Iterable, Iterator, Sequence
from contextlib import contextmanager
from typing import Any

import torch as th
from torch import nn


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


def polyak_update_foreach(params: Sequence[th.Tensor], target_params: Sequence[th.Tensor], tau: float) -> None:
    """
    SB3's :func:`~stable_baselines3.common.utils.polyak_update` (``target = (1 - tau) * target + tau * param``, the
    same two operations per entry, hence the same results) in two ``torch._foreach_*`` calls instead of a loop.

    :param params: Source parameters.
    :param target_params: Target parameters, updated in place (the same shapes, in the same order).
    :param tau: Soft update coefficient in ``[0, 1]``.
    """
    if not params:
        return
    with th.no_grad():
        targets = [target.data for target in target_params]
        th._foreach_mul_(targets, 1.0 - tau)
        th._foreach_add_(targets, [param.data for param in params], alpha=tau)


#: Device types whose Adam has torch's fused kernel (one kernel per parameter for the whole update; torch >= 2.4 on CPU).
FUSED_DEVICES = ("cpu", "cuda")


def fast_optimizer_kwargs(
    policy_kwargs: dict[str, Any], device: th.device, adam_defaults: dict[str, Any] | None = None
) -> dict[str, Any]:
    """
    ``policy_kwargs`` with the fastest implementation of the optimizer added when neither ``foreach`` nor ``fused`` is
    set: ``fused=True`` where the optimizer class accepts it and the device has the kernel (:data:`FUSED_DEVICES`),
    else ``foreach=True`` where accepted (one kernel per operation over all tensors). ``foreach`` gives the results of
    torch's for-loop default bit for bit; ``fused`` computes the same update in one pass per tensor, within a few ulp of
    it (benchmarks/README.md).

    :param policy_kwargs: An algorithm's ``policy_kwargs`` (not modified).
    :param device: The model's device.
    :param adam_defaults: The ``optimizer_kwargs`` the policy uses for its default Adam when none are given (SB3's
        ``ActorCriticPolicy``: ``{"eps": 1e-5}``; its SAC policy: none).
    :return: A new dict.
    """
    optimizer_class = policy_kwargs.get("optimizer_class", th.optim.Adam)
    optimizer_kwargs = policy_kwargs.get("optimizer_kwargs")
    if optimizer_kwargs is None:
        optimizer_kwargs = dict(adam_defaults or {}) if optimizer_class is th.optim.Adam else {}
    if {"foreach", "fused"} & set(optimizer_kwargs):
        return dict(policy_kwargs)
    try:
        accepted = inspect.signature(optimizer_class).parameters
    except (TypeError, ValueError):
        return dict(policy_kwargs)
    fused_cpu = device.type != "cpu" or tuple(int(part) for part in th.__version__.split(".")[:2]) >= (2, 4)
    if "fused" in accepted and device.type in FUSED_DEVICES and fused_cpu:
        return {**policy_kwargs, "optimizer_kwargs": {**optimizer_kwargs, "fused": True}}
    if "foreach" in accepted:
        return {**policy_kwargs, "optimizer_kwargs": {**optimizer_kwargs, "foreach": True}}
    return dict(policy_kwargs)
