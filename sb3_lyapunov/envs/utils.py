"""Small helpers shared by the safe environments: spaces, input checks and reset options."""

from __future__ import annotations

import math
from typing import Any

import numpy as np
from gymnasium import spaces

#: The ``reset`` option that starts an episode outside the safe set (the authors' recovery experiment).
RECOVERY_OPTION = "recovery_magnitude"

_FLOAT32_MAX = float(np.finfo(np.float32).max)


def unbounded_box(size: int) -> spaces.Box:
    """
    A float32 observation Box without practical bounds.

    Gymnasium's checker warns about infinite bounds, so "unbounded" is the largest finite float32.

    :param size: Dimension of the observation.
    :return: ``Box(-max_float32, max_float32, (size,), float32)``.
    """
    return spaces.Box(low=-_FLOAT32_MAX, high=_FLOAT32_MAX, shape=(size,), dtype=np.float32)


def check_finite(name: str, value: Any, minimum: float | None = None, strictly_above: bool = False) -> float:
    """
    Check a scalar constructor or method argument.

    :param name: Argument name, for the error message.
    :param value: The value given.
    :param minimum: Lower bound, or ``None`` for none.
    :param strictly_above: Whether the bound is excluded.
    :return: The value as a Python float.
    :raises ValueError: If the value is not a finite number, or below the bound.
    """
    try:
        number = float(value)
    except (TypeError, ValueError):
        raise ValueError(f"{name} must be a finite number, got {value!r}") from None
    if not math.isfinite(number):
        raise ValueError(f"{name} must be a finite number, got {value!r}")
    if minimum is not None and (number < minimum or (strictly_above and number == minimum)):
        relation = ">" if strictly_above else ">="
        raise ValueError(f"{name} must be {relation} {minimum}, got {value!r}")
    return number


def as_action(action: Any, shape: tuple[int, ...], env_name: str) -> np.ndarray:
    """
    Convert a step's action to a float64 array of the action space's shape, clipped to [-1, 1].

    :param action: The action passed to ``step``.
    :param shape: The action space's shape.
    :param env_name: Class name of the environment, for error messages.
    :return: The action as a new float64 array.
    :raises ValueError: If the action has the wrong size or is not finite.
    """
    array = np.asarray(action, dtype=np.float64)
    if array.shape != shape:
        if array.size != math.prod(shape):
            raise ValueError(f"{env_name}.step expects an action of shape {shape}, got shape {array.shape}")
        array = array.reshape(shape)
    # A sum is much cheaper than isfinite on tiny arrays; a non-finite sum is checked element-wise (overflow).
    if not math.isfinite(array.sum()) and not np.isfinite(array).all():
        raise ValueError(f"{env_name}.step got a non-finite action {array}")
    return array.clip(-1.0, 1.0)


def recovery_magnitude(options: dict[str, Any] | None, env_name: str) -> float | None:
    """
    Read the ``reset`` options of a safe environment.

    :param options: The ``options`` passed to ``reset``.
    :param env_name: Class name of the environment, for error messages.
    :return: The value of ``options["recovery_magnitude"]`` (a finite float >= 0), or ``None`` when absent.
    :raises ValueError: On an unknown option key or an invalid magnitude.
    """
    if not options:
        return None
    unknown = sorted(set(options) - {RECOVERY_OPTION})
    if unknown:
        raise ValueError(f"{env_name}.reset got unknown option(s) {unknown}; known options: [{RECOVERY_OPTION!r}]")
    if options.get(RECOVERY_OPTION) is None:
        return None
    return check_finite(f"options[{RECOVERY_OPTION!r}]", options[RECOVERY_OPTION], minimum=0.0)
