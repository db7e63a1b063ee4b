"""The plot command on the small fixture logs of tests/fixtures (see tests/fixtures/make_fixtures.py)."""

from __future__ import annotations

import glob
import gzip
import os
import shutil
import subprocess
import sys

import numpy as np
import pandas as pd
import pytest

from sb3_lyapunov import cli, plot
from sb3_lyapunov.plot import band, find_runs, learning_bands, learning_note, main, recovery_bands

FIXTURES = os.path.join(os.path.dirname(os.path.abspath(__file__)), "fixtures")
LOGS = os.path.join(FIXTURES, "zoo_logs")
RECOVERY = os.path.join(FIXTURES, "recovery")
PNG_MAGIC = b"\x89PNG\r\n\x1a\n"


def test_runs_are_grouped_by_algorithm_folder():
    runs = find_runs(LOGS, "CartPoleSafe-v0")
    assert sorted(runs) == ["lsac", "sac"]
    assert [os.path.basename(p) for p in runs["lsac"]] == ["CartPoleSafe-v0_1", "CartPoleSafe-v0_2"]
    assert find_runs(LOGS, "PointCircle-v0") == {}
    assert list(find_runs(LOGS, "CartPoleSafe-v0", algos=["sac"])) == ["sac"]
    with pytest.raises(FileNotFoundError, match="does not exist"):
        find_runs("no/such/folder", "CartPoleSafe-v0")


def test_bands_from_monitor_files_and_evaluations():
    runs = find_runs(LOGS, "CartPoleSafe-v0")
    monitor = learning_bands(runs, "monitor")
    # Episode k of lsac run r: return 100 k + 10 r, cost max(3 - k, 0) / r: first episode mean 15 +/- 5, 2.25 +/- 0.75.
    first = monitor["return"]["lsac"]
    assert first.n_runs == 2 and first.x[0] == 250
    assert (first.mean[0], first.std[0]) == (pytest.approx(15.0), pytest.approx(5.0))
    assert (monitor["cost"]["lsac"].mean[0], monitor["cost"]["lsac"].std[0]) == (pytest.approx(2.25), pytest.approx(0.75))
    assert monitor["violations"]["lsac"].mean[0] == pytest.approx(4.0)
    assert "sac" in monitor["return"] and "sac" not in monitor["cost"]  # a plain Monitor has no cost

    evals = learning_bands(runs, "eval")
    # results of evaluation i: (10 i + r, 10 i - r) -> mean 10 i in both runs; costs (2 - 0.5 i, 1) -> 1.5 - 0.25 i.
    lsac = evals["return"]["lsac"]
    np.testing.assert_allclose(lsac.mean, (lsac.x - 500) / 50)
    np.testing.assert_allclose(lsac.std, 0.0, atol=1e-12)
    np.testing.assert_allclose(evals["cost"]["lsac"].mean, 1.5 - 0.25 * (lsac.x - 500) / 500)
    assert "sac" not in evals["cost"]
    # A moving average over 2 episodes: first point unchanged, the second the mean of the first two.
    smooth = learning_bands({"lsac": runs["lsac"][:1]}, "monitor", window=2, n_points=8)
    np.testing.assert_allclose(smooth["return"]["lsac"].mean[:2], [10.0, 60.0])
    with pytest.raises(ValueError, match="source"):
        learning_bands(runs, "tensorboard")


def test_a_gzip_compressed_monitor_file_reads_as_the_plain_one(tmp_path):
    """The experiments' archive keeps monitor files as ``0.monitor.csv.gz``; plots and reports read them the same."""
    run = find_runs(LOGS, "CartPoleSafe-v0")["lsac"][0]
    for name in glob.glob(os.path.join(run, "*.monitor.csv")):
        with open(name, "rb") as plain, gzip.open(tmp_path / (os.path.basename(name) + ".gz"), "wb") as packed:
            shutil.copyfileobj(plain, packed)
    assert glob.glob(str(tmp_path / "*.monitor.csv.gz"))
    expected, compressed = plot.load_monitor_run(run), plot.load_monitor_run(str(tmp_path))
    assert len(expected) > 0
    pd.testing.assert_frame_equal(compressed, expected)


def test_recovery_bands_average_the_seeds_of_a_folder():
    files = (("lsac", "seed1.csv"), ("lsac", "seed2.csv"), ("sac", "seed1.csv"))
    paths = [os.path.join(RECOVERY, algo, name) for algo, name in files]
    bands = recovery_bands(paths)
    np.testing.assert_allclose(bands["lsac"].x, [20, 40, 60, 80])
    np.testing.assert_allclose(bands["lsac"].mean, [1.0, 0.95, 0.85, 0.55])
    np.testing.assert_allclose(bands["lsac"].std, [0.0, 0.05, 0.05, 0.05])
    assert bands["sac"].n_runs == 1
    relabelled = recovery_bands(paths, labels=["A", "A", "B"])
    assert sorted(relabelled) == ["A", "B"]
    with pytest.raises(ValueError, match="labels"):
        recovery_bands(paths, labels=["A"])


def _is_image(path: str, magic: bytes) -> bool:
    with open(path, "rb") as file:
        head = file.read(len(magic))
    return head == magic and os.path.getsize(path) > 5000


def test_plot_commands_write_images(tmp_path, capsys):
    out = str(tmp_path / "curves.png")
    assert main(["learning", "-f", LOGS, "-e", "CartPoleSafe-v0", "--source", "monitor", "-w", "2", "-o", out]) == 0
    assert _is_image(out, PNG_MAGIC)
    assert "not recorded for sac" in capsys.readouterr().err

    pdf = str(tmp_path / "figs" / "recovery.pdf")
    csvs = [os.path.join(RECOVERY, "lsac", "seed1.csv"), os.path.join(RECOVERY, "lsac", "seed2.csv")]
    assert cli.main(["plot", "recovery", *csvs, "-o", pdf, "--title", "CartPole"]) == 0
    assert _is_image(pdf, b"%PDF")

    assert main(["learning", "-f", LOGS, "-e", "Ant-v5", "-o", str(tmp_path / "none.png")]) == 1
    assert not (tmp_path / "none.png").exists()


def test_python_dash_m_entry_point(tmp_path):
    out = tmp_path / "eval.png"
    command = [sys.executable, "-m", "sb3_lyapunov.plot", "learning", "-f", LOGS, "-e", "CartPoleSafe-v0", "--source", "eval"]
    completed = subprocess.run([*command, "-o", str(out)], capture_output=True, text=True, timeout=120, check=False)
    assert completed.returncode == 0, completed.stderr
    assert _is_image(str(out), PNG_MAGIC)


# --------------------------------------------------------------------------------------------------
# User mistakes: one line, never a traceback


def assert_one_error_line(err: str, message: str) -> None:
    """The command's stderr ends with one ``error:`` line holding ``message`` (after any warnings)."""
    lines = err.splitlines()
    assert lines and lines[-1].startswith("error: ") and message in lines[-1], err
    assert all(line.startswith("warning: ") for line in lines[:-1]), err


def _copy_logs(tmp_path) -> str:
    logs = str(tmp_path / "logs")
    shutil.copytree(LOGS, logs)
    return logs


def test_a_run_without_evaluations_is_skipped_with_a_warning_naming_it_and_the_flag(tmp_path, capsys):
    logs = _copy_logs(tmp_path)
    missing = os.path.join(logs, "lsac", "CartPoleSafe-v0_2")
    os.remove(os.path.join(missing, "evaluations.npz"))
    assert main(["learning", "-f", logs, "-e", "CartPoleSafe-v0", "--source", "eval", "-o", "curves.png"]) == 0
    err = capsys.readouterr().err
    assert f"warning: skipped {missing}: no evaluations.npz" in err and "--eval-freq" in err and "--source monitor" in err
    assert "Traceback" not in err and os.path.isfile("curves.png")


def test_nothing_to_draw_is_one_error_line_and_status_1(tmp_path, capsys):
    logs = _copy_logs(tmp_path)
    for run in glob.glob(os.path.join(logs, "*", "*", "evaluations.npz")):
        os.remove(run)
    cases = [
        (["learning", "-f", logs, "-e", "CartPoleSafe-v0", "--source", "eval"], "has a readable evaluations.npz"),
        (["learning", "-f", str(tmp_path / "nowhere"), "-e", "CartPoleSafe-v0"], "does not exist"),
        (["learning", "-f", str(tmp_path / "empty"), "-e", "CartPoleSafe-v0"], "no run of CartPoleSafe-v0"),
        (["learning", "-f", logs, "-e", "PointCircle-v0"], "no run of PointCircle-v0"),
        (["learning", "-f", LOGS, "-e", "CartPoleSafe-v0", "-w", "0"], "--window"),
        (["learning", "-f", LOGS, "-e", "CartPoleSafe-v0", "-o", "curves.xyz"], "cannot write the figure"),
    ]
    (tmp_path / "empty").mkdir()
    for argv, message in cases:
        assert main(argv) == 1, argv
        err = capsys.readouterr().err
        assert_one_error_line(err, message)


def test_recovery_mistakes_are_one_error_line(tmp_path, capsys):
    (tmp_path / "bad.csv").write_text("a,b\n1,2\n")
    (tmp_path / "binary.csv").write_bytes(b"\x89PNG\r\n\x1a\n\x00\xff\xfe")
    good = os.path.join(RECOVERY, "lsac", "seed1.csv")
    cases = [
        ([good, "rec/sac/*.csv"], "'rec/sac/*.csv' matched no file"),
        ([good, "no_such.csv"], "'no_such.csv' is not a file"),
        ([str(tmp_path / "bad.csv")], "needs a 'magnitude' column"),
        ([str(tmp_path / "binary.csv")], "cannot read recovery CSV"),
        ([good, "-l", "a", "b"], "labels"),
    ]
    for argv, message in cases:
        assert cli.main(["plot", "recovery", *argv, "-o", "r.png"]) == 1, argv
        err = capsys.readouterr().err
        assert_one_error_line(err, message)
    assert not os.path.exists("r.png")


def test_the_figure_says_how_runs_were_cut_and_smoothed(monkeypatch):
    short, long = (np.array([0.0, 100.0]), np.array([1.0, 1.0])), (np.array([0.0, 100.0, 300.0]), np.array([1.0, 1.0, 5.0]))
    cut = band([short, long], n_points=5)
    assert cut.cut and cut.x[-1] == 100.0 and cut.longest == 300.0
    assert not band([short, short]).cut
    note = learning_note({"return": {"lsac": cut}}, "monitor", window=3)
    assert "moving average over 3 episodes" in note and "cut to their common range: lsac at 100 (longest 300)" in note
    assert learning_note({"return": {}}, "eval", window=1).startswith("Smoothing: none")
    notes = []
    monkeypatch.setattr(plot, "plot_learning_curves", lambda bands, output, title, note: notes.append(note) or output)
    assert main(["learning", "-f", LOGS, "-e", "CartPoleSafe-v0", "-w", "2"]) == 0
    assert notes and "moving average over 2 episodes" in notes[0]


def test_a_long_recovery_title_stays_inside_the_figure(monkeypatch, tmp_path):
    from matplotlib.backends.backend_agg import FigureCanvasAgg

    figures = []
    monkeypatch.setattr(plot, "_save", lambda fig, output: figures.append(fig) or output)
    bands = recovery_bands(sorted(glob.glob(os.path.join(RECOVERY, "*", "*.csv"))))
    title = "PointCircle-v0: recovery from a start outside the safe set, seeds 0-4"
    plot.plot_recovery(bands, str(tmp_path / "r.png"), title)
    (fig,) = figures
    FigureCanvasAgg(fig).draw()
    (ax,) = fig.axes
    extent = ax.title.get_window_extent()
    assert extent.x0 >= 0 and extent.x1 <= fig.bbox.x1 and extent.y1 <= fig.bbox.y1
    assert ax.title.get_text().replace("\n", " ") == title
