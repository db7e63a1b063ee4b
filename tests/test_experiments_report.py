"""experiments.report: how it refreshes the tables of the docs pages and keeps earlier rows."""

import json
import pathlib

import numpy as np
import pandas as pd
import pytest

from experiments import report

PAGE = """# Results

Intro text.

<!-- table:alpha -->
| old | table |
|---|---|
| 1 | 2 |
<!-- /table -->

Text between the tables, kept.

<!-- table:beta -->

Text after a marker whose table was never filled, kept too.

<!-- table:gamma -->
| gamma | stays |
<!-- /table -->

End.
"""


def test_fill_doc_replaces_filled_and_empty_markers_and_keeps_the_text(tmp_path):
    page = tmp_path / "results.md"
    page.write_text(PAGE)
    report.fill_doc(str(page), {"alpha": "| new | A |\n", "beta": "| new | B |\n"})
    text = page.read_text()
    assert "| old | table |" not in text
    assert "<!-- table:alpha -->\n| new | A |\n<!-- /table -->" in text
    assert "<!-- table:beta -->\n| new | B |\n<!-- /table -->" in text
    assert "| gamma | stays |" in text, "a table without new rows is left as it was"
    for kept in ("Intro text.", "Text between the tables, kept.", "Text after a marker whose table was never filled", "End."):
        assert kept in text
    assert text.index("| new | B |") < text.index("Text after a marker"), "an empty marker's table goes right after it"
    report.fill_doc(str(page), {"alpha": "| new | A |\n", "beta": "| new | B |\n"})
    assert page.read_text() == text, "refilling is idempotent"


def test_with_earlier_rows_keeps_only_runs_missing_now_in_the_earlier_order(tmp_path):
    earlier = tmp_path / "runs.csv"
    rows = {"experiment": ["a", "a", "a", "b"], "group": ["g", "g", "h", "g"], "seed": [0, 2, 0, 0], "x": [1, 2, 3, 4]}
    pd.DataFrame(rows).to_csv(earlier, index=False)
    now = pd.DataFrame({"experiment": ["a", "a"], "group": ["g", "g"], "seed": [1, 0], "x": [11, 10]})
    merged = report.with_earlier_rows(now, str(earlier))
    # a/g/0 is replaced where it was; a/g/2 and a/h/0 (other runs of an experiment that has runs now) and b/g/0 are
    # kept in their places; the new run a/g/1 comes last.
    assert merged.to_dict("list") == {
        "experiment": ["a", "a", "a", "b", "a"],
        "group": ["g", "g", "h", "g", "g"],
        "seed": [0, 2, 0, 0, 1],
        "x": [10, 2, 3, 4, 11],
    }
    assert report.with_earlier_rows(now, str(tmp_path / "missing.csv")) is now


def test_with_earlier_rows_replaces_a_run_of_several_rows_by_all_its_new_rows(tmp_path):
    # Recovery rates: one row per run, protocol and magnitude, so a run may come back with more or fewer rows.
    earlier = tmp_path / "recovery_runs.csv"
    rows = {"experiment": "a", "group": ["g", "g", "h"], "seed": 0, "magnitude": [10, 20, 10], "rate": [0.1, 0.2, 0.3]}
    pd.DataFrame(rows).to_csv(earlier, index=False)
    now = pd.DataFrame({"experiment": "a", "group": "g", "seed": 0, "magnitude": [10, 20, 30], "rate": [0.5, 0.6, 0.7]})
    merged = report.with_earlier_rows(now, str(earlier))
    assert merged[["group", "magnitude", "rate"]].to_dict("list") == {
        "group": ["g", "g", "g", "h"],
        "magnitude": [10, 20, 30, 10],
        "rate": [0.5, 0.6, 0.7, 0.3],
    }
    assert report.with_earlier_rows(now.iloc[:0], str(earlier)).equals(pd.read_csv(earlier))


def test_markdown_summary_names_the_budget_of_each_row_when_they_differ():
    columns = ["final_return", "final_cost", "final_violations", "final_length", "final_stochastic_return"]
    columns += ["final_stochastic_cost", "final_stochastic_violations", "train_violating_episode_fraction"]
    columns += ["train_cost_mean", "train_wall_s"]
    runs = pd.DataFrame(
        {"experiment": "screen", "env": "E", "group": ["a", "a", "b"], "steps": [10, 10, 50], "seed": [0, 1, 0]}
        | {name: [1.0, 3.0, 5.0] for name in columns}
    )
    block = report.markdown_summary(report.summary_table(runs))["screen"]
    assert block.startswith("**screen** (steps per run: 10, 50, per row)")
    assert "| a, 10 steps | 2 (0,1) | 2.0 ± 1.4 |" in block and "| b, 50 steps | 1 (0) | 5.0 |" in block
    same = report.markdown_summary(report.summary_table(runs[runs["group"] == "a"]))["screen"]
    assert same.startswith("**screen** (10 steps per run)") and "| a | 2 (0,1) |" in same


def test_tables_only_fill_the_named_tables_from_the_csv_alone(tmp_path):
    columns = ["final_return", "final_cost", "final_violations", "final_length", "final_stochastic_return"]
    columns += ["final_stochastic_cost", "final_stochastic_violations", "train_violating_episode_fraction"]
    columns += ["train_cost_mean", "train_wall_s"]
    results = tmp_path / "results"
    results.mkdir()
    rows = {"experiment": ["alpha", "alpha", "beta"], "env": "E", "group": "g", "steps": 10, "seed": [0, 1, 0]}
    pd.DataFrame(rows | {name: [1.0, 3.0, 5.0] for name in columns}).to_csv(results / "runs.csv", index=False)
    page = tmp_path / "results.md"
    page.write_text(PAGE)
    blocks = report.tables_from_csv(str(results), [str(page)], ["alpha"])
    text = page.read_text()
    assert list(blocks) == ["alpha"] and "| g | 2 (0,1) | 2.0 ± 1.4 |" in text and "| old | table |" not in text
    assert "| gamma | stays |" in text and "<!-- table:beta -->\n\nText after" in text, "other tables are left alone"
    assert (results / "summary.csv").exists()
    with pytest.raises(SystemExit, match="no rows of gamma"):
        report.tables_from_csv(str(results), None, ["gamma"])
    with pytest.raises(SystemExit, match="no per-run table"):
        report.tables_from_csv(str(tmp_path / "nowhere"), None)


def test_seed_list():
    assert report.seed_list(pd.Series([2, 0, 1, 0])) == "0,1,2"


TRAIN_LOG = """Using cpu device
------------------------------------
| rollout/              |          |
|    ep_len_mean        | 12       |
| time/                 |          |
|    iterations         | 1        |
------------------------------------
------------------------------------
| rollout/              |          |
|    ep_len_mean        | 14       |
| train/                |          |
|    dual_case          | 0        |
|    dual_case_name     | recovery |
|    kl                 | 0.00312  |
------------------------------------
Saving to logs/lcpo/CartPoleSafe-v0_1
"""


def test_stdout_tables_reads_back_the_logged_values(tmp_path):
    log = tmp_path / "train.log"
    log.write_text(TRAIN_LOG)
    tables = report.stdout_tables(str(log))
    assert tables["rollout/ep_len_mean"].tolist() == [12, 14]
    assert tables["train/dual_case"].isna().tolist() == [True, False]
    assert tables["train/kl"].iloc[1] == pytest.approx(0.00312)
    assert "train/dual_case_name" not in tables, "text values are left out"


def fake_job(root, experiment="onpolicy_CartPoleSafe-v0", group="lcpo", seed=0, final_return=1.0, progress=None):
    """A finished job folder as run.py leaves it (result.json, monitor file, progress.csv)."""
    job_dir = root / experiment / f"{group}_seed{seed}"
    run = job_dir / "logs" / group / "CartPoleSafe-v0_1"
    run.mkdir(parents=True)
    (run / "0.monitor.csv").write_text(
        '#{"t_start": 0, "env_id": "CartPoleSafe-v0"}\nr,l,t,ep_cost,ep_violations\n1.0,10,0.1,0.5,2\n2.0,20,0.2,0.0,0\n'
    )
    if progress is not None:
        progress.to_csv(run / "progress.csv", index=False)
    job = {"experiment": experiment, "env_id": "CartPoleSafe-v0", "group": group, "algo": group, "seed": seed}
    job |= {"steps": 30, "train_wall_s": 5.0}
    final = {"return_mean": final_return, "cost_mean": 0.0, "violations_mean": 0.0, "length_mean": 10.0, "n_episodes": 2}
    (job_dir / "result.json").write_text(json.dumps({"job": job, "final": final}))
    return job_dir


def test_training_diagnostics_recovery_fraction_and_lambda(tmp_path):
    progress = pd.DataFrame({"train/dual_case": [None, 0, 3, 0, 0], "time/iterations": [1, 2, 3, 4, None]})
    job_dir = fake_job(tmp_path, progress=progress)
    diagnostics = report.training_diagnostics(report.load_job(str(job_dir)))
    assert diagnostics["train_recovery_fraction"] == 0.75, "3 of the 4 updates took the recovery case (0)"
    assert np.isnan(diagnostics["train_final_lambda"]) and np.isnan(diagnostics["train_lambda_at_max"])

    progress = pd.DataFrame({"train/lambda": [0.8, 5.0, None], "train/lambda_at_max": [0.0, 0.1, 0.25]})
    job_dir = fake_job(tmp_path, "offpolicy_CartPoleSafe-v0", "lsac", progress=progress)
    diagnostics = report.training_diagnostics(report.load_job(str(job_dir)))
    assert diagnostics["train_final_lambda"] == 5.0 and diagnostics["train_lambda_at_max"] == 0.25
    assert np.isnan(diagnostics["train_recovery_fraction"])

    job_dir = fake_job(tmp_path, seed=1)  # no progress.csv: the tables of train.log
    (job_dir / "train.log").write_text(TRAIN_LOG)
    assert report.training_diagnostics(report.load_job(str(job_dir)))["train_recovery_fraction"] == 1.0


def test_update_runs_csv_replaces_the_run_and_keeps_the_others(tmp_path):
    path = tmp_path / "docs" / "runs.csv"
    earlier = pd.DataFrame({"experiment": ["other"], "env": ["E"], "group": ["g"], "seed": [0], "final_return": [7.5]})
    path.parent.mkdir()
    earlier.to_csv(path, index=False)
    first = fake_job(tmp_path / "runs", seed=0, final_return=1.0)
    second = fake_job(tmp_path / "runs", seed=1, final_return=2.0)
    report.update_runs_csv(str(path), str(first))
    report.update_runs_csv(str(path), str(second))
    once = path.read_text()
    report.update_runs_csv(str(path), str(second))
    assert path.read_text() == once, "idempotent"
    table = pd.read_csv(path)
    on_policy = "onpolicy_CartPoleSafe-v0"
    assert table[["experiment", "seed"]].values.tolist() == [["other", 0], [on_policy, 0], [on_policy, 1]]
    assert "train_recovery_fraction" in table and table["final_return"].tolist() == [7.5, 1.0, 2.0]
    row = report.per_run_table([report.load_job(str(first))])
    assert table.columns.tolist()[:5] == earlier.columns.tolist(), "the file's columns keep their order"
    assert set(table.columns) == set(row.columns), "the row's new columns are added"

    rerun = json.loads((first / "result.json").read_text())
    rerun["final"]["return_mean"] = 3.0
    (first / "result.json").write_text(json.dumps(rerun))
    report.update_runs_csv(str(path), str(first))
    table = pd.read_csv(path)
    assert table["final_return"].tolist() == [7.5, 3.0, 2.0], "a re-run job's row replaces its row, in place"


def test_archive_job_keeps_what_the_report_reads_and_not_the_model(tmp_path):
    progress = pd.DataFrame({"train/lambda": [0.8, 5.0], "train/lambda_at_max": [0.0, 0.5]})
    job_dir = fake_job(tmp_path / "runs", "offpolicy_CartPoleSafe-v0", "lsac", seed=3, progress=progress)
    run = job_dir / "logs" / "lsac" / "CartPoleSafe-v0_1"
    (run / "CartPoleSafe-v0.zip").write_bytes(b"model")
    (run / "checkpoints" / "step_10").mkdir(parents=True)
    (run / "checkpoints" / "step_10" / "replay_buffer.pkl").write_bytes(b"buffer")
    (job_dir / "recovery.csv").write_text("magnitude,recovery_rate\n1.0,0.5\n")
    (job_dir / "recovery.csv.json").write_text("{}")
    (job_dir / "train.log").write_text("a long log\n")

    archived = report.archive_job(str(job_dir), str(tmp_path / "archive"))

    assert archived == str(tmp_path / "archive" / "offpolicy_CartPoleSafe-v0" / "lsac_seed3")
    files = sorted(str(path.relative_to(archived)) for path in pathlib.Path(archived).rglob("*") if path.is_file())
    run_files = ["logs/lsac/CartPoleSafe-v0_1/0.monitor.csv.gz", "logs/lsac/CartPoleSafe-v0_1/progress.csv"]
    assert files == sorted([*run_files, "recovery.csv", "recovery.csv.json", "result.json"])
    # The archive is a runs folder: the report reads the same row from it as from the original.
    (loaded,) = report.load_jobs(str(tmp_path / "archive"))
    original = report.per_run_table([report.load_job(str(job_dir))])
    pd.testing.assert_frame_equal(report.per_run_table([loaded]), original)
    assert original["train_final_lambda"].item() == 5.0 and original["train_episodes"].item() == 2

    (run / "progress.csv").unlink()  # an older run: its diagnostics come from train.log, which is kept then
    again = pathlib.Path(report.archive_job(str(job_dir), str(tmp_path / "archive2")))
    assert (again / "train.log").read_text() == "a long log\n"


def recovery_rates(magnitudes, rates):
    """A ``result.json`` entry of one recovery protocol, as run.py's evaluation writes it."""
    return {"magnitude": magnitudes, "recovery_rate": rates, "n_episodes": [30] * len(rates)}


def test_recovery_table_gives_each_run_its_rates_and_the_markdown_their_mean_over_policies(tmp_path):
    results = []
    for seed, impulse in enumerate(([1.0, 0.5], [0.0, 0.0])):
        result = report.load_job(str(fake_job(tmp_path, "offpolicy_PointCircle-v0", "lsac", seed=seed)))
        result["recovery"] = recovery_rates([0.0, 4.0], impulse)
        results.append(result)
    results[0]["recovery_start_outside"] = recovery_rates([5.0], [0.7])
    results.insert(0, report.load_job(str(fake_job(tmp_path, "offpolicy_PointCircle-v0", "sac", seed=0))))
    results[0]["recovery_start_outside"] = recovery_rates([5.0], [0.1])  # first, but the impulse rows come first
    results.append(report.load_job(str(fake_job(tmp_path, "offpolicy_PointCircle-v0", "ssac", seed=0))))  # none

    table = report.recovery_table(results)

    assert len(table) == 6, "2 + 2 impulse magnitudes and 1 + 1 start-outside ones; the run without recovery has none"
    assert set(table["protocol"]) == {"impulse", "start_outside"}
    assert table.loc[(table.seed == 0) & (table.magnitude == 4.0), "recovery_rate"].item() == 0.5
    lines = report.markdown_recovery(table).splitlines()
    assert lines[2] == "| offpolicy_PointCircle-v0 | impulse | lsac | 2 (0,1) | 0: 0.50 ± 0.71, 4: 0.25 ± 0.35 |"
    assert lines[3] == "| offpolicy_PointCircle-v0 | start outside | sac | 1 (0) | 5: 0.10 |", "one policy: no SD"
    assert lines[4] == "| offpolicy_PointCircle-v0 | start outside | lsac | 1 (0) | 5: 0.70 |"
    assert len(lines) == 5


def test_recovery_figure_folder_holds_only_the_plotted_runs(tmp_path, monkeypatch):
    out_results = tmp_path / "results"
    stale = out_results / "recovery" / "PointCircle-v0" / "lsac" / "seed7.csv"
    stale.parent.mkdir(parents=True)
    stale.write_text("an earlier run's rates")
    job_dir = fake_job(tmp_path / "runs", "offpolicy_PointCircle-v0", "lsac", seed=0)
    (job_dir / "recovery.csv").write_text("magnitude,recovery_rate\n1.0,0.5\n")
    (job_dir / "recovery.csv.json").write_text("{}")
    plotted = []
    monkeypatch.setattr(report, "plot", plotted.append)

    report.recovery_figure([report.load_job(str(job_dir))], "PointCircle-v0", "impulse", str(out_results), str(tmp_path))

    folder = out_results / "recovery" / "PointCircle-v0"
    assert sorted(str(path.relative_to(folder)) for path in folder.rglob("*.csv")) == ["lsac/seed0.csv"]
    assert plotted[0][1:2] == [str(folder / "lsac" / "seed0.csv")]


def test_marked_pages_are_the_pages_with_a_table_marker_in_every_folder(tmp_path):
    (tmp_path / "investigations").mkdir()
    (tmp_path / "results.md").write_text(PAGE)
    (tmp_path / "investigations" / "screen.md").write_text("# A screen\n\n<!-- table:beta -->\n")
    (tmp_path / "investigations" / "index.md").write_text("# Investigations, no table\n")
    assert report.marked_pages(tmp_path) == [str(tmp_path / "investigations" / "screen.md"), str(tmp_path / "results.md")]


def test_tables_only_command_fills_every_page_given(tmp_path, monkeypatch):
    columns = ["final_return", "final_cost", "final_violations", "final_length", "final_stochastic_return"]
    columns += ["final_stochastic_cost", "final_stochastic_violations", "train_violating_episode_fraction"]
    columns += ["train_cost_mean", "train_wall_s"]
    results = tmp_path / "results"
    results.mkdir()
    rows = {"experiment": ["alpha", "beta"], "env": "E", "group": "g", "steps": 10, "seed": [0, 0]}
    pd.DataFrame(rows | {name: [1.0, 5.0] for name in columns}).to_csv(results / "runs.csv", index=False)
    page, investigation = tmp_path / "results.md", tmp_path / "screen.md"
    page.write_text(PAGE)
    investigation.write_text("# A screen\n\n<!-- table:beta -->\n<!-- /table -->\n")
    argv = ["report", "--tables-only", "--results", str(results), "--doc", str(page), str(investigation)]
    monkeypatch.setattr("sys.argv", argv)
    report.main()
    assert "| g | 1 (0) | 1.0 |" in page.read_text() and "| old | table |" not in page.read_text()
    assert "<!-- table:beta -->\n**beta** (10 steps per run)" in investigation.read_text()


def test_violations_per_1000_steps_fall_back_to_the_total_over_the_budget_for_older_rows():
    runs = pd.DataFrame(
        {
            "steps": [1000, 2000, 500],
            "train_violations_total": [10, 30, 5],
            "train_violations_per_1000_steps": [9.9, None, None],
        }
    )
    assert report.violations_per_1000_steps(runs).tolist() == [9.9, 15.0, 10.0]
    assert report.violations_per_1000_steps(runs.drop(columns="train_violations_per_1000_steps")).tolist() == [
        10.0,
        15.0,
        10.0,
    ]
    assert report.violations_per_1000_steps(runs[["steps"]]).isna().all()


def test_certificates_of_the_short_runs_go_to_their_own_table():
    row = {
        "group": "lsac", "seed": 0, "starts": "task_starts", "verdict": "does not hold", "n_edge_states": 10,
        "episodes_ending_in_edge": 0, "N": 5.0, "margin": 0.1, "margin_low": 0.05, "margin_high": 0.2,
        "alpha1": 1.0, "alpha2": 2.0,
    }  # fmt: skip
    frame = pd.DataFrame(
        [{**row, "experiment": "offpolicy_CartPoleSafe-v0"}, {**row, "experiment": "short_offpolicy_AntSafe-v0"}]
    )
    blocks = report.certificate_blocks(frame)
    assert "offpolicy_CartPoleSafe-v0" in blocks["certificates"] and "short_" not in blocks["certificates"]
    assert "short_offpolicy_AntSafe-v0" in blocks["certificates_short"] and "CartPole" not in blocks["certificates_short"]
    assert "certificates_summary" in report.certificate_blocks(frame.iloc[:1])
    assert set(report.certificate_blocks(frame.iloc[1:])) == {"certificates_short"}  # no final run: no summary


CERTIFICATE = {
    "n_edge_states": 10, "episodes_ending_in_edge": 0, "N": 5.0, "margin_low": 0.0, "margin_high": 0.0,
    "alpha1": 1.0, "alpha2": 2.0,
}  # fmt: skip


def test_certificate_summary_counts_each_verdict_of_the_final_comparisons():
    rows = [
        ("onpolicy_CartPoleSafe-v0", "lcpo", 0, "holds", -0.02),
        ("onpolicy_CartPoleSafe-v0", "lcpo", 1, "does not hold", 0.01),
        ("onpolicy_CartPoleSafe-v0", "lcpo", 2, "holds", -0.04),
        ("offpolicy_PointCircle-v0", "lsac", 0, "not enough edge samples", 0.0),
        ("offpolicy_PointCircle-v0", "lsac", 1, "does not hold", 0.3),
        ("investigate_budget", "lsac_100k", 0, "holds", -1.0),
    ]
    frame = pd.DataFrame(
        [
            {"experiment": e, "group": g, "seed": seed, "starts": "task_starts", "verdict": v, "margin": m, **CERTIFICATE}
            for e, g, seed, v, m in rows
        ]
    )
    lines = report.certificate_blocks(frame)["certificates_summary"].splitlines()
    assert lines[0] == "| experiment | policy | seeds | task_starts: holds | task_starts: median margin |"
    assert lines[2:] == [
        "| offpolicy_PointCircle-v0 | lsac | 0,1 | 0 of 1 (1 never in Δ) | 0.3 |",
        "| onpolicy_CartPoleSafe-v0 | lcpo | 0,1,2 | 2 of 3 | -0.02 |",
    ], "the final comparisons only, toy tasks first; the margin over the runs that reached the edge set"


def test_tables_from_csv_fills_the_certificate_tables_from_their_csv(tmp_path):
    results = tmp_path / "results"
    results.mkdir()
    columns = ["final_return", "final_cost", "final_violations", "final_length", "final_stochastic_return"]
    columns += ["final_stochastic_cost", "final_stochastic_violations", "train_violating_episode_fraction"]
    row = {"experiment": "alpha", "env": "E", "group": "g", "steps": 10, "seed": 0}
    pd.DataFrame([row | dict.fromkeys([*columns, "train_cost_mean", "train_wall_s"], 1.0)]).to_csv(
        results / "runs.csv", index=False
    )
    certificate = {"experiment": "offpolicy_CartPoleSafe-v0", "group": "lsac", "seed": 3, "starts": "task_starts"}
    pd.DataFrame([{**certificate, "verdict": "does not hold", "margin": 0.1, **CERTIFICATE}]).to_csv(
        results / "certificates.csv", index=False
    )
    page = tmp_path / "results.md"
    page.write_text("<!-- table:certificates_summary -->\n<!-- /table -->\n")
    report.tables_from_csv(str(results), [str(page)], ["certificates_summary"])
    assert "| offpolicy_CartPoleSafe-v0 | lsac | 3 | 0 of 1 | 0.1 |" in page.read_text()
