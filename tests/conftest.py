"""Shared test settings: one torch thread, every test in its own directory, and a loader of scripts."""

import importlib.util
import pathlib
import types
from collections.abc import Callable

import pytest
import torch

torch.set_num_threads(1)


@pytest.fixture(autouse=True)
def _run_in_tmp_path(tmp_path, monkeypatch):
    """
    Run every test in its own temporary directory so that no run artefact lands in the repository, and point
    SB3's default log folder (``configure()`` without a folder) there instead of ``SB3-<date>`` in the system's.
    """
    monkeypatch.chdir(tmp_path)
    monkeypatch.setenv("SB3_LOGDIR", str(tmp_path / "sb3_logs"))


@pytest.fixture(scope="session")
def load_script() -> Callable[[pathlib.Path, str], types.ModuleType]:
    """A loader of a script outside the packages (``examples/``, ``benchmarks/``) as a module: ``load_script(path, name)``."""

    def load(path: pathlib.Path, name: str) -> types.ModuleType:
        spec = importlib.util.spec_from_file_location(name, path)
        assert spec is not None and spec.loader is not None
        module = importlib.util.module_from_spec(spec)
        spec.loader.exec_module(module)
        return module

    return load
