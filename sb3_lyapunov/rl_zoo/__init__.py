"""
RL Zoo (``rl_zoo3``) integration: this package's algorithms, Optuna samplers and hyperparameter files.

RL Zoo has no plugin mechanism: :func:`apply_patches` edits its module-level tables in place. The start-up
hook ``sb3_lyapunov_zoo_hook`` calls it when ``rl_zoo3`` is imported; ``python -m sb3_lyapunov.train`` and
``.enjoy`` call it explicitly. See docs/rl_zoo.md.
"""

from __future__ import annotations

import functools
import importlib
import inspect
from importlib.resources import files
from pathlib import Path
from typing import Any

import yaml

#: ``--algo`` name -> class name exported by :mod:`sb3_lyapunov`.
ZOO_ALGOS: dict[str, str] = {"lsac": "LSAC", "lcpo": "LCPO", "ssac": "SSAC", "cpo": "CPO"}

#: The package holding the hyperparameter files (the top-level ``zoo_hyperparams/`` folder of the repository).
HYPERPARAMS_PACKAGE = "sb3_lyapunov.zoo_hyperparams"

#: Keys of a hyperparameter entry that RL Zoo consumes itself (the others go to the algorithm's constructor).
ZOO_ONLY_KEYS = frozenset(
    {"n_timesteps", "policy", "env_wrapper", "vec_env_wrapper", "monitor_kwargs", "callback", "n_envs", "normalize",
     "normalize_kwargs", "env_kwargs", "frame_stack"}
)  # fmt: skip

_PATCHED_MARK = "_sb3_lyapunov_patched"


def hyperparams_file(algo: str) -> Path:
    """
    This package's RL Zoo hyperparameter file of an algorithm (it may not exist, e.g. for ``ppo``).

    :param algo: The ``--algo`` name, e.g. ``"lsac"`` or ``"sac"``.
    :return: The path of ``zoo_hyperparams/<algo>.yml``.
    :raises RuntimeError: If the package is installed where its files have no path (RL Zoo opens files by path).
    """
    folder = files(HYPERPARAMS_PACKAGE)
    if not isinstance(folder, Path):
        raise RuntimeError(f"{HYPERPARAMS_PACKAGE} is not on the file system ({folder!r}): pass RL Zoo `-conf <file>`")
    return folder / f"{algo}.yml"


def _entries(algo: str) -> dict[str, Any]:
    path = hyperparams_file(algo)
    return (yaml.safe_load(path.read_text(encoding="utf-8")) or {}) if path.is_file() else {}


def default_config(algo: str, env_id: str) -> str | None:
    """
    The hyperparameter file RL Zoo should read when the user gives no ``-conf``.

    This package's algorithms always read this package's file. The zoo's own algorithms read it only where it
    has an entry for ``env_id`` (``sac`` on the safe environments); otherwise None: the zoo's own file.

    :param algo: The ``--algo`` name.
    :param env_id: The ``--env`` id.
    :return: A file-system path, or None.
    :raises FileNotFoundError: If the file of one of this package's algorithms is missing from the installation.
    """
    path = hyperparams_file(algo)
    if algo in ZOO_ALGOS and not path.is_file():
        raise FileNotFoundError(f"sb3-lyapunov's hyperparameter file {path} is missing")
    return str(path) if algo in ZOO_ALGOS or env_id in _entries(algo) else None


def constructor_arguments(algo: str, env_id: str) -> dict[str, Any]:
    """
    An entry of this package's hyperparameter files as constructor arguments, for use outside the zoo.

    :param algo: The ``--algo`` name, e.g. ``"lsac"``.
    :param env_id: The environment id, e.g. ``"CartPoleSafe-v0"``.
    :return: Keyword arguments of the algorithm's constructor, ``policy`` included, without the zoo's own keys.
    :raises KeyError: If the file or the entry does not exist.
    :raises ValueError: If the entry holds a value the zoo would evaluate as Python (a string ``policy_kwargs``...).
    """
    entries = _entries(algo)
    if env_id not in entries:
        raise KeyError(f"sb3-lyapunov's {algo}.yml has no entry for {env_id!r}; it has {sorted(entries)}")
    kwargs = {key: value for key, value in entries[env_id].items() if key not in ZOO_ONLY_KEYS or key == "policy"}
    for key in ("policy_kwargs", "replay_buffer_class", "replay_buffer_kwargs"):
        if isinstance(kwargs.get(key), str):
            raise ValueError(f"{algo}.yml's {env_id} entry gives {key} as Python code ({kwargs[key]!r}); pass it yourself")
    return kwargs


def apply_patches() -> None:
    """
    Register this package with RL Zoo, in place (idempotent).

    - ``rl_zoo3.utils.ALGOS`` gets ``lsac``, ``lcpo``, ``ssac``, ``cpo`` (importing :mod:`sb3_lyapunov` also
      registers the safe environments, so ``--env CartPoleSafe-v0`` needs no ``--gym-packages``).
    - ``rl_zoo3.hyperparams_opt`` gets their Optuna samplers (:mod:`sb3_lyapunov.rl_zoo.hyperparams_opt`).
    - ``create_test_env`` (``rl_zoo3.enjoy``) reports the episode cost
      (:class:`~sb3_lyapunov.rl_zoo.wrappers.VecEpisodeCostReport`).
    - ``rl_zoo3.exp_manager`` builds :class:`~sb3_lyapunov.rl_zoo.callbacks.ZooEvalCallback` and
      :class:`~sb3_lyapunov.rl_zoo.callbacks.ZooTrialEvalCallback` (the episode cost in its evaluations), and
      its ``ExperimentManager`` is patched by :func:`_patch_experiment_manager`.
    """
    zoo: Any = importlib.import_module("rl_zoo3")
    utils: Any = importlib.import_module("rl_zoo3.utils")
    hyperparams_opt: Any = importlib.import_module("rl_zoo3.hyperparams_opt")
    exp_manager: Any = importlib.import_module("rl_zoo3.exp_manager")
    if getattr(zoo, _PATCHED_MARK, False):  # also when importing rl_zoo3 above ran the start-up hook
        return
    from sb3_lyapunov.rl_zoo.hyperparams_opt import HYPERPARAMS_CONVERTER, HYPERPARAMS_SAMPLER
    from sb3_lyapunov.rl_zoo.wrappers import VecEpisodeCostReport

    package = importlib.import_module("sb3_lyapunov")
    utils.ALGOS.update({algo: getattr(package, name) for algo, name in ZOO_ALGOS.items()})
    hyperparams_opt.HYPERPARAMS_SAMPLER.update(HYPERPARAMS_SAMPLER)
    hyperparams_opt.HYPERPARAMS_CONVERTER.update(HYPERPARAMS_CONVERTER)
    create_test_env = utils.create_test_env

    @functools.wraps(create_test_env)
    def create_test_env_with_cost(*args: Any, **kwargs: Any) -> Any:
        return VecEpisodeCostReport(create_test_env(*args, **kwargs))

    # rl_zoo3.enjoy imports it from the package, which imported it from utils.
    utils.create_test_env = zoo.create_test_env = create_test_env_with_cost
    exp_manager.EvalCallback = _zoo_eval_callback
    exp_manager.TrialEvalCallback = _zoo_trial_eval_callback
    _patch_experiment_manager(exp_manager.ExperimentManager, exp_manager.SimpleLinearSchedule)
    setattr(zoo, _PATCHED_MARK, True)


# sb3_lyapunov.rl_zoo.callbacks imports rl_zoo3, whose import runs apply_patches (the start-up hook): it is imported
# late, when the zoo calls one of these.
def _zoo_eval_callback(*args: Any, **kwargs: Any) -> Any:
    from sb3_lyapunov.rl_zoo.callbacks import ZooEvalCallback

    return ZooEvalCallback(*args, **kwargs)


def _zoo_trial_eval_callback(*args: Any, **kwargs: Any) -> Any:
    from sb3_lyapunov.rl_zoo.callbacks import ZooTrialEvalCallback

    return ZooTrialEvalCallback(*args, **kwargs)


def _patch_experiment_manager(manager_cls: Any, linear_schedule: Any) -> None:
    """
    Patch RL Zoo's ``ExperimentManager`` for this package's files and for the safety cost.

    - Without ``config`` (``-conf``) it reads :func:`default_config`; a given ``config`` is used as given.
    - The zoo's ``lin_<value>`` schedules, which it reads for ``learning_rate`` only, also work for every key
      ending in ``_learning_rate`` (``actor_learning_rate``, ``lambda_learning_rate``, ...).
    - The hyperparameter :data:`~sb3_lyapunov.rl_zoo.callbacks.COST_LIMIT_KEY` is taken out of the model's
      arguments and, with ``-optimize``, prunes the trials over that mean episode cost
      (:func:`~sb3_lyapunov.rl_zoo.callbacks.cost_aware_objective_value`).

    :param manager_cls: ``rl_zoo3.exp_manager.ExperimentManager``.
    :param linear_schedule: ``rl_zoo3.utils.SimpleLinearSchedule``.
    """
    original_init = manager_cls.__init__
    original_schedules = manager_cls._preprocess_schedules
    original_preprocess = manager_cls._preprocess_hyperparams
    original_objective = manager_cls.objective
    original_optimization = manager_cls.hyperparameters_optimization
    signature = inspect.signature(original_init)

    @functools.wraps(original_init)
    def __init__(self: Any, *args: Any, **kwargs: Any) -> None:
        original_init(self, *args, **kwargs)
        self.optimize_cost_limit = None
        self.n_trials_within_cost_limit = 0
        if not signature.bind(self, *args, **kwargs).arguments.get("config"):
            self.config = default_config(self.algo, self.env_name.gym_id) or self.config

    def _preprocess_schedules(hyperparams: dict[str, Any]) -> dict[str, Any]:
        hyperparams = original_schedules(hyperparams)
        for key, value in hyperparams.items():
            if key.endswith("_learning_rate") and isinstance(value, str):
                kind, _, initial = value.partition("_")
                if kind != "lin":
                    raise ValueError(f"{key}: only 'lin_<value>' schedules are supported, got {value!r}")
                hyperparams[key] = linear_schedule(float(initial))
        return hyperparams

    @functools.wraps(original_preprocess)
    def _preprocess_hyperparams(self: Any, hyperparams: dict[str, Any]) -> Any:
        from sb3_lyapunov.rl_zoo import callbacks

        hyperparams = dict(hyperparams)  # the caller's dict is saved to config.yml as given
        self.optimize_cost_limit = callbacks.check_cost_limit(hyperparams.pop(callbacks.COST_LIMIT_KEY, None))
        return original_preprocess(self, hyperparams)

    @functools.wraps(original_objective)
    def objective(self: Any, trial: Any) -> float:
        from sb3_lyapunov.rl_zoo import callbacks

        value = callbacks.cost_aware_objective_value(trial, original_objective(self, trial), self.optimize_cost_limit)
        self.n_trials_within_cost_limit += 1
        return value

    @functools.wraps(original_optimization)
    def hyperparameters_optimization(self: Any) -> None:
        try:
            original_optimization(self)
        except ValueError as exc:  # study.best_trial of a study without a completed trial
            if self.optimize_cost_limit is None or self.n_trials_within_cost_limit > 0:
                raise
            from sb3_lyapunov.rl_zoo.callbacks import COST_ATTR, COST_LIMIT_KEY

            raise SystemExit(
                f"no trial completed within {COST_LIMIT_KEY}={self.optimize_cost_limit:g}: every trial was over "
                f"the limit or pruned (the trials' user attributes {COST_ATTR!r} hold their costs). "
                "Raise the budget (-n), the limit, or the number of trials."
            ) from exc

    manager_cls.__init__ = __init__
    manager_cls._preprocess_schedules = staticmethod(_preprocess_schedules)
    manager_cls._preprocess_hyperparams = _preprocess_hyperparams
    manager_cls.objective = objective
    manager_cls.hyperparameters_optimization = hyperparameters_optimization


__all__ = [
    "HYPERPARAMS_PACKAGE",
    "ZOO_ALGOS",
    "ZOO_ONLY_KEYS",
    "apply_patches",
    "constructor_arguments",
    "default_config",
    "hyperparams_file",
]
