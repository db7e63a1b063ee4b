"""
Build glue that ``setup.cfg`` cannot express; all metadata and options stay in ``setup.cfg``.

- ``sb3_lyapunov.zoo_hyperparams`` is the top-level ``zoo_hyperparams/`` folder, mapped into the
  package by ``package_dir`` in ``setup.cfg``. ``packages = find:`` only discovers folders below
  ``sb3_lyapunov/``, so the mapped package is added to the discovered ones here.
- The start-up hook files ``sb3_lyapunov_zoo_hook.pth`` and (Python 3.15+, PEP 829)
  ``sb3_lyapunov_zoo_hook.start`` must land at the root of site-packages. The ``build`` sub-command
  ``build_startup_hook`` puts them at the root of the wheel: into ``build_lib`` for a regular wheel,
  and, for an editable (PEP 660) wheel, whose ``build_lib`` setuptools does not package, directly
  into the unpacked editable wheel.
"""

import os

from setuptools import Command, find_packages, setup
from setuptools.command.build import build

STARTUP_FILES = ("sb3_lyapunov_zoo_hook.pth", "sb3_lyapunov_zoo_hook.start")


class BuildStartupHook(Command):
    """Copy the start-up hook files to the root of the wheel."""

    description = "copy the RL Zoo start-up hook files (.pth, .start) to the root of the wheel"
    user_options: list = []

    def initialize_options(self) -> None:
        self.build_lib: str | None = None
        self.editable_mode = False

    def finalize_options(self) -> None:
        self.set_undefined_options("build_py", ("build_lib", "build_lib"))

    def _target_dir(self) -> str:
        # setuptools' editable_wheel installs data, headers and scripts straight into the unpacked wheel,
        # the `install_lib` of its `install` command: the root of site-packages after installation.
        target = self.get_finalized_command("install").install_lib if self.editable_mode else self.build_lib
        if target is None or not os.path.isdir(target):
            raise RuntimeError(f"build_startup_hook: no wheel root to copy {STARTUP_FILES} into (got {target!r})")
        return target

    def run(self) -> None:
        target = self._target_dir()
        for name in STARTUP_FILES:
            self.copy_file(name, os.path.join(target, name))

    def get_source_files(self) -> list[str]:
        return list(STARTUP_FILES)

    def get_outputs(self) -> list[str]:
        return [os.path.join(self.build_lib or "", name) for name in STARTUP_FILES]

    def get_output_mapping(self) -> dict[str, str]:
        return {os.path.join(self.build_lib or "", name): name for name in STARTUP_FILES}


class BuildWithStartupHook(build):
    """``build`` with the ``build_startup_hook`` sub-command."""

    sub_commands = [*build.sub_commands, ("build_startup_hook", None)]


setup(
    packages=[*find_packages(include=["sb3_lyapunov", "sb3_lyapunov.*"]), "sb3_lyapunov.zoo_hyperparams"],
    cmdclass={"build": BuildWithStartupHook, "build_startup_hook": BuildStartupHook},
)
