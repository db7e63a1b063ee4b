"""A Lagrange multiplier lambda in [0, lambda_max], learned by gradient ascent on lambda * violation."""

from __future__ import annotations

import math

import torch as th
from torch import nn


class BoundedLagrangeMultiplier(nn.Module):
    """
    Lagrange multiplier ``lambda >= 0`` of a constraint ``g <= 0``, bounded by ``lambda_max`` without wind-up.

    :meth:`step` does one gradient-ascent step of the optimizer on ``lambda * g`` (``lambda`` rises while
    the constraint is broken, ``g > 0``, and falls otherwise), then clamps the parameter itself to
    ``[0, lambda_max]``. Because the raw parameter is clamped (not a transform of it), ``lambda`` stops
    exactly at 0 and never accumulates a hidden excess beyond ``lambda_max`` that it would have to
    unlearn before it can decrease.

    The default optimizer is plain SGD, the update of the paper's Algorithm 1
    (``lambda <- lambda + lr * g``): it responds to the sign of ``g`` at once. A momentum optimizer (Adam)
    keeps pushing ``lambda`` against the bound for many steps after the constraint became satisfied
    (momentum wind-up); pass ``optimizer_class=th.optim.Adam`` for scale-free steps if you accept that.

    Save it with SB3's ``_get_torch_save_params`` as the state dicts ``"<name>"`` and ``"<name>.optimizer"``.

    :param init_value: Initial value of ``lambda``, in ``[0, lambda_max]``.
    :param max_value: Upper bound ``lambda_max > 0``.
    :param learning_rate: Learning rate of the optimizer.
    :param optimizer_class: Optimizer of the multiplier.
    :param device: PyTorch device.
    """

    optimizer: th.optim.Optimizer

    def __init__(
        self,
        init_value: float,
        max_value: float,
        learning_rate: float,
        optimizer_class: type[th.optim.Optimizer] = th.optim.SGD,
        device: th.device | str = "cpu",
    ) -> None:
        super().__init__()
        init_value, max_value, learning_rate = float(init_value), float(max_value), float(learning_rate)
        if not math.isfinite(max_value) or max_value <= 0.0:
            raise ValueError(f"lambda_max must be a finite number > 0, got {max_value}")
        if not math.isfinite(init_value) or not 0.0 <= init_value <= max_value:
            raise ValueError(f"lambda_init must be in [0, lambda_max={max_value}], got {init_value}")
        if not math.isfinite(learning_rate) or learning_rate <= 0.0:
            raise ValueError(f"lambda_learning_rate must be a finite number > 0, got {learning_rate}")
        self.max_value = max_value
        self.raw = nn.Parameter(th.tensor([init_value], dtype=th.float32, device=device))
        self.optimizer = optimizer_class([self.raw], lr=learning_rate)  # type: ignore[call-arg]

    @property
    def value(self) -> th.Tensor:
        """``lambda`` as a detached copy of shape ``(1,)`` (no host synchronisation; later steps do not change it)."""
        return self.raw.detach().clone()

    def step(self, violation: th.Tensor) -> None:
        """
        One ascent step on ``lambda * violation``, then clamp to ``[0, lambda_max]``.

        :param violation: The constraint value ``g`` (a scalar tensor; its gradient is not used).
        """
        # d(-lambda * g)/d lambda = -g: descend on -lambda * g without building a graph.
        self.raw.grad = -violation.detach().reshape(1).to(self.raw.dtype)
        self.optimizer.step()
        with th.no_grad():
            self.raw.clamp_(0.0, self.max_value)
