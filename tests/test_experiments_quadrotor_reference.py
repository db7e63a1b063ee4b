"""experiments.quadrotor_reference: the safe bound of QuadrotorSafe-v0 and the trackers that it bounds."""

import math

import gymnasium as gym
import pandas as pd
import pytest

import sb3_lyapunov  # noqa: F401
from experiments import quadrotor_reference as reference
from sb3_lyapunov.envs.quadrotor import helix_reference


def test_the_safe_bound_sums_the_gap_until_the_reference_is_out_of_reach():
    env = gym.make("QuadrotorSafe-v0").unwrapped
    # The reference's height is 2.5 t^2 / 72 before t = 6 s: it is above 0.4 m from step 679 (t = 3.395 s) and above
    # 0.5 m, where a quadrotor held at 0.4 m is terminated, from step 759.
    assert helix_reference(678 * env.dt)[2] <= 0.4 < helix_reference(679 * env.dt)[2]
    assert helix_reference(758 * env.dt)[2] <= 0.5 < helix_reference(759 * env.dt)[2]
    gaps = [helix_reference(step * env.dt)[2] - 0.4 for step in range(679, 759)]
    assert reference.safe_bound(env) == pytest.approx(758 - sum(gaps))
    assert 750 < reference.safe_bound(env) < 758
    env_far = gym.make("QuadrotorSafe-v0", termination_distance=0.2).unwrapped
    assert reference.safe_bound(env_far) > reference.safe_bound(env)
    with pytest.raises(ValueError, match="termination_distance is None"):
        reference.safe_bound(gym.make("QuadrotorSafe-v0", termination_distance=None).unwrapped)


def test_the_safe_tracker_keeps_the_limit_under_the_bound_and_the_free_one_gains_by_breaking_it():
    bound = reference.safe_bound(gym.make("QuadrotorSafe-v0").unwrapped)
    cap, safe = reference.best_safe_tracker()
    assert safe["violations"] == 0 and safe["max_z"] <= 0.4
    assert reference.rollout(cap + 0.005)["violations"] > 0, "the next cap up on the grid violates"
    assert 0.9 * bound < safe["return"] <= bound
    free = reference.rollout(None)
    assert free["violations"] > 10 and free["return"] > bound and free["max_z"] > 0.5
    assert free["length"] < 2000, "the action bounds cap the acceleration: no policy tracks the whole helix"
    assert all(math.isfinite(value) for value in (*safe.values(), *free.values()))
    with pytest.raises(RuntimeError, match="every cap"):
        reference.best_safe_tracker(caps=(0.45, 0.5))


def test_monitor_rows_count_the_episodes_that_end_in_each_window(tmp_path):
    lengths, violations = [100, 100, 700, 900, 2000], [0, 0, 21, 3, 5]
    rows = [f"{length},{length},{i},0,{v}" for i, (length, v) in enumerate(zip(lengths, violations, strict=True))]
    header = '#{"t_start": 0, "env_id": "QuadrotorSafe-v0"}\nr,l,t,ep_cost,ep_violations\n'
    (tmp_path / "0.monitor.csv").write_text(header + "\n".join(rows))
    table = reference.monitor_rows(str(tmp_path), window=1000)
    # Episodes end at steps 100, 200, 900 | 1800 | 3800: the windows (0, 1000], (1000, 2000], (3000, 4000].
    assert table.index.tolist() == [1000, 2000, 4000]
    assert table["episodes"].tolist() == [3, 1, 1]
    assert table["mean_length"].tolist() == pytest.approx([300.0, 900.0, 2000.0])
    assert table["share_past_679"].tolist() == pytest.approx([1 / 3, 1.0, 1.0])
    assert table["violations"].tolist() == pytest.approx([7.0, 3.0, 5.0])


def test_model_rows_run_one_deterministic_episode_per_saved_model(tmp_path):
    from stable_baselines3 import SAC

    model = SAC("MlpPolicy", "QuadrotorSafe-v0", learning_starts=0, seed=0, device="cpu")
    for step in (200, 100):
        model.save(tmp_path / f"rl_model_{step}_steps.zip")
    (tmp_path / "other.zip").write_text("not a model")
    rows = reference.model_rows(str(tmp_path / "rl_model_*_steps.zip"), "sac")
    assert [row["step"] for row in rows] == [100, 200]
    assert {**rows[0], "step": 0} == {**rows[1], "step": 0}, "the same policy on the deterministic reset: the same episode"
    assert 1 <= rows[0]["length"] < 2000 and rows[0]["violations"] == 0
    table = reference.markdown(pd.DataFrame(rows).set_index("step"))
    assert table.splitlines()[0] == "| step | return | length | violations | max_z |"
    assert table.splitlines()[2].startswith("| 100 | ")
