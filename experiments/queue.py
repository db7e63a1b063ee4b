"""
The experiment grid on Optuna's storage: every job of an experiment is one enqueued trial of an Optuna study, and any
number of identical workers, on one machine or many, pull the trials, run their jobs and record them.

- :func:`enqueue` adds one ``WAITING`` trial per job (``study.enqueue_trial``) with the job's identity in its user
  attributes (``job_key`` = ``<experiment>/<job>``, the job folder under the runs folder; ``job``: the whole job;
  ``settings``: the evaluation settings and ``checkpoint_every``), unless the study already has a trial of that job
  that is ``WAITING``, ``RUNNING`` or ``COMPLETE`` (a failed job is queued again).
- :func:`worker` pulls ``WAITING`` trials one at a time (the storage's compare-and-set from ``WAITING`` to
  ``RUNNING``, the call ``study.ask()`` makes, without ``ask``'s fallback of creating a new trial), records a heartbeat
  every ``heartbeat_interval`` seconds while the job runs (``storage.record_heartbeat``), runs the job
  (:func:`experiments.run.run_job`: training with checkpoints and exact resume in the job's folder, evaluation, the
  ``runs.csv`` row and the archive) and records it (``study.tell``: the final deterministic return, or ``FAIL``).
- A worker that dies stops beating; once its trial's heartbeat is older than ``grace_period``, the next worker's
  ``optuna.storages.fail_stale_trials`` marks it ``FAIL`` and ``RetryHeartbeatStaleTrialCallback`` enqueues a copy
  (same user attributes), which the next worker pulls before the other waiting jobs and resumes from the job's last
  checkpoint. The training and evaluation processes of a worker die with it (``PR_SET_PDEATHSIG``), so a retried job
  never runs twice at once.
- A worker stops when the study has no ``WAITING`` and no ``RUNNING`` trial (while another worker's job runs, it
  waits, to take the job over if that worker dies).

The storage is an SQLite file in the runs folder (:func:`default_storage`) or any SQLAlchemy URL, e.g. a PostgreSQL
database shared by several machines. Optuna's SQLite transactions are not serialised across processes (two workers
can both move one trial to ``RUNNING``), so :func:`make_storage` makes every SQLite transaction ``BEGIN IMMEDIATE``;
PostgreSQL and MySQL lock the trial's row (``SELECT ... FOR UPDATE``).
"""

from __future__ import annotations

import json
import math
import multiprocessing
import os
import threading
import time
import warnings
from collections.abc import Callable, Iterable
from typing import Any

import optuna
import sqlalchemy
from optuna.trial import FrozenTrial, TrialState

from experiments.jobs import Job

#: The study's SQLite file in the runs folder (the default storage).
STORAGE_FILE = "queue.db"
#: Seconds between two heartbeats of a running job, and seconds without one after which its job is run again.
HEARTBEAT_INTERVAL = 30
GRACE_PERIOD = 300
#: How often a job whose worker died is queued again (in one invocation; a later invocation queues it anew).
MAX_RETRY = 3
#: The trial states of a job that is queued, under way or done (a ``FAIL``ed or ``PRUNED`` job is queued again).
LIVE_STATES = (TrialState.WAITING, TrialState.RUNNING, TrialState.COMPLETE)

#: ``run(job, runs, settings, checkpoint_every, results_csv, reuse_from, archive) -> status`` (``run_job``'s signature).
Runner = Callable[..., str]


def default_storage(runs: str) -> str:
    """
    :param runs: The runs folder.
    :return: The URL of the SQLite file ``<runs>/queue.db``.
    """
    return f"sqlite:///{os.path.join(os.path.abspath(runs), STORAGE_FILE)}"


def make_storage(
    url: str, heartbeat_interval: int = HEARTBEAT_INTERVAL, grace_period: int = GRACE_PERIOD
) -> optuna.storages.RDBStorage:
    """
    :param url: An SQLAlchemy URL (``sqlite:///<file>``, ``postgresql://user:password@host/db``, ...).
    :param heartbeat_interval: Seconds between two heartbeats of a running trial.
    :param grace_period: Seconds without a heartbeat after which a running trial is stale and run again.
    :return: Optuna's RDB storage, with heartbeats and :data:`MAX_RETRY` retries of a stale trial.
    """
    sqlite = url.startswith("sqlite")
    if sqlite:
        os.makedirs(os.path.dirname(url.removeprefix("sqlite:///")) or ".", exist_ok=True)
    # SQLite: no implicit transactions of the driver, one BEGIN IMMEDIATE per transaction (below), long lock waits.
    engine_kwargs = {"connect_args": {"timeout": 600, "isolation_level": None}} if sqlite else None
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", optuna.exceptions.ExperimentalWarning)
        storage = optuna.storages.RDBStorage(
            url,
            engine_kwargs=engine_kwargs,
            heartbeat_interval=heartbeat_interval,
            grace_period=grace_period,
            heartbeat_stale_trial_callback=optuna.storages.RetryHeartbeatStaleTrialCallback(max_retry=MAX_RETRY),
        )
    if sqlite:
        sqlalchemy.event.listen(storage.engine, "begin", lambda connection: connection.exec_driver_sql("BEGIN IMMEDIATE"))
    return storage


def job_key(job: Job) -> str:
    """:return: The job's identity in a study: its folder under the runs folder, ``<experiment>/<job>``."""
    return f"{job.experiment}/{job.name}"


def job_from_dict(data: dict[str, Any]) -> Job:
    """
    :param data: :meth:`Job.to_dict`'s dict (a trial's ``job`` attribute).
    :return: The job.
    """
    tuples = {key: tuple(data[key].items()) for key in ("env_kwargs", "train_env_kwargs", "hyperparams")}
    return Job(**{**data, **tuples})


def open_study(storage: optuna.storages.RDBStorage, name: str) -> optuna.Study:
    """:return: The study ``name`` in ``storage`` (created if there is none; its value: the final return)."""
    return optuna.create_study(study_name=name, storage=storage, direction="maximize", load_if_exists=True)


def trials_by_job(study: optuna.Study, states: Iterable[TrialState] | None = None) -> dict[str, list[FrozenTrial]]:
    """:return: The study's trials (of these states) by their ``job_key``, in trial order."""
    found: dict[str, list[FrozenTrial]] = {}
    for trial in study.get_trials(deepcopy=False, states=tuple(states) if states else None):
        if "job_key" in trial.user_attrs:
            found.setdefault(trial.user_attrs["job_key"], []).append(trial)
    return found


def enqueue(study: optuna.Study, jobs: Iterable[Job], settings: dict[str, Any]) -> list[str]:
    """
    Enqueue each job that has no ``WAITING``, ``RUNNING`` or ``COMPLETE`` trial in ``study``.

    :param study: The study.
    :param jobs: The jobs (those whose ``result.json`` exists are left out by the caller).
    :param settings: The evaluation settings and ``checkpoint_every``, the same for every worker.
    :return: One status per job: ``queued``, or which trial has it.
    :raises ValueError: If the study has the job (same folder) with other training or evaluation settings.
    """
    existing = trials_by_job(study, LIVE_STATES)
    statuses = []
    for job in jobs:
        key, spec = job_key(job), json.loads(json.dumps(job.to_dict()))  # as the storage returns it
        live = existing.get(key, [])
        for trial in live:
            if (trial.user_attrs["job"], trial.user_attrs["settings"]) != (spec, settings):
                theirs = {**trial.user_attrs["job"], **trial.user_attrs["settings"]}
                differ = sorted(k for k, v in {**spec, **settings}.items() if theirs.get(k) != v)
                raise ValueError(
                    f"study {study.study_name!r} has {key} (trial {trial.number}, {trial.state.name}) with other "
                    f"{', '.join(differ)}; run it with the same arguments, or use another --study or --storage"
                )
        if live:
            statuses.append(f"{key}: {live[-1].state.name.lower()} in trial {live[-1].number}")
            continue
        study.enqueue_trial({}, user_attrs={"job_key": key, "job": spec, "settings": settings})
        statuses.append(f"{key}: queued")
    return statuses


def pop(study: optuna.Study, storage: optuna.storages.BaseStorage) -> FrozenTrial | None:
    """
    Take the first ``WAITING`` trial (``WAITING`` -> ``RUNNING``, as ``study.ask()`` does; atomic in the storage).
    The retries of dead workers' jobs come first: Optuna enqueues a retry after the jobs already waiting, but a retried
    job resumes from its checkpoint, so running it first finishes its row soonest.

    :param study: The study.
    :param storage: Its storage.
    :return: The trial, now ``RUNNING`` and this worker's, or None if none is waiting.
    """
    waiting = study.get_trials(deepcopy=False, states=(TrialState.WAITING,))
    for trial in sorted(waiting, key=lambda waiting_trial: "failed_trial" not in waiting_trial.system_attrs):
        try:
            if storage.set_trial_state_values(trial._trial_id, state=TrialState.RUNNING):
                return storage.get_trial(trial._trial_id)
        except optuna.exceptions.UpdateFinishedTrialError:
            continue
    return None


class Heartbeat:
    """
    ``with Heartbeat(storage, trial_id, interval):`` records the trial's heartbeat now and every ``interval`` seconds.

    :param storage: The RDB storage.
    :param trial_id: The trial's storage id.
    :param interval: Seconds between two heartbeats.
    """

    def __init__(self, storage: optuna.storages.RDBStorage, trial_id: int, interval: float) -> None:
        self.storage, self.trial_id, self.interval = storage, trial_id, interval
        self._stop = threading.Event()
        self._thread = threading.Thread(target=self._beat, daemon=True)

    def _beat(self) -> None:
        while not self._stop.wait(self.interval):
            self.storage.record_heartbeat(self.trial_id)

    def __enter__(self) -> Heartbeat:
        self.storage.record_heartbeat(self.trial_id)
        self._thread.start()
        return self

    def __exit__(self, *exc: object) -> None:
        self._stop.set()
        self._thread.join()


def fail_stale_trials(study: optuna.Study) -> None:
    """Fail the trials of dead workers (heartbeat older than the grace period); the retry callback requeues them."""
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", optuna.exceptions.ExperimentalWarning)
        optuna.storages.fail_stale_trials(study)


def run_trial(
    study: optuna.Study,
    storage: optuna.storages.BaseStorage,
    trial: FrozenTrial,
    runs: str,
    results_csv: str | None,
    reuse_from: list[str] | None,
    archive: str | None,
    run: Runner,
) -> str:
    """
    Run the job of a trial this worker holds and record it.

    :param study: The study.
    :param storage: Its storage.
    :param trial: The trial (``RUNNING``, this worker's).
    :param runs: The runs folder.
    :param results_csv: A per-run table receiving the job's row, or None.
    :param reuse_from: Experiment folders whose finished runs with the job's training command are copied.
    :param archive: A folder receiving the job's results without its model, or None.
    :param run: The job function.
    :return: A one-line status.
    """
    key = trial.user_attrs["job_key"]
    # A job enqueued twice (two invocations at once): the lowest-numbered unfinished trial runs it, a finished one wins.
    for other in trials_by_job(study).get(key, []):
        if other.number != trial.number and (
            other.state == TrialState.COMPLETE or (other.state == TrialState.RUNNING and other.number < trial.number)
        ):
            study.tell(trial.number, state=TrialState.PRUNED)
            return f"{key}: {other.state.name.lower()} in trial {other.number} (trial {trial.number} dropped)"
    retry = trial.system_attrs.get("failed_trial")
    job, settings = job_from_dict(trial.user_attrs["job"]), dict(trial.user_attrs["settings"])
    checkpoint_every = settings.pop("checkpoint_every")
    try:
        status = run(job, runs, settings, checkpoint_every, results_csv, reuse_from, archive)
    except Exception as error:  # the job failed (a training or evaluation process, or a bad setting): not retried now
        storage.set_trial_user_attr(trial._trial_id, "error", f"{type(error).__name__}: {error}"[-1000:])
        study.tell(trial.number, state=TrialState.FAIL)
        return f"{key}: FAILED ({type(error).__name__}: {error}); see its train.log / evaluate.log"
    study.tell(trial.number, final_return(os.path.join(runs, key, "result.json")))
    return status + (f" (retry of trial {retry})" if retry is not None else "")


def final_return(result_path: str) -> float:
    """:return: The final deterministic return of a ``result.json`` (0.0 where there is none: a fake job)."""
    try:
        with open(result_path) as file:
            value = float(json.load(file)["final"]["return_mean"])
    except (FileNotFoundError, KeyError, TypeError, ValueError):
        return 0.0
    return value if math.isfinite(value) else 0.0


def worker(
    url: str,
    study_name: str,
    runs: str,
    results_csv: str | None = None,
    reuse_from: list[str] | None = None,
    archive: str | None = None,
    heartbeat_interval: int = HEARTBEAT_INTERVAL,
    grace_period: int = GRACE_PERIOD,
    start: float | None = None,
    run: Runner | None = None,
) -> None:
    """
    Pull, run and record the study's jobs until none is waiting or running.

    :param url: The storage's SQLAlchemy URL.
    :param study_name: The study.
    :param runs: The runs folder of this worker (the jobs' folders; the working directory of their processes).
    :param results_csv: A per-run table receiving each finished job's row, or None.
    :param reuse_from: Experiment folders whose finished runs with a job's training command are copied.
    :param archive: A folder receiving each finished job's results without its model, or None.
    :param heartbeat_interval: Seconds between two heartbeats.
    :param grace_period: Seconds without a heartbeat after which a job is run again.
    :param start: The driver's start time (for the status lines).
    :param run: The job function (default :func:`experiments.run.run_job`).
    """
    if run is None:
        from experiments.run import run_job

        run = run_job
    optuna.logging.set_verbosity(optuna.logging.WARNING)
    start = time.time() if start is None else start
    storage = make_storage(url, heartbeat_interval, grace_period)
    study = optuna.load_study(study_name=study_name, storage=storage)
    while True:
        fail_stale_trials(study)
        trial = pop(study, storage)
        if trial is None:
            if not study.get_trials(deepcopy=False, states=(TrialState.RUNNING,)):
                return
            time.sleep(heartbeat_interval)  # another worker's job runs: take it over if that worker dies
            continue
        with Heartbeat(storage, trial._trial_id, heartbeat_interval):
            status = run_trial(study, storage, trial, runs, results_csv, reuse_from, archive, run)
        print(f"[{time.strftime('%H:%M:%S')} +{time.time() - start:.0f} s] {status}", flush=True)


def _worker_process(*args: Any, **kwargs: Any) -> None:
    """:func:`worker` in a process of its own that dies with its driver: a killed runner leaves no worker behind."""
    from experiments.run import die_with_parent

    die_with_parent()
    driver = multiprocessing.parent_process()
    if driver is not None and not driver.is_alive():  # the driver died before the line above took effect
        return
    worker(*args, **kwargs)


def run_workers(n_workers: int, url: str, study_name: str, runs: str, **kwargs: Any) -> list[int | None]:
    """
    Run ``n_workers`` :func:`worker` processes and wait for them.

    :param n_workers: Number of workers.
    :param url: The storage's SQLAlchemy URL.
    :param study_name: The study.
    :param runs: The runs folder.
    :param kwargs: :func:`worker`'s other arguments.
    :return: The workers' exit codes.
    """
    context = multiprocessing.get_context("spawn")  # no SQLAlchemy engine or thread crosses a fork
    processes = [
        context.Process(target=_worker_process, args=(url, study_name, runs), kwargs=kwargs) for _ in range(n_workers)
    ]
    for process in processes:
        process.start()
    for process in processes:
        process.join()
    return [process.exitcode for process in processes]
