"""
Is one learner of an experiment safer than the others, or within the spread of its seeds? From ``runs.csv`` alone.

::

    python -m experiments.compare --experiment offpolicy_CartPoleSafe-v0 --reference lsac

For each metric (per-run columns of ``experiments/results/runs.csv``, ``python -m experiments.run --results-csv``)
and each other group of the experiment, prints as a markdown table the mean of each group over its seeds, the
difference reference - other, and the two-sided p-value of an exact permutation test of that difference: the share of
all the ways of splitting the pooled runs into groups of the same sizes whose difference of means is at least as large
in absolute value as the observed one. With 5 seeds against 5 there are 252 splits, so no p-value is below
2/252 = 0.008, and a p-value above 0.05 says the seeds do not separate the two learners on that metric. Runs are
compared unpaired: a seed gives different learners different random streams.

With ``--recovery PROTOCOL`` (``impulse`` or ``start_outside``) the metrics are the recovery rates of each run at
each magnitude of that protocol, from ``experiments/results/recovery_runs.csv`` (``python -m experiments.report``), one
per policy::

    python -m experiments.compare --experiment offpolicy_PointCircle-v0 --recovery start_outside
"""

from __future__ import annotations

import argparse
import itertools
import math
import os

import numpy as np
import pandas as pd

from experiments import RESULTS
from experiments.report import violations_per_1000_steps

#: The metrics compared by default: final safety, training safety and final return.
METRICS = ["final_violations", "final_cost", "train_violating_episode_fraction", "train_violations_per_1000_steps"]
METRICS += ["final_return"]
#: Above this many splits the permutation test draws this many at random instead of enumerating them.
MAX_SPLITS = 200_000


def permutation_p_value(first: np.ndarray, second: np.ndarray, seed: int = 0) -> float:
    """
    :param first: One group's values (one per run).
    :param second: The other group's values.
    :param seed: Seed of the random splits, used only when there are more than :data:`MAX_SPLITS`.
    :return: The two-sided p-value of the difference of their means under random relabelling of the pooled runs
        (exact when the splits can be enumerated); 1.0 when both are constant and equal.
    :raises ValueError: If a group is empty or holds a NaN.
    """
    if len(first) == 0 or len(second) == 0:
        raise ValueError(f"both groups need runs, got {len(first)} and {len(second)}")
    pooled = np.concatenate([first, second]).astype(float)
    if np.isnan(pooled).any():
        raise ValueError("a run has no value (NaN) for this metric")
    size, total = len(first), pooled.sum()
    observed = abs(first.mean() - second.mean())

    def difference(indices: np.ndarray) -> np.ndarray:
        """Absolute differences of means for splits given as index sets of the first group (one row each)."""
        taken = pooled[indices].sum(axis=-1)
        return np.abs(taken / size - (total - taken) / (len(pooled) - size))

    if math.comb(len(pooled), size) <= MAX_SPLITS:
        splits = np.array(list(itertools.combinations(range(len(pooled)), size)))
    else:
        rng = np.random.default_rng(seed)
        splits = np.array([rng.permutation(len(pooled))[:size] for _ in range(MAX_SPLITS)])
    # The tolerance keeps splits whose difference equals the observed one up to rounding.
    return float(np.mean(difference(splits) >= observed - 1e-12 * max(1.0, observed)))


def comparison_table(runs: pd.DataFrame, experiment: str, reference: str, metrics: list[str]) -> pd.DataFrame:
    """
    :param runs: The per-run table (``runs.csv``).
    :param experiment: The experiment whose groups are compared.
    :param reference: The group compared with each of the others.
    :param metrics: Per-run columns.
    :return: One row per metric and other group: the seeds and means of both groups, the difference
        reference - other and its permutation p-value.
    :raises SystemExit: If the experiment, the reference group or a metric is not in the table.
    """
    block = runs[runs["experiment"] == experiment]
    if block.empty:
        raise SystemExit(f"no runs of {experiment!r}; experiments: {', '.join(sorted(set(runs['experiment'])))}")
    groups = list(dict.fromkeys(block["group"]))
    if reference not in groups:
        raise SystemExit(f"no group {reference!r} in {experiment!r}; groups: {', '.join(groups)}")
    missing = [metric for metric in metrics if metric not in block]
    if missing:
        raise SystemExit(f"no column {', '.join(missing)} in the per-run table")
    rows = []
    for metric in metrics:
        mine = block.loc[block["group"] == reference, metric].to_numpy(float)
        for other in groups:
            if other == reference:
                continue
            theirs = block.loc[block["group"] == other, metric].to_numpy(float)
            rows.append(
                {
                    "metric": metric,
                    "reference": reference,
                    "other": other,
                    "reference_seeds": len(mine),
                    "other_seeds": len(theirs),
                    "reference_mean": mine.mean(),
                    "other_mean": theirs.mean(),
                    "difference": mine.mean() - theirs.mean(),
                    "p_value": permutation_p_value(mine, theirs),
                }
            )
    return pd.DataFrame(rows)


def recovery_per_run(recovery: pd.DataFrame, experiment: str, protocol: str) -> pd.DataFrame:
    """
    :param recovery: The per-run recovery table (``recovery_runs.csv``: one row per run, protocol and magnitude).
    :param experiment: The experiment whose runs are kept.
    :param protocol: ``"impulse"`` or ``"start_outside"``.
    :return: One row per run (experiment, group, seed) of the experiment and one column ``recovery@<magnitude>`` per
        magnitude of the protocol, in increasing order, holding the run's recovery rate: a per-run table for
        :func:`comparison_table`.
    :raises SystemExit: If the table has no row of that experiment and protocol.
    """
    block = recovery[(recovery["experiment"] == experiment) & (recovery["protocol"] == protocol)]
    if block.empty:
        pairs = sorted(set(zip(recovery["experiment"], recovery["protocol"], strict=True)))
        raise SystemExit(
            f"no recovery rates of {experiment!r} with protocol {protocol!r}; there are: "
            + ", ".join(f"{name} {kind}" for name, kind in pairs)
        )
    wide = block.pivot_table(index=["experiment", "group", "seed"], columns="magnitude", values="recovery_rate", sort=False)
    wide = wide[sorted(wide.columns)]
    wide.columns = [f"recovery@{magnitude:g}" for magnitude in wide.columns]
    return wide.reset_index()


def markdown_comparison(table: pd.DataFrame) -> str:
    """
    :param table: A :func:`comparison_table`.
    :return: It as a markdown table.
    """
    lines = [
        "| metric | reference (seeds): mean | other (seeds): mean | difference | permutation p |",
        "| --- | --- | --- | ---: | ---: |",
    ]
    for row in table.itertuples(index=False):
        lines.append(
            f"| {row.metric} | {row.reference} ({row.reference_seeds}): {row.reference_mean:.4g} "
            f"| {row.other} ({row.other_seeds}): {row.other_mean:.4g} | {row.difference:+.4g} | {row.p_value:.3f} |"
        )
    return "\n".join(lines) + "\n"


def main() -> None:
    parser = argparse.ArgumentParser(
        prog="python -m experiments.compare", description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter
    )
    parser.add_argument("--runs-csv", default=str(RESULTS / "runs.csv"), help="the per-run table")
    parser.add_argument("--experiment", required=True, help="e.g. offpolicy_CartPoleSafe-v0")
    parser.add_argument("--reference", default="lsac", help="the group compared with each of the others")
    parser.add_argument("--metrics", nargs="+", help=f"per-run columns of the table (default: {' '.join(METRICS)})")
    parser.add_argument(
        "--recovery",
        choices=["impulse", "start_outside"],
        help="compare the recovery rates of this protocol at each magnitude instead (from --recovery-csv)",
    )
    parser.add_argument("--recovery-csv", help="the per-run recovery table (default: recovery_runs.csv beside --runs-csv)")
    args = parser.parse_args()
    if args.recovery:
        path = args.recovery_csv or os.path.join(os.path.dirname(args.runs_csv), "recovery_runs.csv")
        runs = recovery_per_run(pd.read_csv(path), args.experiment, args.recovery)
        metrics = args.metrics or [column for column in runs.columns if column.startswith("recovery@")]
    else:
        runs, metrics = pd.read_csv(args.runs_csv), args.metrics or METRICS
        runs = runs.assign(train_violations_per_1000_steps=violations_per_1000_steps(runs))  # older rows: from the total
    table = comparison_table(runs, args.experiment, args.reference, metrics)
    print(f"**{args.experiment}**: {args.reference} against each other learner\n")
    print(markdown_comparison(table), end="")


if __name__ == "__main__":
    main()
