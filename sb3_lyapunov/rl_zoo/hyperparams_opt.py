"""
Optuna samplers for ``python -m rl_zoo3.train --algo <lsac|ssac|lcpo|cpo> -optimize``.

Each sampler draws RL Zoo's SAC or TRPO optimisation hyperparameters plus its algorithm's own. What defines
the constraint (``cost_limit``, ``eta``, ``lambda_max``) and the network architectures are never sampled.
:data:`HYPERPARAMS_CONVERTER` turns the zoo-style names back into constructor arguments (``--trial-id``):
``one_minus_<name>`` -> ``<name> = 1 - value``, ``<name>_pow`` -> ``<name> = 2 ** value``, and ``train_freq``
also sets ``gradient_steps``.
"""

from __future__ import annotations

from collections.abc import Callable
from typing import Any

import optuna

_ONE_MINUS = {
    "one_minus_gamma": "gamma",
    "one_minus_gae_lambda": "gae_lambda",
    "one_minus_cost_gae_lambda": "cost_gae_lambda",
}
_POWERS_OF_TWO = ("batch_size_pow", "n_steps_pow")

Sampler = Callable[[optuna.Trial, int, int, dict], dict[str, Any]]


def convert_params(sampled_params: dict[str, Any]) -> dict[str, Any]:
    """
    Turn sampled values into constructor arguments.

    :param sampled_params: The trial's parameters, as the samplers below name them.
    :return: Keyword arguments of the algorithm's constructor.
    """
    hyperparams = dict(sampled_params)
    for key, target in _ONE_MINUS.items():
        if key in hyperparams:
            hyperparams[target] = 1.0 - hyperparams.pop(key)
    for key in _POWERS_OF_TWO:
        if key in hyperparams:
            hyperparams[key.removesuffix("_pow")] = 2 ** int(hyperparams.pop(key))
    if "train_freq" in hyperparams:
        # One gradient step per environment step, as RL Zoo's off-policy samplers (for n_envs=1).
        hyperparams["gradient_steps"] = hyperparams["train_freq"]
    return hyperparams


def _check_n_actions(n_actions: int, algo: str) -> None:
    if n_actions < 1:
        raise ValueError(f"{algo} tuning needs a continuous (Box) action space; RL Zoo reported n_actions={n_actions}")


def _sample_sac_core(trial: optuna.Trial) -> dict[str, Any]:
    return {
        "one_minus_gamma": trial.suggest_float("one_minus_gamma", 0.0001, 0.03, log=True),
        "learning_rate": trial.suggest_float("learning_rate", 1e-5, 2e-3, log=True),
        "actor_learning_rate": trial.suggest_float("actor_learning_rate", 1e-5, 2e-3, log=True),
        "batch_size_pow": trial.suggest_int("batch_size_pow", 6, 10),
        "tau": trial.suggest_float("tau", 0.001, 0.08, log=True),
        "train_freq": trial.suggest_int("train_freq", 1, 10),
        "lambda_learning_rate": trial.suggest_float("lambda_learning_rate", 1e-5, 1e-2, log=True),
    }


def _sample_trust_region_core(trial: optuna.Trial) -> dict[str, Any]:
    return {
        "n_steps_pow": trial.suggest_int("n_steps_pow", 11, 14),
        "batch_size_pow": trial.suggest_int("batch_size_pow", 6, 10),
        "one_minus_gamma": trial.suggest_float("one_minus_gamma", 0.0001, 0.03, log=True),
        "one_minus_gae_lambda": trial.suggest_float("one_minus_gae_lambda", 0.0001, 0.1, log=True),
        "learning_rate": trial.suggest_float("learning_rate", 1e-5, 2e-3, log=True),
        "n_critic_updates": trial.suggest_int("n_critic_updates", 5, 30),
        "cg_max_steps": trial.suggest_int("cg_max_steps", 5, 30),
        "target_kl": trial.suggest_float("target_kl", 0.001, 0.05, log=True),
    }


def sample_lsac_params(trial: optuna.Trial, n_actions: int, n_envs: int, additional_args: dict) -> dict[str, Any]:
    """
    Sampler for LSAC: SAC's optimisation hyperparameters plus the Lyapunov ones.

    :param trial: The Optuna trial.
    :param n_actions: Dimension of the action space (the target entropy is drawn in ``[-2, -0.25]·n_actions``).
    :param n_envs: Number of environments (unused).
    :param additional_args: RL Zoo's extra arguments (unused).
    :return: Constructor arguments of :class:`sb3_lyapunov.LSAC`.
    """
    _check_n_actions(n_actions, "LSAC")
    params = _sample_sac_core(trial)
    params.update(
        lyapunov_learning_rate=trial.suggest_float("lyapunov_learning_rate", 1e-5, 2e-3, log=True),
        lyapunov_candidate=trial.suggest_categorical("lyapunov_candidate", ["value", "cost"]),
        alpha3=trial.suggest_float("alpha3", 0.05, 2.0, log=True),
        target_entropy=trial.suggest_float("target_entropy", -2.0 * n_actions, -0.25 * n_actions),
    )
    return convert_params(params)


def sample_ssac_params(trial: optuna.Trial, n_actions: int, n_envs: int, additional_args: dict) -> dict[str, Any]:
    """
    Sampler for SSAC: SAC's optimisation hyperparameters plus the multiplier's and the safety discount.

    :param trial: The Optuna trial.
    :param n_actions: Dimension of the action space (the target entropy is drawn in ``[-2, -0.25]·n_actions``).
    :param n_envs: Number of environments (unused).
    :param additional_args: RL Zoo's extra arguments (unused).
    :return: Constructor arguments of :class:`sb3_lyapunov.SSAC`.
    """
    _check_n_actions(n_actions, "SSAC")
    params = _sample_sac_core(trial)
    params.update(
        cost_gamma=trial.suggest_float("cost_gamma", 0.3, 0.99),
        target_entropy=trial.suggest_float("target_entropy", -2.0 * n_actions, -0.25 * n_actions),
    )
    return convert_params(params)


def sample_lcpo_params(trial: optuna.Trial, n_actions: int, n_envs: int, additional_args: dict) -> dict[str, Any]:
    """
    Sampler for LCPO: the trust-region hyperparameters (as RL Zoo's TRPO sampler) plus those of LCPO's default
    constraint form, LCPO-T (``constraint_form="telescoped"``).

    :param trial: The Optuna trial.
    :param n_actions: Dimension of the action space (unused).
    :param n_envs: Number of environments (unused).
    :param additional_args: RL Zoo's extra arguments (unused).
    :return: Constructor arguments of :class:`sb3_lyapunov.LCPO`.
    """
    params = _sample_trust_region_core(trial)
    params.update(
        lyapunov_learning_rate=trial.suggest_float("lyapunov_learning_rate", 1e-5, 2e-3, log=True),
        alpha3=trial.suggest_float("alpha3", 0.05, 2.0, log=True),
        edge_budget=trial.suggest_float("edge_budget", 0.1, 10.0, log=True),
        absorbing_gamma=trial.suggest_categorical("absorbing_gamma", [0.0, 0.95, 0.99]),
        edge_gae_lambda=trial.suggest_float("edge_gae_lambda", 0.8, 1.0),
    )
    return convert_params(params)


def sample_cpo_params(trial: optuna.Trial, n_actions: int, n_envs: int, additional_args: dict) -> dict[str, Any]:
    """
    Sampler for CPO: the trust-region hyperparameters plus the cost critic's learning rate and the cost GAE λ.

    :param trial: The Optuna trial.
    :param n_actions: Dimension of the action space (unused).
    :param n_envs: Number of environments (unused).
    :param additional_args: RL Zoo's extra arguments (unused).
    :return: Constructor arguments of :class:`sb3_lyapunov.CPO`.
    """
    params = _sample_trust_region_core(trial)
    params["cost_value_learning_rate"] = trial.suggest_float("cost_value_learning_rate", 1e-5, 2e-3, log=True)
    params["one_minus_cost_gae_lambda"] = trial.suggest_float("one_minus_cost_gae_lambda", 0.0001, 0.1, log=True)
    return convert_params(params)


#: Added to ``rl_zoo3.hyperparams_opt.HYPERPARAMS_SAMPLER``.
HYPERPARAMS_SAMPLER: dict[str, Sampler] = {
    "lsac": sample_lsac_params,
    "ssac": sample_ssac_params,
    "lcpo": sample_lcpo_params,
    "cpo": sample_cpo_params,
}

#: Added to ``rl_zoo3.hyperparams_opt.HYPERPARAMS_CONVERTER``.
HYPERPARAMS_CONVERTER: dict[str, Callable[[dict[str, Any]], dict[str, Any]]] = dict.fromkeys(
    HYPERPARAMS_SAMPLER, convert_params
)

__all__ = [
    "HYPERPARAMS_CONVERTER",
    "HYPERPARAMS_SAMPLER",
    "convert_params",
    "sample_cpo_params",
    "sample_lcpo_params",
    "sample_lsac_params",
    "sample_ssac_params",
]
