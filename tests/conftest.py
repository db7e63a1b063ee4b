"""Shared test settings: one torch thread (fastest on small CPU machines, and deterministic)."""

import pytest
import torch

torch.set_num_threads(1)


@pytest.fixture(autouse=True)
def _no_mujoco_log_in_cwd(tmp_path, monkeypatch):
    """Run every test in its own temporary directory so that no run artefact lands in the repository."""
    monkeypatch.chdir(tmp_path)
