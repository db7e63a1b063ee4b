"""
Route MuJoCo's warnings through Python's :mod:`warnings`.

By default MuJoCo prints its warnings and appends them to ``MUJOCO_LOG.TXT`` in the current
directory (gymnasium's ``half_cheetah.xml``, for one, triggers a ``settotalmass`` deprecation
warning when it is compiled), which litters the directory of every run. Importing a MuJoCo
environment of this package installs :func:`install_mujoco_warning_handler`, after which MuJoCo's
warnings are :class:`MujocoWarning` warnings that Python's filters can show or silence. A filter that
turns them into errors cannot stop MuJoCo (an exception cannot cross its C code): the message then goes
to ``sys.stderr``.
"""

from __future__ import annotations

import sys
import warnings

import mujoco


class MujocoWarning(RuntimeWarning):
    """A warning issued by the MuJoCo library (model compilation or simulation)."""


def _warn(message: str) -> None:
    try:
        warnings.warn(f"MuJoCo: {message}", category=MujocoWarning, stacklevel=2)
    except Exception as error:
        # A warning filter turned the warning into an exception ("error" filter, ``python -W error``), but an
        # exception cannot cross MuJoCo's C code (the process would abort): report it on stderr instead.
        print(f"{type(error).__name__} (not raised: it cannot propagate through MuJoCo): {error}", file=sys.stderr)


def install_mujoco_warning_handler() -> None:
    """Make MuJoCo's warnings :class:`MujocoWarning` warnings instead of ``MUJOCO_LOG.TXT`` entries (idempotent)."""
    mujoco.set_mju_user_warning(_warn)


install_mujoco_warning_handler()
