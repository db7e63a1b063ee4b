"""
The algorithms of the experiments' jobs, and the trained off-policy models of an experiment of
``python -m experiments.run``, for the probes of final policies.
"""

from __future__ import annotations

import glob
import json
import os
from collections.abc import Iterator
from typing import Any

from stable_baselines3 import SAC
from stable_baselines3.common.base_class import BaseAlgorithm

from sb3_lyapunov import CPO, LCPO, LSAC, SSAC

#: The off-policy algorithms of the experiments' jobs, by their ``algo`` name.
CLASSES: dict[str, type[BaseAlgorithm]] = {"lsac": LSAC, "ssac": SSAC, "sac": SAC}
#: Every algorithm of the experiments' jobs (off- and on-policy), by its ``algo`` name.
ALL_CLASSES: dict[str, type[BaseAlgorithm]] = {**CLASSES, "lcpo": LCPO, "cpo": CPO}


def trained_models(
    runs: str, experiment: str, env_id: str, groups: list[str] | None = None
) -> Iterator[tuple[dict[str, Any], BaseAlgorithm]]:
    """
    The final models of an experiment's trained jobs (``<runs>/<experiment>/<job>/job.json``), in job order.

    :param runs: The runs directory of ``python -m experiments.run``.
    :param experiment: The experiment.
    :param env_id: Only the jobs on this environment.
    :param groups: Only the jobs of these groups (``None``: all).
    :return: ``(job spec, model)`` per job with an off-policy algorithm of :data:`CLASSES`, the model on the CPU.
    :raises SystemExit: If the experiment has no trained job.
    """
    paths = sorted(glob.glob(os.path.join(runs, experiment, "*", "job.json")))
    if not paths:
        raise SystemExit(f"no trained job (job.json) under {os.path.join(runs, experiment)!r}")
    for path in paths:
        with open(path) as file:
            spec = json.load(file)
        if spec["env_id"] != env_id or spec["algo"] not in CLASSES or (groups is not None and spec["group"] not in groups):
            continue
        yield spec, CLASSES[spec["algo"]].load(spec["model_path"], device="cpu")
