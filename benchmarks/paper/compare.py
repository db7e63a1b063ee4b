"""
Is one learner of an experiment safer than the others, or within the spread of its seeds? From ``runs.csv`` alone.

::

    python /work/main/benchmarks/paper/compare.py --experiment offpolicy_CartPoleSafe-v0 --reference lsac

For each metric (per-run columns of ``docs/results/runs.csv``, ``run.py --results-csv``) and each other group of the
experiment, prints as a markdown table the mean of each group over its seeds, the difference reference - other,
and the two-sided p-value of an exact permutation test of that difference: the share of all the ways of splitting
the pooled runs into groups of the same sizes whose difference of means is at least as large in absolute value as
the observed one. With 5 seeds against 5 there are 252 splits, so no p-value is below 2/252 = 0.008, and a p-value
above 0.05 says the seeds do not separate the two learners on that metric. Runs are compared unpaired: a seed
gives different learners different random streams.
"""

from __future__ import annotations

import argparse
import itertools
import math
import os

import numpy as np
import pandas as pd

#: The metrics compared by default: final safety, training safety and final return.
METRICS = ["final_violations", "final_cost", "train_violating_episode_fraction", "final_return"]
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
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    default_csv = os.path.join(os.path.dirname(os.path.abspath(__file__)), "..", "..", "docs", "results", "runs.csv")
    parser.add_argument("--runs-csv", default=os.path.normpath(default_csv), help="the per-run table")
    parser.add_argument("--experiment", required=True, help="e.g. offpolicy_CartPoleSafe-v0")
    parser.add_argument("--reference", default="lsac", help="the group compared with each of the others")
    parser.add_argument("--metrics", nargs="+", default=METRICS, help="per-run columns of the table")
    args = parser.parse_args()
    table = comparison_table(pd.read_csv(args.runs_csv), args.experiment, args.reference, args.metrics)
    print(f"**{args.experiment}**: {args.reference} against each other learner\n")
    print(markdown_comparison(table), end="")


if __name__ == "__main__":
    main()
