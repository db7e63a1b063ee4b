"""Shared test settings: one torch thread (fastest on small CPU machines, and deterministic)."""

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
