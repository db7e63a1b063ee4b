"""
Cost-aware stand-ins for RL Zoo's evaluation callbacks, and the cost limit of ``-optimize``.

:func:`sb3_lyapunov.rl_zoo.apply_patches` makes ``rl_zoo3.exp_manager`` build :class:`ZooEvalCallback`
(``--eval-freq``) and :class:`ZooTrialEvalCallback` (``-optimize``) for every algorithm, the zoo's included.
With the hyperparameter :data:`COST_LIMIT_KEY` set (``-params optimize_cost_limit:0.5``), a trial whose last
evaluation's mean episode cost exceeds it is pruned (:func:`cost_aware_objective_value`).
"""

from __future__ import annotations

import math
from typing import Any

import optuna
from rl_zoo3.callbacks import TrialEvalCallback
from stable_baselines3.common.callbacks import EvalCallback

from sb3_lyapunov.common.cost import MissingCostError
from sb3_lyapunov.evaluation.callbacks import SafetyEvalCallback

#: Hyperparameter (``-params`` / ``-conf`` key) holding the cost limit of ``-optimize``; never passed to the model.
COST_LIMIT_KEY = "optimize_cost_limit"
#: Trial user attributes written by :class:`ZooTrialEvalCallback` and :func:`cost_aware_objective_value`.
COST_ATTR = "eval_mean_cost"
VIOLATIONS_ATTR = "eval_mean_violations"
LIMIT_ATTR = "optimize_cost_limit"
OVER_LIMIT_ATTR = "over_cost_limit"


class ZooEvalCallback(SafetyEvalCallback):
    """
    RL Zoo's evaluation callback with the safety cost where the environment reports one.

    At the first evaluation it finds out whether the evaluation environment reports ``info["cost"]``: if so,
    every evaluation is :class:`~sb3_lyapunov.evaluation.callbacks.SafetyEvalCallback`'s (``costs`` and
    ``violations`` in ``evaluations.npz``, ``eval/mean_ep_cost``, ``best_safe_model.zip``); if not, SB3's
    ``EvalCallback``'s, unchanged.

    :param eval_env: The evaluation environment.
    :param kwargs: Further arguments of :class:`~sb3_lyapunov.evaluation.callbacks.SafetyEvalCallback`.
    """

    def __init__(self, eval_env: Any, **kwargs: Any) -> None:
        super().__init__(eval_env, **kwargs)
        #: Whether the evaluation environment reports ``info["cost"]`` (None before the first evaluation).
        self.reports_cost: bool | None = None

    def _on_step(self) -> bool:
        if self.reports_cost is False:
            return EvalCallback._on_step(self)
        if self.reports_cost is None and self.eval_freq > 0 and self.n_calls % self.eval_freq == 0:
            try:
                continue_training = super()._on_step()
            except MissingCostError:
                self.reports_cost = False
                return EvalCallback._on_step(self)
            self.reports_cost = True
            return continue_training
        return super()._on_step()


class ZooTrialEvalCallback(TrialEvalCallback, ZooEvalCallback):  # type: ignore[misc]
    """
    RL Zoo's ``TrialEvalCallback`` on :class:`ZooEvalCallback`: reports the mean return to Optuna
    (and prunes) as the zoo does, and keeps the last evaluation's mean episode cost and violations in
    the trial's user attributes :data:`COST_ATTR` and :data:`VIOLATIONS_ATTR`.

    :param eval_env: The evaluation environment.
    :param trial: The Optuna trial.
    :param kwargs: Further arguments of RL Zoo's ``TrialEvalCallback``.
    """

    def _on_step(self) -> bool:
        n_evaluations = self.eval_idx
        continue_training = super()._on_step()
        if self.eval_idx > n_evaluations and self.reports_cost:
            self.trial.set_user_attr(COST_ATTR, self.last_mean_cost)
            self.trial.set_user_attr(VIOLATIONS_ATTR, self.last_mean_violations)
        return continue_training


def check_cost_limit(value: Any) -> float | None:
    """
    Validate the cost limit of ``-optimize``.

    :param value: The value of :data:`COST_LIMIT_KEY` (``None``: no limit).
    :return: The limit as a float, or None.
    :raises ValueError: If it is not a finite number >= 0.
    """
    if value is None:
        return None
    try:
        limit = float(value)
    except (TypeError, ValueError):
        limit = math.nan
    if isinstance(value, bool) or not math.isfinite(limit) or limit < 0.0:
        raise ValueError(f"{COST_LIMIT_KEY} must be a finite number >= 0 (mean episode cost), got {value!r}")
    return limit


def cost_aware_objective_value(trial: optuna.Trial, value: float, cost_limit: float | None) -> float:
    """
    The objective value of a finished trial under the cost limit of ``-optimize``.

    :param trial: The trial (its user attribute :data:`COST_ATTR` holds the last evaluation's mean episode cost).
    :param value: The zoo's objective value (the last evaluation's mean return).
    :param cost_limit: The limit; ``None``: the zoo's ranking by return alone, ``value`` unchanged.
    :return: ``value`` when the trial is within the limit.
    :raises optuna.TrialPruned: When the trial's mean episode cost exceeds the limit.
    :raises ValueError: When a limit is set but no evaluation recorded a cost.
    """
    if cost_limit is None:
        return value
    trial.set_user_attr(LIMIT_ATTR, cost_limit)
    cost = trial.user_attrs.get(COST_ATTR)
    if cost is None:
        raise ValueError(
            f"{COST_LIMIT_KEY}={cost_limit:g} but trial {trial.number} recorded no evaluation cost: the environment must "
            "report info['cost'], and the trial needs at least one evaluation (--n-evaluations)"
        )
    over = cost > cost_limit
    trial.set_user_attr(OVER_LIMIT_ATTR, over)
    if over:
        raise optuna.TrialPruned(
            f"trial {trial.number}: mean episode cost {cost:.3f} > {COST_LIMIT_KEY}={cost_limit:g} (mean return {value:.2f})"
        )
    return value


__all__ = [
    "COST_ATTR",
    "COST_LIMIT_KEY",
    "LIMIT_ATTR",
    "OVER_LIMIT_ATTR",
    "VIOLATIONS_ATTR",
    "ZooEvalCallback",
    "ZooTrialEvalCallback",
    "check_cost_limit",
    "cost_aware_objective_value",
]
