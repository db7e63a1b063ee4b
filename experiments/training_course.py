"""
A training run's course, per window of environment steps: what its training episodes earned and violated, and
where its Lagrange multiplier stood. The mechanism paragraphs of ``docs/results.md`` read a run this way::

    python -m experiments.training_course experiments/results/archive/offpolicy_SafetyBallRun-v0/lsac_seed0 \
        --window 5000

Each argument is a run folder (``<runs>/<experiment>/<job>``, or its copy in ``experiments/results/archive``) or
the zoo's log folder inside it. One table per run, one row per window (the episodes that ended in it):

- ``episodes``, ``return`` (mean), ``cost`` (mean episode cost), ``violating_share`` (the share of episodes with a
  violating step) and ``violations`` (violating steps per episode), from the monitor file;
- ``lambda``: the multiplier's last logged value in the window (``train/lambda`` of ``progress.csv``; LSAC and
  SSAC log it), absent for a learner without one.
"""

from __future__ import annotations

import argparse
import glob
import os

import pandas as pd
from pandas.core.groupby import DataFrameGroupBy

from sb3_lyapunov.evaluation.monitor import load_monitor_results

#: The multiplier's key in SB3's ``progress.csv``.
LAMBDA_KEY = "train/lambda"
#: The step counter's key in SB3's ``progress.csv``.
STEPS_KEY = "time/total_timesteps"


def log_folder(run: str) -> str:
    """
    :param run: A run folder (holding ``logs/<algo>/<env>_1/``) or a log folder (holding a monitor file).
    :return: The folder holding the run's monitor file and ``progress.csv``.
    :raises FileNotFoundError: If no monitor file lies in or below ``run``.
    """
    if glob.glob(os.path.join(run, "*.monitor.csv*")):
        return run
    found = sorted(glob.glob(os.path.join(run, "logs", "*", "*_1", "*.monitor.csv*")))
    if not found:
        raise FileNotFoundError(f"no monitor file in {run} nor in {run}/logs/<algo>/<env>_1/")
    return os.path.dirname(found[0])


def window_end(steps: pd.Series, window: int) -> pd.Series:
    """:return: For each step count, the last step of the window of ``window`` steps that holds it."""
    return (steps - 1) // window * window + window


def by_window(episodes: pd.DataFrame, window: int) -> DataFrameGroupBy:
    """
    :param episodes: Training episodes in order (SB3's monitor results; ``l`` is the length).
    :param window: Training steps per window.
    :return: The episodes grouped by the window in which they ended, keyed by the window's last step (``until``).
    :raises ValueError: If ``window`` is not positive.
    """
    if window < 1:
        raise ValueError(f"window must be >= 1, got {window}")
    return episodes.assign(until=window_end(episodes["l"].cumsum(), window)).groupby("until")


def course(run: str, window: int) -> pd.DataFrame:
    """
    :param run: A run folder or its log folder (:func:`log_folder`).
    :param window: Training steps per row.
    :return: One row per window, the columns of the module's docstring.
    """
    folder = log_folder(run)
    grouped = by_window(load_monitor_results(folder), window)
    frame = pd.DataFrame(
        {
            "episodes": grouped.size(),
            "return": grouped["r"].mean(),
            "cost": grouped["ep_cost"].mean(),
            "violating_share": grouped["ep_violations"].apply(lambda violations: float((violations > 0).mean())),
            "violations": grouped["ep_violations"].mean(),
        }
    )
    progress_path = os.path.join(folder, "progress.csv")
    if os.path.exists(progress_path):
        progress = pd.read_csv(progress_path)
        if LAMBDA_KEY in progress:
            logged = progress[[STEPS_KEY, LAMBDA_KEY]].dropna()
            ends = window_end(logged[STEPS_KEY], window)
            frame["lambda"] = logged.groupby(ends)[LAMBDA_KEY].last().reindex(frame.index)
    return frame


def number(value: float) -> str:
    """:return: ``value`` rounded to a whole number from 100 on, else to 3 significant digits; blank if missing."""
    if pd.isna(value):
        return ""
    return f"{value:.0f}" if abs(value) >= 100 else f"{value:.3g}"


def markdown(frame: pd.DataFrame) -> str:
    """:return: The frame as a markdown table, its index first (:func:`number` for the values)."""
    columns = [frame.index.name or "", *frame.columns]
    lines = ["| " + " | ".join(columns) + " |", "| ---: |" + " ---: |" * len(frame.columns)]
    for index, row in frame.iterrows():
        lines.append(f"| {index} | " + " | ".join(number(value) for value in row) + " |")
    return "\n".join(lines)


def main() -> None:
    parser = argparse.ArgumentParser(
        prog="python -m experiments.training_course",
        description=__doc__,
        formatter_class=argparse.RawDescriptionHelpFormatter,
    )
    parser.add_argument("runs", nargs="+", help="run folders (or their log folders)")
    parser.add_argument("--window", type=int, default=10_000, help="training steps per row")
    args = parser.parse_args()
    if args.window < 1:
        parser.error(f"--window must be >= 1, got {args.window}")
    for run in args.runs:
        print(f"**{run}**\n\n{markdown(course(run, args.window))}\n")


if __name__ == "__main__":
    main()
