"""
Start-up hook: registers sb3-lyapunov's algorithms with RL Zoo (``rl_zoo3``) when RL Zoo is imported.

RL Zoo has no plugin mechanism, so the distribution installs ``sb3_lyapunov_zoo_hook.pth`` (and, for
Python 3.15+, PEP 829, ``sb3_lyapunov_zoo_hook.start``) into site-packages; it calls :func:`install` at
interpreter start-up. :func:`install` puts a finder in front of ``sys.meta_path`` and imports nothing else.
Right after the package ``rl_zoo3`` has been imported, :func:`register` checks its version against
:data:`KNOWN_VERSIONS` and calls :func:`sb3_lyapunov.rl_zoo.apply_patches`. On a version it does not know
it warns and leaves RL Zoo as it is; ``python -m sb3_lyapunov.train`` (the same arguments as
``python -m rl_zoo3.train``) registers everything explicitly.

Set ``SB3_LYAPUNOV_DISABLE_ZOO_HOOK`` to a non-empty value other than ``0`` to switch the hook off.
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

#: The rl_zoo3 releases (major.minor) whose internals :mod:`sb3_lyapunov.rl_zoo` patches.
KNOWN_VERSIONS = ("2.7", "2.8", "2.9")

_EXPLICIT = "`python -m sb3_lyapunov.train` (or `.enjoy`) with the same arguments as `python -m rl_zoo3.train`"


def is_disabled() -> bool:
    """
    Whether the user switched the hook off with :data:`DISABLE_ENV_VAR`.

    :return: True when the variable is set to a non-empty value other than ``"0"``.
    """
    return os.environ.get(DISABLE_ENV_VAR, "").strip() not in ("", "0")


def register(zoo: Any) -> bool:
    """
    Register sb3-lyapunov with the freshly imported package ``rl_zoo3``, if its version is a known one.

    Never raises: an unknown version or a failed patch becomes a warning that says what to do, and RL Zoo's
    own algorithms keep working.

    :param zoo: The module ``rl_zoo3``.
    :return: Whether the patches were applied.
    """
    version = str(getattr(zoo, "__version__", "unknown"))
    if ".".join(version.split(".")[:2]) not in KNOWN_VERSIONS:
        warnings.warn(
            f"sb3-lyapunov's RL Zoo hook knows rl_zoo3 {', '.join(KNOWN_VERSIONS)}, not the installed {version}: it leaves "
            f"RL Zoo unpatched, so `python -m rl_zoo3.train` does not know --algo lsac/ssac/lcpo/cpo. Use {_EXPLICIT}, "
            f"or install rl-zoo3=={KNOWN_VERSIONS[-1]}.*. Set {DISABLE_ENV_VAR}=1 to silence this warning.",
            RuntimeWarning,
            stacklevel=2,
        )
        return False
    try:
        from sb3_lyapunov.rl_zoo import apply_patches

        apply_patches()
    except Exception as exc:
        warnings.warn(
            f"sb3-lyapunov could not register its algorithms with RL Zoo: {type(exc).__name__}: {exc}. "
            f"{_EXPLICIT} shows the full error; {DISABLE_ENV_VAR}=1 switches this start-up hook off.",
            RuntimeWarning,
            stacklevel=2,
        )
        return False
    return True


class _RegisteringLoader:
    """
    Runs the real loader of ``rl_zoo3``, then :func:`register`; the module keeps the real loader.

    :param loader: The loader the other finders found.
    """

    def __init__(self, loader: Any) -> None:
        self.loader = loader

    def create_module(self, spec: ModuleSpec) -> ModuleType | None:
        return self.loader.create_module(spec)

    def exec_module(self, module: ModuleType) -> None:
        module.__loader__ = self.loader
        if module.__spec__ is not None:
            module.__spec__.loader = self.loader
        self.loader.exec_module(module)
        register(module)

    def __getattr__(self, name: str) -> Any:  # get_source, get_filename, is_package, ...
        return getattr(self.loader, name)


class ZooImportHook:
    """Meta path finder that wraps the loader of ``rl_zoo3`` in :class:`_RegisteringLoader`."""

    def find_spec(
        self, fullname: str, path: Sequence[str] | None = None, target: ModuleType | None = None
    ) -> ModuleSpec | None:
        """
        Find ``rl_zoo3`` with the other finders and wrap its loader; leave every other import to them.

        :param fullname: Name of the module being imported.
        :param path: The parent package's ``__path__``.
        :param target: Module object of a reload.
        :return: The wrapped spec, or None.
        """
        if fullname != "rl_zoo3":
            return None
        for finder in sys.meta_path:
            if isinstance(finder, ZooImportHook) or not hasattr(finder, "find_spec"):
                continue
            spec = finder.find_spec(fullname, path, target)
            if spec is not None:
                if spec.loader is not None:
                    spec.loader = _RegisteringLoader(spec.loader)  # type: ignore[assignment]
                return spec
        return None


def install() -> None:
    """Put :class:`ZooImportHook` in front of ``sys.meta_path`` (once), unless :func:`is_disabled`."""
    if not is_disabled() and not any(isinstance(finder, ZooImportHook) for finder in sys.meta_path):
        sys.meta_path.insert(0, ZooImportHook())
