"""
Start-up hook that makes RL Zoo (``rl_zoo3``) know the algorithms of sb3-lyapunov.

RL Zoo has no plugin mechanism: ``python -m rl_zoo3.train`` builds its ``--algo`` choices from
``rl_zoo3.utils.ALGOS``, its Optuna samplers from ``rl_zoo3.hyperparams_opt`` and its default
hyperparameter file from the location of ``rl_zoo3.exp_manager``. The distribution installs
``sb3_lyapunov_zoo_hook.pth`` (and, for Python 3.15+ (PEP 829), ``sb3_lyapunov_zoo_hook.start``)
into site-packages, which calls :func:`install` at interpreter start-up. :func:`install` only puts
a small import finder in front of ``sys.meta_path`` (standard library only, no torch import at
start-up); when one of those three ``rl_zoo3`` modules has been imported, the finder calls the
matching function of :mod:`sb3_lyapunov.rl_zoo`, which adds this package's algorithms, samplers
and default hyperparameter files.

Set the environment variable ``SB3_LYAPUNOV_DISABLE_ZOO_HOOK`` to a non-empty value other than
``0`` to switch the hook off (``python -m sb3_lyapunov.train`` then still registers everything
explicitly).
"""

from __future__ import annotations

import os
import sys
import warnings
from collections.abc import Sequence
from importlib.machinery import ModuleSpec
from types import ModuleType
from typing import Any

#: Environment variable that switches the hook off.
DISABLE_ENV_VAR = "SB3_LYAPUNOV_DISABLE_ZOO_HOOK"

#: The ``rl_zoo3`` modules to patch, each with the function of ``sb3_lyapunov.rl_zoo`` to call on it.
TARGETS: dict[str, str] = {
    "rl_zoo3.utils": "patch_utils",
    "rl_zoo3.hyperparams_opt": "patch_hyperparams_opt",
    "rl_zoo3.exp_manager": "patch_exp_manager",
}


def is_disabled() -> bool:
    """
    Whether the user switched the hook off with :data:`DISABLE_ENV_VAR`.

    :return: True when the variable is set to a non-empty value other than ``"0"``.
    """
    return os.environ.get(DISABLE_ENV_VAR, "").strip() not in ("", "0")


def _apply(module: ModuleType) -> None:
    """
    Run the patch of ``sb3_lyapunov.rl_zoo`` that belongs to ``module``.

    A failure must not break ``import rl_zoo3`` for the zoo's own algorithms: it becomes a warning
    that names the error and how to switch the hook off.

    :param module: A freshly imported module named in :data:`TARGETS`.
    """
    try:
        from sb3_lyapunov import rl_zoo

        getattr(rl_zoo, TARGETS[module.__name__])(module)
    except Exception as exc:
        warnings.warn(
            f"sb3-lyapunov could not register its algorithms with RL Zoo ({module.__name__}): "
            f"{type(exc).__name__}: {exc}. Set {DISABLE_ENV_VAR}=1 to switch this start-up hook off, "
            "or use `python -m sb3_lyapunov.train` to see the full error.",
            RuntimeWarning,
            stacklevel=2,
        )


class _PatchingLoader:
    """
    Loader wrapper: executes the module with the real loader, then applies the patch.

    Afterwards the module's ``__loader__`` and ``__spec__.loader`` are the real loader again.

    :param loader: The loader found by the other finders.
    """

    def __init__(self, loader: Any) -> None:
        self.loader = loader

    def create_module(self, spec: ModuleSpec) -> ModuleType | None:
        return self.loader.create_module(spec)

    def exec_module(self, module: ModuleType) -> None:
        try:
            self.loader.exec_module(module)
        finally:
            module.__loader__ = self.loader
            if module.__spec__ is not None:
                module.__spec__.loader = self.loader
        _apply(module)

    def __getattr__(self, name: str) -> Any:  # get_source, get_filename, is_package, ...
        return getattr(self.loader, name)


class ZooImportHook:
    """Meta path finder that wraps the loaders of the modules named in :data:`TARGETS`."""

    def find_spec(
        self, fullname: str, path: Sequence[str] | None = None, target: ModuleType | None = None
    ) -> ModuleSpec | None:
        """
        Find ``fullname`` with the other finders; wrap its loader when it is a target.

        :param fullname: Name of the module being imported.
        :param path: The parent package's ``__path__``.
        :param target: Module object of a reload.
        :return: The wrapped spec, or None to let the other finders handle the import.
        """
        if fullname not in TARGETS:
            return None
        for finder in sys.meta_path:
            if finder is self or isinstance(finder, ZooImportHook) or not hasattr(finder, "find_spec"):
                continue
            spec = finder.find_spec(fullname, path, target)
            if spec is not None:
                if spec.loader is not None and hasattr(spec.loader, "exec_module"):
                    spec.loader = _PatchingLoader(spec.loader)  # type: ignore[assignment]
                return spec
        return None


def install() -> None:
    """
    Install the hook (idempotent); patch at once the target modules that are already imported.

    Called from the ``.pth`` / ``.start`` file at start-up. Does nothing when :func:`is_disabled`.
    """
    if is_disabled():
        return
    if not any(isinstance(finder, ZooImportHook) for finder in sys.meta_path):
        sys.meta_path.insert(0, ZooImportHook())
    for name in TARGETS:
        module = sys.modules.get(name)
        if module is not None:
            _apply(module)
