"""QuadrotorSafe-v0: reference helix, rotor mixing, attitude conventions, hover, signs of the controller, reward and cost."""

import math

import gymnasium as gym
import numpy as np
import pytest

import sb3_lyapunov  # noqa: F401  (registers the environments)
from sb3_lyapunov.envs.quadrotor import (
    ARM_LENGTH,
    GRAVITY,
    MASS,
    MAX_THRUST,
    MIN_THRUST,
    QuadrotorSafeEnv,
    euler_zxy,
    helix_reference,
    rotor_mixing,
)

ZERO = np.zeros(6, dtype=np.float32)


def test_helix_reference_values():
    np.testing.assert_allclose(helix_reference(0.0), [5.0, 0.0, 0.0], atol=1e-12)
    # t = 3: alpha = pi/36 * 9 = pi/4
    np.testing.assert_allclose(
        helix_reference(3.0), [5 * math.cos(math.pi / 4), 5 * math.sin(math.pi / 4), 2.5 / 8], atol=1e-12
    )
    # t = 6: alpha = pi, half a turn, half the climb
    np.testing.assert_allclose(helix_reference(6.0), [-5.0, 0.0, 1.25], atol=1e-12)
    # t = 9: alpha = 2 pi - pi/36 * 9 = 7 pi / 4
    np.testing.assert_allclose(helix_reference(9.0), [5 * math.cos(7 * math.pi / 4), -5 * math.sin(math.pi / 4), 2.5 * 7 / 8])
    np.testing.assert_allclose(helix_reference(12.0), [5.0, 0.0, 2.5], atol=1e-12)
    np.testing.assert_allclose(helix_reference(20.0), [5.0, 0.0, 2.5], atol=1e-12)
    # continuous where the two pieces meet
    np.testing.assert_allclose(helix_reference(6.0 - 1e-9), helix_reference(6.0), atol=1e-6)
    np.testing.assert_allclose(helix_reference(12.0 - 1e-9), helix_reference(12.0), atol=1e-6)


def test_rotor_mixing_round_trip_and_clipping():
    hover = MASS * GRAVITY
    np.testing.assert_allclose(rotor_mixing(hover, 1e-4, -2e-4), [hover, 1e-4, -2e-4], rtol=1e-12)
    # A huge pitch moment saturates rotor 1 at its minimum and rotor 3 at its maximum; rotors 2 and 4 stay at F/4.
    thrust, mx, my = rotor_mixing(hover, 0.0, 1.0)
    assert thrust == pytest.approx(MIN_THRUST / 4 + MAX_THRUST / 4 + hover / 2)
    assert mx == 0.0
    assert my == pytest.approx(ARM_LENGTH * (MAX_THRUST - MIN_THRUST) / 4)
    # Zero thrust command still leaves each rotor at its minimum.
    assert rotor_mixing(0.0, 0.0, 0.0) == pytest.approx((MIN_THRUST, 0.0, 0.0))


def test_euler_zxy_conventions():
    assert euler_zxy(1.0, 0.0, 0.0, 0.0) == (0.0, 0.0, 0.0)
    # q is body-from-world: q = [cos(a/2), 0, 0, sin(a/2)] is bRw = Rz(a), a yaw of -a.
    np.testing.assert_allclose(euler_zxy(math.cos(0.15), 0.0, 0.0, -math.sin(0.15)), [0.0, 0.0, 0.3], atol=1e-12)
    np.testing.assert_allclose(euler_zxy(math.cos(0.1), 0.0, -math.sin(0.1), 0.0), [0.0, 0.2, 0.0], atol=1e-12)
    np.testing.assert_allclose(euler_zxy(math.cos(0.1), -math.sin(0.1), 0.0, 0.0), [0.2, 0.0, 0.0], atol=1e-12)
    # an unnormalised quaternion gives the same angles
    np.testing.assert_allclose(euler_zxy(2 * math.cos(0.1), -2 * math.sin(0.1), 0.0, 0.0), [0.2, 0.0, 0.0], atol=1e-12)


def test_zero_action_from_rest_hovers():
    env = QuadrotorSafeEnv()
    obs, info = env.reset(seed=0)
    np.testing.assert_array_equal(obs, [5, 0, 0, 0, 0, 0, 0, 0, 0, 0, 0, 0, 5, 0, 0])
    assert info["cost"] == 0.0 and info["violation"] is False
    for _ in range(10):
        obs, _, terminated, _, info = env.step(ZERO)
        assert not terminated
    np.testing.assert_allclose(env.state, [5, 0, 0, 0, 0, 0, 1, 0, 0, 0, 0, 0, 0], atol=1e-12)  # thrust = m g exactly
    np.testing.assert_allclose(obs[12:15], helix_reference(10 * 0.005), rtol=1e-6)
    assert env.time == pytest.approx(0.05)


@pytest.mark.parametrize(
    ("axis", "velocity_index", "angle_index", "angle_sign"),
    [(0, 3, 1, 1.0), (1, 4, 0, -1.0), (2, 5, None, 0.0)],  # +x pitches up (theta > 0), +y rolls negative
)
def test_controller_moves_towards_the_commanded_change(axis, velocity_index, angle_index, angle_sign):
    env = QuadrotorSafeEnv(termination_distance=None)
    env.reset(seed=0)
    action = np.zeros(6, dtype=np.float32)
    action[axis] = 1.0
    for _ in range(20):
        env.step(action)
    state = env.state
    assert state[velocity_index] > 0.01
    others = [i for i in (3, 4) if i != velocity_index]
    assert all(abs(state[i]) < 1e-9 for i in others)
    if angle_index is not None:
        assert angle_sign * euler_zxy(*state[6:10])[angle_index] > 0.01
    # the same command as a desired velocity change pushes the same way
    velocity_action = np.zeros(6, dtype=np.float32)
    velocity_action[3 + axis] = 1.0
    env.reset(seed=0)
    for _ in range(20):
        env.step(velocity_action)
    assert env.state[velocity_index] > 0.01


def test_quaternion_norm_stays_one_and_rk4_option():
    for integrator in ("euler", "rk4"):
        env = QuadrotorSafeEnv(termination_distance=None, integrator=integrator)
        env.reset(seed=0)
        env.action_space.seed(0)
        for _ in range(1000):
            env.step(env.action_space.sample())
        assert np.linalg.norm(env.state[6:10]) == pytest.approx(1.0, abs=1e-3)
        assert np.all(np.isfinite(env.state))
    with pytest.raises(ValueError, match="integrator"):
        QuadrotorSafeEnv(integrator="rk45")


def test_euler_and_rk4_agree_on_a_short_manoeuvre():
    states = {}
    for integrator in ("euler", "rk4"):
        env = QuadrotorSafeEnv(termination_distance=None, integrator=integrator)
        env.reset(seed=0)
        for _ in range(40):
            env.step(np.array([1, -1, 1, 0, 0, 0], dtype=np.float32))
        states[integrator] = env.state
    np.testing.assert_allclose(states["euler"][:3], states["rk4"][:3], atol=5e-3)
    assert not np.array_equal(states["euler"], states["rk4"])


def test_reward_cost_and_termination_by_hand():
    env = QuadrotorSafeEnv()
    env.reset(seed=0)
    env.set_state([5.0, 0.0, 0.5, 0, 0, 0, 1, 0, 0, 0, 0, 0, 0])  # hovering 0.5 m up, level, at rest
    obs, reward, terminated, _, info = env.step(ZERO)
    assert obs[2] == pytest.approx(0.5)  # level hover thrust: stays at 0.5
    alpha = math.pi / 36 * 0.005**2
    distance = math.dist((5.0, 0.0, 0.5), (5 * math.cos(alpha), 5 * math.sin(alpha), 2.5 * alpha / (2 * math.pi)))
    assert reward == pytest.approx(1.0 - distance)
    assert info["distance"] == pytest.approx(distance)
    assert info["cost"] == pytest.approx(100.0 * 0.1)
    assert info["violation"] is True
    assert terminated  # 0.5 m > 0.1 m from the reference
    env = QuadrotorSafeEnv(safe_z=1.0, cost_weight=2.0, termination_distance=None)
    assert env.cost(-1.5) == pytest.approx(1.0)
    env.reset(seed=0)
    env.set_state([5.0, 0.0, 0.5, 0, 0, 0, 1, 0, 0, 0, 0, 0, 0])
    _, _, terminated, _, info = env.step(ZERO)
    assert not terminated and info["cost"] == 0.0 and info["violation"] is False


def test_hovering_terminates_once_the_reference_is_more_than_01_m_away():
    env = gym.make("QuadrotorSafe-v0")
    env.reset(seed=0)
    n_steps, terminated, truncated = 0, False, False
    while not (terminated or truncated):
        _, _, terminated, truncated, info = env.step(ZERO)
        n_steps += 1
    assert terminated and not truncated and n_steps < 2000
    assert info["distance"] > 0.1
    previous = math.dist((5.0, 0.0, 0.0), helix_reference((n_steps - 1) * 0.005))
    assert previous <= 0.1  # it ended at the first step beyond 0.1 m


def test_impulse_and_recovery_reset():
    pushed, unpushed = QuadrotorSafeEnv(), QuadrotorSafeEnv()
    for env in (pushed, unpushed):
        env.reset(seed=0)
    pushed.apply_impulse(1.0)
    pushed.step(ZERO)
    unpushed.step(ZERO)
    assert pushed.state[5] - unpushed.state[5] == pytest.approx(1.0)
    assert pushed.state[2] - unpushed.state[2] == pytest.approx(0.005)  # Euler: z moves by dt * the new vz
    pushed.step(ZERO)
    unpushed.step(ZERO)
    assert pushed.state[5] - unpushed.state[5] == pytest.approx(1.0, abs=1e-6)  # one push, not one per step

    env = QuadrotorSafeEnv(termination_distance=None)
    obs, info = env.reset(seed=0, options={"recovery_magnitude": 0.3})
    assert obs[2] == pytest.approx(0.7)
    assert info["cost"] == pytest.approx(30.0) and info["violation"] is True
    obs, info = env.reset(seed=0)
    assert obs[2] == 0.0 and info["cost"] == 0.0


def test_set_state_validates():
    env = QuadrotorSafeEnv()
    with pytest.raises(ValueError, match="13 finite numbers"):
        env.set_state(np.zeros(13))  # zero quaternion
    with pytest.raises(ValueError, match="13 finite numbers"):
        env.set_state(np.ones(12))
    with pytest.raises(ValueError, match="termination_distance"):
        QuadrotorSafeEnv(termination_distance=0.0)
