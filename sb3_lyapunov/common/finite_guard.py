"""The NaN/inf guard of an off-policy ``train()`` call: no NaN/inf of a minibatch, a loss or a gradient reaches the model.

:class:`FiniteGuard` has a small interface, used by :meth:`~sb3_lyapunov.common.safe_sac.SafeSAC.train`:

- :meth:`FiniteGuard.train_call`, a context for the whole call, which yields the call's logs and, on a normal exit,
  records their means (:attr:`FiniteGuard.means`) after the call's one end-of-call check;
- :meth:`FiniteGuard.check_minibatch`, a sampled minibatch before the gradient step that uses it;
- :meth:`FiniteGuard.step`, ``zero_grad``, ``backward`` and ``step`` of one optimizer, checked before it is taken.

Two strategies (``finite_check``), both raising ``FloatingPointError`` naming the first non-finite quantity:

- ``"step"``: the minibatch, each loss and each gradient are checked before the optimizer step that would apply them
  (one host read per step, free on a CPU); the failing step is not taken, the steps before it are kept.
- ``"call"``: the trainable state is copied on entry to the call (:class:`~sb3_lyapunov.common.snapshot.TrainingSnapshot`)
  and restored when the call raises or when its single check (the logged means and the trained parameters, one host
  read per call, for GPUs) fails.

``"auto"`` (the default) is ``"step"`` on a CPU and ``"call"`` on other devices.
"""

from __future__ import annotations

import math
from collections import defaultdict
from collections.abc import Iterator
from contextlib import contextmanager
from typing import Any

import torch as th

from sb3_lyapunov.common.replay_buffers import CostReplayBufferSamples
from sb3_lyapunov.common.snapshot import TrainingSnapshot, restored_error, stopped_error
from sb3_lyapunov.common.validation import describe_non_finite_buffer

#: The strategies of ``finite_check``.
FINITE_CHECKS = ("auto", "step", "call")


class FiniteGuard:
    """
    Keeps NaN/inf out of an off-policy model during its ``train()`` calls.

    :param model: The algorithm (a :class:`~sb3_lyapunov.common.safe_sac.SafeSAC`): its ``device``, ``policy``,
        ``replay_buffer``, ``logger``, ``_n_updates`` and ``_get_torch_save_params`` are used.
    :param finite_check: ``"auto"``, ``"step"`` or ``"call"`` (see the module's docstring).
    """

    def __init__(self, model: Any, finite_check: str) -> None:
        self._model = model
        self.finite_check = finite_check
        self._snapshot = TrainingSnapshot(model)
        #: ``checks_each_step`` as resolved at the start of the current call (read by every step of the call).
        self._each_step = self.checks_each_step
        #: Log key -> mean of the last successful call.
        self.means: dict[str, float] = {}

    @property
    def checks_each_step(self) -> bool:
        """Whether each optimizer step is checked before it is taken (``finite_check``, ``"auto"`` resolved)."""
        return self.finite_check == "step" or (self.finite_check == "auto" and self._model.device.type == "cpu")

    # --- the interface ---

    @contextmanager
    def train_call(self) -> Iterator[dict[str, list[th.Tensor]]]:
        """
        The block of one ``train()`` call.

        With ``"call"``, the trainable state is copied on entry and restored when the block raises or the end-of-call
        check fails. That check runs on a normal exit: the mean of each non-empty list of the yielded logs and, with
        ``"call"``, the sum of the trained parameters' norms reach the host in one transfer; when all are finite the
        means are recorded with the model's logger and kept in :attr:`means`.

        :return: The call's logs (log key -> scalar tensors, appended by the gradient steps).
        :raises FloatingPointError: When a check fails (or another error of the call comes with NaN/inf data in the
            replay buffer); the message names the first non-finite quantity.
        """
        self._each_step = self.checks_each_step
        snapshot = not self._each_step
        if snapshot:
            self._snapshot.take()
        logs: dict[str, list[th.Tensor]] = defaultdict(list)
        try:
            yield logs
        except FloatingPointError:
            if snapshot:
                self._snapshot.restore()
            raise  # the checks' own errors, which name the first non-finite quantity
        except Exception as error:
            if snapshot:
                self._snapshot.restore()
            data = self._non_finite_replay_data()
            if data is not None:
                raise self._error(data) from error
            raise
        self.means = self._checked_means(logs, snapshot)
        for key, mean in self.means.items():
            self._model.logger.record(key, mean)

    def check_minibatch(self, data: CostReplayBufferSamples) -> None:
        """
        With ``"step"``, check a sampled minibatch before the gradient step that uses it (one host read).

        :param data: The minibatch.
        :raises FloatingPointError: When it holds a NaN/inf (named by a scan of the replay buffer where it comes from
            there, else the minibatch as sampled, e.g. after ``VecNormalize``).
        """
        if not self._each_step:
            return
        fields = (data.observations, data.actions, data.next_observations, data.rewards, data.costs)
        if math.isfinite(th.stack([field.sum() for field in fields]).sum().item()):
            return  # one host read; a sum that overflows is checked entry by entry
        if not all(bool(th.isfinite(field).all()) for field in fields):
            first = self._non_finite_replay_data() or "the sampled minibatch (as normalised), not the stored data"
            raise self._error(first, "a minibatch")

    def step(self, optimizer: th.optim.Optimizer, loss: th.Tensor, what: str, grad_norm: bool = False) -> th.Tensor | None:
        """
        ``zero_grad``, ``backward`` and ``step`` of one optimizer on ``loss``. With ``"step"``, the loss and the gradient
        are checked first, and the step is not taken when the loss is non-finite or a gradient entry's square is (Adam
        would store it). One host read: the sum of the squared norms of the loss and of each gradient tensor; only when
        that overflows are the parts checked one by one.

        :param optimizer: The optimizer.
        :param loss: Its loss (a scalar tensor).
        :param what: What it trains, for the error message (``"critic"``).
        :param grad_norm: Return the L2 norm of the gradient.
        :return: The gradient's L2 norm over the optimizer's parameters (a device scalar) when asked, else ``None``.
        :raises FloatingPointError: When the checked loss or gradient is non-finite.
        """
        optimizer.zero_grad()
        loss.backward()
        checked = self._each_step
        if not (checked or grad_norm):
            optimizer.step()  # "call": nothing to compute here
            return None
        grads = [param.grad for group in optimizer.param_groups for param in group["params"] if param.grad is not None]
        if checked:  # one norm pass serves the check (with the loss as an extra entry) and the returned norm
            norms = list(th._foreach_norm([*grads, loss.detach().reshape(1)]))
            if not math.isfinite(th.stack(norms).square().sum().item()):
                self._check_step_exactly(optimizer, loss, what)
            norms.pop()
        else:
            norms = list(th._foreach_norm(grads))
        optimizer.step()
        return th.linalg.vector_norm(th.stack(norms)) if grad_norm else None

    # --- the checks' details and messages ---

    def _check_step_exactly(self, optimizer: th.optim.Optimizer, loss: th.Tensor, what: str) -> None:
        """
        The exact check of :meth:`step`, when its one-read test overflowed.

        :param optimizer: An optimizer whose parameters hold gradients.
        :param loss: Its loss.
        :param what: What it trains.
        :raises FloatingPointError: When the loss is non-finite or an entry of a gradient has a non-finite square; the
            message names the data where the replay buffer holds NaN/inf, else the loss or the first such parameter.
        """
        names = {id(param): f"policy.{name}" for name, param in self._model.policy.named_parameters()}
        params = [param for group in optimizer.param_groups for param in group["params"] if param.grad is not None]
        damaged = [param for param in params if not bool(th.isfinite(param.grad.square()).all())]
        loss_value = loss.item()
        if math.isfinite(loss_value) and not damaged:
            return  # finite, only large
        first = self._non_finite_replay_data()
        if first is None and not math.isfinite(loss_value):
            first = f"the {what} loss {loss_value}; the networks produced NaN/inf (diverging critic, too large learning rates)"
        if first is None:
            first = f"a non-finite gradient of {names.get(id(damaged[0]), 'a parameter')} (the {what} loss was finite)"
        raise self._error(first, f"the {what} step")

    def _checked_means(self, logs: dict[str, list[th.Tensor]], snapshot: bool) -> dict[str, float]:
        """
        The end-of-call check: the means of the logs (and with ``"call"`` the trained parameters) in one host read.

        :param logs: Log key -> tensors collected over the gradient steps.
        :param snapshot: Whether the state was copied on entry (``"call"``); it is restored when the check fails.
        :return: Log key -> mean, for the non-empty lists.
        :raises FloatingPointError: If a mean or a parameter is NaN or infinite.
        """
        keys = [key for key, tensors in logs.items() if tensors]
        checks = [th.stack([t.reshape(()) for t in logs[key]]).float().mean() for key in keys]
        if snapshot:
            checks.append(self._snapshot.trained_norm().float())
        read = th.stack(checks).tolist() if checks else []
        means, largest = read[: len(keys)], read[-1] if snapshot else 0.0
        if math.isfinite(largest) and all(math.isfinite(mean) for mean in means):
            return dict(zip(keys, means, strict=True))
        damaged = None
        if snapshot:
            damaged = self._snapshot.first_non_finite()
            self._snapshot.restore()
        first = self._non_finite_replay_data()
        if first is None:
            bad = [f"{key}={mean}" for key, mean in zip(keys, means, strict=True) if not math.isfinite(mean)]
            if bad:
                first = (
                    f"the mean {bad[0]} (all: {', '.join(bad)}); the networks produced NaN/inf "
                    "(diverging critic, too large learning rates)"
                )
            else:
                first = f"a non-finite gradient reached {damaged} (the losses were finite)"
        raise self._error(first)

    def _non_finite_replay_data(self) -> str | None:
        """:return: Where the replay buffer holds NaN/inf data (a slow scan, for error messages), or ``None``."""
        buffer = self._model.replay_buffer
        found = describe_non_finite_buffer(buffer, buffer.buffer_size if buffer.full else buffer.pos)
        return None if found is None else f"the replay buffer holds {found}: it comes from the data"

    def _error(self, first: str, step: str | None = None) -> FloatingPointError:
        """
        :param first: The first non-finite quantity.
        :param step: The step that was not taken (``"step"``), e.g. ``"the critic step"``.
        :return: The ``FloatingPointError`` of a failed ``train()`` call.
        """
        owner, updates = type(self._model).__name__, self._model._n_updates
        if self._each_step:
            return stopped_error(owner, f"{step or 'a step'} after update {updates}", first)
        return restored_error(owner, f"the train() call ending at update {updates}", first)
