"""
Build glue that ``setup.cfg`` cannot express (all metadata and options are in ``setup.cfg``).

- The packages: ``sb3_lyapunov`` and its sub-packages, plus ``sb3_lyapunov.zoo_hyperparams``, the top-level
  ``zoo_hyperparams/`` folder mapped by ``package_dir``. ``experiments/`` is not part of the distribution.
- The start-up hook files ``sb3_lyapunov_zoo_hook.pth`` and ``.start`` (Python 3.15+, PEP 829) must sit at the
  root of site-packages: ``build_startup_hook`` copies them to the root of the wheel, ``build_lib`` for a regular
  wheel, and the unpacked wheel itself for an editable (PEP 660) install, whose ``build_lib`` is not packaged.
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

    def run(self) -> None:
        # setuptools' editable_wheel installs straight into the unpacked wheel: its `install` command's install_lib.
        target = self.get_finalized_command("install").install_lib if self.editable_mode else self.build_lib
        if target is None or not os.path.isdir(target):
            raise RuntimeError(f"build_startup_hook: no wheel root to copy {STARTUP_FILES} into (got {target!r})")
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
