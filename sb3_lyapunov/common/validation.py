"""Checks of constructor arguments and of the data that enters training, shared by LSAC, SSAC, LCPO and CPO.

Every check raises a ``ValueError`` of the same form, ``"<owner>: <name> must be <domain>, got <value>"`` (for
instance ``"LSAC: gamma must be in [0, 1], got 1.5"``), and returns the value converted (``float`` / ``int``), so
that a constructor reads ``self.gamma = check_unit_interval(owner, "gamma", gamma)``. ``owner`` is the
algorithm's class name. :func:`check_finite_data` rejects NaN/inf observations and rewards where they enter the
replay or rollout buffer, naming the field, the environment index and the step.
"""

from __future__ import annotations

import math
from collections.abc import Collection
from typing import Any, TypeVar

import numpy as np
from stable_baselines3.common.type_aliases import Schedule

T = TypeVar("T")


def _fail(owner: str, name: str, domain: str, value: Any) -> ValueError:
    return ValueError(f"{owner}: {name} must be {domain}, got {value!r}")


def _real(owner: str, name: str, value: Any, domain: str) -> float:
    """
    :return: ``value`` as a finite float.
    :raises ValueError: If it is not a finite real number (``bool`` excluded).
    """
    if isinstance(value, bool) or not isinstance(value, (int, float, np.integer, np.floating)):
        raise _fail(owner, name, domain, value)
    value = float(value)
    if not math.isfinite(value):
        raise _fail(owner, name, domain, value)
    return value


def check_finite(owner: str, name: str, value: Any) -> float:
    """
    :param owner: The algorithm's name (the message's prefix).
    :param name: The argument's name.
    :param value: Its value.
    :return: ``value`` as a float.
    :raises ValueError: Unless ``value`` is a finite number.
    """
    return _real(owner, name, value, "a finite number")


def check_positive(owner: str, name: str, value: Any) -> float:
    """
    :param owner: The algorithm's name (the message's prefix).
    :param name: The argument's name.
    :param value: Its value.
    :return: ``value`` as a float.
    :raises ValueError: Unless ``value`` is a finite number ``> 0``.
    """
    domain = "a finite number > 0"
    if _real(owner, name, value, domain) <= 0.0:
        raise _fail(owner, name, domain, value)
    return float(value)


def check_non_negative(owner: str, name: str, value: Any) -> float:
    """
    :param owner: The algorithm's name.
    :param name: The argument's name.
    :param value: Its value.
    :return: ``value`` as a float.
    :raises ValueError: Unless ``value`` is a finite number ``>= 0``.
    """
    domain = "a finite number >= 0"
    if _real(owner, name, value, domain) < 0.0:
        raise _fail(owner, name, domain, value)
    return float(value)


def check_interval(
    owner: str, name: str, value: Any, low: float, high: float, *, open_low: bool = False, open_high: bool = False
) -> float:
    """
    :param owner: The algorithm's name.
    :param name: The argument's name.
    :param value: Its value.
    :param low: Lower bound.
    :param high: Upper bound.
    :param open_low: Whether ``low`` itself is excluded.
    :param open_high: Whether ``high`` itself is excluded.
    :return: ``value`` as a float.
    :raises ValueError: Unless ``value`` is in the interval, e.g. ``[0, 1)``.
    """
    domain = f"in {'(' if open_low else '['}{low:g}, {high:g}{')' if open_high else ']'}"
    number = _real(owner, name, value, domain)
    above = number > low if open_low else number >= low
    below = number < high if open_high else number <= high
    if not (above and below):
        raise _fail(owner, name, domain, value)
    return number


def check_unit_interval(owner: str, name: str, value: Any, *, open_high: bool = False) -> float:
    """
    A discount, a GAE lambda or a Polyak coefficient: in ``[0, 1]`` (``[0, 1)`` with ``open_high``).

    :param owner: The algorithm's name.
    :param name: The argument's name.
    :param value: Its value.
    :param open_high: Whether 1 is excluded.
    :return: ``value`` as a float.
    """
    return check_interval(owner, name, value, 0.0, 1.0, open_high=open_high)


def check_int(owner: str, name: str, value: Any, minimum: int = 1) -> int:
    """
    :param owner: The algorithm's name.
    :param name: The argument's name.
    :param value: Its value.
    :param minimum: Smallest allowed value.
    :return: ``value`` as an int.
    :raises ValueError: Unless ``value`` is an integer ``>= minimum`` (``bool`` and floats excluded).
    """
    if isinstance(value, bool) or not isinstance(value, (int, np.integer)) or value < minimum:
        raise _fail(owner, name, f"an integer >= {minimum}", value)
    return int(value)


def check_learning_rate(owner: str, name: str, value: Any) -> float | Schedule:
    """
    :param owner: The algorithm's name.
    :param name: The argument's name.
    :param value: A learning rate or a schedule of the remaining progress.
    :return: ``value`` (a float when it is a number).
    :raises ValueError: Unless ``value`` is callable or a finite number ``> 0``.
    """
    if callable(value):
        return value
    domain = "a finite number > 0 or a schedule (callable)"
    if _real(owner, name, value, domain) <= 0.0:
        raise _fail(owner, name, domain, value)
    return float(value)


def check_choice(owner: str, name: str, value: T, choices: Collection[T]) -> T:
    """
    :param owner: The algorithm's name.
    :param name: The argument's name.
    :param value: Its value.
    :param choices: The allowed values.
    :return: ``value``.
    :raises ValueError: Unless ``value`` is one of ``choices``.
    """
    if value not in choices:
        raise _fail(owner, name, f"one of {tuple(choices)}", value)
    return value


def check_train_freq(owner: str, value: Any) -> int | tuple[int, str]:
    """
    SB3's ``train_freq``: an integer ``>= 1`` (steps) or a pair ``(n >= 1, "step" | "episode")``.

    :param owner: The algorithm's name.
    :param value: Its value.
    :return: ``value``.
    """
    if isinstance(value, tuple):
        domain = 'an integer >= 1 or a pair (n >= 1, "step" | "episode")'
        if len(value) != 2 or getattr(value[1], "value", value[1]) not in ("step", "episode"):  # str or SB3's enum
            raise _fail(owner, "train_freq", domain, value)
        check_int(owner, "train_freq[0]", value[0])
        return value
    return check_int(owner, "train_freq", value)


def check_gradient_steps(owner: str, value: Any) -> int:
    """
    :param owner: The algorithm's name.
    :param value: ``gradient_steps``: an integer ``>= 1``, or ``-1`` (as many as environment steps).
    :return: ``value`` as an int.
    """
    if isinstance(value, bool) or not isinstance(value, (int, np.integer)) or (value < 1 and value != -1):
        raise _fail(owner, "gradient_steps", "an integer >= 1 or -1 (as many as environment steps)", value)
    return int(value)


#: Names of the per-step fields checked by :func:`check_finite_data`, as the message writes them.
DATA_FIELDS = {"observations": "observation", "next_observations": "next observation", "rewards": "reward"}


def check_finite_data(owner: str, when: str, **fields: Any) -> None:
    """
    Reject NaN/inf in one VecEnv step's data before it enters a buffer.

    :param owner: The algorithm's name.
    :param when: Where the data comes from, e.g. ``"at step 123"`` or ``"at reset"``.
    :param fields: ``observations`` / ``next_observations`` / ``rewards`` (see :data:`DATA_FIELDS`), arrays whose
        first axis is the environment index.
    :raises ValueError: ``"<owner>: non-finite <field> from env <i> <when>: <values>"`` for the first bad entry.
    """
    for key, values in fields.items():
        array = np.asarray(values)
        if np.issubdtype(array.dtype, np.number) and not np.isfinite(array).all():
            rows = np.isfinite(array.reshape(array.shape[0], -1)).all(axis=1) if array.ndim > 0 else np.array([False])
            env = int(np.flatnonzero(~rows)[0])
            shown = array[env] if array.ndim > 0 else array
            raise ValueError(f"{owner}: non-finite {DATA_FIELDS.get(key, key)} from env {env} {when}: {shown}")


#: Fields of the replay and rollout buffers searched by :func:`describe_non_finite_buffer`, as the message names them.
BUFFER_FIELDS = {**DATA_FIELDS, "costs": "cost"}


def describe_non_finite_buffer(buffer: Any, size: int) -> str | None:
    """
    Where a buffer holds NaN/inf data (a slow scan, for error messages).

    :param buffer: A replay or rollout buffer (fields of :data:`BUFFER_FIELDS` that it has are searched).
    :param size: Number of filled entries along the first axis.
    :return: e.g. ``"a non-finite next observation (next_observations[41, 0, 2] = nan)"``, or ``None``.
    """
    for attr, label in BUFFER_FIELDS.items():
        array = getattr(buffer, attr, None)
        if not isinstance(array, np.ndarray) or not np.issubdtype(array.dtype, np.number):
            continue
        bad = ~np.isfinite(array[:size])
        if bad.any():
            index = tuple(int(i) for i in np.argwhere(bad)[0])
            return f"a non-finite {label} ({attr}[{', '.join(map(str, index))}] = {array[index]})"
    return None
