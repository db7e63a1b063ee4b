"""
RL Zoo (``rl_zoo3``) integration: this package's algorithms, Optuna samplers and hyperparameter files.

RL Zoo has no plugin mechanism. Three functions patch its module-level tables in place, each on
the module it patches; the start-up hook ``sb3_lyapunov_zoo_hook`` calls them as soon as the zoo
imports those modules, and :func:`apply_patches` (used by ``python -m sb3_lyapunov.train`` /
``.enjoy``) calls them explicitly. All three are idempotent.

- :func:`patch_utils`: ``rl_zoo3.utils.ALGOS`` gets ``lsac``, ``lcpo``, ``ssac``, ``cpo``
  (importing :mod:`sb3_lyapunov` also registers the safe environments with gymnasium, so
  ``--env CartPoleSafe-v0`` needs no ``--gym-packages``); ``enjoy`` prints the episode cost.
- :func:`patch_hyperparams_opt`: Optuna samplers and converters for those algorithms
  (:mod:`sb3_lyapunov.rl_zoo.hyperparams_opt`).
- :func:`patch_exp_manager`: when no ``-conf`` is given, ``ExperimentManager`` reads this
  package's ``zoo_hyperparams/<algo>.yml`` (see :func:`default_config`); its evaluations record the
  episode cost and violations, and ``-optimize`` takes a cost limit (:mod:`sb3_lyapunov.rl_zoo.callbacks`).
"""

from __future__ import annotations

import functools
import importlib
import inspect
import os
import pathlib
import sys
from importlib.resources import files
from types import ModuleType
from typing import Any

import yaml

if sys.version_info >= (3, 11):
    from importlib.resources.abc import Traversable
else:  # pragma: no cover
    from importlib.abc import Traversable

#: ``--algo`` name -> class name exported by :mod:`sb3_lyapunov`.
ZOO_ALGOS: dict[str, str] = {"lsac": "LSAC", "lcpo": "LCPO", "ssac": "SSAC", "cpo": "CPO"}

#: The package holding the hyperparameter files (the top-level ``zoo_hyperparams/`` folder of the repository).
HYPERPARAMS_PACKAGE = "sb3_lyapunov.zoo_hyperparams"

_PATCHED_MARK = "_sb3_lyapunov_default_config"

#: Keys of a hyperparameter entry that RL Zoo consumes itself (the others go to the algorithm's constructor).
ZOO_ONLY_KEYS = frozenset(
    {"n_timesteps", "policy", "env_wrapper", "vec_env_wrapper", "monitor_kwargs", "callback", "n_envs", "normalize",
     "normalize_kwargs", "env_kwargs", "frame_stack"}
)  # fmt: skip


def hyperparams_file(algo: str) -> Traversable:
    """
    This package's RL Zoo hyperparameter file of an algorithm (it may not exist, e.g. for ``ppo``).

    :param algo: The ``--algo`` name, e.g. ``"lsac"`` or ``"sac"``.
    :return: The resource ``zoo_hyperparams/<algo>.yml``.
    """
    return files(HYPERPARAMS_PACKAGE) / f"{algo}.yml"


def default_config(algo: str, env_id: str) -> str | None:
    """
    The hyperparameter file RL Zoo should read when the user gives no ``-conf``.

    For this package's algorithms, always this package's file. For the zoo's own algorithms, this
    package's file only when it has an entry for ``env_id`` (``sac`` on the safe environments, for the
    baseline comparison); otherwise None, and the zoo keeps its own file.

    :param algo: The ``--algo`` name.
    :param env_id: The ``--env`` id.
    :return: A file-system path, or None.
    :raises FileNotFoundError: If the file of one of this package's algorithms is missing from the installation.
    """
    resource = hyperparams_file(algo)
    if algo not in ZOO_ALGOS:
        if not resource.is_file():
            return None
        entries = yaml.safe_load(resource.read_text(encoding="utf-8")) or {}
        if env_id not in entries:
            return None
    elif not resource.is_file():
        raise FileNotFoundError(f"sb3-lyapunov's hyperparameter file {algo}.yml is missing from {HYPERPARAMS_PACKAGE}")
    if not isinstance(resource, pathlib.Path):
        raise RuntimeError(
            f"sb3-lyapunov is installed in a way that does not put {algo}.yml on the file system ({resource!r}); "
            "RL Zoo opens hyperparameter files by path: pass `-conf <file>`."
        )
    return os.fspath(resource)


def hyperparams_entry(algo: str, env_id: str) -> dict[str, Any]:
    """
    The entry of ``env_id`` in this package's hyperparameter file of ``algo``, as the file writes it.

    :param algo: The ``--algo`` name, e.g. ``"lsac"``.
    :param env_id: The environment id, e.g. ``"CartPoleSafe-v0"``.
    :return: The entry (zoo keys such as ``n_timesteps`` included).
    :raises KeyError: If the file or the entry does not exist.
    """
    resource = hyperparams_file(algo)
    if not resource.is_file():
        raise KeyError(f"sb3-lyapunov has no hyperparameter file {algo}.yml")
    entries = yaml.safe_load(resource.read_text(encoding="utf-8")) or {}
    if env_id not in entries:
        raise KeyError(f"{algo}.yml has no entry for {env_id!r}; it has {sorted(entries)}")
    return dict(entries[env_id])


def constructor_arguments(algo: str, env_id: str) -> dict[str, Any]:
    """
    The constructor arguments of an entry of this package's hyperparameter files, for use outside the zoo.

    ``policy`` is included; the keys the zoo consumes itself (:data:`ZOO_ONLY_KEYS` but ``policy``) are not.

    :param algo: The ``--algo`` name.
    :param env_id: The environment id.
    :return: Keyword arguments of the algorithm's constructor (``policy`` included).
    :raises ValueError: If the entry holds a value the zoo would evaluate as Python (a string ``policy_kwargs``...).
    """
    entry = hyperparams_entry(algo, env_id)
    kwargs = {key: value for key, value in entry.items() if key not in ZOO_ONLY_KEYS or key == "policy"}
    for key in ("policy_kwargs", "replay_buffer_class", "replay_buffer_kwargs"):
        if isinstance(kwargs.get(key), str):
            raise ValueError(f"{algo}.yml's {env_id} entry gives {key} as Python code ({kwargs[key]!r}); pass it yourself")
    return kwargs


def algorithm_class(algo: str) -> type:
    """
    The class of one of this package's algorithms.

    :param algo: One of :data:`ZOO_ALGOS`.
    :return: The algorithm class.
    :raises KeyError: If ``algo`` is not one of this package's algorithms.
    """
    if algo not in ZOO_ALGOS:
        raise KeyError(f"{algo!r} is not an sb3-lyapunov algorithm; choose one of {sorted(ZOO_ALGOS)}")
    module = importlib.import_module("sb3_lyapunov")
    return getattr(module, ZOO_ALGOS[algo])


def patch_utils(module: ModuleType) -> None:
    """
    Add this package's algorithms to ``rl_zoo3.utils.ALGOS`` and report the cost in ``enjoy`` (in place).

    ``create_test_env`` (the environment of ``python -m rl_zoo3.enjoy``) is wrapped so that its VecEnv
    is a :class:`~sb3_lyapunov.rl_zoo.wrappers.VecEpisodeCostReport`: ``enjoy`` then also prints the
    episode cost and violations (on environments that report ``info["cost"]``).

    :param module: The module ``rl_zoo3.utils``.
    :raises ImportError: Naming every algorithm that could not be imported (the others are registered).
    """
    original = module.create_test_env
    if not getattr(original, _PATCHED_MARK, False):
        from sb3_lyapunov.rl_zoo.wrappers import VecEpisodeCostReport

        @functools.wraps(original)
        def create_test_env(*args: Any, **kwargs: Any) -> Any:
            return VecEpisodeCostReport(original(*args, **kwargs))

        setattr(create_test_env, _PATCHED_MARK, True)
        module.create_test_env = create_test_env  # type: ignore[attr-defined]
        package = sys.modules.get("rl_zoo3")
        if package is not None and getattr(package, "create_test_env", None) is original:
            # rl_zoo3 imported its utils before this patch (apply_patches): rl_zoo3.enjoy imports it from the package.
            package.create_test_env = create_test_env  # type: ignore[attr-defined]
    errors = []
    for algo in ZOO_ALGOS:
        try:
            module.ALGOS[algo] = algorithm_class(algo)
        except (ImportError, AttributeError) as exc:
            errors.append(f"{algo}: {type(exc).__name__}: {exc}")
    if errors:
        raise ImportError("could not import " + "; ".join(errors))


def patch_hyperparams_opt(module: ModuleType) -> None:
    """
    Add this package's Optuna samplers and converters to ``rl_zoo3.hyperparams_opt`` (in place).

    :param module: The module ``rl_zoo3.hyperparams_opt``.
    """
    from sb3_lyapunov.rl_zoo.hyperparams_opt import HYPERPARAMS_CONVERTER, HYPERPARAMS_SAMPLER

    module.HYPERPARAMS_SAMPLER.update(HYPERPARAMS_SAMPLER)
    module.HYPERPARAMS_CONVERTER.update(HYPERPARAMS_CONVERTER)


def patch_exp_manager(module: ModuleType) -> None:
    """
    Patch ``rl_zoo3.exp_manager`` (in place) for this package's files and for the safety cost.

    - ``ExperimentManager`` defaults to this package's hyperparameter files (:func:`default_config`);
      an explicit ``config`` (``-conf``) is always used as given.
    - The zoo's ``lin_<value>`` schedule strings, which it reads for ``learning_rate`` only, also work for this
      package's other rates (``actor_learning_rate``, ``lyapunov_learning_rate``, ``lambda_learning_rate``,
      ``ent_coef_learning_rate``, ...: every key ending in ``_learning_rate``).
    - Its evaluation callbacks become :class:`~sb3_lyapunov.rl_zoo.callbacks.ZooEvalCallback` (``--eval-freq``)
      and :class:`~sb3_lyapunov.rl_zoo.callbacks.ZooTrialEvalCallback` (``-optimize``): the episode cost and
      violations in ``evaluations.npz`` and the logs, on environments that report ``info["cost"]``.
    - The hyperparameter :data:`~sb3_lyapunov.rl_zoo.callbacks.COST_LIMIT_KEY` is taken out of the model's
      arguments and, with ``-optimize``, prunes the trials over that mean episode cost
      (:func:`~sb3_lyapunov.rl_zoo.callbacks.cost_aware_objective_value`).

    :param module: The module ``rl_zoo3.exp_manager``.
    """
    from sb3_lyapunov.rl_zoo import callbacks

    module.EvalCallback = callbacks.ZooEvalCallback  # type: ignore[attr-defined]
    module.TrialEvalCallback = callbacks.ZooTrialEvalCallback  # type: ignore[attr-defined]
    manager_cls = module.ExperimentManager
    original_schedules = manager_cls._preprocess_schedules
    if not getattr(original_schedules, _PATCHED_MARK, False):

        def _preprocess_schedules(hyperparams: dict[str, Any]) -> dict[str, Any]:
            hyperparams = original_schedules(hyperparams)
            for key, value in hyperparams.items():
                if key.endswith("_learning_rate") and isinstance(value, str):
                    kind, _, initial = value.partition("_")
                    if kind != "lin":
                        raise ValueError(f"{key}: only 'lin_<value>' schedules are supported, got {value!r}")
                    hyperparams[key] = module.SimpleLinearSchedule(float(initial))
            return hyperparams

        setattr(_preprocess_schedules, _PATCHED_MARK, True)
        manager_cls._preprocess_schedules = staticmethod(_preprocess_schedules)
    if getattr(manager_cls.__init__, _PATCHED_MARK, False):
        return
    original_init = manager_cls.__init__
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
            config = default_config(self.algo, self.env_name.gym_id)
            if config is not None:
                self.config = config

    @functools.wraps(original_preprocess)
    def _preprocess_hyperparams(self: Any, hyperparams: dict[str, Any]) -> Any:
        hyperparams = dict(hyperparams)
        self.optimize_cost_limit = callbacks.check_cost_limit(hyperparams.pop(callbacks.COST_LIMIT_KEY, None))
        return original_preprocess(self, hyperparams)

    @functools.wraps(original_objective)
    def objective(self: Any, trial: Any) -> float:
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
            raise SystemExit(
                f"no trial completed within {callbacks.COST_LIMIT_KEY}={self.optimize_cost_limit:g}: every trial was over "
                f"the limit or pruned (the trials' user attributes {callbacks.COST_ATTR!r} hold their costs). "
                "Raise the budget (-n), the limit, or the number of trials."
            ) from exc

    setattr(__init__, _PATCHED_MARK, True)
    manager_cls.__init__ = __init__
    manager_cls._preprocess_hyperparams = _preprocess_hyperparams
    manager_cls.objective = objective
    manager_cls.hyperparameters_optimization = hyperparameters_optimization


def apply_patches() -> None:
    """
    Import ``rl_zoo3``'s utils, hyperparams_opt and exp_manager and patch them (idempotent).

    The explicit equivalent of the start-up hook, for environments where it does not run.
    """
    patch_utils(importlib.import_module("rl_zoo3.utils"))
    patch_hyperparams_opt(importlib.import_module("rl_zoo3.hyperparams_opt"))
    patch_exp_manager(importlib.import_module("rl_zoo3.exp_manager"))


__all__ = [
    "HYPERPARAMS_PACKAGE",
    "ZOO_ALGOS",
    "ZOO_ONLY_KEYS",
    "algorithm_class",
    "apply_patches",
    "constructor_arguments",
    "default_config",
    "hyperparams_entry",
    "hyperparams_file",
    "patch_exp_manager",
    "patch_hyperparams_opt",
    "patch_utils",
]
