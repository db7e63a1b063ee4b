"""Figures of the paper from the files SB3 and RL Zoo write: learning curves and recovery rates.

.. code-block:: bash

    # Learning curves (return, safety cost, violations), mean and 1-SD band over the runs of each algorithm,
    # from RL Zoo's layout logs/<algo>/<env>_<run>/ (monitor files *.monitor.csv, or evaluations.npz):
    python -m sb3_lyapunov.plot learning --log-folder logs --env CartPoleSafe-v0 --source eval -o curves.png
    # Recovery rate against the impulse magnitude, from CSVs written by RecoveryResult.save_csv
    # (the files of one folder are the seeds of one curve, labelled by the folder's name):
    python -m sb3_lyapunov.plot recovery results/lsac/*.csv results/sac/*.csv -o recovery.pdf

The same commands run as ``sb3-lyapunov plot learning ...`` and ``sb3-lyapunov plot recovery ...``.
Monitor files hold the episode cost only when the env was wrapped in
:class:`~sb3_lyapunov.evaluation.monitor.CostMonitor` (columns ``ep_cost``, ``ep_violations``);
``evaluations.npz`` holds it when written by
:class:`~sb3_lyapunov.evaluation.callbacks.SafetyEvalCallback` (arrays ``costs``, ``violations``).
"""

from __future__ import annotations

import argparse
import os
import re
import sys
from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np
import pandas as pd
from matplotlib.figure import Figure
from stable_baselines3.common.monitor import load_results

from sb3_lyapunov.evaluation.monitor import EP_COST_KEY, EP_VIOLATIONS_KEY
from sb3_lyapunov.evaluation.recovery import load_recovery_csv

#: Metric column -> axis label of the learning-curve panels.
METRICS = {"return": "Return", "cost": "Safety cost", "violations": "Constraint violations"}
SOURCES = ("monitor", "eval")


@dataclass
class Band:
    """
    A mean curve with its 1-SD band over runs, on a common x grid.

    :param x: The grid.
    :param mean: Mean over runs.
    :param std: Standard deviation over runs (population).
    :param n_runs: Number of runs averaged.
    """

    x: np.ndarray
    mean: np.ndarray
    std: np.ndarray
    n_runs: int


def find_runs(log_folder: str, env_id: str, algos: Sequence[str] | None = None) -> dict[str, list[str]]:
    """
    The run folders of RL Zoo's layout ``<log_folder>/<algo>/<env_id>_<run>[_suffix]/``, per algorithm.

    :param log_folder: The log folder.
    :param env_id: The environment id.
    :param algos: Algorithms (sub-folders) to include; ``None``: every sub-folder with a run of ``env_id``.
    :return: Algorithm -> sorted run folders (algorithms without runs are left out).
    :raises FileNotFoundError: If the log folder does not exist.
    """
    if not os.path.isdir(log_folder):
        raise FileNotFoundError(f"log folder {log_folder!r} does not exist")
    pattern = re.compile(rf"^{re.escape(env_id)}_\d+")
    names = sorted(algos) if algos is not None else sorted(os.listdir(log_folder))
    runs: dict[str, list[str]] = {}
    for algo in names:
        algo_dir = os.path.join(log_folder, algo)
        if not os.path.isdir(algo_dir):
            continue
        found = sorted(
            os.path.join(algo_dir, name)
            for name in os.listdir(algo_dir)
            if pattern.match(name) and os.path.isdir(os.path.join(algo_dir, name))
        )
        if found:
            runs[algo] = found
    return runs


def load_monitor_run(run_dir: str) -> pd.DataFrame:
    """
    One run's episodes from its monitor files (SB3's ``load_results``), in order of time.

    :param run_dir: Folder holding ``*.monitor.csv``.
    :return: Columns ``timesteps`` (cumulative episode lengths), ``return``, and ``cost`` and
        ``violations`` when the files have ``ep_cost`` / ``ep_violations``.
    """
    frame = load_results(run_dir)
    out = pd.DataFrame({"timesteps": np.cumsum(frame["l"].to_numpy()), "return": frame["r"].to_numpy()})
    if EP_COST_KEY in frame.columns:
        out["cost"] = frame[EP_COST_KEY].to_numpy()
    if EP_VIOLATIONS_KEY in frame.columns:
        out["violations"] = frame[EP_VIOLATIONS_KEY].to_numpy()
    return out


def load_eval_run(run_dir: str) -> pd.DataFrame:
    """
    One run's evaluations from its ``evaluations.npz``, averaged over each evaluation's episodes.

    :param run_dir: Folder holding ``evaluations.npz``.
    :return: Columns ``timesteps``, ``return``, and ``cost`` and ``violations`` when the file has them
        (written by ``SafetyEvalCallback``).
    """
    path = os.path.join(run_dir, "evaluations.npz")
    if not os.path.isfile(path):
        raise FileNotFoundError(f"no evaluations.npz in {run_dir!r}")
    with np.load(path) as data:
        out = pd.DataFrame({"timesteps": data["timesteps"], "return": np.mean(data["results"], axis=1)})
        if "costs" in data:
            out["cost"] = np.mean(data["costs"], axis=1)
        if "violations" in data:
            out["violations"] = np.mean(data["violations"], axis=1)
    return out


def band(curves: Sequence[tuple[np.ndarray, np.ndarray]], n_points: int = 100) -> Band | None:
    """
    Mean and 1-SD band of curves, interpolated on a grid over the x range all of them cover.

    :param curves: ``(x, y)`` pairs, ``x`` increasing.
    :param n_points: Number of grid points.
    :return: The band, or ``None`` without curves or without a common x range.
    """
    curves = [(np.asarray(x, dtype=float), np.asarray(y, dtype=float)) for x, y in curves if len(x) > 0]
    if not curves:
        return None
    start, stop = max(x[0] for x, _ in curves), min(x[-1] for x, _ in curves)
    if stop < start:
        return None
    grid = np.linspace(start, stop, n_points) if stop > start else np.array([start])
    values = np.stack([np.interp(grid, x, y) for x, y in curves])
    return Band(grid, values.mean(axis=0), values.std(axis=0), len(curves))


def learning_bands(
    runs: dict[str, list[str]], source: str = "monitor", window: int = 1, n_points: int = 100
) -> dict[str, dict[str, Band]]:
    """
    The band of each metric for each algorithm.

    :param runs: Algorithm -> run folders (see :func:`find_runs`).
    :param source: ``"monitor"`` (``*.monitor.csv``) or ``"eval"`` (``evaluations.npz``).
    :param window: Moving-average window over episodes (monitor) or evaluations (eval), 1 for none.
    :param n_points: Points of the common grid.
    :return: Metric -> algorithm -> band; an algorithm none of whose runs recorded a metric is left out of it.
    """
    if source not in SOURCES:
        raise ValueError(f"source must be one of {SOURCES}, got {source!r}")
    if window < 1:
        raise ValueError(f"window must be >= 1, got {window}")
    loader = load_monitor_run if source == "monitor" else load_eval_run
    bands: dict[str, dict[str, Band]] = {metric: {} for metric in METRICS}
    for algo, run_dirs in runs.items():
        frames = [loader(run_dir) for run_dir in run_dirs]
        for metric in METRICS:
            curves = []
            for frame in frames:
                if metric in frame.columns and len(frame) > 0:
                    smooth = frame[metric].rolling(window, min_periods=1).mean()
                    curves.append((frame["timesteps"].to_numpy(), smooth.to_numpy()))
            result = band(curves, n_points)
            if result is not None:
                bands[metric][algo] = result
    return bands


def plot_learning_curves(
    bands: dict[str, dict[str, Band]], output: str, title: str | None = None, metrics: Sequence[str] = tuple(METRICS)
) -> str:
    """
    One panel per metric, one curve (mean, 1-SD band) per algorithm; saved as PNG or PDF (by suffix).

    :param bands: From :func:`learning_bands`.
    :param output: Path of the figure.
    :param title: Figure title.
    :param metrics: Metrics to draw, in order.
    :return: The path written.
    """
    fig = Figure(figsize=(5 * len(metrics), 4), layout="constrained")
    axes = fig.subplots(1, len(metrics), squeeze=False)[0]
    for ax, metric in zip(axes, metrics, strict=True):
        for algo, curve in sorted(bands.get(metric, {}).items()):
            (line,) = ax.plot(curve.x, curve.mean, label=_label(algo, curve.n_runs))
            ax.fill_between(curve.x, curve.mean - curve.std, curve.mean + curve.std, color=line.get_color(), alpha=0.25)
        if not bands.get(metric):
            ax.text(0.5, 0.5, "not recorded", ha="center", va="center", transform=ax.transAxes)
        ax.set_xlabel("Timesteps")
        ax.set_ylabel(METRICS[metric])
        ax.grid(alpha=0.3)
        if bands.get(metric):
            ax.legend()
    if title:
        fig.suptitle(title)
    return _save(fig, output)


def recovery_bands(paths: Sequence[str], labels: Sequence[str] | None = None) -> dict[str, Band]:
    """
    Recovery rate against magnitude, mean and 1-SD band over the files of each label.

    :param paths: CSVs written by :meth:`~sb3_lyapunov.evaluation.recovery.RecoveryResult.save_csv`.
    :param labels: A label per file (files with the same label are averaged); ``None``: each file's
        folder name.
    :return: Label -> band (x = magnitudes).
    """
    if not paths:
        raise ValueError("give at least one recovery CSV")
    if labels is not None and len(labels) != len(paths):
        raise ValueError(f"got {len(labels)} labels for {len(paths)} files")
    names = list(labels) if labels is not None else [os.path.basename(os.path.dirname(os.path.abspath(p))) for p in paths]
    groups: dict[str, list[pd.DataFrame]] = {}
    for name, path in zip(names, paths, strict=True):
        groups.setdefault(name, []).append(load_recovery_csv(path))
    bands = {}
    for name, frames in groups.items():
        table = pd.concat(frames).groupby("magnitude")["recovery_rate"]
        bands[name] = Band(
            np.asarray(table.mean().index, dtype=float),
            table.mean().to_numpy(),
            table.std(ddof=0).to_numpy(),
            len(frames),
        )
    return bands


def plot_recovery(bands: dict[str, Band], output: str, title: str | None = None, xlabel: str = "Impulse magnitude") -> str:
    """
    Recovery rate against the disturbance magnitude, one curve (mean, 1-SD band) per label.

    :param bands: From :func:`recovery_bands`.
    :param output: Path of the figure (PNG or PDF by suffix).
    :param title: Figure title.
    :param xlabel: Label of the x axis.
    :return: The path written.
    """
    fig = Figure(figsize=(5, 4), layout="constrained")
    ax = fig.subplots()
    for name, curve in sorted(bands.items()):
        (line,) = ax.plot(curve.x, curve.mean, marker="o", label=_label(name, curve.n_runs))
        low, high = np.clip(curve.mean - curve.std, 0, 1), np.clip(curve.mean + curve.std, 0, 1)
        ax.fill_between(curve.x, low, high, color=line.get_color(), alpha=0.25)
    ax.set_xlabel(xlabel)
    ax.set_ylabel("Recovery rate")
    ax.set_ylim(-0.02, 1.02)
    ax.grid(alpha=0.3)
    ax.legend()
    if title:
        ax.set_title(title)
    return _save(fig, output)


def _label(name: str, n_runs: int) -> str:
    return f"{name} ({n_runs} run{'s' if n_runs != 1 else ''})"


def _save(fig: Figure, output: str) -> str:
    directory = os.path.dirname(output)
    if directory:
        os.makedirs(directory, exist_ok=True)
    fig.savefig(output, dpi=120)
    return output


def add_arguments(parser: argparse.ArgumentParser) -> None:
    """
    Add the ``learning`` and ``recovery`` sub-commands to a parser (``python -m sb3_lyapunov.plot`` and
    ``sb3-lyapunov plot``).

    :param parser: The parser.
    """
    commands = parser.add_subparsers(dest="figure", required=True, metavar="{learning,recovery}")
    learning = commands.add_parser("learning", help="learning curves: return, safety cost, violations")
    learning.add_argument("-f", "--log-folder", required=True, help="RL Zoo log folder: <folder>/<algo>/<env>_<run>/")
    learning.add_argument("-e", "--env", required=True, help="environment id, e.g. CartPoleSafe-v0")
    learning.add_argument("-a", "--algos", nargs="+", default=None, help="algorithms (sub-folders); default: all")
    learning.add_argument("--source", choices=SOURCES, default="monitor", help="*.monitor.csv or evaluations.npz")
    learning.add_argument("-w", "--window", type=int, default=1, help="moving-average window (episodes/evaluations)")
    learning.add_argument("--points", type=int, default=100, help="points of the common timestep grid")
    learning.add_argument("-o", "--output", default="learning_curves.png", help="figure path (.png or .pdf)")
    learning.add_argument("--title", default=None)
    learning.set_defaults(_plot=_run_learning)
    recovery = commands.add_parser("recovery", help="recovery rate against the disturbance magnitude")
    recovery.add_argument("csv", nargs="+", help="recovery CSVs (RecoveryResult.save_csv); grouped by folder name")
    recovery.add_argument("-l", "--labels", nargs="+", default=None, help="one label per CSV (same label: averaged)")
    recovery.add_argument("--xlabel", default="Impulse magnitude")
    recovery.add_argument("-o", "--output", default="recovery.png", help="figure path (.png or .pdf)")
    recovery.add_argument("--title", default=None)
    recovery.set_defaults(_plot=_run_recovery)


def _run_learning(args: argparse.Namespace) -> int:
    runs = find_runs(args.log_folder, args.env, args.algos)
    if not runs:
        print(f"error: no run of {args.env} under {args.log_folder} (expected <algo>/{args.env}_<n>/)", file=sys.stderr)
        return 1
    bands = learning_bands(runs, args.source, args.window, args.points)
    for metric, label in METRICS.items():
        missing = sorted(set(runs) - set(bands[metric]))
        if missing:
            print(f"warning: {label.lower()} not recorded for {', '.join(missing)} ({args.source} files)", file=sys.stderr)
    path = plot_learning_curves(bands, args.output, args.title or args.env)
    print(f"wrote {path}")
    return 0


def _run_recovery(args: argparse.Namespace) -> int:
    path = plot_recovery(recovery_bands(args.csv, args.labels), args.output, args.title, args.xlabel)
    print(f"wrote {path}")
    return 0


def run(args: argparse.Namespace) -> int:
    """
    Run a parsed ``plot`` command.

    :param args: Arguments parsed by a parser set up with :func:`add_arguments`.
    :return: Exit status.
    """
    return int(args._plot(args))


def main(argv: Sequence[str] | None = None) -> int:
    """
    ``python -m sb3_lyapunov.plot {learning,recovery} ...``.

    :param argv: Arguments (default: ``sys.argv[1:]``).
    :return: Exit status.
    """
    parser = argparse.ArgumentParser(prog="python -m sb3_lyapunov.plot", description=__doc__.split("\n\n")[0])
    add_arguments(parser)
    return run(parser.parse_args(argv))


if __name__ == "__main__":
    sys.exit(main())
