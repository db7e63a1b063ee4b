"""
experiments.queue: the experiment grid as trials of an Optuna study (SQLite here), pulled by identical worker processes.

Two workers run each job exactly once; a job is never run again once done (also when it was queued twice, and across
invocations); a worker SIGKILLed in the middle of a training run loses its job to the next worker, which resumes it
from the last checkpoint to the same final parameters as an uninterrupted run.
"""

from __future__ import annotations

import json
import os
import pathlib
import signal
import subprocess
import sys
import time

import optuna
import pandas as pd
import pytest
from optuna.trial import TrialState

from experiments import child_env, queue
from experiments.jobs import Job

SETTINGS = {"eval_episodes": 1, "recovery_episodes": 1, "cert_episodes": 1, "checkpoint_every": 150}


def fake_job(job, runs, settings, checkpoint_every, results_csv=None, reuse_from=None, archive=None) -> str:
    """A job that logs who ran it (``<runs>/ran.txt``), takes a second, and leaves its ``result.json``."""
    job_dir = pathlib.Path(runs, job.experiment, job.name)
    job_dir.mkdir(parents=True, exist_ok=True)
    with open(pathlib.Path(runs, "ran.txt"), "a") as file:
        file.write(f"{job.experiment}/{job.name} {os.getpid()}\n")
    time.sleep(1.0)
    (job_dir / "result.json").write_text(json.dumps({"job": job.to_dict(), "final": {"return_mean": float(job.seed)}}))
    return f"{job.experiment}/{job.name}: faked"


def ran(runs: pathlib.Path) -> list[tuple[str, str]]:
    """:return: (job, worker pid) per run of :func:`fake_job`."""
    path = runs / "ran.txt"
    return [tuple(line.split()) for line in path.read_text().splitlines()] if path.exists() else []


def jobs(n: int, experiment: str = "grid") -> list[Job]:
    return [Job(experiment, "sac", "sac", "CartPoleSafe-v0", seed, 100) for seed in range(n)]


def study_of(runs: pathlib.Path, name: str = "grid") -> tuple[str, optuna.Study]:
    url = queue.default_storage(str(runs))
    return url, queue.open_study(queue.make_storage(url, 1, 5), name)


def test_two_workers_run_each_job_exactly_once(tmp_path):
    url, study = study_of(tmp_path)
    assert queue.enqueue(study, jobs(8), SETTINGS) == [f"grid/sac_seed{seed}: queued" for seed in range(8)]
    codes = queue.run_workers(2, url, "grid", str(tmp_path), run=fake_job, heartbeat_interval=1, grace_period=30)
    assert codes == [0, 0]
    runs = ran(tmp_path)
    assert sorted(job for job, _ in runs) == sorted(f"grid/sac_seed{seed}" for seed in range(8)), "each job once"
    assert len({pid for _, pid in runs}) == 2, "both workers pulled jobs"
    trials = study.get_trials()
    assert len(trials) == 8 and {t.state for t in trials} == {TrialState.COMPLETE}
    assert sorted((t.user_attrs["job_key"], t.value) for t in trials) == [(f"grid/sac_seed{s}", float(s)) for s in range(8)]
    assert trials[0].user_attrs["job"] == jobs(1)[0].to_dict() and trials[0].user_attrs["settings"] == SETTINGS
    assert queue.job_from_dict(trials[3].user_attrs["job"]) == jobs(8)[3]


def test_a_finished_job_is_never_run_again(tmp_path):
    url, study = study_of(tmp_path)
    queue.enqueue(study, jobs(2), SETTINGS)
    # The same job queued twice (two invocations at the same moment): it still runs once.
    study.enqueue_trial({}, user_attrs={"job_key": "grid/sac_seed0", "job": jobs(1)[0].to_dict(), "settings": SETTINGS})
    assert queue.run_workers(1, url, "grid", str(tmp_path), run=fake_job, heartbeat_interval=1) == [0]
    assert sorted(job for job, _ in ran(tmp_path)) == ["grid/sac_seed0", "grid/sac_seed1"]
    assert [t.state for t in study.get_trials()] == [TrialState.COMPLETE, TrialState.COMPLETE, TrialState.PRUNED]

    # Another invocation: the done jobs are not queued again, the new one is; the workers run only that one.
    statuses = queue.enqueue(study, jobs(3), SETTINGS)
    assert statuses == ["grid/sac_seed0: complete in trial 0", "grid/sac_seed1: complete in trial 1", "grid/sac_seed2: queued"]
    assert queue.run_workers(1, url, "grid", str(tmp_path), run=fake_job, heartbeat_interval=1) == [0]
    assert sorted(job for job, _ in ran(tmp_path)) == ["grid/sac_seed0", "grid/sac_seed1", "grid/sac_seed2"]

    # The same job with another budget is refused, naming what differs; a failed job is queued again.
    with pytest.raises(ValueError, match=r"grid/sac_seed0 \(trial 0, COMPLETE\) with other steps"):
        queue.enqueue(study, [Job("grid", "sac", "sac", "CartPoleSafe-v0", 0, 200)], SETTINGS)
    failed = jobs(4)[3]
    study.enqueue_trial({}, user_attrs={"job_key": "grid/sac_seed3", "job": failed.to_dict(), "settings": SETTINGS})
    popped = queue.pop(study, queue.make_storage(url, 1, 5))
    assert popped is not None and popped.user_attrs["job_key"] == "grid/sac_seed3"
    study.tell(popped.number, state=TrialState.FAIL)
    assert queue.enqueue(study, [failed], SETTINGS) == ["grid/sac_seed3: queued"]


def test_a_dead_workers_job_is_pulled_before_the_jobs_waiting(tmp_path):
    url = queue.default_storage(str(tmp_path))
    storage = queue.make_storage(url, heartbeat_interval=1, grace_period=1)
    study = queue.open_study(storage, "grid")
    queue.enqueue(study, jobs(3), SETTINGS)
    dead = queue.pop(study, storage)
    assert dead is not None and dead.user_attrs["job_key"] == "grid/sac_seed0"
    storage.record_heartbeat(dead._trial_id)  # then its worker dies: no heartbeat after this one
    time.sleep(2.0)
    queue.fail_stale_trials(study)
    assert [t.state for t in study.get_trials()] == [TrialState.FAIL] + [TrialState.WAITING] * 3
    order = [queue.pop(study, storage) for _ in range(3)]
    assert [(t.number, t.user_attrs["job_key"]) for t in order if t is not None] == [
        (3, "grid/sac_seed0"),  # the retry, enqueued last, comes first
        (1, "grid/sac_seed1"),
        (2, "grid/sac_seed2"),
    ]
    assert order[0].system_attrs["failed_trial"] == 0 and queue.pop(study, storage) is None


def test_the_runner_skips_jobs_with_a_result_and_queues_the_others(tmp_path, monkeypatch, capsys):
    from experiments import run as run_py

    runs = tmp_path / "runs"
    (job,) = run_py.build_jobs("first-run-cartpole", 100, (0,), False)[:1]
    job_dir = runs / job.experiment / job.name
    job_dir.mkdir(parents=True)
    (job_dir / "result.json").write_text(json.dumps({"job": job.to_dict()}))  # done before the queue existed
    monkeypatch.setattr(run_py.job_queue, "run_workers", lambda *args, **kwargs: [0])
    argv = ["run", "first-run-cartpole", "--steps", "100", "--seeds", "0", "--runs", str(runs), "--groups", job.group, "sac"]
    monkeypatch.setattr(sys, "argv", argv)
    run_py.main()
    out = capsys.readouterr().out
    assert f"{job.experiment}/{job.name}: done before" in out and f"{job.experiment}/sac_seed0: queued" in out
    study = optuna.load_study(study_name="first-run-cartpole", storage=queue.default_storage(str(runs)))
    assert [t.user_attrs["job_key"] for t in study.get_trials()] == [f"{job.experiment}/sac_seed0"]
    run_py.main()  # again: nothing new is queued
    assert len(study.get_trials()) == 1 and f"{job.experiment}/sac_seed0: waiting in trial 0" in capsys.readouterr().out


#: The first try's training process: at step 380 (after the checkpoint of step 300) it SIGKILLs its worker, then waits
#: for PR_SET_PDEATHSIG to kill it too.
KILL_THE_WORKER = """
import os, signal, sys, time
from stable_baselines3.common.callbacks import BaseCallback
from experiments import resumable_train

class KillTheWorker(BaseCallback):
    def _on_step(self):
        if self.num_timesteps == 380:
            with open({marker!r}, "w") as file:
                file.write(str(os.getpid()))
            os.kill(os.getppid(), signal.SIGKILL)
            time.sleep(120)
        return True

resumable_train.main(sys.argv[1:], extra_callbacks=[KillTheWorker()])
"""
TINY_LSAC = (
    ("learning_starts", "100"),
    ("batch_size", "32"),
    ("edge_batch_size", "32"),
    ("policy_kwargs", "dict(net_arch=[16, 16])"),
)


def run_or_kill_the_worker(job, runs, settings, checkpoint_every, results_csv=None, reuse_from=None, archive=None):
    """:func:`experiments.run.run_job`, whose first training run SIGKILLs the worker after its second checkpoint."""
    from experiments import run as run_py

    marker = os.path.join(runs, "killed.pid")
    if not os.path.exists(marker):
        zoo_command = run_py.train_command

        def killing_command(job, log_folder, every):
            command = zoo_command(job, log_folder, every)
            module = command.index("experiments.resumable_train")
            return [sys.executable, "-c", KILL_THE_WORKER.format(marker=marker), *command[module + 1 :]]

        run_py.train_command = killing_command
    return run_py.run_job(job, runs, settings, checkpoint_every, results_csv, reuse_from, archive)


def pid_is_gone(pid: int, wait: float = 10.0) -> bool:
    """:return: Whether the process is gone (or a zombie) within ``wait`` seconds."""
    deadline = time.time() + wait
    while time.time() < deadline:
        try:
            with open(f"/proc/{pid}/stat") as file:
                if file.read().rsplit(")", 1)[1].split()[0] in ("Z", "X"):
                    return True
        except FileNotFoundError:
            return True
        time.sleep(0.2)
    return False


def slow_fake_job(job, runs, settings, checkpoint_every, results_csv=None, reuse_from=None, archive=None) -> str:
    """A job that logs who runs it (``<runs>/ran.txt``) and then takes a minute."""
    with open(pathlib.Path(runs, "ran.txt"), "a") as file:
        file.write(f"{job.experiment}/{job.name} {os.getpid()}\n")
    time.sleep(60.0)
    return f"{job.experiment}/{job.name}: faked slowly"


#: A runner (``experiments.run`` in short): one worker on the study of ``runs``, running :func:`slow_fake_job`.
DRIVER = """
import sys
sys.path.insert(0, {tests!r})
from experiments import queue
from test_experiments_queue import slow_fake_job
queue.run_workers(1, {url!r}, "grid", {runs!r}, run=slow_fake_job, heartbeat_interval=1)
"""


@pytest.mark.skipif(not sys.platform.startswith("linux"), reason="PR_SET_PDEATHSIG is Linux's")
def test_a_killed_runner_leaves_no_worker_behind(tmp_path):
    url, study = study_of(tmp_path)
    queue.enqueue(study, jobs(1), SETTINGS)
    script = DRIVER.format(tests=os.path.dirname(__file__), url=url, runs=str(tmp_path))
    driver = subprocess.Popen([sys.executable, "-c", script], cwd=tmp_path, env=child_env())
    deadline = time.time() + 120
    while not ran(tmp_path) and time.time() < deadline:
        time.sleep(0.2)
    assert ran(tmp_path), "the worker started the job"
    worker_pid = int(ran(tmp_path)[0][1])
    driver.kill()
    driver.wait(timeout=10)
    assert pid_is_gone(worker_pid), "the worker dies with the runner that started it"


@pytest.mark.skipif(not sys.platform.startswith("linux"), reason="PR_SET_PDEATHSIG is Linux's")
def test_a_killed_workers_job_is_resumed_by_the_next_worker_to_the_same_parameters(tmp_path):
    import torch as th

    from experiments import run as run_py
    from sb3_lyapunov import LSAC

    job = Job("grid", "lsac", "lsac", "CartPoleSafe-v0", 3, 500, hyperparams=TINY_LSAC)
    straight_logs = tmp_path / "straight" / "grid" / "lsac_seed3" / "logs"
    command = run_py.train_command(job, str(straight_logs), checkpoint_every=0)  # the job's training, uninterrupted
    subprocess.run(command, check=True, cwd=tmp_path, env=child_env(), capture_output=True, timeout=600)

    runs = tmp_path / "queued"
    url, study = study_of(runs)
    queue.enqueue(study, [job], SETTINGS)
    kwargs = {"run": run_or_kill_the_worker, "heartbeat_interval": 1, "grace_period": 2}
    assert queue.run_workers(1, url, "grid", str(runs), **kwargs) == [-signal.SIGKILL]
    assert pid_is_gone(int((runs / "killed.pid").read_text())), "the training process dies with its worker"
    run = pathlib.Path("logs", "lsac", "CartPoleSafe-v0_1")
    assert os.listdir(runs / "grid" / "lsac_seed3" / run / "checkpoints") == ["step_300"]
    assert [t.state for t in study.get_trials()] == [TrialState.RUNNING]

    assert queue.run_workers(1, url, "grid", str(runs), **kwargs) == [0]  # the next worker
    first, retry = study.get_trials()
    assert (first.state, retry.state) == (TrialState.FAIL, TrialState.COMPLETE)
    assert retry.system_attrs["failed_trial"] == 0 and retry.user_attrs["job_key"] == "grid/lsac_seed3"
    assert "checkpoints/step_300 (step 300)" in (runs / "grid" / "lsac_seed3" / "train.log").read_text()
    assert (runs / "grid" / "lsac_seed3" / "result.json").exists()
    straight = LSAC.load(tmp_path / "straight" / "grid" / "lsac_seed3" / run / "CartPoleSafe-v0.zip", device="cpu")
    resumed = LSAC.load(runs / "grid" / "lsac_seed3" / run / "CartPoleSafe-v0.zip", device="cpu")
    assert (straight.num_timesteps, straight._n_updates) == (resumed.num_timesteps, resumed._n_updates)
    assert straight.num_timesteps == 500
    a, b = straight.get_parameters(), resumed.get_parameters()
    assert a.keys() == b.keys()
    for name in a:
        for key, value in a[name].items():
            if isinstance(value, th.Tensor):
                assert th.equal(value, b[name][key]), f"{name}.{key}"
    monitors = [
        pd.read_csv(folder / "grid" / "lsac_seed3" / run / "0.monitor.csv", skiprows=1).drop(columns="t")
        for folder in (tmp_path / "straight", runs)
    ]
    assert len(monitors[0]) >= 2
    pd.testing.assert_frame_equal(*monitors)
