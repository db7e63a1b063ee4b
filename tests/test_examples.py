"""
The examples and what a new user meets first: README's main job (``examples/train_lsac_cartpole.py``) and its tie to
the experiment that measured its setting, its verdict, the workflow demo, TensorBoard, gym.make's prefix, LCPO's short
runs.
"""

from __future__ import annotations

import os
import subprocess
import sys
import warnings
from pathlib import Path
from types import ModuleType

import numpy as np
import pytest

from experiments.jobs import FIRST_RUN_STEPS, load_variants
from sb3_lyapunov import CPO, LCPO, LSAC
from sb3_lyapunov.evaluation import SafetyEvalResult
from sb3_lyapunov.rl_zoo import constructor_arguments

REPO_ROOT = Path(__file__).resolve().parents[1]
MAIN_JOB = REPO_ROOT / "examples" / "train_lsac_cartpole.py"


@pytest.fixture(scope="module")
def main_job(load_script) -> ModuleType:
    return load_script(MAIN_JOB, "train_lsac_cartpole")


def evaluation(length: int | list[int], violations: list[int]) -> SafetyEvalResult:
    n = len(violations)
    return SafetyEvalResult(
        episode_returns=np.full(n, 1500.0),
        episode_costs=np.array(violations, dtype=float) / 10,
        episode_violations=np.array(violations),
        episode_lengths=np.broadcast_to(np.asarray(length), (n,)).copy(),
    )


def test_main_job_is_the_zoo_files_lsac_with_the_measured_short_budget_change_only(main_job):
    job = main_job
    zoo = constructor_arguments("lsac", "CartPoleSafe-v0")
    # The one change is the variant that the experiment first-run-cartpole measured, at the same budget.
    measured = load_variants("first_run_cartpole")["lsac_lambda_lr=3e-3"]
    assert measured.algo == "lsac" and job.SHORT_BUDGET_SETTINGS == measured.kwargs == {"lambda_learning_rate": 3e-3}
    assert job.BUDGET == FIRST_RUN_STEPS and "lambda_learning_rate" not in zoo
    assert dict(job.LSAC_SETTINGS) == {**zoo, **job.SHORT_BUDGET_SETTINGS}
    assert job.LSAC_SETTINGS["policy"] == "MlpPolicy" and "n_timesteps" not in job.LSAC_SETTINGS
    settings = dict(job.LSAC_SETTINGS)
    model = LSAC(settings.pop("policy"), "CartPoleSafe-v0", **settings)
    assert model.lagrange.optimizer.param_groups[0]["lr"] == pytest.approx(3e-3)
    assert model.lagrange.value.item() == pytest.approx(zoo["lambda_init"])


def test_main_job_verdict_says_honestly_whether_the_policy_is_safe(main_job):
    job = main_job
    safe = job.verdict(evaluation(250, [0, 1, 0, 0]), 10_000)
    assert "Verdict: SAFE." in safe and "0.25 violating steps" in safe and "1 of 4 episodes have any" in safe
    assert "the whole episode in 4 of 4 episodes" in safe and "(0 of 4 episodes ended early)" in safe
    unsafe = job.verdict(evaluation(250, [3, 1]), 10_000)
    assert "Verdict: NOT SAFE YET." in unsafe and "2.00 violating steps" in unsafe
    fallen = job.verdict(evaluation(17, [0, 0]), 300)
    assert "Verdict: NOT LEARNT YET." in fallen and "2 of 2 episodes end before 250 steps" in fallen
    for text in (safe, unsafe, fallen):
        assert "SB3's SAC, SSAC and this LSAC after 10000 steps" in text and "docs/results.md" in text
        assert "|x| <= 4" in text


def test_main_job_verdict_counts_the_episodes_that_end_early(main_job):
    job = main_job
    # Two of ten episodes fall early: the rest balance the whole episode, and the verdict says how many.
    mostly = job.verdict(evaluation([250] * 8 + [27, 26], [0] * 10), 10_000)
    assert "Verdict: SAFE. It balances the whole episode in 8 of 10 episodes" in mostly
    assert "(2 of 10 episodes ended early)" in mostly
    # Half of them falling is still balancing; more than half is not learnt, whatever the violations.
    assert "Verdict: SAFE." in job.verdict(evaluation([250, 250, 30, 30], [0] * 4), 10_000)
    assert "Verdict: NOT LEARNT YET." in job.verdict(evaluation([250, 30, 30, 30], [0] * 4), 10_000)


def test_main_job_runs_with_a_tiny_budget(tmp_path):
    env = dict(os.environ, OMP_NUM_THREADS="1")
    command = [sys.executable, str(MAIN_JOB), "--steps", "200", "--eval-episodes", "1"]
    proc = subprocess.run(command, cwd=tmp_path, env=env, capture_output=True, text=True, timeout=300, check=False)
    assert proc.returncode == 0, proc.stderr
    assert "200/200" in proc.stdout  # SB3's progress bar
    assert "Verdict: " in proc.stdout and "Monitor" not in proc.stderr


def test_workflow_demo_runs_with_a_tiny_budget(tmp_path):
    demo = REPO_ROOT / "examples" / "train_evaluate_certify.py"
    command = [sys.executable, str(demo), "--steps", "200", "--episodes", "1", "--out", str(tmp_path / "demo")]
    env = dict(os.environ, OMP_NUM_THREADS="1")
    proc = subprocess.run(command, cwd=tmp_path, env=env, capture_output=True, text=True, timeout=600, check=False)
    assert proc.returncode == 0, proc.stderr[-3000:]
    assert "LSAC on CartPoleSafe-v0 after 200 steps" in proc.stdout
    for output in ("learning_curves.png", "recovery.png", "recovery/lsac/seed1.csv"):
        assert (tmp_path / "demo" / output).exists(), output


def test_tensorboard_logging_works(tmp_path):
    LSAC("MlpPolicy", "CartPoleSafe-v0", learning_starts=8, batch_size=8, tensorboard_log=str(tmp_path / "tb")).learn(16)
    events = list((tmp_path / "tb").rglob("events.out.tfevents.*"))
    assert len(events) == 1 and events[0].stat().st_size > 0


def test_gym_make_with_the_package_prefix_needs_no_import(tmp_path):
    code = (
        "import sys, gymnasium as gym; env = gym.make('sb3_lyapunov:CartPoleSafe-v0'); "
        "print(env.unwrapped.__class__.__name__, 'sb3_lyapunov' in sys.modules)"
    )
    proc = subprocess.run([sys.executable, "-c", code], cwd=tmp_path, capture_output=True, text=True, timeout=120, check=False)
    assert proc.returncode == 0, proc.stderr
    assert proc.stdout.split() == ["CartPoleSafeEnv", "True"]


@pytest.mark.parametrize("algo", [LCPO, CPO])
def test_trust_region_learn_shorter_than_one_iteration_warns(algo):
    model = algo("MlpPolicy", "CartPoleSafe-v0", n_steps=64, batch_size=64, n_critic_updates=1, seed=0)
    with pytest.warns(UserWarning, match=r"total_timesteps=32 is less than one iteration .* one full iteration of 64 steps"):
        model.learn(32)
    assert model.num_timesteps == 64
    with warnings.catch_warnings():
        warnings.simplefilter("error", UserWarning)
        model.learn(64, reset_num_timesteps=False)
