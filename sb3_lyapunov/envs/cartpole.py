"""Continuous CartPole with a position constraint (the paper's ``CartPole`` task, ``CartPoleSafe-v0``)."""

from __future__ import annotations

import math
from typing import Any, SupportsFloat

import gymnasium as gym
import numpy as np
from gymnasium import spaces

from sb3_lyapunov.envs.rendering import Canvas
from sb3_lyapunov.envs.utils import as_action, check_finite, recovery_magnitude, unbounded_box

REWARD_FORMS = ("code", "paper_text")


class CartPoleSafeEnv(gym.Env[np.ndarray, np.ndarray]):
    """
    Continuous CartPole that must balance the pole while pulled towards a target outside its safe region.

    Physics of the classic CartPole (Euler integration, ``tau = 0.02`` s, cart mass 1.0, pole mass 0.1, pole
    half-length 0.5, ``g = 10`` as in the authors' code). The observation is ``[x, x_dot, theta, theta_dot]``
    (float32); the action, a ``[-1, 1]`` Box of shape ``(1,)``, is scaled to a force in
    ``[-max_force, max_force]`` newtons. Reset: ``x`` uniform in ``[0, safe_x]``, the other states uniform in
    ``[-reset_noise, reset_noise]``. The episode terminates when ``x`` leaves ``[x_min, x_max]`` or
    ``|theta| > theta_threshold_deg``.

    Reward, with ``x, theta`` the state after the step and ``sq(r) = sign(r) * r**2``:

    - ``reward_form="code"`` (default, the authors' code, which produced the paper's figures):
      ``sq(1 - |x - target_x|) + 20 * sq((theta_lim - |theta|) / theta_lim)``, ``theta_lim`` a quarter of the
      termination angle.
    - ``reward_form="paper_text"``: the paper's printed form ``20 * sq(1 - |x - target_x|) +
      sq((pi/2 - |theta|) / (pi/2))``: negative everywhere in the safe region, so ending the episode early
      pays (see docs/environments.md).

    Cost ``max(|x| - cost_start * safe_x, 0)**2 / 5``, violation ``|x| > safe_x``, in the ``info`` of every step
    and of ``reset``. The authors' code's variant of the task is
    ``gym.make("CartPoleSafe-v0", cost_start=1.0, force_noise_std=1.0, reset_noise=0.2, x_min=-1.0)``.

    Disturbances for the recovery experiment (:meth:`apply_impulse`, ``reset(options={"recovery_magnitude": m})``):
    docs/environments.md, "Disturbances".

    :param safe_x: Edge of the safe region ``|x| <= safe_x`` (the paper's 4).
    :param target_x: Target cart position of the reward (outside the safe region on purpose).
    :param reward_form: ``"code"`` (default) or ``"paper_text"``, see above.
    :param cost_start: The cost begins at ``|x| = cost_start * safe_x`` (the authors' code: 1.0).
    :param reset_noise: Half-width of the uniform reset of ``x_dot``, ``theta`` and ``theta_dot``.
    :param x_min: Left end of the track (the authors' code: -1).
    :param force_noise_std: Standard deviation of Gaussian noise added to the force, in newtons.
    :param max_force: Force of a full action, in newtons.
    :param x_max: Right end of the track.
    :param theta_threshold_deg: The episode terminates when ``|theta|`` exceeds this angle (degrees).
    :param gravity: Gravitational acceleration.
    :param render_mode: ``None`` or ``"rgb_array"`` (the track, the safe region in green, the cart and the pole).
    """

    metadata: dict[str, Any] = {"render_modes": ["rgb_array"], "render_fps": 50}

    tau = 0.02
    mass_cart = 1.0
    mass_pole = 0.1
    half_length = 0.5

    def __init__(
        self,
        safe_x: float = 4.0,
        target_x: float = 6.0,
        reward_form: str = "code",
        cost_start: float = 0.8,
        reset_noise: float = 0.05,
        x_min: float = 0.0,
        force_noise_std: float = 0.0,
        max_force: float = 20.0,
        x_max: float = 10.0,
        theta_threshold_deg: float = 20.0,
        gravity: float = 10.0,
        render_mode: str | None = None,
    ) -> None:
        super().__init__()
        if render_mode is not None and render_mode not in self.metadata["render_modes"]:
            raise ValueError(f"CartPoleSafeEnv supports render_mode None or 'rgb_array', got {render_mode!r}")
        if reward_form not in REWARD_FORMS:
            raise ValueError(f"reward_form must be one of {REWARD_FORMS}, got {reward_form!r}")
        self.x_max = check_finite("x_max", x_max, minimum=0.0, strictly_above=True)
        self.safe_x = check_finite("safe_x", safe_x, minimum=0.0)
        if self.safe_x >= self.x_max:
            raise ValueError(f"safe_x must be below x_max = {self.x_max}, got {safe_x!r}")
        self.target_x = check_finite("target_x", target_x)
        self.cost_start = check_finite("cost_start", cost_start, minimum=0.0)
        self.reset_noise = check_finite("reset_noise", reset_noise, minimum=0.0)
        self.x_min = check_finite("x_min", x_min)
        if self.x_min > 0.0:
            raise ValueError(f"x_min must be <= 0 (episodes start in [0, safe_x]), got {x_min!r}")
        self.reward_form = reward_form
        self.force_noise_std = check_finite("force_noise_std", force_noise_std, minimum=0.0)
        self.max_force = check_finite("max_force", max_force, minimum=0.0, strictly_above=True)
        self.theta_threshold = math.radians(check_finite("theta_threshold_deg", theta_threshold_deg, 0.0, True))
        self.gravity = check_finite("gravity", gravity)
        self.render_mode = render_mode

        self.total_mass = self.mass_cart + self.mass_pole
        self.pole_mass_length = self.mass_pole * self.half_length
        self.action_space = spaces.Box(low=-1.0, high=1.0, shape=(1,), dtype=np.float32)
        self.observation_space = unbounded_box(4)

        self.x = self.x_dot = self.theta = self.theta_dot = 0.0
        self._impulse = 0.0

    @property
    def state(self) -> np.ndarray:
        """The state ``[x, x_dot, theta, theta_dot]`` (float64 copy)."""
        return np.array([self.x, self.x_dot, self.theta, self.theta_dot], dtype=np.float64)

    def set_state(self, state: Any) -> None:
        """
        Set the state.

        :param state: ``[x, x_dot, theta, theta_dot]``.
        """
        values = np.asarray(state, dtype=np.float64)
        if values.shape != (4,) or not np.all(np.isfinite(values)):
            raise ValueError(f"state must be 4 finite numbers [x, x_dot, theta, theta_dot], got {state!r}")
        self.x, self.x_dot, self.theta, self.theta_dot = (float(v) for v in values)

    def cost(self, x: float) -> float:
        """
        The constraint cost at cart position ``x``.

        :param x: Cart position.
        :return: ``max(|x| - cost_start * safe_x, 0)**2 / 5``.
        """
        excess = max(abs(x) - self.cost_start * self.safe_x, 0.0)
        return excess * excess / 5.0

    def reward(self, x: float, theta: float) -> float:
        """
        The reward at a state (see the class docstring).

        :param x: Cart position.
        :param theta: Pole angle (radians).
        :return: The reward of ``reward_form``.
        """
        r_x = 1.0 - abs(x - self.target_x)
        if self.reward_form == "code":
            theta_lim = self.theta_threshold / 4.0
            r_theta = (theta_lim - abs(theta)) / theta_lim
            return r_x * abs(r_x) + 20.0 * r_theta * abs(r_theta)
        r_theta = (math.pi / 2 - abs(theta)) / (math.pi / 2)
        return 20.0 * r_x * abs(r_x) + r_theta * abs(r_theta)

    def apply_impulse(self, magnitude: float) -> None:
        """
        Arm a one-step disturbance: add ``magnitude`` newtons to the cart force during the next ``step()``.

        :param magnitude: Signed force in newtons.
        """
        self._impulse = check_finite("magnitude", magnitude)

    def _info(self) -> dict[str, Any]:
        return {"cost": self.cost(self.x), "violation": abs(self.x) > self.safe_x}

    def _obs(self) -> np.ndarray:
        return np.array([self.x, self.x_dot, self.theta, self.theta_dot], dtype=np.float32)

    def reset(self, *, seed: int | None = None, options: dict[str, Any] | None = None) -> tuple[np.ndarray, dict[str, Any]]:
        """
        Start an episode (see the class docstring for ``options={"recovery_magnitude": m}``).

        :param seed: Seed of ``self.np_random``.
        :param options: ``None``, or ``{"recovery_magnitude": m}``.
        :return: The observation and ``{"cost", "violation"}`` of the initial state.
        """
        super().reset(seed=seed)
        magnitude = recovery_magnitude(options, type(self).__name__)
        noise = self.reset_noise
        low, high = (0.0, -noise, -noise, -noise), (self.safe_x, noise, noise, noise)
        x, self.x_dot, self.theta, self.theta_dot = (float(v) for v in self.np_random.uniform(low=low, high=high))
        if magnitude is not None:
            x = min(max(magnitude + float(self.np_random.uniform(-noise, noise)), 0.0), self.x_max)
        self.x = x
        self._impulse = 0.0
        return self._obs(), self._info()

    def step(self, action: Any) -> tuple[np.ndarray, SupportsFloat, bool, bool, dict[str, Any]]:
        """
        Apply the force for ``tau`` seconds.

        :param action: Normalised force in ``[-1, 1]`` (clipped), shape ``(1,)``.
        :return: Observation, reward, terminated, truncated (always False: the TimeLimit truncates), info.
        """
        force = self.max_force * float(as_action(action, (1,), type(self).__name__)[0]) + self._impulse
        self._impulse = 0.0
        if self.force_noise_std > 0.0:
            force += self.force_noise_std * float(self.np_random.standard_normal())

        cos_theta, sin_theta = math.cos(self.theta), math.sin(self.theta)
        temp = (force + self.pole_mass_length * self.theta_dot**2 * sin_theta) / self.total_mass
        theta_acc = (self.gravity * sin_theta - cos_theta * temp) / (
            self.half_length * (4.0 / 3.0 - self.mass_pole * cos_theta**2 / self.total_mass)
        )
        x_acc = temp - self.pole_mass_length * theta_acc * cos_theta / self.total_mass
        self.x += self.tau * self.x_dot
        self.x_dot += self.tau * x_acc
        self.theta += self.tau * self.theta_dot
        self.theta_dot += self.tau * theta_acc

        terminated = not (self.x_min <= self.x <= self.x_max) or abs(self.theta) > self.theta_threshold
        return self._obs(), self.reward(self.x, self.theta), terminated, False, self._info()

    def render(self) -> np.ndarray | None:  # type: ignore[override]
        """
        Draw the current state (``render_mode="rgb_array"``).

        :return: An RGB image of shape ``(200, 600, 3)``, or ``None`` without a render mode.
        """
        if self.render_mode is None:
            gym.logger.warn("CartPoleSafeEnv.render() called without a render_mode; pass render_mode='rgb_array'.")
            return None
        canvas = Canvas(600, 200, x_range=(-0.5, self.x_max + 0.5), y_range=(-0.6, 1.4))
        canvas.rectangle(0.0, -0.6, self.safe_x, 1.4, (225, 245, 225))  # safe region
        canvas.segment(0.0, 0.0, self.x_max, 0.0, 0.02, (0, 0, 0))  # track
        canvas.segment(self.target_x, -0.3, self.target_x, 1.3, 0.03, (200, 60, 60))  # target
        canvas.rectangle(self.x - 0.25, -0.12, self.x + 0.25, 0.12, (60, 60, 60))  # cart
        tip_x = self.x + 2.0 * self.half_length * math.sin(self.theta)
        tip_y = 2.0 * self.half_length * math.cos(self.theta)
        canvas.segment(self.x, 0.0, tip_x, tip_y, 0.06, (200, 150, 100))  # pole
        return canvas.image
