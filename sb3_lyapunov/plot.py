"""Figures of the paper from the files SB3 and RL Zoo write: learning curves and recovery rates.

Learning curves (return, safety cost, violations; mean and 1-SD band over runs) from RL Zoo's layout
``logs/<algo>/<env>_<run>/`` (``*.monitor.csv`` of :class:`~sb3_lyapunov.evaluation.monitor.CostMonitor`, or the
``evaluations.npz`` of :class:`~sb3_lyapunov.evaluation.callbacks.SafetyEvalCallback`), and recovery rates from the
CSVs of ``RecoveryResult.save_csv``: ``python -m sb3_lyapunov.plot {learning,recovery} ...`` or ``sb3-lyapunov plot``,
see docs/evaluation.md, "Figures". A mistake in the input is one line on stderr and exit status 1, never a traceback.
"""

from __future__ import annotations

import argparse
import os
import re
import sys
import textwrap
from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np
import pandas as pd
from matplotlib.figure import Figure
from stable_baselines3.common.monitor import LoadMonitorResultsError

from sb3_lyapunov.evaluation.monitor import EP_COST_KEY, EP_VIOLATIONS_KEY, load_monitor_results
from sb3_lyapunov.evaluation.recovery import load_recovery_csv

#: Metric column -> axis label of the learning-curve panels.
METRICS = {"return": "Return", "cost": "Safety cost", "violations": "Constraint violations"}
SOURCES = ("monitor", "eval")
#: The files of each source, and what writes them (for the warning about a run without them).
SOURCE_FILES = {"monitor": "*.monitor.csv", "eval": "evaluations.npz"}
SOURCE_HINTS = {
    "monitor": "RL Zoo writes them for every run; outside the zoo, wrap the env in sb3_lyapunov.evaluation.CostMonitor",
    "eval": "RL Zoo writes it with --eval-freq N (N at most the run's steps); or plot with --source monitor",
}


class PlotError(Exception):
    """A mistake in the plot command's input (shown as one line, exit status 1)."""


@dataclass
class Band:
    """
    A mean curve with its 1-SD band over runs, on a common x grid.

    :param x: The grid.
    :param mean: Mean over runs.
    :param std: Standard deviation over runs (population).
    :param n_runs: Number of runs averaged.
    :param longest: The largest x any run reaches (above ``x[-1]`` when longer runs were cut to the common range).
    """

    x: np.ndarray
    mean: np.ndarray
    std: np.ndarray
    n_runs: int
    longest: float | None = None

    @property
    def cut(self) -> bool:
        """Whether some runs went beyond the common range (they were cut to it)."""
        return self.longest is not None and self.longest > self.x[-1]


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
    One run's episodes from its monitor files (``*.monitor.csv``, or gzip-compressed), in order of time.

    :param run_dir: Folder holding ``*.monitor.csv``.
    :return: Columns ``timesteps`` (cumulative episode lengths), ``return``, and ``cost`` and
        ``violations`` when the files have ``ep_cost`` / ``ep_violations``.
    """
    try:
        frame = load_monitor_results(run_dir)
    except LoadMonitorResultsError:
        raise FileNotFoundError(f"no *.monitor.csv in {run_dir!r}") from None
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
    return Band(grid, values.mean(axis=0), values.std(axis=0), len(curves), longest=max(x[-1] for x, _ in curves))


def load_runs(runs: dict[str, list[str]], source: str = "monitor") -> tuple[dict[str, list[pd.DataFrame]], dict[str, str]]:
    """
    Load every run of :func:`find_runs`, skipping those whose files are missing or unreadable.

    :param runs: Algorithm -> run folders.
    :param source: ``"monitor"`` (``*.monitor.csv``) or ``"eval"`` (``evaluations.npz``).
    :return: Algorithm -> the frames of its loaded runs (algorithms without one are left out), and
        run folder -> why it was skipped.
    """
    if source not in SOURCES:
        raise ValueError(f"source must be one of {SOURCES}, got {source!r}")
    loader = load_monitor_run if source == "monitor" else load_eval_run
    frames: dict[str, list[pd.DataFrame]] = {}
    skipped: dict[str, str] = {}
    for algo, run_dirs in runs.items():
        for run_dir in run_dirs:
            try:
                frame = loader(run_dir)
            except FileNotFoundError:
                skipped[run_dir] = f"no {SOURCE_FILES[source]} ({SOURCE_HINTS[source]})"
            except (OSError, ValueError, KeyError, pd.errors.ParserError, UnicodeDecodeError) as exc:
                skipped[run_dir] = f"cannot read its {SOURCE_FILES[source]}: {type(exc).__name__}: {exc}"
            else:
                frames.setdefault(algo, []).append(frame)
    return frames, skipped


def learning_bands(
    runs: dict[str, list[str]] | dict[str, list[pd.DataFrame]],
    source: str = "monitor",
    window: int = 1,
    n_points: int = 100,
) -> dict[str, dict[str, Band]]:
    """
    The band of each metric for each algorithm.

    :param runs: Algorithm -> run folders (see :func:`find_runs`; a run that cannot be read raises),
        or algorithm -> frames already loaded (see :func:`load_runs`).
    :param source: ``"monitor"`` (``*.monitor.csv``) or ``"eval"`` (``evaluations.npz``), for run folders.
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
    for algo, items in runs.items():
        frames = [item if isinstance(item, pd.DataFrame) else loader(item) for item in items]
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


def learning_note(bands: dict[str, dict[str, Band]], source: str, window: int) -> str:
    """
    The figure's note: the smoothing applied, and which algorithms' runs were cut to a common range.

    :param bands: From :func:`learning_bands`.
    :param source: The source the bands were read from.
    :param window: The moving-average window.
    :return: One or two lines of text.
    """
    unit = "episodes" if source == "monitor" else "evaluations"
    smoothing = f"moving average over {window} {unit}" if window > 1 else "none"
    lines = [f"Smoothing: {smoothing}; mean and 1-SD band over runs ({source} files)."]
    cut = {algo: curve for algo, curve in bands.get("return", {}).items() if curve.cut}
    if cut:
        parts = [f"{algo} at {curve.x[-1]:.0f} (longest {curve.longest:.0f})" for algo, curve in sorted(cut.items())]
        lines.append("Runs of different lengths cut to their common range: " + ", ".join(parts) + ".")
    return "\n".join(lines)


def plot_learning_curves(
    bands: dict[str, dict[str, Band]],
    output: str,
    title: str | None = None,
    metrics: Sequence[str] = tuple(METRICS),
    note: str | None = None,
) -> str:
    """
    One panel per metric, one curve (mean, 1-SD band) per algorithm; saved as PNG or PDF (by suffix).

    :param bands: From :func:`learning_bands`.
    :param output: Path of the figure.
    :param title: Figure title.
    :param metrics: Metrics to draw, in order.
    :param note: Text under the panels (e.g. :func:`learning_note`).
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
    if note:
        fig.supxlabel(note, fontsize="small")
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
        groups.setdefault(name, []).append(_read_recovery_csv(path))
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


RECOVERY_TITLE_WIDTH = 45
"""Characters per line of :func:`plot_recovery`'s title (what its panel holds at the default font)."""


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
        # Wrapped to the 5-inch panel: a longer line would run past the figure's edge and be cut off.
        ax.set_title(textwrap.fill(title, RECOVERY_TITLE_WIDTH))
    return _save(fig, output)


def _read_recovery_csv(path: str) -> pd.DataFrame:
    """:func:`load_recovery_csv` with a :class:`PlotError` naming the file for every way it can fail."""
    if any(char in path for char in "*?[") and not os.path.exists(path):
        raise PlotError(f"{path!r} matched no file (the shell passes an unmatched pattern on as it is)")
    if not os.path.isfile(path):
        raise PlotError(f"{path!r} is not a file")
    try:
        return load_recovery_csv(path)
    except (OSError, ValueError, KeyError, pd.errors.ParserError, UnicodeDecodeError) as exc:
        message = str(exc) if str(exc).startswith(path) else f"{path}: {type(exc).__name__}: {exc}"
        raise PlotError(f"cannot read recovery CSV {message}") from None


def _label(name: str, n_runs: int) -> str:
    return f"{name} ({n_runs} run{'s' if n_runs != 1 else ''})"


def _save(fig: Figure, output: str) -> str:
    try:
        directory = os.path.dirname(output)
        if directory:
            os.makedirs(directory, exist_ok=True)
        fig.savefig(output, dpi=120)
    except (OSError, ValueError) as exc:  # an unwritable path, a suffix matplotlib cannot write
        raise PlotError(f"cannot write the figure {output!r}: {exc}") from None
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
    if args.window < 1 or args.points < 1:
        raise PlotError(f"--window and --points must be >= 1, got {args.window} and {args.points}")
    try:
        runs = find_runs(args.log_folder, args.env, args.algos)
    except FileNotFoundError as exc:
        raise PlotError(str(exc)) from None
    if not runs:
        raise PlotError(f"no run of {args.env} under {args.log_folder!r} (expected <algo>/{args.env}_<n>/ folders)")
    frames, skipped = load_runs(runs, args.source)
    if not frames:
        raise PlotError(
            f"none of the {len(skipped)} runs of {args.env} under {args.log_folder!r} has a readable "
            f"{SOURCE_FILES[args.source]} ({SOURCE_HINTS[args.source]})"
        )
    for run_dir, reason in skipped.items():
        print(f"warning: skipped {run_dir}: {reason}", file=sys.stderr)
    bands = learning_bands(frames, args.source, args.window, args.points)
    for metric, label in METRICS.items():
        missing = sorted(set(frames) - set(bands[metric]))
        if missing:
            print(f"warning: {label.lower()} not recorded for {', '.join(missing)} ({args.source} files)", file=sys.stderr)
    note = learning_note(bands, args.source, args.window)
    path = plot_learning_curves(bands, args.output, args.title or args.env, note=note)
    print(f"wrote {path}")
    return 0


def _run_recovery(args: argparse.Namespace) -> int:
    try:
        bands = recovery_bands(args.csv, args.labels)
    except ValueError as exc:  # labels that do not match the files
        raise PlotError(str(exc)) from None
    path = plot_recovery(bands, args.output, args.title, args.xlabel)
    print(f"wrote {path}")
    return 0


def run(args: argparse.Namespace) -> int:
    """
    Run a parsed ``plot`` command.

    :param args: Arguments parsed by a parser set up with :func:`add_arguments`.
    :return: Exit status: 0, or 1 after one line on stderr when the input cannot be drawn.
    """
    try:
        return int(args._plot(args))
    except PlotError as exc:
        print(f"error: {exc}", file=sys.stderr)
        return 1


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
