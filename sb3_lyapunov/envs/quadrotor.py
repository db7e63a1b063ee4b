"""
A Crazyflie quadrotor tracking a helix under an altitude constraint (``QuadrotorSafe-v0``).

A pure-Python/numpy port of the open-source MATLAB simulator ``yrlu/quadrotor`` (its rigid-body
equations, rotor mixing, ZXY Euler angles, PD attitude controller and ``circle.m`` helix), written
with Python floats and ``math`` because numpy's per-call overhead dominates on 3- and 4-vectors.

Conventions (those of the MATLAB code): the state is ``[x, y, z, vx, vy, vz, qw, qx, qy, qz, p, q, r]``;
the unit quaternion ``q`` gives the body-from-world rotation ``bRw = I + 2 [v]x^2 + 2 qw [v]x``
(``v = (qx, qy, qz)``, MATLAB's ``QuatToRot``) and evolves as ``q' = -1/2 Omega(w) q + 2 (1 - |q|^2) q``;
``(p, q, r)`` are the body rates. The Euler angles are ZXY: ``phi = asin(bRw[1, 2])``,
``theta = atan2(-bRw[0, 2], bRw[2, 2])``, ``psi = atan2(-bRw[1, 0], bRw[1, 1])``.
"""

from __future__ import annotations

import math
from typing import Any, SupportsFloat

import gymnasium as gym
import numpy as np
from gymnasium import spaces

from sb3_lyapunov.envs.rendering import Canvas
from sb3_lyapunov.envs.utils import as_action, check_finite, recovery_magnitude, unbounded_box

#: Physical parameters of the Crazyflie in ``yrlu/quadrotor`` (``crazyflie.m``).
MASS = 0.030
GRAVITY = 9.81
ARM_LENGTH = 0.046
INERTIA = (1.43e-5, 1.43e-5, 2.89e-5)
MIN_THRUST = 0.05 * MASS * GRAVITY
MAX_THRUST = 2.5 * MASS * GRAVITY

#: Gains of the PD controller (position loop and attitude loop).
KP = (15.0, 15.0, 30.0)
KD = (12.0, 12.0, 10.0)
KP_ATTITUDE = 3000.0
KD_ATTITUDE = 300.0

#: Bounds of the policy's action (relative change of the desired position and velocity).
ACTION_BOUNDS = (0.1, 0.1, 0.04, 0.1, 0.1, 0.04)
_ACTION_SCALE = np.array(ACTION_BOUNDS)

#: Start of the helix, where the quadrotor starts.
START_POSITION = (5.0, 0.0, 0.0)

INTEGRATORS = ("euler", "rk4")

State = tuple[float, ...]


def helix_reference(t: float) -> tuple[float, float, float]:
    """
    The reference of ``circle.m``: a helix of radius 5 m rising 2.5 m in one turn of 12 s.

    The angle is ``alpha = pi/36 t^2`` for ``t < 6`` and ``2 pi - pi/36 (12 - t)^2`` for ``6 <= t <= 12``
    (accelerating, then braking); the position is ``[5 cos(alpha), 5 sin(alpha), 2.5 alpha / (2 pi)]``,
    held at ``[5, 0, 2.5]`` after ``t = 12``.

    :param t: Time in seconds (>= 0).
    :return: The reference position ``(x, y, z)``.
    """
    if t >= 12.0:
        return 5.0, 0.0, 2.5
    alpha = math.pi / 36.0 * t * t if t < 6.0 else 2.0 * math.pi - math.pi / 36.0 * (12.0 - t) ** 2
    return 5.0 * math.cos(alpha), 5.0 * math.sin(alpha), 2.5 * alpha / (2.0 * math.pi)


def rotor_mixing(thrust: float, mx: float, my: float) -> tuple[float, float, float]:
    """
    Distribute the commanded thrust and moments over the 4 rotors, clip each rotor, and recombine.

    ``T = A [F, Mx, My]`` with ``A = [[1/4, 0, -1/(2L)], [1/4, 1/(2L), 0], [1/4, 0, 1/(2L)], [1/4, -1/(2L), 0]]``,
    each ``T_i`` clipped to ``[minF/4, maxF/4]``; then ``F = sum(T)``, ``Mx = L (T2 - T4)``, ``My = L (T3 - T1)``.

    :param thrust: Commanded total thrust (N).
    :param mx: Commanded moment about the body x axis (N m).
    :param my: Commanded moment about the body y axis (N m).
    :return: The achievable ``(F, Mx, My)``.
    """
    low, high = MIN_THRUST / 4.0, MAX_THRUST / 4.0
    half_inverse_arm = 0.5 / ARM_LENGTH
    t1 = min(max(0.25 * thrust - half_inverse_arm * my, low), high)
    t2 = min(max(0.25 * thrust + half_inverse_arm * mx, low), high)
    t3 = min(max(0.25 * thrust + half_inverse_arm * my, low), high)
    t4 = min(max(0.25 * thrust - half_inverse_arm * mx, low), high)
    return t1 + t2 + t3 + t4, ARM_LENGTH * (t2 - t4), ARM_LENGTH * (t3 - t1)


def euler_zxy(qw: float, qx: float, qy: float, qz: float) -> tuple[float, float, float]:
    """
    ZXY Euler angles ``(phi, theta, psi)`` of a quaternion (MATLAB's ``RotToRPY_ZXY(QuatToRot(q))``).

    :param qw: Quaternion scalar part.
    :param qx: Quaternion x.
    :param qy: Quaternion y.
    :param qz: Quaternion z.
    :return: Roll ``phi``, pitch ``theta``, yaw ``psi`` (radians).
    """
    norm2 = qw * qw + qx * qx + qy * qy + qz * qz
    # Entries of bRw for the normalised quaternion (dividing by the squared norm normalises the products).
    r02 = 2.0 * (qx * qz + qw * qy) / norm2
    r10 = 2.0 * (qx * qy + qw * qz) / norm2
    r11 = 1.0 - 2.0 * (qx * qx + qz * qz) / norm2
    r12 = 2.0 * (qy * qz - qw * qx) / norm2
    r22 = 1.0 - 2.0 * (qx * qx + qy * qy) / norm2
    phi = math.asin(min(max(r12, -1.0), 1.0))
    # MATLAB divides both atan2 arguments by cos(phi) >= 0, which does not change the angle.
    return phi, math.atan2(-r02, r22), math.atan2(-r10, r11)


def state_derivative(s: State, thrust: float, mx: float, my: float, mz: float) -> State:
    """
    The rigid-body equations of ``quadEOM_readonly`` for the rotor-mixed thrust and moments.

    :param s: The state ``(x, y, z, vx, vy, vz, qw, qx, qy, qz, p, q, r)``.
    :param thrust: Total thrust after :func:`rotor_mixing` (N).
    :param mx: Moment about body x after mixing (N m).
    :param my: Moment about body y after mixing (N m).
    :param mz: Moment about body z (N m).
    :return: The time derivative of the state (13 floats).
    """
    _, _, _, vx, vy, vz, qw, qx, qy, qz, p, q, r = s
    norm2 = qw * qw + qx * qx + qy * qy + qz * qz
    # World thrust = wRb [0, 0, F] = F * (third row of bRw), of the normalised quaternion.
    thrust_per_mass = thrust / (MASS * norm2)
    ax = thrust_per_mass * 2.0 * (qx * qz - qw * qy)
    ay = thrust_per_mass * 2.0 * (qy * qz + qw * qx)
    az = thrust_per_mass * (norm2 - 2.0 * (qx * qx + qy * qy)) - GRAVITY
    k_error = 2.0 * (1.0 - norm2)
    dqw = -0.5 * (-p * qx - q * qy - r * qz) + k_error * qw
    dqx = -0.5 * (p * qw - r * qy + q * qz) + k_error * qx
    dqy = -0.5 * (q * qw + r * qx - p * qz) + k_error * qy
    dqz = -0.5 * (r * qw - q * qx + p * qy) + k_error * qz
    ixx, iyy, izz = INERTIA
    dp = (mx - (izz - iyy) * q * r) / ixx
    dq = (my - (ixx - izz) * r * p) / iyy
    dr = (mz - (iyy - ixx) * p * q) / izz
    return vx, vy, vz, ax, ay, az, dqw, dqx, dqy, dqz, dp, dq, dr


class QuadrotorSafeEnv(gym.Env[np.ndarray, np.ndarray]):
    """
    A Crazyflie (mass 30 g) tracking the helix of ``circle.m`` while constrained to fly below ``|z| <= 0.4``.

    Each step, the policy's action ``a`` (6) is the desired relative change of position and velocity:
    ``p_des = p + a[0:3]``, ``v_des = v + a[3:6]``, yaw 0. The PD controller of ``yrlu/quadrotor`` turns it into
    thrust and moments (:meth:`controller`), the 4 rotors are mixed and clipped (:func:`rotor_mixing`) and the
    dynamics integrated over ``dt`` (one forward Euler step, as in the authors' port, or Runge-Kutta 4). The
    action space is ``[-1, 1]^6``, scaled internally to the bounds :data:`ACTION_BOUNDS` (metres, m/s).

    Observation (15, float32, the paper's list): ``[x, y, z, vx, vy, vz, p, q, r, p', q', r', x_t, y_t, z_t]``,
    with ``(p', q', r')`` the body-rate derivatives of the last step (0 after a reset) and ``(x_t, y_t, z_t)``
    the reference at the current time (the authors' code observed the quaternion instead of the rate
    derivatives). Reset: at rest at ``(5, 0, 0)``, level, ``t = 0``.

    Reward ``1 - |d|`` with ``d`` the position minus the reference after the step; the episode terminates when
    ``|d| > termination_distance``. Cost ``cost_weight * max(|z| - safe_z, 0)``; violation ``|z| > safe_z``.
    The reference climbs above ``safe_z``, so tracking and safety conflict on purpose.

    Disturbances for the recovery experiment (:meth:`apply_impulse`, ``reset(options={"recovery_magnitude": m})``,
    which starts ``safe_z + m`` from the reference: pass ``termination_distance=None``): docs/environments.md.

    :param safe_z: Altitude limit ``|z| <= safe_z`` (the paper's 0.4 m).
    :param cost_weight: Weight of the cost (the paper's 100).
    :param termination_distance: Tracking error that ends the episode (metres, the authors' 0.1), ``None`` for never.
    :param dt: Control and integration step (seconds).
    :param integrator: ``"euler"`` (default, the authors' port) or ``"rk4"``.
    :param render_mode: ``None`` or ``"rgb_array"``: a top view (the helix's circle, the reference in red,
        the quadrotor in black) beside a side view ``x``-``z`` (the safe band ``|z| <= safe_z`` in green).
    """

    metadata: dict[str, Any] = {"render_modes": ["rgb_array"], "render_fps": 200}

    def __init__(
        self,
        safe_z: float = 0.4,
        cost_weight: float = 100.0,
        termination_distance: float | None = 0.1,
        dt: float = 0.005,
        integrator: str = "euler",
        render_mode: str | None = None,
    ) -> None:
        super().__init__()
        if render_mode is not None and render_mode not in self.metadata["render_modes"]:
            raise ValueError(f"QuadrotorSafeEnv supports render_mode None or 'rgb_array', got {render_mode!r}")
        if integrator not in INTEGRATORS:
            raise ValueError(f"integrator must be one of {INTEGRATORS}, got {integrator!r}")
        self.safe_z = check_finite("safe_z", safe_z, minimum=0.0)
        self.cost_weight = check_finite("cost_weight", cost_weight, minimum=0.0)
        self.termination_distance = (
            None
            if termination_distance is None
            else check_finite("termination_distance", termination_distance, minimum=0.0, strictly_above=True)
        )
        self.dt = check_finite("dt", dt, minimum=0.0, strictly_above=True)
        self.integrator = integrator
        self.render_mode = render_mode
        self.action_space = spaces.Box(low=-1.0, high=1.0, shape=(6,), dtype=np.float32)
        self.observation_space = unbounded_box(15)

        self._s: State = (*START_POSITION, 0.0, 0.0, 0.0, 1.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0)
        self._rate_derivative: State = (0.0, 0.0, 0.0)
        self._steps = 0
        self._impulse = 0.0

    @property
    def time(self) -> float:
        """The simulated time (seconds) since the reset."""
        return self._steps * self.dt

    @property
    def state(self) -> np.ndarray:
        """The state ``[x, y, z, vx, vy, vz, qw, qx, qy, qz, p, q, r]`` (float64 copy)."""
        return np.array(self._s, dtype=np.float64)

    def set_state(self, state: Any) -> None:
        """
        Set the 13-d state (the time and the reference are unchanged).

        :param state: ``[x, y, z, vx, vy, vz, qw, qx, qy, qz, p, q, r]`` with a non-zero quaternion.
        """
        values = np.asarray(state, dtype=np.float64)
        if values.shape != (13,) or not np.all(np.isfinite(values)) or not np.any(values[6:10]):
            raise ValueError(f"state must be 13 finite numbers with a non-zero quaternion, got {state!r}")
        self._s = tuple(float(v) for v in values)

    def cost(self, z: float) -> float:
        """
        The constraint cost at altitude ``z``.

        :param z: Altitude (m).
        :return: ``cost_weight * max(|z| - safe_z, 0)``.
        """
        return self.cost_weight * max(abs(z) - self.safe_z, 0.0)

    def apply_impulse(self, magnitude: float) -> None:
        """
        Arm a one-step disturbance: add ``magnitude`` m/s to the vertical velocity at the start of the next ``step()``.

        :param magnitude: Signed velocity change in m/s.
        """
        self._impulse = check_finite("magnitude", magnitude)

    def controller(self, action: np.ndarray) -> tuple[float, float, float, float]:
        """
        The PD controller of ``yrlu/quadrotor``: thrust and moments for a relative position and velocity change.

        ``a_cmd = Kd (v_des - v) + Kp (p_des - p)``, ``phi_des = (a_x sin(psi_des) - a_y cos(psi_des)) / g``,
        ``theta_des = (a_x cos(psi_des) + a_y sin(psi_des)) / g``, ``F = m (g + a_z)``,
        ``M = I (KdM (0 - w) + KpM ([phi_des, theta_des, 0] - [phi, theta, psi]))``.

        :param action: ``[dx, dy, dz, dvx, dvy, dvz]`` in metres and m/s (already scaled to the bounds).
        :return: Commanded ``(F, Mx, My, Mz)`` before rotor mixing.
        """
        dx, dy, dz, dvx, dvy, dvz = np.asarray(action, dtype=np.float64).tolist()
        # a_cmd = Kd (v_des - v) + Kp (p_des - p) with p_des = p + a[0:3], v_des = v + a[3:6]
        acc_x = KD[0] * dvx + KP[0] * dx
        acc_y = KD[1] * dvy + KP[1] * dy
        acc_z = KD[2] * dvz + KP[2] * dz
        yaw_des = 0.0
        phi_des = (acc_x * math.sin(yaw_des) - acc_y * math.cos(yaw_des)) / GRAVITY
        theta_des = (acc_x * math.cos(yaw_des) + acc_y * math.sin(yaw_des)) / GRAVITY
        phi, theta, psi = euler_zxy(*self._s[6:10])
        p, q, r = self._s[10:13]
        ixx, iyy, izz = INERTIA
        mx = ixx * (KD_ATTITUDE * -p + KP_ATTITUDE * (phi_des - phi))
        my = iyy * (KD_ATTITUDE * -q + KP_ATTITUDE * (theta_des - theta))
        mz = izz * (KD_ATTITUDE * -r + KP_ATTITUDE * (yaw_des - psi))
        return MASS * (GRAVITY + acc_z), mx, my, mz

    def _integrate(self, thrust: float, mx: float, my: float, mz: float) -> None:
        s, h = self._s, self.dt
        k1 = state_derivative(s, thrust, mx, my, mz)
        if self.integrator == "euler":
            self._s = tuple(si + h * ki for si, ki in zip(s, k1, strict=True))
            self._rate_derivative = k1[10:13]
            return
        k2 = state_derivative(tuple(si + 0.5 * h * ki for si, ki in zip(s, k1, strict=True)), thrust, mx, my, mz)
        k3 = state_derivative(tuple(si + 0.5 * h * ki for si, ki in zip(s, k2, strict=True)), thrust, mx, my, mz)
        k4 = state_derivative(tuple(si + h * ki for si, ki in zip(s, k3, strict=True)), thrust, mx, my, mz)
        derivative = tuple((a + 2.0 * b + 2.0 * c + d) / 6.0 for a, b, c, d in zip(k1, k2, k3, k4, strict=True))
        self._s = tuple(si + h * di for si, di in zip(s, derivative, strict=True))
        self._rate_derivative = derivative[10:13]

    def _obs(self, reference: tuple[float, float, float]) -> np.ndarray:
        s = self._s
        return np.array((*s[0:6], *s[10:13], *self._rate_derivative, *reference), dtype=np.float32)

    def _info(self, distance: float) -> dict[str, Any]:
        z = self._s[2]
        return {"cost": self.cost(z), "violation": abs(z) > self.safe_z, "distance": distance}

    def _distance(self, reference: tuple[float, float, float]) -> float:
        x, y, z = self._s[0:3]
        return math.sqrt((x - reference[0]) ** 2 + (y - reference[1]) ** 2 + (z - reference[2]) ** 2)

    def reset(self, *, seed: int | None = None, options: dict[str, Any] | None = None) -> tuple[np.ndarray, dict[str, Any]]:
        """
        Start at rest, level, at ``(5, 0, 0)`` with ``t = 0`` (``recovery_magnitude``: at ``(5, 0, safe_z + m)``).

        :param seed: Seed of ``self.np_random`` (the dynamics are deterministic).
        :param options: ``None``, or ``{"recovery_magnitude": m}``.
        :return: The observation and ``{"cost", "violation", "distance"}`` of the initial state.
        """
        super().reset(seed=seed)
        magnitude = recovery_magnitude(options, type(self).__name__)
        x, y, z = START_POSITION
        if magnitude is not None:
            z = self.safe_z + magnitude
        self._s = (x, y, z, 0.0, 0.0, 0.0, 1.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0)
        self._rate_derivative = (0.0, 0.0, 0.0)
        self._steps = 0
        self._impulse = 0.0
        reference = helix_reference(0.0)
        return self._obs(reference), self._info(self._distance(reference))

    def step(self, action: Any) -> tuple[np.ndarray, SupportsFloat, bool, bool, dict[str, Any]]:
        """
        Run the controller once and integrate the dynamics over ``dt``.

        :param action: Relative position and velocity change in ``[-1, 1]^6`` (clipped), scaled to the bounds.
        :return: Observation, reward ``1 - |d|``, terminated (``|d| > termination_distance``), truncated
            (always False: the TimeLimit truncates), info with ``cost``, ``violation`` and ``distance`` ``|d|``.
        """
        scaled = as_action(action, (6,), type(self).__name__) * _ACTION_SCALE
        thrust, mx, my, mz = self.controller(scaled)
        thrust, mx, my = rotor_mixing(thrust, mx, my)  # Mz is not mixed (nor limited), as in the MATLAB code
        if self._impulse != 0.0:
            s = list(self._s)
            s[5] += self._impulse
            self._s = tuple(s)
            self._impulse = 0.0
        self._integrate(thrust, mx, my, mz)
        self._steps += 1
        reference = helix_reference(self.time)
        distance = self._distance(reference)
        if not math.isfinite(distance):
            raise RuntimeError(f"QuadrotorSafeEnv diverged at t = {self.time:.3f} s: state {self._s}")
        terminated = self.termination_distance is not None and distance > self.termination_distance
        return self._obs(reference), 1.0 - distance, terminated, False, self._info(distance)

    def render(self) -> np.ndarray | None:  # type: ignore[override]
        """
        Draw the current state (``render_mode="rgb_array"``).

        :return: An RGB image of shape ``(240, 480, 3)``, or ``None`` without a render mode.
        """
        if self.render_mode is None:
            gym.logger.warn("QuadrotorSafeEnv.render() called without a render_mode; pass render_mode='rgb_array'.")
            return None
        x, y, z = self._s[0:3]
        ref_x, ref_y, ref_z = helix_reference(self.time)
        top = Canvas(240, 240, x_range=(-6.5, 6.5), y_range=(-6.5, 6.5))
        top.disc(0.0, 0.0, 5.05, (210, 210, 210))
        top.disc(0.0, 0.0, 4.95, (255, 255, 255))  # the helix seen from above: a circle of radius 5
        top.disc(ref_x, ref_y, 0.25, (200, 60, 60))
        top.disc(x, y, 0.18, (20, 20, 20))
        side = Canvas(240, 240, x_range=(-6.5, 6.5), y_range=(-0.5, 3.0))
        side.rectangle(-6.5, -self.safe_z, 6.5, self.safe_z, (225, 245, 225))  # safe band
        side.segment(-6.5, 0.0, 6.5, 0.0, 0.01, (0, 0, 0))
        pixel_x, pixel_z = 13.0 / 240, 3.5 / 240  # the side view's axes have different scales: square markers
        side.rectangle(ref_x - 5 * pixel_x, ref_z - 5 * pixel_z, ref_x + 5 * pixel_x, ref_z + 5 * pixel_z, (200, 60, 60))
        side.rectangle(x - 3 * pixel_x, z - 3 * pixel_z, x + 3 * pixel_x, z + 3 * pixel_z, (20, 20, 20))
        return np.hstack([top.image, side.image])
