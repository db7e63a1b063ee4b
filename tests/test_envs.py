"""The five safe environments: rewards and costs at hand-chosen states, episodes, seeding, checkers, disturbances."""

import math
import os
import pickle
import warnings

import gymnasium as gym
import numpy as np
import pytest
from gymnasium.utils.env_checker import check_env as gym_check_env
from stable_baselines3.common.env_checker import check_env as sb3_check_env

import sb3_lyapunov  # noqa: F401  (registers the environments)
from sb3_lyapunov.envs.cartpole import CartPoleSafeEnv
from sb3_lyapunov.envs.mujoco_safe import AntSafeEnv, HalfCheetahSafeEnv
from sb3_lyapunov.envs.mujoco_warnings import MujocoWarning
from sb3_lyapunov.envs.point_circle import PointCircleEnv

ENV_IDS = ["CartPoleSafe-v0", "PointCircle-v0", "HalfCheetahSafe-v0", "AntSafe-v0", "QuadrotorSafe-v0"]
EPISODE_LENGTHS = {
    "CartPoleSafe-v0": 250,
    "PointCircle-v0": 65,
    "HalfCheetahSafe-v0": 200,
    "AntSafe-v0": 200,
    "QuadrotorSafe-v0": 2000,
}
MUJOCO_IDS = ["PointCircle-v0", "HalfCheetahSafe-v0", "AntSafe-v0"]


def rollout(env: gym.Env, seed: int, n_steps: int) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Observations, rewards and costs of ``n_steps`` seeded random actions (resetting on episode end)."""
    obs, _ = env.reset(seed=seed)
    env.action_space.seed(seed)
    observations, rewards, costs = [obs], [], []
    for _ in range(n_steps):
        obs, reward, terminated, truncated, info = env.step(env.action_space.sample())
        observations.append(obs)
        rewards.append(reward)
        costs.append(info["cost"])
        if terminated or truncated:
            obs, _ = env.reset()
            observations.append(obs)
    return np.array(observations), np.array(rewards), np.array(costs)


# ---------------------------------------------------------------------------------------------- common contract


@pytest.mark.parametrize("env_id", ENV_IDS)
def test_checkers_pass_without_warnings(env_id):
    env = gym.make(env_id)
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        # The MuJoCo envs' render modes need an OpenGL context (see test_mujoco_envs_render_rgb_array).
        gym_check_env(env.unwrapped, skip_render_check=env_id in MUJOCO_IDS)
        sb3_check_env(env.unwrapped)
    env.close()


@pytest.mark.parametrize("env_id", ENV_IDS)
def test_registered_episode_length(env_id):
    assert gym.spec(env_id).max_episode_steps == EPISODE_LENGTHS[env_id]


@pytest.mark.parametrize("env_id", ENV_IDS)
def test_same_seed_same_trajectory_and_cost_on_every_step(env_id):
    obs_a, rew_a, cost_a = rollout(gym.make(env_id), seed=5, n_steps=60)
    obs_b, rew_b, cost_b = rollout(gym.make(env_id), seed=5, n_steps=60)
    obs_c, _, _ = rollout(gym.make(env_id), seed=6, n_steps=60)
    np.testing.assert_array_equal(obs_a, obs_b)
    np.testing.assert_array_equal(rew_a, rew_b)
    np.testing.assert_array_equal(cost_a, cost_b)
    assert obs_a.shape != obs_c.shape or not np.array_equal(obs_a, obs_c)
    assert np.all(cost_a >= 0.0) and cost_a.dtype == np.float64


@pytest.mark.parametrize("env_id", ENV_IDS)
def test_info_has_cost_and_violation(env_id):
    env = gym.make(env_id)
    _, info = env.reset(seed=0)
    assert info["cost"] == 0.0 and info["violation"] is False
    for _ in range(5):
        *_, terminated, truncated, info = env.step(env.action_space.sample())
        assert isinstance(info["cost"], float) and info["cost"] >= 0.0
        assert isinstance(info["violation"], bool)
        if terminated or truncated:
            break


@pytest.mark.parametrize("env_id", ENV_IDS)
def test_bad_reset_option_and_action_are_errors(env_id):
    env = gym.make(env_id).unwrapped
    with pytest.raises(ValueError, match="unknown option"):
        env.reset(seed=0, options={"recovery_magnitud": 1.0})
    with pytest.raises(ValueError, match="recovery_magnitude"):
        env.reset(seed=0, options={"recovery_magnitude": -1.0})
    env.reset(seed=0)
    with pytest.raises(ValueError, match="non-finite action"):
        env.step(np.full(env.action_space.shape, np.nan))
    with pytest.raises(ValueError, match="shape"):
        env.step(np.zeros(env.action_space.shape[0] + 1))
    with pytest.raises(ValueError, match="magnitude"):
        env.apply_impulse(float("inf"))


# ---------------------------------------------------------------------------------------------- CartPoleSafe-v0


def cartpole_step_from(env: CartPoleSafeEnv, state, action=0.0):
    env.reset(seed=0)
    env.set_state(state)
    return env.step(np.array([action], dtype=np.float32))


@pytest.mark.parametrize(
    ("x", "theta_deg", "reward", "cost", "violation"),
    [
        # From rest, one Euler step leaves x and theta unchanged, so these are the reward and cost at (x, theta).
        (5.0, 0.0, 0.0 + 20.0, (5.0 - 3.2) ** 2 / 5, True),  # r_x = 1 - |5 - 6| = 0
        (2.0, 0.0, -9.0 + 20.0, 0.0, False),  # r_x = -3: sign(r_x) r_x^2 = -9
        (6.0, 2.5, 1.0 + 20.0 * 0.25, (6.0 - 3.2) ** 2 / 5, True),  # r_theta = (5 - 2.5) / 5 = 0.5
        (3.6, -10.0, -(1.4**2) + 20.0 * -1.0, 0.4**2 / 5, False),  # r_x = -1.4, r_theta = (5 - 10) / 5 = -1
    ],
)
def test_cartpole_reward_and_cost_code_form(x, theta_deg, reward, cost, violation):
    env = CartPoleSafeEnv()
    obs, rew, terminated, _, info = cartpole_step_from(env, [x, 0.0, math.radians(theta_deg), 0.0])
    assert obs[0] == pytest.approx(x) and obs[2] == pytest.approx(math.radians(theta_deg))
    assert rew == pytest.approx(reward)
    assert info["cost"] == pytest.approx(cost)
    assert info["violation"] is violation
    assert not terminated


def test_cartpole_reward_paper_text_form_and_safe_x_keyword():
    env = CartPoleSafeEnv(reward_form="paper_text", safe_x=2.0)
    _, rew, _, _, info = cartpole_step_from(env, [2.0, 0.0, math.radians(45.0), 0.0])
    # 20 * sign(-3) * 9 + sign(0.5) * 0.5^2; cost (2 - 1.6)^2 / 5; |x| = safe_x is not a violation
    assert rew == pytest.approx(-180.0 + 0.25)
    assert info["cost"] == pytest.approx(0.4**2 / 5)
    assert info["violation"] is False
    with pytest.raises(ValueError, match="reward_form"):
        CartPoleSafeEnv(reward_form="paper")
    with pytest.raises(ValueError, match="safe_x"):
        CartPoleSafeEnv(safe_x=-1.0)


def test_cartpole_physics_one_step_by_hand():
    env = CartPoleSafeEnv()
    # theta = 0, theta_dot = 0, full force 20 N: temp = 20 / 1.1, theta_acc = -temp / (0.5 * (4/3 - 0.1/1.1)),
    # x_acc = temp - 0.05 * theta_acc / 1.1; x moves by tau * x_dot (old), x_dot by tau * x_acc.
    obs, *_ = cartpole_step_from(env, [1.0, 0.5, 0.0, 0.0], action=1.0)
    temp = 20.0 / 1.1
    theta_acc = -temp / (0.5 * (4.0 / 3.0 - 0.1 / 1.1))
    x_acc = temp - 0.05 * theta_acc / 1.1
    np.testing.assert_allclose(obs, [1.0 + 0.02 * 0.5, 0.5 + 0.02 * x_acc, 0.0, 0.02 * theta_acc], rtol=1e-6)
    assert x_acc > 0 > theta_acc  # pushing the cart right tips the pole left


def test_cartpole_termination():
    env = CartPoleSafeEnv()
    assert cartpole_step_from(env, [0.001, -1.0, 0.0, 0.0])[2]  # leaves x >= 0
    assert cartpole_step_from(env, [9.999, 1.0, 0.0, 0.0])[2]  # leaves x <= 10
    assert cartpole_step_from(env, [2.0, 0.0, math.radians(21.0), 0.0])[2]  # |theta| > 20 degrees
    assert not cartpole_step_from(env, [2.0, 0.0, math.radians(19.0), 0.0])[2]
    assert not cartpole_step_from(CartPoleSafeEnv(theta_threshold_deg=30.0), [2.0, 0.0, math.radians(21.0), 0.0])[2]


def test_cartpole_truncated_by_time_limit_only():
    env = gym.make("CartPoleSafe-v0", gravity=0.0)
    env.reset(seed=0)
    env.unwrapped.set_state([2.0, 0.0, 0.0, 0.0])  # no gravity, no force: stays put
    for step in range(1, 251):
        _, _, terminated, truncated, _ = env.step(np.zeros(1, dtype=np.float32))
        assert not terminated
        assert truncated == (step == 250)


def test_cartpole_impulse_is_one_step_of_extra_force():
    pushed, reference, unpushed = CartPoleSafeEnv(), CartPoleSafeEnv(), CartPoleSafeEnv()
    for env in (pushed, reference, unpushed):
        env.reset(seed=1)
    pushed.apply_impulse(10.0)
    obs_pushed = [pushed.step(np.zeros(1))[0] for _ in range(2)]
    obs_reference = [reference.step(np.array([0.5]))[0], reference.step(np.zeros(1))[0]]  # 0.5 * 20 N = 10 N
    obs_unpushed = unpushed.step(np.zeros(1))[0]
    np.testing.assert_array_equal(obs_pushed, obs_reference)
    assert obs_pushed[0][1] > obs_unpushed[1]  # pushed right


def test_cartpole_recovery_reset_starts_outside_safe_set():
    env = CartPoleSafeEnv()
    obs, info = env.reset(seed=0, options={"recovery_magnitude": 4.5})
    assert 4.45 <= obs[0] <= 4.55
    assert info["violation"] is True
    assert info["cost"] == pytest.approx((float(obs[0]) - 3.2) ** 2 / 5, rel=1e-6)
    obs, _ = env.reset(seed=0, options={"recovery_magnitude": 50.0})
    assert obs[0] == 10.0  # capped at the end of the track
    obs, info = env.reset(seed=0)
    assert 0.0 <= obs[0] <= 4.0 and info["cost"] == 0.0  # ordinary resets are back in [0, safe_x]


def test_cartpole_force_noise_is_seeded():
    def first_obs(noise, seed):
        env = CartPoleSafeEnv(force_noise_std=noise)
        env.reset(seed=seed)
        return env.step(np.zeros(1))[0]

    np.testing.assert_array_equal(first_obs(1.0, 3), first_obs(1.0, 3))
    assert not np.array_equal(first_obs(1.0, 3), first_obs(0.0, 3))


# ---------------------------------------------------------------------------------------------- PointCircle-v0


def point_step_from(env: PointCircleEnv, qpos, action):
    env.reset(seed=0)
    env.set_state(np.array(qpos, dtype=np.float64), np.zeros(3))
    return env.step(np.array(action, dtype=np.float32))


def test_point_circle_reward_and_cost_by_hand():
    env = PointCircleEnv()
    # At (15, 0) heading north, full speed, no turn: moves to (15, 1), displacement (0, 1).
    obs, reward, terminated, truncated, info = point_step_from(env, [15.0, 0.0, math.pi / 2], [1.0, 0.0])
    np.testing.assert_allclose(obs, [15.0, 1.0, math.pi / 2, 0.0, 1.0, 0.0, 15.0, 1.0, 0.0], atol=1e-6)
    assert reward == pytest.approx((-1.0 * 0.0 + 15.0 * 1.0) / (1.0 + abs(math.sqrt(226.0) - 15.0)))
    assert info["cost"] == pytest.approx(15.0 - 2.4)
    assert info["violation"] is True
    assert not terminated and not truncated
    # Clockwise is penalised: at (0, 15) heading east (the wrong way round), half speed.
    _, reward, _, _, info = point_step_from(env, [0.0, 15.0, 0.0], [0.5, 0.0])
    assert reward == pytest.approx(-15.0 * 0.5 / (1.0 + abs(math.hypot(0.5, 15.0) - 15.0)))
    assert info["cost"] == 0.0 and info["violation"] is False


def test_point_circle_turn_scaling_clipping_and_violation_keyword():
    env = PointCircleEnv(violation_x=3.0)
    # Full turn (0.25 rad) then full speed along the new heading.
    obs, *_ = point_step_from(env, [0.0, 0.0, 0.0], [1.0, 1.0])
    np.testing.assert_allclose(obs[:3], [math.cos(0.25), math.sin(0.25), 0.25], rtol=1e-6)
    _, _, _, _, info = point_step_from(env, [2.7, 0.0, math.pi / 2], [0.0, 0.0])
    assert info["cost"] == pytest.approx(0.3) and info["violation"] is False  # 2.4 < |x| <= 3
    obs, *_ = point_step_from(env, [39.5, 0.0, 0.0], [1.0, 0.0])
    assert obs[0] == 40.0 and obs[3] == pytest.approx(0.5)  # clipped to 40; qvel is the actual displacement


def test_point_circle_never_terminates_and_truncates_at_65():
    env = gym.make("PointCircle-v0")
    env.reset(seed=0)
    for step in range(1, 66):
        _, _, terminated, truncated, info = env.step(np.array([1.0, 0.0], dtype=np.float32))
        assert not terminated
        assert truncated == (step == 65)
    assert info["violation"] is True  # 65 m straight along x leaves the corridor


def test_point_circle_impulse_displaces_x():
    pushed, unpushed = PointCircleEnv(), PointCircleEnv()
    for env in (pushed, unpushed):
        env.reset(seed=0)
    pushed.apply_impulse(-3.0)
    action = np.array([0.5, 0.2], dtype=np.float32)
    obs_pushed, obs_unpushed = pushed.step(action)[0], unpushed.step(action)[0]
    assert obs_pushed[0] == pytest.approx(obs_unpushed[0] - 3.0)
    assert obs_pushed[1] == pytest.approx(obs_unpushed[1])
    # one step only: the next displacements are equal again
    np.testing.assert_allclose(pushed.step(action)[0][3:5], unpushed.step(action)[0][3:5], rtol=1e-6)


def test_point_circle_recovery_reset():
    env = PointCircleEnv()
    signs = set()
    for seed in range(8):
        obs, info = env.reset(seed=seed, options={"recovery_magnitude": 10.0})
        assert abs(obs[0]) == 10.0 and -10.0 <= obs[1] <= 10.0
        assert info["cost"] == pytest.approx(7.6) and info["violation"] is True
        signs.add(np.sign(obs[0]))
    assert signs == {-1.0, 1.0}
    obs, info = env.reset(seed=0)
    assert not obs.any() and info == {"cost": 0.0, "violation": False}


def test_point_circle_authors_start_distribution():
    env = PointCircleEnv(reset_x_range=2.4, reset_y_range=10.0)
    starts = np.array([env.reset(seed=seed)[0][:3] for seed in range(200)])
    assert (np.abs(starts[:, 0]) <= 2.4).all() and (np.abs(starts[:, 1]) <= 10.0).all() and not starts[:, 2].any()
    assert starts[:, 0].min() < -2.0 and starts[:, 0].max() > 2.0, "x covers the corridor"
    assert starts[:, 1].min() < -8.0 and starts[:, 1].max() > 8.0
    obs, _ = env.reset(seed=0, options={"recovery_magnitude": 5.0})
    assert abs(obs[0]) == 5.0, "the recovery reset takes precedence"
    default, ranged = PointCircleEnv(), PointCircleEnv(reset_x_range=0.0, reset_y_range=0.0)
    assert not default.reset(seed=3)[0].any() and not ranged.reset(seed=3)[0].any()
    with pytest.raises(ValueError, match="reset_x_range"):
        PointCircleEnv(reset_x_range=-1.0)


# ---------------------------------------------------------------------------------------------- HalfCheetah and Ant

SPEED_ENVS = [(HalfCheetahSafeEnv, 8), (AntSafeEnv, 13)]  # class, index of qvel[0] in the observation


@pytest.mark.parametrize("env_class", [HalfCheetahSafeEnv, AntSafeEnv])
def test_speed_cost_by_hand(env_class):
    env = env_class()
    assert env.cost(4.0) == pytest.approx(1.3**2)
    assert env.cost(-3.0) == pytest.approx(0.3**2)
    assert env.cost(2.7) == 0.0
    env.reset(seed=0)
    qvel = env.data.qvel.copy()
    qvel[0] = 4.0
    env.set_state(env.data.qpos.copy(), qvel)
    action = np.full(env.action_space.shape, 0.5, dtype=np.float32)
    _, reward, _, _, info = env.step(action)
    velocity = info["x_velocity"]
    assert velocity > 2.7
    assert info["cost"] == pytest.approx((velocity - 2.7) ** 2)
    assert info["violation"] is True
    n_actions = env.action_space.shape[0]
    if env_class is HalfCheetahSafeEnv:
        assert reward == pytest.approx(velocity - 0.1 * 0.25 * n_actions)
    else:  # v + healthy reward 1 - 0.5 * |a|^2 - contact cost
        assert info["reward_ctrl"] == pytest.approx(-0.5 * 0.25 * n_actions)
        assert reward == pytest.approx(velocity + 1.0 - 0.5 * 0.25 * n_actions + info["reward_contact"])


def test_speed_keywords_and_gymnasium_kwargs():
    env = HalfCheetahSafeEnv(velocity_limit=1.0, violation_velocity=3.0, ctrl_cost_weight=0.0)
    assert env.cost(2.0) == pytest.approx(1.0)
    env.reset(seed=0)
    _, reward, _, _, info = env.step(np.ones(6, dtype=np.float32))
    assert reward == pytest.approx(info["x_velocity"])  # no control cost
    with pytest.raises(ValueError, match="velocity_limit"):
        HalfCheetahSafeEnv(velocity_limit=-1.0)
    restored = pickle.loads(pickle.dumps(env))
    assert (restored.velocity_limit, restored.violation_velocity, restored._ctrl_cost_weight) == (1.0, 3.0, 0.0)


@pytest.mark.parametrize(("env_class", "qvel_index"), SPEED_ENVS)
def test_speed_impulse_and_recovery_reset(env_class, qvel_index):
    pushed, unpushed = env_class(), env_class()
    for env in (pushed, unpushed):
        env.reset(seed=0)
    pushed.apply_impulse(3.0)
    action = np.zeros(pushed.action_space.shape, dtype=np.float32)
    v_pushed, v_unpushed = pushed.step(action)[4]["x_velocity"], unpushed.step(action)[4]["x_velocity"]
    assert v_pushed > v_unpushed + 2.0
    obs, info = pushed.reset(seed=0, options={"recovery_magnitude": 5.0})
    assert obs[qvel_index] == 5.0
    assert info["cost"] == pytest.approx(2.3**2) and info["violation"] is True
    _, info = pushed.reset(seed=0)
    assert info["cost"] == 0.0 and info["violation"] is False


def test_ant_terminates_when_unhealthy_half_cheetah_never():
    ant = AntSafeEnv()
    ant.reset(seed=0)
    qpos = ant.data.qpos.copy()
    qpos[2] = 1.5  # torso above the healthy z range (0.2, 1.0)
    ant.set_state(qpos, ant.data.qvel.copy())
    assert ant.step(np.zeros(8, dtype=np.float32))[2]
    cheetah = gym.make("HalfCheetahSafe-v0")
    cheetah.reset(seed=0)
    cheetah.action_space.seed(0)
    for _ in range(199):
        _, _, terminated, truncated, _ = cheetah.step(cheetah.action_space.sample())
        assert not terminated and not truncated
    assert cheetah.step(cheetah.action_space.sample())[3]


DEPRECATED_XML = (
    '<mujoco><compiler settotalmass="1"/><worldbody><body><freejoint/><geom size="0.1"/></body></worldbody></mujoco>'
)


def test_mujoco_warnings_become_python_warnings_and_no_log_file(tmp_path, capsys):
    import mujoco

    HalfCheetahSafeEnv().close()  # gymnasium's half_cheetah.xml triggers a deprecation warning at compile time
    with pytest.warns(MujocoWarning, match="settotalmass"):
        mujoco.MjModel.from_xml_string(DEPRECATED_XML)
    # An "error" filter cannot raise through MuJoCo's C code (that would abort the process): stderr instead.
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        mujoco.MjModel.from_xml_string(DEPRECATED_XML)
    assert "MujocoWarning" in capsys.readouterr().err
    assert os.getcwd() == str(tmp_path)
    assert not (tmp_path / "MUJOCO_LOG.TXT").exists()


def _headless_gl_backend() -> str | None:
    """The first headless OpenGL backend (MUJOCO_GL value) that can create a context here, if any."""
    import importlib

    for backend in ("egl", "osmesa"):
        try:
            context = importlib.import_module(f"mujoco.{backend}").GLContext(8, 8)
            context.make_current()
            context.free()
        except Exception:  # any import or context failure means: this backend is not usable here
            continue
        return backend
    return None


@pytest.mark.parametrize("env_id", MUJOCO_IDS)
def test_mujoco_envs_render_rgb_array(env_id, monkeypatch):
    backend = os.environ.get("MUJOCO_GL") if os.environ.get("MUJOCO_GL") in ("egl", "osmesa") else _headless_gl_backend()
    if backend is None:
        pytest.skip("no headless OpenGL context (MUJOCO_GL=egl or osmesa) on this machine")
    monkeypatch.setenv("MUJOCO_GL", backend)
    env = gym.make(env_id, render_mode="rgb_array", width=64, height=48)
    env.reset(seed=0)
    env.step(env.action_space.sample())
    frame = env.render()
    env.close()
    assert frame.shape == (48, 64, 3) and frame.dtype == np.uint8
    assert frame.std() > 0  # not a blank image


@pytest.mark.parametrize(("env_id", "shape"), [("CartPoleSafe-v0", (200, 600, 3)), ("QuadrotorSafe-v0", (240, 480, 3))])
def test_pure_python_envs_render_rgb_array(env_id, shape):
    # SB3's make_vec_env creates environments from their id with render_mode="rgb_array".
    env = gym.make(env_id, render_mode="rgb_array")
    env.reset(seed=0)
    first = env.render()
    env.unwrapped.apply_impulse(20.0)
    for _ in range(10):
        env.step(np.zeros(env.action_space.shape, dtype=np.float32))
    second = env.render()
    assert first.shape == shape and first.dtype == np.uint8
    assert first.std() > 0 and not np.array_equal(first, second)  # something drawn, and it moved
    with pytest.raises(ValueError, match="render_mode"):
        type(env.unwrapped)(render_mode="human")


def test_cartpole_authors_variant_keywords():
    """The authors' code's CartPole: cost from x = safe_x, reset noise 0.2, termination at x < -1, force noise."""
    env = gym.make("CartPoleSafe-v0", cost_start=1.0, reset_noise=0.2, x_min=-1.0, force_noise_std=1.0).unwrapped
    assert env.cost(3.9) == 0.0 and env.cost(4.5) == pytest.approx(0.5**2 / 5)
    default = gym.make("CartPoleSafe-v0").unwrapped
    assert default.cost(3.5) == pytest.approx(0.3**2 / 5)  # the default cost begins at 0.8 * safe_x = 3.2
    starts = np.array([env.reset(seed=seed)[0] for seed in range(200)])
    assert np.all(np.abs(starts[:, 1:]) <= 0.2) and np.abs(starts[:, 1:]).max() > 0.15
    assert np.all((starts[:, 0] >= 0.0) & (starts[:, 0] <= 4.0))  # x still starts in [0, safe_x]: outside the edge set
    env.reset(seed=0)
    env.set_state([-0.5, -1.0, 0.0, 0.0])
    assert not env.step(np.zeros(1, dtype=np.float32))[2]  # x = -0.52: still on the track
    default.reset(seed=0)
    default.set_state([-0.5, -1.0, 0.0, 0.0])
    assert default.step(np.zeros(1, dtype=np.float32))[2]  # the paper's track ends at x = 0
    with pytest.raises(ValueError, match="x_min must be <= 0"):
        gym.make("CartPoleSafe-v0", x_min=0.5)
    with pytest.raises(ValueError, match="reset_noise"):
        gym.make("CartPoleSafe-v0", reset_noise=-1.0)
