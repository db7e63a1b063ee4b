"""
Route MuJoCo's warnings through Python's ``warnings``.

By default MuJoCo prints its warnings and appends them to ``MUJOCO_LOG.TXT`` in the current directory, which
litters the directory of every run. The MuJoCo environments of this package call
:func:`install_mujoco_warning_handler` when imported, after which MuJoCo's warnings are :class:`MujocoWarning`
warnings that Python's filters can show or silence. A filter that turns them into errors cannot stop MuJoCo
(an exception cannot cross its C code): the message then goes to ``sys.stderr``.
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
        # An "error" filter turned the warning into an exception, which cannot cross MuJoCo's C code.
        print(f"{type(error).__name__} (not raised: it cannot propagate through MuJoCo): {error}", file=sys.stderr)


def install_mujoco_warning_handler() -> None:
    """Make MuJoCo's warnings :class:`MujocoWarning` warnings instead of ``MUJOCO_LOG.TXT`` entries (idempotent)."""
    mujoco.set_mju_user_warning(_warn)
