"""The training course of a run (``experiments/training_course.py``): hand-built monitor files and progress logs."""

import gzip

import pandas as pd
import pytest

from experiments import training_course

HEADER = '#{"t_start": 0, "env_id": "SafetyBallRun-v0"}\nr,l,t,ep_cost,ep_violations\n'


def write_run(folder, episodes, progress=None, compress=False):
    """Write ``logs/lsac/SafetyBallRun-v0_1/`` under ``folder``: episodes (return, length, cost, violations)."""
    log = folder / "logs" / "lsac" / "SafetyBallRun-v0_1"
    log.mkdir(parents=True)
    text = HEADER + "\n".join(f"{r},{length},{i},{c},{v}" for i, (r, length, c, v) in enumerate(episodes))
    if compress:
        with gzip.open(log / "0.monitor.csv.gz", "wt") as file:
            file.write(text)
    else:
        (log / "0.monitor.csv").write_text(text)
    if progress is not None:
        pd.DataFrame(progress).to_csv(log / "progress.csv", index=False)
    return log


@pytest.mark.parametrize("compress", [False, True])
def test_course_sums_each_window_of_episodes_and_reads_the_multiplier_at_its_end(tmp_path, compress):
    # Episodes of 100 steps end at 100, 200, 300, 400: windows of 200 steps hold two each.
    episodes = [(10.0, 100, 0.0, 0), (30.0, 100, 4.0, 4), (50.0, 100, 2.0, 2), (70.0, 100, 0.0, 0)]
    progress = {
        "time/total_timesteps": [150, 200, 250, 400],
        "train/lambda": [1.0, 2.0, 5.0, 8.0],
        "rollout/ep_rew_mean": [0.0, 0.0, 0.0, 0.0],
    }
    write_run(tmp_path, episodes, progress, compress=compress)
    table = training_course.course(str(tmp_path), window=200)
    assert table.index.tolist() == [200, 400]
    assert table["episodes"].tolist() == [2, 2]
    assert table["return"].tolist() == pytest.approx([20.0, 60.0])
    assert table["cost"].tolist() == pytest.approx([2.0, 1.0])
    assert table["violating_share"].tolist() == pytest.approx([0.5, 0.5])
    assert table["violations"].tolist() == pytest.approx([2.0, 1.0])
    assert table["lambda"].tolist() == pytest.approx([2.0, 8.0]), "the last value logged in each window"


def test_a_learner_without_a_multiplier_has_no_lambda_column_and_a_window_without_a_log_is_blank(tmp_path):
    log = write_run(tmp_path, [(1.0, 100, 0.0, 0), (1.0, 100, 0.0, 0)], {"time/total_timesteps": [100], "x": [0]})
    assert "lambda" not in training_course.course(str(log), window=100)
    (log / "progress.csv").write_text("time/total_timesteps,train/lambda\n100,3.0\n")
    table = training_course.course(str(log), window=100)
    assert table["lambda"].iloc[0] == 3.0 and pd.isna(table["lambda"].iloc[1])
    assert training_course.markdown(table).splitlines()[-1] == "| 200 | 1 | 1 | 0 | 0 | 0 |  |"


def test_bad_input_names_what_is_wrong(tmp_path):
    with pytest.raises(FileNotFoundError, match="no monitor file"):
        training_course.course(str(tmp_path), window=100)
    write_run(tmp_path, [(1.0, 100, 0.0, 0)])
    with pytest.raises(ValueError, match="window must be >= 1"):
        training_course.course(str(tmp_path), window=0)


def test_markdown_rounds_large_values_to_whole_numbers():
    frame = pd.DataFrame({"return": [1561.2, 0.8812]}, index=pd.Index([5000, 10000], name="until"))
    assert training_course.markdown(frame).splitlines()[2:] == ["| 5000 | 1561 |", "| 10000 | 0.881 |"]
