"""
The experiments behind ``docs/results.md``: the paper's section 5 as queues of RL Zoo training runs, their evaluation,
the result tables and figures, and the screens and probes of the investigations (``docs/investigations/``).

Run the modules from the repository root, e.g. ``python -m experiments.run offpolicy-cartpole --jobs 2``;
``experiments/README.md`` lists them. Named variants (curve label -> algorithm and hyperparameter overrides) are YAML
files in ``experiments/variants/`` (:func:`experiments.jobs.load_variants`); result data lives in
``experiments/results/``, figures in ``docs/figures/``.
"""

from __future__ import annotations

import os
from pathlib import Path

#: The repository (the folder holding ``experiments/``).
REPO_ROOT = Path(__file__).resolve().parents[1]
#: The named variants (YAML files).
VARIANTS = Path(__file__).resolve().parent / "variants"
#: The committed result data: ``runs.csv``, ``summary.csv``, ``tables.md``, ``certificates.csv``, the recovery CSVs and
#: ``archive/`` (the finished runs' results without their models).
RESULTS = REPO_ROOT / "experiments" / "results"
#: The pages whose ``<!-- table:NAME -->`` markers receive the tables, and the figures' folder.
DOCS = REPO_ROOT / "docs"
FIGURES = DOCS / "figures"
#: Default runs folder (models, checkpoints, logs): ignored by git (``.gitignore``: ``runs/``).
RUNS = REPO_ROOT / "runs"


def child_env() -> dict[str, str]:
    """
    :return: The environment of a child process that runs a module of this package (``python -m experiments...``)
        from another working directory (a runs folder): this one's, with the repository first on ``PYTHONPATH``.
    """
    paths = [str(REPO_ROOT), *filter(None, os.environ.get("PYTHONPATH", "").split(os.pathsep))]
    return {**os.environ, "PYTHONPATH": os.pathsep.join(dict.fromkeys(paths))}
