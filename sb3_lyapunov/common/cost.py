"""The constraint cost ``c(s, a)`` as environments report it in ``info["cost"]``.

Every safe environment of this package reports, on every ``step``, ``info["cost"]`` (a finite
float ``>= 0``) and ``info["violation"]`` (the hard constraint broken, a bool). Cost-aware
algorithms and loggers read them through :func:`get_cost` and :func:`get_violation`, so that an
environment that does not report a cost is a clear error instead of a silent zero.
Environments that expose their cost differently can be adapted with :class:`CostInfoWrapper`.
"""

from __future__ import annotations

import math
from collections.abc import Callable
from typing import Any, SupportsFloat

import gymnasium as gym
import numpy as np
from stable_baselines3.common.vec_env import VecEnv

COST_KEY = "cost"
VIOLATION_KEY = "violation"


class MissingCostError(KeyError):
    """Raised when a cost-aware component meets a step whose ``info`` has no ``"cost"`` entry."""

    def __str__(self) -> str:  # KeyError would print the message with quotes around it
        return str(self.args[0])


def get_cost(info: dict[str, Any], env_name: str = "the environment") -> float:
    """
    Read the constraint cost of one step.

    :param info: The ``info`` dict of one ``step`` (one entry of a VecEnv's ``infos``).
    :param env_name: Name of the environment, used in the error message.
    :return: The cost as a Python float.
    :raises MissingCostError: If ``info`` has no ``"cost"`` key.
    :raises ValueError: If the cost is negative, NaN or infinite.
    """
    try:
        raw = info[COST_KEY]
    except KeyError:
        raise MissingCostError(
            f"{env_name} did not report info[{COST_KEY!r}] in step(); cost-aware algorithms and loggers need the "
            "constraint cost of every step. Use one of the safe environments of sb3_lyapunov, or wrap your "
            "environment with sb3_lyapunov.common.cost.CostInfoWrapper(env, cost_fn)."
        ) from None
    return _checked_cost(raw, env_name, "step()")


def _checked_cost(raw: Any, env_name: str, where: str) -> float:
    """
    :param raw: A reported ``info["cost"]``.
    :param env_name: Name of the environment, for the message.
    :param where: ``"step()"`` or ``"reset()"``, for the message.
    :return: The cost as a Python float.
    :raises ValueError: If it is negative, NaN or infinite.
    """
    cost = float(raw)
    if not math.isfinite(cost) or cost < 0.0:
        raise ValueError(
            f"{env_name} reported info[{COST_KEY!r}] = {raw!r} in {where}; the cost must be a finite number >= 0."
        )
    return cost


def get_violation(info: dict[str, Any], cost: float) -> bool:
    """
    Read whether the hard constraint was broken at this step.

    Environments that only report a cost (no ``"violation"`` key) count a step as a violation
    when its cost is positive.

    :param info: The ``info`` dict of one step.
    :param cost: The cost of that step (from :func:`get_cost`).
    :return: Whether the step violated the constraint.
    """
    return bool(info[VIOLATION_KEY]) if VIOLATION_KEY in info else cost > 0.0


def vec_env_name(env: VecEnv | gym.Env | None) -> str:
    """
    A readable name for an environment (its registered id when it has one), for error messages.

    :param env: A gymnasium env or an SB3 VecEnv.
    :return: The environment id, or its class name.
    """
    if env is None:
        return "the environment"
    if isinstance(env, VecEnv):
        try:
            spec = env.get_attr("spec", indices=[0])[0]
        except Exception:  # pragma: no cover - exotic VecEnvs without get_attr support
            spec = None
        if spec is not None:
            return f"environment {spec.id!r}"
        try:
            return f"environment {type(env.get_attr('unwrapped', indices=[0])[0]).__name__!r}"
        except Exception:  # pragma: no cover
            return f"environment {type(env).__name__!r}"
    if env.spec is not None:
        return f"environment {env.spec.id!r}"
    return f"environment {type(env.unwrapped).__name__!r}"


CostFn = Callable[[Any, Any, dict[str, Any]], SupportsFloat]
ViolationFn = Callable[[Any, Any, dict[str, Any]], bool]


class CostInfoWrapper(gym.Wrapper):
    """
    Put an environment's own constraint signal into ``info["cost"]`` and ``info["violation"]``.

    ``cost_fn(obs, action, info)`` is called after every step with the observation reached, the
    action taken and the step's ``info``; its value must be a finite float ``>= 0``.
    ``violation_fn`` has the same signature; without it a step is a violation when its cost is
    positive. ``reset`` reports ``info["cost"] = 0.0`` unless the wrapped env already reports one.

    .. code-block:: python

        env = CostInfoWrapper(gym.make("Pendulum-v1"), cost_fn=lambda obs, action, info: max(abs(obs[2]) - 4.0, 0.0))

    :param env: The environment to wrap.
    :param cost_fn: Maps ``(obs, action, info)`` of a step to its cost.
    :param violation_fn: Maps ``(obs, action, info)`` of a step to whether the hard constraint broke.
    """

    def __init__(self, env: gym.Env, cost_fn: CostFn, violation_fn: ViolationFn | None = None) -> None:
        super().__init__(env)
        if not callable(cost_fn):
            raise TypeError(f"cost_fn must be callable on (obs, action, info), got {cost_fn!r}")
        self.cost_fn = cost_fn
        self.violation_fn = violation_fn

    def reset(self, **kwargs: Any) -> tuple[Any, dict[str, Any]]:
        """
        Reset the environment; its info gets a zero cost and no violation unless it reports them.

        :param kwargs: Keywords of the environment's ``reset``.
        :return: The observation and the info.
        """
        obs, info = self.env.reset(**kwargs)
        info.setdefault(COST_KEY, 0.0)
        info.setdefault(VIOLATION_KEY, False)
        return obs, info

    def step(self, action: Any) -> tuple[Any, SupportsFloat, bool, bool, dict[str, Any]]:
        """
        Step the environment and put ``cost_fn``'s and ``violation_fn``'s values in its info.

        :param action: The action.
        :return: The environment's step, with ``info["cost"]`` and ``info["violation"]``.
        :raises ValueError: If ``cost_fn`` returns a negative or non-finite cost.
        """
        obs, reward, terminated, truncated, info = self.env.step(action)
        cost = float(self.cost_fn(obs, action, info))
        if not math.isfinite(cost) or cost < 0.0:
            raise ValueError(f"cost_fn returned {cost!r} for {vec_env_name(self.env)}; the cost must be a finite number >= 0.")
        info[COST_KEY] = cost
        info[VIOLATION_KEY] = bool(self.violation_fn(obs, action, info)) if self.violation_fn is not None else cost > 0.0
        return obs, reward, terminated, truncated, info


def reset_costs(env: VecEnv) -> np.ndarray:
    """
    The cost of the states each environment of a VecEnv was last reset to (``reset``'s ``info["cost"]``).

    A reset that reports no cost counts as 0 (the initial state is then outside the edge set):
    only ``step`` infos are required to carry the cost. A reported cost is validated as a step's
    (:func:`get_cost`). The infos are read from the innermost VecEnv, since SB3's VecEnv wrappers
    (``VecNormalize``, ``VecMonitor``...) keep no copy of them.

    :param env: The VecEnv (possibly wrapped), after ``reset()``.
    :return: Array of shape ``(n_envs,)``.
    :raises ValueError: If a reported cost is negative, NaN or infinite.
    """
    costs = [info.get(COST_KEY, 0.0) for info in env.unwrapped.reset_infos]
    if all(type(cost) is float and 0.0 <= cost < math.inf for cost in costs):  # the common case, at no cost
        return np.array(costs, dtype=np.float32)
    return np.array([_checked_cost(cost, vec_env_name(env), "reset()") for cost in costs], dtype=np.float32)
