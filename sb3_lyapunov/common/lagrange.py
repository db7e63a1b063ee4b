"""A Lagrange multiplier lambda in [0, lambda_max], learned by gradient ascent on lambda * violation."""

from __future__ import annotations

import math
from typing import Literal

import torch as th
from torch import nn

LambdaParameterization = Literal["linear", "log"]

#: In ``"log"`` parameterization ``lambda`` is kept in ``[LOG_FLOOR_RATIO * lambda_max, lambda_max]``: a floor on
#: ``log(lambda)`` bounds how far it can drift down (and so how long it takes to rise again) while the constraint
#: holds. ``1e-4 * 80`` gives the constraint a negligible weight.
LOG_FLOOR_RATIO = 1e-4


class BoundedLagrangeMultiplier(nn.Module):
    """
    Lagrange multiplier ``lambda >= 0`` of a constraint ``g <= 0``, bounded by ``lambda_max`` without wind-up.

    :meth:`step` does one gradient-ascent step on the constraint term (``lambda`` rises while the constraint
    is broken, ``g > 0``, and falls otherwise), then clamps the parameter itself, so that ``lambda`` never
    accumulates a hidden excess beyond its bounds that it would have to unlearn before it can move back.

    Two parameterizations:

    - ``"linear"``: the parameter is ``lambda``, updated by plain SGD on ``lambda * g``, the update of the
      paper's Algorithm 1 (``lambda <- lambda + lr * g``), clamped to ``[0, lambda_max]``. The step is
      proportional to ``g``: with a small violation (``|g|`` of order 0.1) and ``lr = 3e-4``, ``lambda``
      moves by about ``3e-5`` per gradient step.
    - ``"log"``: the parameter is ``log(lambda)``, updated by Adam on ``log(lambda) * g`` (as SB3's SAC learns
      its entropy coefficient), clamped to ``[log(LOG_FLOOR_RATIO * lambda_max), log(lambda_max)]``. Adam's
      steps are scale-free, about ``lr`` in ``log(lambda)`` per gradient step while ``g`` keeps its sign, so
      ``lambda`` changes by a constant factor per step whatever the size of the violation. Adam's momentum
      keeps ``lambda`` at the bound for a few tens of steps after the constraint became satisfied.

    Save it with SB3's ``_get_torch_save_params`` as the state dicts ``"<name>"`` and ``"<name>.optimizer"``.

    :param init_value: Initial value of ``lambda``, in ``[0, lambda_max]`` (``"log"``: in
        ``[LOG_FLOOR_RATIO * lambda_max, lambda_max]``).
    :param max_value: Upper bound ``lambda_max > 0``.
    :param learning_rate: Learning rate of the optimizer.
    :param parameterization: ``"linear"`` (SGD on ``lambda``) or ``"log"`` (Adam on ``log(lambda)``).
    :param device: PyTorch device.
    """

    optimizer: th.optim.Optimizer

    def __init__(
        self,
        init_value: float,
        max_value: float,
        learning_rate: float,
        parameterization: LambdaParameterization = "linear",
        device: th.device | str = "cpu",
    ) -> None:
        super().__init__()
        init_value, max_value, learning_rate = float(init_value), float(max_value), float(learning_rate)
        if parameterization not in ("linear", "log"):
            raise ValueError(f"lambda_parameterization must be 'linear' or 'log', got {parameterization!r}")
        if not math.isfinite(max_value) or max_value <= 0.0:
            raise ValueError(f"lambda_max must be a finite number > 0, got {max_value}")
        low = 0.0 if parameterization == "linear" else LOG_FLOOR_RATIO * max_value
        if not math.isfinite(init_value) or not low <= init_value <= max_value:
            raise ValueError(
                f"lambda_init must be in [{low:g}, lambda_max={max_value:g}] "
                f"with lambda_parameterization={parameterization!r}, got {init_value}"
            )
        if not math.isfinite(learning_rate) or learning_rate <= 0.0:
            raise ValueError(f"lambda_learning_rate must be a finite number > 0, got {learning_rate}")
        self.parameterization = parameterization
        self.max_value = max_value
        self.log = parameterization == "log"
        if self.log:
            self._bounds = (math.log(low), math.log(max_value))
            raw = math.log(init_value)
        else:
            self._bounds = (0.0, max_value)
            raw = init_value
        self.raw = nn.Parameter(th.tensor([raw], dtype=th.float32, device=device))
        optimizer_class = th.optim.Adam if self.log else th.optim.SGD
        self.optimizer = optimizer_class([self.raw], lr=learning_rate)

    @property
    def value(self) -> th.Tensor:
        """``lambda`` as a detached tensor of shape ``(1,)`` (no host synchronisation; later steps do not change it)."""
        raw = self.raw.detach()
        return raw.exp() if self.log else raw.clone()

    def step(self, violation: th.Tensor) -> None:
        """
        One ascent step on the constraint term, then clamp the parameter to its bounds.

        :param violation: The constraint value ``g`` (a scalar tensor; its gradient is not used).
        """
        # d(-raw * g)/d raw = -g: descend on -raw * g without building a graph (for "log", raw = log(lambda)).
        self.raw.grad = -violation.detach().reshape(1).to(self.raw.dtype)
        self.optimizer.step()
        with th.no_grad():
            self.raw.clamp_(*self._bounds)
