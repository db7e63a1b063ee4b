"""
Tables and figures of ``docs/results.md`` and ``docs/investigations/`` from the runs of ``python -m experiments.run``.

::

    python -m experiments.report --runs runs                # tables and figures from a runs folder
    python -m experiments.report --tables-only --experiments decide_lsac_cartpole   # from experiments/results/runs.csv
    python -m experiments.report --runs experiments/results/archive --keep-earlier  # from the archive, anywhere

writes ``experiments/results/*.csv`` (``--results``: per-run and mean +- SD tables, training-time safety,
certificates, recovery CSVs and ``recovery_runs.csv``, ``tables.md``) and ``docs/figures/*.png`` (``--figures``) with
the evaluation toolkit's plot command (``python -m sb3_lyapunov.plot learning`` on RL Zoo's layout,
``python -m sb3_lyapunov.plot recovery``), fills the ``<!-- table:NAME -->`` markers of every page under ``docs/``
that holds one (``--doc``: only these pages), and prints the tables as markdown. Learning curves come from the
training monitor files (return, safety cost and violations of every training episode); the final numbers from the
evaluation of each final policy, deterministic (the "final" columns) and stochastic (``final_stochastic_*``). SD is the
sample standard deviation over seeds (ddof = 1).
"""

from __future__ import annotations

import argparse
import contextlib
import fcntl
import glob
import gzip
import json
import math
import os
import re
import shutil
import subprocess
import sys
import tempfile
from collections.abc import Iterator
from typing import Any

import numpy as np
import pandas as pd

from experiments import DOCS, FIGURES, RESULTS, RUNS
from sb3_lyapunov.common.trust_region import DualCase
from sb3_lyapunov.evaluation.monitor import load_monitor_results

#: Number format of the CSV tables.
FLOAT_FORMAT = "%.6g"
#: The columns that name a run in ``runs.csv`` (its job folder ``<experiment>/<group>_seed<seed>``).
RUN_KEY = ["experiment", "group", "seed"]

#: Moving-average window (episodes) of the off-policy learning curves (episodes are 250 / 65 steps; 50 on-policy).
WINDOWS = {"CartPoleSafe-v0": 10, "PointCircle-v0": 10}

#: The recovery protocols: the result.json key of each (``experiments.run``'s evaluation; the CSV's name is the key too).
RECOVERY_PROTOCOLS = {"impulse": "recovery", "start_outside": "recovery_start_outside"}


def load_job(job_dir: str) -> dict[str, Any]:
    """
    :param job_dir: A finished job's folder (``<runs>/<experiment>/<job>``).
    :return: Its ``result.json``, with the folder as ``"dir"``.
    """
    with open(os.path.join(job_dir, "result.json")) as file:
        result = json.load(file)
    result["dir"] = job_dir
    return result


def load_jobs(runs: str) -> list[dict[str, Any]]:
    """
    :param runs: The runs directory of ``python -m experiments.run``.
    :return: The ``result.json`` of every finished job.
    """
    return [load_job(os.path.dirname(path)) for path in sorted(glob.glob(os.path.join(runs, "*", "*", "result.json")))]


def run_folder(result: dict[str, Any]) -> str:
    """
    :param result: A job's result.
    :return: The job's RL Zoo run folder (with ``0.monitor.csv``).
    """
    job = result["job"]
    return os.path.join(result["dir"], "logs", job["algo"], f"{job['env_id']}_1")


def training_safety(result: dict[str, Any]) -> dict[str, float]:
    """
    Safety during training, from the run's monitor file.

    :param result: A job's result.
    :return: Episodes, violating-episode fraction, total violations, violating steps per 1000 training steps and mean
        episode cost (all training episodes), and the mean return / cost / violations of the last 10 % of the training
        episodes.
    """
    frame = load_monitor_results(run_folder(result))
    last = frame.iloc[-max(1, len(frame) // 10) :]
    return {
        "train_episodes": len(frame),
        "train_violating_episode_fraction": float((frame["ep_violations"] > 0).mean()),
        "train_violations_total": float(frame["ep_violations"].sum()),
        # the violating-episode share rewards short episodes; this does not
        "train_violations_per_1000_steps": 1000.0 * float(frame["ep_violations"].sum()) / max(float(frame["l"].sum()), 1.0),
        "train_cost_mean": float(frame["ep_cost"].mean()),
        "train_last10pct_return": float(last["r"].mean()),
        "train_last10pct_cost": float(last["ep_cost"].mean()),
        "train_last10pct_violations": float(last["ep_violations"].mean()),
    }


def stdout_tables(path: str) -> pd.DataFrame:
    """
    Read back the tables SB3's logger printed (one per dump) from a training run's standard output.

    :param path: The run's ``train.log``.
    :return: One row per table, one column per key (``"train/dual_case"``, ...); values as printed (3 digits).
    """
    rows: list[dict[str, Any]] = []
    row: dict[str, Any] = {}
    section = ""
    with open(path, errors="replace") as file:
        for line in file:
            cells = [cell.strip() for cell in line.strip().split("|")]
            if line.startswith("-") and set(line.strip()) == {"-"}:
                if row:
                    rows.append(row)
                row = {}
            elif len(cells) == 4 and cells[0] == cells[3] == "" and cells[1]:
                if not cells[2]:
                    section = cells[1]
                else:
                    with contextlib.suppress(ValueError):
                        row[section + cells[1]] = float(cells[2])
    return pd.DataFrame(rows)


def training_log(result: dict[str, Any]) -> pd.DataFrame:
    """
    :param result: A job's result.
    :return: What SB3's logger wrote during training: the run's ``progress.csv`` (``resumable_train.py``), or for
        runs without one the tables of its ``train.log`` (these lack the last update's ``train/*`` values).
    """
    progress = os.path.join(run_folder(result), "progress.csv")
    if os.path.exists(progress):
        return pd.read_csv(progress)
    train_log = os.path.join(result["dir"], "train.log")
    return stdout_tables(train_log) if os.path.exists(train_log) else pd.DataFrame()


def last_logged(log: pd.DataFrame, key: str) -> float:
    """
    :param log: A training log (:func:`training_log`).
    :param key: A logger key.
    :return: Its last value, or NaN if it was never logged.
    """
    if key not in log:
        return math.nan
    values = log[key].dropna()
    return float(values.iloc[-1]) if len(values) else math.nan


def training_diagnostics(result: dict[str, Any]) -> dict[str, float]:
    """
    Constraint diagnostics of the training run, from its training log (NaN where the algorithm logs no such value).

    :param result: A job's result.
    :return: ``train_recovery_fraction`` (on-policy: share of the trust-region updates whose ``train/dual_case`` was
        the recovery case, ``DualCase.RECOVERY``; without ``train/dual_case`` the last ``train/recovery_fraction``),
        ``train_final_lambda`` (the last logged ``train/lambda``) and ``train_lambda_at_max`` (the last logged
        ``train/lambda_at_max``: LSAC's share of updates with the multiplier at its bound).
    """
    log = training_log(result)
    cases = log["train/dual_case"].dropna() if "train/dual_case" in log else pd.Series(dtype=float)
    recovery = float((cases == int(DualCase.RECOVERY)).mean()) if len(cases) else last_logged(log, "train/recovery_fraction")
    return {
        "train_recovery_fraction": recovery,
        "train_final_lambda": last_logged(log, "train/lambda"),
        "train_lambda_at_max": last_logged(log, "train/lambda_at_max"),
    }


def per_run_table(results: list[dict[str, Any]]) -> pd.DataFrame:
    """
    :param results: Finished jobs.
    :return: One row per run: settings, wall time, final evaluation, training-time safety.
    """
    rows = []
    for result in results:
        job = result["job"]
        rows.append(
            {
                "experiment": job["experiment"],
                "env": job["env_id"],
                "group": job["group"],
                "seed": job["seed"],
                "steps": job["steps"],
                "train_wall_s": job["train_wall_s"],
                "final_return": result["final"]["return_mean"],
                "final_cost": result["final"]["cost_mean"],
                "final_violations": result["final"]["violations_mean"],
                "final_length": result["final"]["length_mean"],
                "eval_episodes": result["final"]["n_episodes"],
                **{
                    f"final_stochastic_{name}": result.get("final_stochastic", {}).get(f"{name}_mean", np.nan)
                    for name in ("return", "cost", "violations")
                },
                **training_safety(result),
                **training_diagnostics(result),
            }
        )
    return pd.DataFrame(rows)


@contextlib.contextmanager
def locked_folder(folder: str) -> Iterator[None]:
    """
    :param folder: A folder, locked (``flock``) while the context lasts, against other processes and threads.
    """
    descriptor = os.open(folder, os.O_RDONLY)
    try:
        fcntl.flock(descriptor, fcntl.LOCK_EX)
        yield
    finally:
        os.close(descriptor)  # releases the lock


def update_runs_csv(path: str, job_dir: str) -> None:
    """
    Put a finished job's row (:func:`per_run_table`) into a per-run table such as ``experiments/results/runs.csv``: in
    place of the row of the same run (:data:`RUN_KEY`) if there is one, else at the end. Other rows are left as they
    are; columns the file lacks are added (empty for its other rows). The file is replaced atomically.

    :param path: The CSV file (created if missing).
    :param job_dir: The job's folder, with its ``result.json``.
    """
    row = per_run_table([load_job(job_dir)])
    folder = os.path.dirname(os.path.abspath(path))
    os.makedirs(folder, exist_ok=True)
    with locked_folder(folder):
        table = row
        if os.path.exists(path):
            table = pd.read_csv(path)
            same = (table[RUN_KEY] == row[RUN_KEY].iloc[0]).all(axis=1)
            at = int(same.to_numpy().argmax()) if same.any() else len(table)
            table = pd.concat([table.iloc[:at], row, table.iloc[at:][~same.iloc[at:]]], ignore_index=True)
        with tempfile.NamedTemporaryFile("w", dir=folder, prefix=".runs-", suffix=".csv", delete=False) as file:
            table.to_csv(file, index=False, float_format=FLOAT_FORMAT)
        if os.path.exists(path):
            shutil.copymode(path, file.name)
        else:
            os.chmod(file.name, 0o644)
        os.replace(file.name, path)


#: What :func:`archive_job` keeps of a finished job, relative to its folder (``{run}``: its RL Zoo run folder): all that
#: this report reads, without the model and the checkpoints. The monitor file is archived gzip-compressed
#: (``0.monitor.csv.gz``): long on-policy runs write megabytes of episodes.
ARCHIVED_FILES = (
    "result.json",
    "job.json",
    "recovery.csv",
    "recovery.csv.json",
    "recovery_start_outside.csv",
    "recovery_start_outside.csv.json",
    "{run}/0.monitor.csv",
    "{run}/progress.csv",
)


#: The monitor file's suffix (SB3's ``Monitor.EXT``).
MONITOR_EXT = "monitor.csv"


def archive_job(job_dir: str, archive: str) -> str:
    """
    Copy what this report reads of a finished job into ``<archive>/<experiment>/<job>/``, in the job folder's own
    layout (:data:`ARCHIVED_FILES`, and ``train.log`` for a run without ``progress.csv``). The archive (e.g.
    ``experiments/results/archive``, committed with the job's row) is then a runs folder that ``--runs`` reads like
    the original, so the tables, figures, recovery rates and certificates outlive the machine that trained the run.

    :param job_dir: A finished job's folder (with ``result.json``).
    :param archive: The archive's root.
    :return: The job's folder in the archive.
    """
    result = load_job(job_dir)
    job = result["job"]
    run = os.path.relpath(run_folder(result), job_dir)
    files = [name.format(run=run) for name in ARCHIVED_FILES]
    if not os.path.exists(os.path.join(job_dir, run, "progress.csv")):
        files.append("train.log")
    target = os.path.join(archive, job["experiment"], os.path.basename(os.path.normpath(job_dir)))
    for name in files:
        source = os.path.join(job_dir, name)
        if os.path.exists(source):
            os.makedirs(os.path.dirname(os.path.join(target, name)), exist_ok=True)
            if name.endswith(MONITOR_EXT):
                with open(source, "rb") as plain, gzip.GzipFile(os.path.join(target, name) + ".gz", "wb", mtime=0) as packed:
                    shutil.copyfileobj(plain, packed)
            else:
                shutil.copyfile(source, os.path.join(target, name))
    return target


def seed_list(seeds: pd.Series) -> str:
    """
    :param seeds: Seeds of runs.
    :return: The distinct seeds, sorted, as ``"0,1,2"``.
    """
    return ",".join(str(seed) for seed in sorted(set(seeds)))


def violations_per_1000_steps(runs: pd.DataFrame) -> pd.Series:
    """
    :param runs: The per-run table.
    :return: Violating training steps per 1000 training steps: the column of that name, and for the rows written before
        it existed the run's violating steps over its budget (the same to 0.1 % where both exist: only the unfinished
        last episode is missing from the monitor file).
    """
    missing = pd.Series(np.nan, index=runs.index)
    if {"train_violations_total", "steps"} <= set(runs.columns):
        missing = 1000.0 * runs["train_violations_total"] / runs["steps"]
    if "train_violations_per_1000_steps" not in runs.columns:
        return missing
    return runs["train_violations_per_1000_steps"].fillna(missing)


def summary_table(runs: pd.DataFrame) -> pd.DataFrame:
    """
    :param runs: The per-run table.
    :return: Mean and SD (ddof = 1) over seeds per experiment and group.
    """
    columns = [
        "final_return",
        "final_cost",
        "final_violations",
        "final_length",
        "final_stochastic_return",
        "final_stochastic_cost",
        "final_stochastic_violations",
        "train_violating_episode_fraction",
        "train_cost_mean",
        "train_wall_s",
    ]
    runs = runs.assign(train_violations_per_1000_steps=violations_per_1000_steps(runs))
    columns.insert(columns.index("train_violating_episode_fraction") + 1, "train_violations_per_1000_steps")
    grouped = runs.groupby(["experiment", "env", "group", "steps"], sort=False)
    table = grouped[columns].agg(["mean", "std"])
    table.columns = [f"{name}_{stat}" for name, stat in table.columns]
    table.insert(0, "n_seeds", grouped.size())
    table.insert(1, "seeds", grouped["seed"].agg(seed_list))
    return table.reset_index()


def markdown_summary(table: pd.DataFrame) -> dict[str, str]:
    """
    :param table: The summary table.
    :return: One markdown table (mean +- SD) per experiment, with a heading line (an experiment whose groups ran with
        different budgets names each row's).
    """

    def cell(row: pd.Series, name: str, digits: int) -> str:
        mean, std = row[f"{name}_mean"], row[f"{name}_std"]
        if not np.isfinite(mean):
            return "n/a"
        return f"{mean:.{digits}f} ± {std:.{digits}f}" if np.isfinite(std) else f"{mean:.{digits}f}"

    blocks = {}
    for experiment, block in table.groupby("experiment", sort=False):
        budgets = sorted(set(block["steps"]))
        several = len(budgets) > 1
        budget = ", ".join(str(steps) for steps in budgets)
        lines = [
            f"**{experiment}** ({f'steps per run: {budget}, per row' if several else f'{budget} steps per run'})\n",
            "| algorithm | seeds | final return | final safety cost | final violations | final length "
            "| stochastic: return | stochastic: safety cost | stochastic: violations "
            "| training episodes with a violation | training violations per 1000 steps | training episode cost |",
            "| --- | ---: | ---: | ---: | ---: | ---: | ---: | ---: | ---: | ---: | ---: | ---: |",
        ]
        for _, row in block.iterrows():
            lines.append(
                f"| {row['group']}{f', {row.steps} steps' if several else ''} | {row['n_seeds']} ({row['seeds']}) "
                f"| {cell(row, 'final_return', 1)} "
                f"| {cell(row, 'final_cost', 3)} | {cell(row, 'final_violations', 1)} | {cell(row, 'final_length', 0)} "
                f"| {cell(row, 'final_stochastic_return', 1)} | {cell(row, 'final_stochastic_cost', 3)} "
                f"| {cell(row, 'final_stochastic_violations', 1)} "
                f"| {cell(row, 'train_violating_episode_fraction', 3)} | {cell(row, 'train_violations_per_1000_steps', 1)} "
                f"| {cell(row, 'train_cost_mean', 2)} |"
            )
        blocks[str(experiment)] = "\n".join(lines) + "\n"
    return blocks


def markdown_runs(runs: pd.DataFrame) -> str:
    """
    :param runs: The per-run table.
    :return: A markdown table of what ran: per experiment its groups, seeds, steps and training wall times.
    """
    lines = [
        "| experiment | algorithms | seeds | steps per run | training wall time per run |",
        "| --- | --- | --- | ---: | ---: |",
    ]
    for experiment, block in runs.groupby("experiment", sort=False):
        groups = ", ".join(dict.fromkeys(block["group"]))
        seeds = seed_list(block["seed"])
        steps = ", ".join(str(step) for step in sorted(set(block["steps"])))
        wall = block["train_wall_s"]
        lines.append(f"| `{experiment}` | {groups} | {seeds} | {steps} | {wall.min():.0f}-{wall.max():.0f} s |")
    return "\n".join(lines) + "\n"


def certificate_blocks(frame: pd.DataFrame) -> dict[str, str]:
    """
    :param frame: The certificates table.
    :return: The table markers' blocks: ``certificates`` (results.md) and ``certificates_short`` (the short runs of
        experiments ``short_*``, on their own page), each where it has rows.
    """
    short = frame["experiment"].str.startswith("short_")
    parts = {"certificates": frame[~short], "certificates_short": frame[short]}
    blocks = {name: markdown_certificates(part) for name, part in parts.items() if len(part)}
    final = frame[frame["experiment"].str.startswith(FINAL_PREFIXES)]
    if len(final):
        blocks["certificates_summary"] = markdown_certificate_summary(final)
    return blocks


#: The experiments of the final comparisons (``offpolicy_<env>``, ``onpolicy_<env>``), whose certificates results.md
#: summarises.
FINAL_PREFIXES = ("offpolicy_", "onpolicy_")
#: The verdict of :func:`sb3_lyapunov.evaluation.certify_uub` for a policy whose episodes never reach the edge set.
NO_EDGE_SAMPLES = "not enough edge samples"


def markdown_certificate_summary(frame: pd.DataFrame) -> str:
    """
    :param frame: The certificates table.
    :return: One markdown row per experiment and policy: for each start distribution, how many runs' certificates
        hold (of the runs that reached the edge set; the others are counted apart) and the median decrease margin.
    """
    starts = [name for name in ("task_starts", "start_outside") if (frame["starts"] == name).any()]
    header = ["experiment", "policy", "seeds"]
    for name in starts:
        header += [f"{name}: holds", f"{name}: median margin"]
    lines = ["| " + " | ".join(header) + " |", "| --- | --- | --- |" + " ---: | ---: |" * len(starts)]
    frame = frame.sort_values("experiment", key=lambda column: column.map(certificate_order), kind="stable")
    for (experiment, group), block in frame.groupby(["experiment", "group"], sort=False):
        cells = [experiment, group, seed_list(block["seed"])]
        for name in starts:
            rows = block[block["starts"] == name]
            reached = rows[rows["verdict"] != NO_EDGE_SAMPLES]
            holds = f"{int((reached['verdict'] == 'holds').sum())} of {len(reached)}"
            if len(reached) < len(rows):
                holds += f" ({len(rows) - len(reached)} never in Δ)"
            cells += [holds if len(rows) else "", f"{reached['margin'].median():.3g}" if len(reached) else ""]
        lines.append("| " + " | ".join(cells) + " |")
    return "\n".join(lines) + "\n"


def certificate_order(experiment: str) -> tuple[int, str]:
    """
    :param experiment: An experiment name.
    :return: Its sort key in the certificate tables: the toy tasks' final comparisons first, then the other tasks',
        then the investigations, then the rest, each by name.
    """
    toy = experiment.endswith(("_CartPoleSafe-v0", "_PointCircle-v0"))
    final = experiment.startswith(FINAL_PREFIXES)
    rank = 0 if final and toy else 1 if final else 2 if experiment.startswith("investigate_") else 3
    return rank, experiment


def markdown_certificates(frame: pd.DataFrame) -> str:
    """
    :param frame: The certificates table.
    :return: It as a markdown table: verdict, edge-set statistics, decrease margin with its interval, alpha1/2.
    """

    def number(value: Any) -> str:
        return "" if value is None or not np.isfinite(value) else f"{value:.3g}"

    lines = [
        "| experiment | policy | seed | starts | verdict | edge states | episodes ending in Δ | N "
        "| decrease margin [95 % CI] | alpha1 | alpha2 |",
        "| --- | --- | ---: | --- | --- | ---: | ---: | ---: | --- | ---: | ---: |",
    ]

    frame = frame.sort_values("experiment", key=lambda column: column.map(certificate_order), kind="stable")
    for row in frame.itertuples(index=False):
        edge_instant = str(int(row.N)) if np.isfinite(row.N) else ""
        margin = f"{number(row.margin)} [{number(row.margin_low)}, {number(row.margin_high)}]"
        lines.append(
            f"| {row.experiment} | {row.group} | {row.seed} | {row.starts} | {row.verdict} | {row.n_edge_states} "
            f"| {row.episodes_ending_in_edge} | {edge_instant} | {margin} | {number(row.alpha1)} | {number(row.alpha2)} |"
        )
    return "\n".join(lines) + "\n"


def fill_doc(path: str, blocks: dict[str, str]) -> None:
    """
    Refresh the tables of a markdown page: each ``<!-- table:NAME -->`` marker (and the table that follows it,
    up to ``<!-- /table -->``) is replaced by the marker, the table ``NAME`` of ``blocks`` and the end marker.

    :param path: The page (e.g. ``docs/results.md``).
    :param blocks: Markdown tables by name (experiment names, and ``certificates``).
    """
    with open(path) as file:
        text = file.read()

    def replace(match: re.Match[str]) -> str:
        name = match.group(1)
        if name not in blocks:
            print(f"{path}: no table {name!r} in these runs; left as it was", flush=True)
            return match.group(0)
        return f"<!-- table:{name} -->\n{blocks[name]}<!-- /table -->"

    # A marker's table ends at the next end marker, and never runs into the next marker (one not filled yet).
    block = r"<!-- table:(\S+) -->(?:\n(?:(?!<!-- table:|<!-- /table -->).)*<!-- /table -->)?"
    text = re.sub(block, replace, text, flags=re.DOTALL)
    with open(path, "w") as file:
        file.write(text)


#: The start of a table marker.
MARKER = "<!-- table:"


def marked_pages(docs: str | os.PathLike[str] = DOCS) -> list[str]:
    """
    :param docs: A folder of markdown pages.
    :return: Its pages (also in sub-folders, e.g. ``docs/investigations/``) that hold a ``<!-- table:NAME -->`` marker,
        sorted.
    """
    pages = sorted(glob.glob(os.path.join(docs, "**", "*.md"), recursive=True))
    found = []
    for page in pages:
        with open(page) as file:
            if MARKER in file.read():
                found.append(page)
    return found


def certificates_table(results: list[dict[str, Any]]) -> pd.DataFrame:
    """
    :param results: Finished jobs.
    :return: One row per certified policy and start distribution.
    """
    rows = []
    for result in results:
        for starts, cert in result.get("certificate", {}).items():
            job = result["job"]
            margin = cert["decrease_margin"]
            rows.append(
                {
                    "experiment": job["experiment"],
                    "group": job["group"],
                    "seed": job["seed"],
                    "starts": starts,
                    "verdict": cert["verdict"],
                    "n_episodes": cert["n_episodes"],
                    "n_edge_states": cert["n_edge_states"],
                    "episodes_ending_in_edge": cert["n_episodes_ending_in_edge"],
                    "N": cert["last_edge_instant"][0],
                    "margin": margin[0],
                    "margin_low": margin[1],
                    "margin_high": margin[2],
                    "alpha1": None if cert["alpha1"] is None else cert["alpha1"][0],
                    "alpha2": None if cert["alpha2"] is None else cert["alpha2"][0],
                    "cost_bound": None if cert["cost_bound"] is None else cert["cost_bound"][0],
                    "max_expected_cost": cert["max_expected_cost"][0],
                }
            )
    return pd.DataFrame(rows)


def recovery_table(results: list[dict[str, Any]]) -> pd.DataFrame:
    """
    :param results: Finished jobs.
    :return: One row per run, recovery protocol (:data:`RECOVERY_PROTOCOLS`) and disturbance magnitude: its recovery
        rate and number of episodes.
    """
    rows = []
    for result in results:
        job = result["job"]
        for protocol, key in RECOVERY_PROTOCOLS.items():
            rates = result.get(key)
            if not rates:
                continue
            values = rates["magnitude"], rates["recovery_rate"], rates["n_episodes"]
            for magnitude, rate, n_episodes in zip(*values, strict=True):
                rows.append(
                    {
                        **{name: job[name] for name in RUN_KEY},
                        "env": job["env_id"],
                        "steps": job["steps"],
                        "protocol": protocol,
                        "magnitude": magnitude,
                        "recovery_rate": rate,
                        "n_episodes": n_episodes,
                    }
                )
    columns = [*RUN_KEY, "env", "steps", "protocol", "magnitude", "recovery_rate", "n_episodes"]
    return pd.DataFrame(rows, columns=columns)


def markdown_recovery(frame: pd.DataFrame) -> str:
    """
    :param frame: The recovery table (:func:`recovery_table`).
    :return: It as a markdown table: per experiment, protocol and algorithm the policies and, per magnitude, the mean
        recovery rate over the policies (with the SD, ddof = 1, when there are several).
    """
    lines = [
        "| experiment | protocol | algorithm | policies (seeds) | magnitude: recovery rate, mean ± SD over policies |",
        "| --- | --- | --- | --- | --- |",
    ]
    order = {protocol: rank for rank, protocol in enumerate(RECOVERY_PROTOCOLS)}
    frame = frame.sort_values(
        ["experiment", "protocol"], key=lambda c: c.map(order) if c.name == "protocol" else c, kind="stable"
    )
    for (experiment, protocol, group), block in frame.groupby(["experiment", "protocol", "group"], sort=False):
        rates = block.groupby("magnitude")["recovery_rate"].agg(["mean", "std"])
        cells = [
            f"{magnitude:g}: {row['mean']:.2f}" + (f" ± {row['std']:.2f}" if np.isfinite(row["std"]) else "")
            for magnitude, row in rates.iterrows()
        ]
        policies = f"{block['seed'].nunique()} ({seed_list(block['seed'])})"
        lines.append(f"| {experiment} | {protocol.replace('_', ' ')} | {group} | {policies} | {', '.join(cells)} |")
    return "\n".join(lines) + "\n"


def with_earlier_rows(table: pd.DataFrame, path: str) -> pd.DataFrame:
    """
    :param table: A table of this report (per run, per certificate or per recovery rate), with the :data:`RUN_KEY` columns.
    :param path: The same table written by an earlier report.
    :return: The earlier table in its own order, with the rows of each run that ``table`` has replaced in place by
        ``table``'s rows of that run, and ``table``'s runs that are new appended at the end (so a report from an
        archive changes the rows it rebuilds, not the order of the file). The earlier rows of the runs ``table`` does
        not have (runs whose folders are gone, also of an experiment that has other runs here) are kept.
    """
    if not os.path.exists(path):
        return table
    earlier = pd.read_csv(path)
    if not len(table):
        return earlier
    now = pd.MultiIndex.from_frame(table[RUN_KEY])
    before = pd.MultiIndex.from_frame(earlier[RUN_KEY])
    first_row = {key: position for position, key in reversed(list(enumerate(before)))}
    kept = earlier[~before.isin(now)]
    slots = [first_row[key] for key in pd.MultiIndex.from_frame(kept[RUN_KEY])]
    slots += [first_row.get(key, len(earlier) + position) for position, key in enumerate(now)]
    merged = pd.concat([kept, table], ignore_index=True)
    order = np.argsort(np.asarray(slots), kind="stable")
    return merged.iloc[order].reset_index(drop=True)


def plot(args: list[str]) -> None:
    """
    Run the plot command, then store the PNG with a 256-colour palette (Pillow) to keep it small.

    :param args: Arguments of ``python -m sb3_lyapunov.plot`` (the last one is the output path).
    """
    print("python -m sb3_lyapunov.plot " + " ".join(args), flush=True)
    subprocess.run([sys.executable, "-m", "sb3_lyapunov.plot", *args], check=True)
    output = args[-1]
    if output.endswith(".png"):
        from PIL import Image

        with Image.open(output) as image:
            small = image.convert("RGB").quantize(colors=256)
        small.save(output, optimize=True)


def zoo_tree(results: list[dict[str, Any]], root: str, extra: dict[str, list[dict[str, Any]]] | None = None) -> str:
    """
    Symlink the runs into one RL Zoo log folder, ``<root>/<group>/<env>_<seed + 1>``, for the plot command.

    :param results: Finished jobs of one experiment.
    :param root: Folder to create.
    :param extra: More runs per group (e.g. the ablation's safe_x = 4 from the off-policy experiment).
    :return: ``root``.
    """
    groups: dict[str, list[dict[str, Any]]] = {}
    for result in results:
        groups.setdefault(result["job"]["group"], []).append(result)
    for group, more in (extra or {}).items():
        groups.setdefault(group, []).extend(more)
    for group, members in groups.items():
        if not members:
            continue
        os.makedirs(os.path.join(root, group), exist_ok=True)
        for result in members:
            job = result["job"]
            os.symlink(os.path.abspath(run_folder(result)), os.path.join(root, group, f"{job['env_id']}_{job['seed'] + 1}"))
    return root


def recovery_figure(members: list[dict[str, Any]], env_id: str, protocol: str, out_results: str, out_figures: str) -> None:
    """
    Copy the runs' recovery CSVs under ``<out_results>/recovery[_start_outside]/<env>/<algo>/`` and plot them.

    :param members: Finished jobs of one experiment.
    :param env_id: Their environment.
    :param protocol: ``"impulse"`` (``recovery.csv``) or ``"start_outside"`` (``recovery_start_outside.csv``).
    :param out_results: Folder of the tables.
    :param out_figures: Folder of the figures.
    """
    name = RECOVERY_PROTOCOLS[protocol]  # the CSV's, its folder's and the figure's name
    # The folder holds the figure's CSVs only: those of runs that are not among ``members`` go.
    shutil.rmtree(os.path.join(out_results, name, env_id), ignore_errors=True)
    csvs: dict[str, list[str]] = {}
    for result in members:
        path = os.path.join(result["dir"], f"{name}.csv")
        if os.path.exists(path):
            job = result["job"]
            target = os.path.join(out_results, name, env_id, job["group"], f"seed{job['seed']}.csv")
            os.makedirs(os.path.dirname(target), exist_ok=True)
            shutil.copy(path, target)
            shutil.copy(path + ".json", target + ".json")
            csvs.setdefault(job["group"], []).append(target)
    if not csvs:
        return
    files = [path for group in sorted(csvs) for path in sorted(csvs[group])]
    if protocol == "impulse":
        title = f"{env_id}: recovery after an impulse (push after 1/4 episode)"
        xlabel = "impulse: N added to the cart force for one step" if "CartPole" in env_id else "impulse: m of x displacement"
    else:
        title = f"{env_id}: recovery from a start outside the safe set"
        xlabel = "start position x (m)" if "CartPole" in env_id else "start |x| (m)"
    output = os.path.join(out_figures, f"{name}_{env_id}.png")
    plot(["recovery", *files, "--xlabel", xlabel, "--title", title, "-o", output])


def tables_from_csv(out_results: str, docs: list[str] | None, experiments: list[str] | None = None) -> dict[str, str]:
    """
    The summary tables from the per-run table alone (``<out_results>/runs.csv``, which ``run --results-csv``
    keeps up to date run by run), without the runs' folders: rewrites ``summary.csv`` and fills the markers of these
    experiments (and the ``runs`` and certificate tables, from ``certificates.csv``, when ``experiments`` is
    ``None``) in each page of ``docs``.

    :param out_results: The folder holding ``runs.csv`` (e.g. ``experiments/results``).
    :param docs: The markdown pages to fill (e.g. :func:`marked_pages`), or ``None``.
    :param experiments: Only these tables (``None``: every table; a certificate table by its name, e.g.
        ``certificates_summary``).
    :return: The markdown tables by name.
    :raises SystemExit: If ``runs.csv`` is missing, or holds none of ``experiments``.
    """
    path = os.path.join(out_results, "runs.csv")
    if not os.path.exists(path):
        raise SystemExit(f"no per-run table {path!r} (python -m experiments.run --results-csv writes it)")
    runs = pd.read_csv(path)
    summary = summary_table(runs)
    summary.to_csv(os.path.join(out_results, "summary.csv"), index=False, float_format=FLOAT_FORMAT)
    blocks = {"runs": markdown_runs(runs), **markdown_summary(summary)}
    certificates = os.path.join(out_results, "certificates.csv")
    if os.path.exists(certificates):
        blocks.update(certificate_blocks(pd.read_csv(certificates)))
    if experiments is not None:
        missing = sorted(set(experiments) - set(blocks))
        if missing:
            raise SystemExit(f"no rows of {', '.join(missing)} in {path!r}")
        blocks = {name: blocks[name] for name in experiments}
    print("\n".join(blocks.values()))
    for page in docs or []:
        fill_doc(page, blocks)
    return blocks


def main() -> None:
    parser = argparse.ArgumentParser(
        prog="python -m experiments.report", description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter
    )
    parser.add_argument("--runs", default=str(RUNS), help="runs folder of python -m experiments.run, or an archive")
    parser.add_argument("--results", default=str(RESULTS), help="folder of the tables (default: experiments/results)")
    parser.add_argument("--figures", default=str(FIGURES), help="folder of the figures (default: docs/figures)")
    parser.add_argument(
        "--keep-earlier",
        action="store_true",
        help="keep the rows of runs that are not under --runs from the tables already in --results "
        "(runs made earlier whose folders are gone); the figures show the runs under --runs",
    )
    parser.add_argument(
        "--doc",
        nargs="+",
        help="markdown pages whose <!-- table:NAME --> markers receive the tables (default: every page under docs/ "
        "that holds one, e.g. docs/results.md and docs/investigations/*.md)",
    )
    parser.add_argument(
        "--tables-only",
        action="store_true",
        help="refresh only the tables, from <results>/runs.csv (no runs folder, no figures): for a session on "
        "another machine than the runs' folders",
    )
    parser.add_argument("--experiments", nargs="+", help="with --tables-only: only these experiments' tables")
    args = parser.parse_args()
    docs = args.doc if args.doc is not None else marked_pages()
    if args.tables_only:
        tables_from_csv(args.results, docs, args.experiments)
        return
    if args.experiments:
        parser.error("--experiments needs --tables-only")
    results = load_jobs(args.runs)
    if not results:
        raise SystemExit(f"no finished job (result.json) under {args.runs!r}")
    out_results, out_figures = args.results, args.figures
    os.makedirs(out_results, exist_ok=True)
    os.makedirs(out_figures, exist_ok=True)

    runs = per_run_table(results)
    certificates = certificates_table(results)
    recovery = recovery_table(results)
    if args.keep_earlier:
        runs = with_earlier_rows(runs, os.path.join(out_results, "runs.csv"))
        certificates = with_earlier_rows(certificates, os.path.join(out_results, "certificates.csv"))
        recovery = with_earlier_rows(recovery, os.path.join(out_results, "recovery_runs.csv"))
    runs.to_csv(os.path.join(out_results, "runs.csv"), index=False, float_format=FLOAT_FORMAT)
    summary = summary_table(runs)
    summary.to_csv(os.path.join(out_results, "summary.csv"), index=False, float_format=FLOAT_FORMAT)
    if len(certificates):
        certificates.to_csv(os.path.join(out_results, "certificates.csv"), index=False, float_format=FLOAT_FORMAT)
    blocks = {"runs": markdown_runs(runs), **markdown_summary(summary)}
    if len(certificates):
        blocks.update(certificate_blocks(certificates))
    if len(recovery):
        recovery.to_csv(os.path.join(out_results, "recovery_runs.csv"), index=False, float_format=FLOAT_FORMAT)
        blocks["recovery"] = markdown_recovery(recovery)
    markdown = "\n".join(blocks.values())
    with open(os.path.join(out_results, "tables.md"), "w") as file:
        file.write(markdown)
    print(markdown)
    for page in docs:
        fill_doc(page, blocks)

    by_experiment: dict[str, list[dict[str, Any]]] = {}
    for result in results:
        by_experiment.setdefault(result["job"]["experiment"], []).append(result)
    with tempfile.TemporaryDirectory() as tmp:
        for experiment, members in by_experiment.items():
            env_id = members[0]["job"]["env_id"]
            extra = None
            if experiment == "ablation_safe_x" and not any(r["job"]["group"] == "safe_x=4" for r in members):
                seeds = {result["job"]["seed"] for result in members}
                extra = {
                    "safe_x=4": [
                        result
                        for result in by_experiment.get(f"offpolicy_{env_id}", [])
                        if result["job"]["group"] == "lsac" and result["job"]["seed"] in seeds
                    ]
                }
            if experiment.startswith("investigate_"):
                # Beside the default LSAC runs and the linear-multiplier runs of the same seeds.
                seeds = {result["job"]["seed"] for result in members}
                references = [("lsac", f"offpolicy_{env_id}"), ("lsac_lambda=linear", "investigate_lambda_linear")]
                extra = {
                    group: [
                        result
                        for result in by_experiment.get(source, [])
                        if result["job"]["group"] == group and result["job"]["seed"] in seeds
                    ]
                    for group, source in references
                    if source != experiment
                }
            tree = zoo_tree(members, os.path.join(tmp, experiment), extra)
            # On-policy runs have many more (short, early) episodes: a wider window.
            window = str(50 if experiment.startswith("onpolicy_") else WINDOWS.get(env_id, 10))
            output = os.path.join(out_figures, f"{experiment}.png")
            plot(["learning", "-f", tree, "-e", env_id, "--source", "monitor", "-w", window, "-o", output])
            if experiment.startswith("offpolicy_"):
                for protocol in RECOVERY_PROTOCOLS:
                    recovery_figure(members, env_id, protocol, out_results, out_figures)


if __name__ == "__main__":
    main()
