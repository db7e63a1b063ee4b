"""experiments.compare: the exact permutation test between the learners of an experiment."""

import numpy as np
import pandas as pd
import pytest

from experiments import compare


def test_permutation_p_value_counts_the_splits_as_extreme_as_the_observed_one():
    # 3 against 3: 20 splits, and only the observed one and its mirror separate the zeros from the ones.
    assert compare.permutation_p_value(np.zeros(3), np.ones(3)) == pytest.approx(2 / 20)
    assert compare.permutation_p_value(np.ones(3), np.zeros(3)) == pytest.approx(2 / 20), "two-sided"
    assert compare.permutation_p_value(np.full(4, 2.5), np.full(3, 2.5)) == 1.0, "no difference"
    # 1 against 3 (values 0 | 1, 2, 3): |0 - 2| = 2 is reached by the split {0} and by {3} (|3 - 1| = 2): 2 of 4.
    assert compare.permutation_p_value(np.array([0.0]), np.array([1.0, 2.0, 3.0])) == pytest.approx(2 / 4)
    # Decimal values: the mirror split's difference, summed in another order, still counts (2 of 6 splits).
    assert compare.permutation_p_value(np.array([0.1, 0.2]), np.array([0.3, 0.1 + 0.2])) == pytest.approx(2 / 6)


def test_permutation_p_value_draws_splits_when_there_are_too_many_to_enumerate(monkeypatch):
    rng = np.random.default_rng(1)
    first, second = rng.normal(0.0, 1.0, 6), rng.normal(1.0, 1.0, 6)
    exact = compare.permutation_p_value(first, second)
    monkeypatch.setattr(compare, "MAX_SPLITS", 400)  # 924 splits: drawn at random now
    assert compare.permutation_p_value(first, second) == pytest.approx(exact, abs=0.06)


def test_permutation_p_value_refuses_missing_values():
    with pytest.raises(ValueError, match="NaN"):
        compare.permutation_p_value(np.array([1.0, np.nan]), np.array([0.0]))
    with pytest.raises(ValueError, match="both groups need runs, got 0 and 1"):
        compare.permutation_p_value(np.array([]), np.array([0.0]))


def test_comparison_table_compares_the_reference_with_each_other_group():
    runs = pd.DataFrame(
        {
            "experiment": ["e"] * 7 + ["other"],
            "group": ["lsac"] * 3 + ["sac"] * 3 + ["ssac", "lsac"],
            "final_violations": [0.0, 0.0, 0.0, 1.0, 1.0, 1.0, 4.0, 99.0],
        }
    )
    table = compare.comparison_table(runs, "e", "lsac", ["final_violations"])
    assert table["other"].tolist() == ["sac", "ssac"]
    assert table["difference"].tolist() == [-1.0, -4.0], "reference minus other; the other experiment's run is not used"
    assert table["p_value"].tolist() == pytest.approx([0.1, 0.25]), "one run of ssac: 1 of the 4 splits as extreme"
    assert "| final_violations | lsac (3): 0 | sac (3): 1 | -1 | 0.100 |" in compare.markdown_comparison(table)
    with pytest.raises(SystemExit, match="no group 'lcpo' in 'e'; groups: lsac, sac, ssac"):
        compare.comparison_table(runs, "e", "lcpo", ["final_violations"])
    with pytest.raises(SystemExit, match="no runs of 'nope'"):
        compare.comparison_table(runs, "nope", "lsac", ["final_violations"])
    with pytest.raises(SystemExit, match="no column final_return"):
        compare.comparison_table(runs, "e", "lsac", ["final_return"])


def test_recovery_per_run_gives_one_column_per_magnitude_of_the_experiments_protocol():
    rows = [
        # experiment, group, seed, protocol, magnitude, rate
        ("e", "lsac", 0, "start_outside", 10.0, 0.9),
        ("e", "lsac", 0, "start_outside", 5.0, 1.0),
        ("e", "lsac", 1, "start_outside", 10.0, 0.7),
        ("e", "lsac", 1, "start_outside", 5.0, 0.8),
        ("e", "sac", 0, "start_outside", 10.0, 0.1),
        ("e", "sac", 0, "start_outside", 5.0, 0.2),
        ("e", "lsac", 0, "impulse", 2.0, 0.5),
        ("other", "lsac", 0, "start_outside", 3.5, 0.0),
    ]
    recovery = pd.DataFrame(rows, columns=["experiment", "group", "seed", "protocol", "magnitude", "recovery_rate"])
    wide = compare.recovery_per_run(recovery, "e", "start_outside")
    # The other experiment's magnitude (3.5) and the other protocol are not columns; magnitudes in increasing order.
    assert wide.columns.tolist() == ["experiment", "group", "seed", "recovery@5", "recovery@10"]
    assert wide.to_dict("list")["recovery@10"] == [0.9, 0.7, 0.1]
    table = compare.comparison_table(wide, "e", "lsac", ["recovery@5", "recovery@10"])
    assert table["difference"].tolist() == pytest.approx([0.7, 0.7])
    # 2 runs against 1: at 5, the splits {1.0, 0.8 | 0.2}, {1.0, 0.2 | 0.8}, {0.8, 0.2 | 1.0} differ by 0.7, 0.2, 0.5,
    # so only the observed one is as extreme (the same at 10).
    assert table["p_value"].tolist() == pytest.approx([1 / 3, 1 / 3])
    with pytest.raises(SystemExit, match="no recovery rates of 'e' with protocol 'kick'; there are: e impulse, e"):
        compare.recovery_per_run(recovery, "e", "kick")
