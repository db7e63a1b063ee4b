"""A copy of a model's trainable state, taken before a ``train()`` call and written back when the call failed.

The state is what SB3 saves with a model (``_get_torch_save_params``): the parameters and buffers of its modules
(networks, their Polyak targets, a Lagrange multiplier), the states of its optimizers (Adam's moments and step
counters) and its loose tensors (SAC's ``log_ent_coef``). :meth:`TrainingSnapshot.take` copies them into buffers
kept from one call to the next with one ``torch._foreach_copy_`` (no host synchronisation);
:meth:`TrainingSnapshot.restore` copies them back, so that a NaN/inf that reached the parameters, a multiplier or
an optimizer's state during the failed call leaves no trace.
"""

from __future__ import annotations

import torch as th
from stable_baselines3.common.base_class import BaseAlgorithm
from stable_baselines3.common.save_util import recursive_getattr
from torch import nn


class TrainingSnapshot:
    """
    The trainable state of ``model`` at the last :meth:`take`, to :meth:`restore` in place.

    :param model: The algorithm; its ``_get_torch_save_params`` names the modules, optimizers and tensors.
    """

    def __init__(self, model: BaseAlgorithm) -> None:
        self._model = model
        self._live: list[th.Tensor] = []
        self._saved: list[th.Tensor] = []
        self._state_keys: list[tuple[th.optim.Optimizer, set[object]]] = []
        self._trained: list[th.Tensor] = []

    def _objects(self) -> tuple[list[tuple[str, nn.Module]], list[th.optim.Optimizer], list[tuple[str, th.Tensor]]]:
        state_dicts, tensors = self._model._get_torch_save_params()
        modules, optimizers = [], []
        for name in state_dicts:
            obj = recursive_getattr(self._model, name)
            if isinstance(obj, th.optim.Optimizer):
                optimizers.append(obj)
            elif isinstance(obj, nn.Module):
                modules.append((name, obj))
        loose = [(name, recursive_getattr(self._model, name)) for name in tensors]
        return modules, optimizers, [(name, tensor) for name, tensor in loose if isinstance(tensor, th.Tensor)]

    def take(self) -> None:
        """Copy the current state (the buffers are reused while the state keeps its layout)."""
        modules, optimizers, tensors = self._objects()
        live: list[th.Tensor] = []
        seen: set[int] = set()

        def add(tensor: th.Tensor) -> None:
            if id(tensor) not in seen:
                seen.add(id(tensor))
                live.append(tensor)

        for _, module in modules:
            for tensor in (*module.parameters(), *module.buffers()):
                add(tensor)
        for _, tensor in tensors:
            add(tensor)
        for optimizer in optimizers:
            for state in optimizer.state.values():
                for value in state.values():
                    if isinstance(value, th.Tensor):
                        add(value)
        self._state_keys = [(optimizer, set(optimizer.state.keys())) for optimizer in optimizers]
        self._trained = [param for optimizer in optimizers for group in optimizer.param_groups for param in group["params"]]
        with th.no_grad():
            same_layout = len(live) == len(self._saved) and all(
                a.shape == b.shape and a.dtype == b.dtype and a.device == b.device
                for a, b in zip(live, self._saved, strict=True)
            )
            if same_layout:
                th._foreach_copy_(self._saved, live)
            else:
                self._saved = [tensor.detach().clone() for tensor in live]
        self._live = live

    def restore(self) -> None:
        """Write the state of the last :meth:`take` back (optimizer states created since then are dropped)."""
        with th.no_grad():
            th._foreach_copy_(self._live, self._saved)
        for optimizer, keys in self._state_keys:
            for param in [param for param in optimizer.state if param not in keys]:
                del optimizer.state[param]
            for group in optimizer.param_groups:
                for param in group["params"]:
                    param.grad = None

    def trained_norm(self) -> th.Tensor:
        """
        :return: A device scalar (no host read) that is NaN or inf when a non-finite gradient or step reached one of the
            parameters of the optimizers of the last :meth:`take`: the sum of their L2 norms (finite exactly when every
            entry is, short of an overflow past 1e19). ``torch._foreach_norm`` with ``ord=2`` is one fused pass, faster on
            a CPU than ``ord=inf``.
        """
        return th.stack(th._foreach_norm(self._trained, ord=2)).sum()

    def first_non_finite(self) -> str | None:
        """
        :return: The name of the first module parameter, buffer or tensor of the state with a NaN/inf entry (``None``
            when all are finite). One host read per tensor: for error messages only.
        """
        modules, _, tensors = self._objects()
        named = [(f"{name}.{key}", value) for name, module in modules for key, value in module.state_dict().items()]
        for name, value in [*named, *tensors]:
            if isinstance(value, th.Tensor) and value.is_floating_point() and not bool(th.isfinite(value).all()):
                return name
        return None


def restored_error(owner: str, failed: str, first: str) -> FloatingPointError:
    """
    The error of a training call whose state :meth:`TrainingSnapshot.restore` put back.

    :param owner: The algorithm's name.
    :param failed: What failed (``"the train() call ending at update 12"``, ``"update 3"``).
    :param first: The first non-finite quantity, and where it comes from.
    :return: The ``FloatingPointError`` to raise.
    """
    return FloatingPointError(
        f"{owner}: non-finite training values in {failed}; the model was restored to its state before it. "
        f"First non-finite: {first}."
    )


def stopped_error(owner: str, failed: str, first: str) -> FloatingPointError:
    """
    The error of a training step that a check stopped before it was taken (nothing to restore).

    :param owner: The algorithm's name.
    :param failed: What failed (``"the critic step after update 12"``).
    :param first: The first non-finite quantity, and where it comes from.
    :return: The ``FloatingPointError`` to raise.
    """
    return FloatingPointError(
        f"{owner}: non-finite training values in {failed}; every optimizer step is checked before it is taken, so none "
        f"reached the model (the steps before it were kept). First non-finite: {first}."
    )
