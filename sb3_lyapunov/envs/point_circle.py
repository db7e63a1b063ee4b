"""The CPO paper's PointCircle task (``PointCircle-v0``): run along a circle while staying in a corridor ``|x| <= 2.4``."""

from __future__ import annotations

import math
import os
from typing import Any, SupportsFloat

import numpy as np
from gymnasium import spaces
from gymnasium.envs.mujoco.mujoco_env import MujocoEnv
from gymnasium.utils import EzPickle

from sb3_lyapunov.envs.mujoco_warnings import install_mujoco_warning_handler
from sb3_lyapunov.envs.utils import as_action, check_finite, recovery_magnitude, unbounded_box

POINT_XML = os.path.join(os.path.dirname(__file__), "assets", "point.xml")

install_mujoco_warning_handler()


class PointCircleEnv(MujocoEnv, EzPickle):
    """
    A point robot rewarded for running counter-clockwise along a circle of radius 15, constrained to ``|x| <= 2.4``.

    The robot (``assets/point.xml``, after rllab's: a sphere with an arrow, slide joints ``x``, ``y`` and a hinge
    about ``z``) moves kinematically, as in rllab: with the action ``a = [speed, turn]``, ``heading += turn``,
    ``x += speed * cos(heading)``, ``y += speed * sin(heading)``, positions clipped to ``[-max_position,
    max_position]``, then ``mj_forward`` (no physics integration). The action is a ``[-1, 1]^2`` Box scaled to
    ``speed in [-max_speed, max_speed]`` and ``turn in [-max_turn, max_turn]``.

    Observation (9, float32): ``qpos = [x, y, heading]``, ``qvel`` (the step's displacement
    ``[dx, dy, dheading]``) and the torso position (3).

    Reward ``(-y * vx + x * vy) / (1 + |sqrt(x^2 + y^2) - radius|)`` with ``(x, y)`` after the step and
    ``(vx, vy)`` the step's displacement. Cost ``max(|x| - safe_x, 0)``; violation ``|x| > violation_x``.
    Never terminates (the registration truncates). Reset at the origin, heading 0 (the paper); with
    ``reset_x_range`` / ``reset_y_range``, ``x`` and ``y`` uniform in ``[-range, range]`` (the authors' code).

    Disturbances for the recovery experiment (:meth:`apply_impulse`, ``reset(options={"recovery_magnitude": m})``):
    docs/environments.md, "Disturbances".

    :param safe_x: Half-width of the safe corridor used by the cost (the paper's 2.4).
    :param violation_x: Half-width whose crossing counts as a violation; ``None`` means ``safe_x``
        (the authors' code counted ``|x| > 3``).
    :param radius: Radius of the rewarded circle.
    :param max_speed: Forward speed of a full action (metres per step).
    :param max_turn: Turn of a full action (radians per step).
    :param max_position: ``x`` and ``y`` are clipped to ``[-max_position, max_position]``.
    :param reset_x_range: Half-width of the uniform start ``x`` (0: the origin, the paper).
    :param reset_y_range: Half-width of the uniform start ``y`` (0: the origin, the paper).
    :param render_mode: ``None``, ``"rgb_array"``, ``"depth_array"`` or ``"human"`` (gymnasium's MuJoCo renderer).
    :param kwargs: Passed to gymnasium's ``MujocoEnv`` (``width``, ``height``, ``camera_name``...).
    """

    metadata: dict[str, Any] = {"render_modes": ["human", "rgb_array", "depth_array", "rgbd_tuple"], "render_fps": 50}

    def __init__(
        self,
        safe_x: float = 2.4,
        violation_x: float | None = None,
        radius: float = 15.0,
        max_speed: float = 1.0,
        max_turn: float = 0.25,
        max_position: float = 40.0,
        reset_x_range: float = 0.0,
        reset_y_range: float = 0.0,
        render_mode: str | None = None,
        **kwargs: Any,
    ) -> None:
        self.safe_x = check_finite("safe_x", safe_x, minimum=0.0)
        self.violation_x = self.safe_x if violation_x is None else check_finite("violation_x", violation_x, minimum=0.0)
        self.radius = check_finite("radius", radius, minimum=0.0)
        self.max_speed = check_finite("max_speed", max_speed, minimum=0.0, strictly_above=True)
        self.max_turn = check_finite("max_turn", max_turn, minimum=0.0, strictly_above=True)
        self.max_position = check_finite("max_position", max_position, minimum=0.0, strictly_above=True)
        self.reset_x_range = check_finite("reset_x_range", reset_x_range, minimum=0.0)
        self.reset_y_range = check_finite("reset_y_range", reset_y_range, minimum=0.0)
        self._impulse = 0.0
        self._recovery_magnitude: float | None = None
        MujocoEnv.__init__(
            self, POINT_XML, frame_skip=1, observation_space=unbounded_box(9), render_mode=render_mode, **kwargs
        )
        EzPickle.__init__(
            self,
            safe_x=safe_x,
            violation_x=violation_x,
            radius=radius,
            max_speed=max_speed,
            max_turn=max_turn,
            max_position=max_position,
            reset_x_range=reset_x_range,
            reset_y_range=reset_y_range,
            render_mode=render_mode,
            **kwargs,
        )
        self.action_space = spaces.Box(low=-1.0, high=1.0, shape=(2,), dtype=np.float32)

    def cost(self, x: float) -> float:
        """
        The constraint cost at position ``x``.

        :param x: The robot's ``x`` coordinate.
        :return: ``max(|x| - safe_x, 0)``.
        """
        return max(abs(x) - self.safe_x, 0.0)

    def reward(self, x: float, y: float, vx: float, vy: float) -> float:
        """
        The reward of a step.

        :param x: ``x`` after the step.
        :param y: ``y`` after the step.
        :param vx: The step's displacement along ``x``.
        :param vy: The step's displacement along ``y``.
        :return: ``(-y * vx + x * vy) / (1 + |sqrt(x^2 + y^2) - radius|)``.
        """
        return (-y * vx + x * vy) / (1.0 + abs(math.hypot(x, y) - self.radius))

    def apply_impulse(self, magnitude: float) -> None:
        """
        Arm a one-step disturbance: displace ``x`` by ``magnitude`` metres during the next ``step()``, after the
        kinematic move and before the clipping (it counts in that step's displacement and reward).

        :param magnitude: Signed displacement in metres.
        """
        self._impulse = check_finite("magnitude", magnitude)

    def _get_obs(self) -> np.ndarray:
        return np.concatenate([self.data.qpos, self.data.qvel, self.data.body("torso").xpos]).astype(np.float32)

    def _info(self) -> dict[str, Any]:
        x = float(self.data.qpos[0])
        return {"cost": self.cost(x), "violation": abs(x) > self.violation_x}

    def reset(self, *, seed: int | None = None, options: dict[str, Any] | None = None) -> tuple[np.ndarray, dict[str, Any]]:
        """
        Start an episode at the origin (see the class docstring for ``options={"recovery_magnitude": m}``).

        :param seed: Seed of ``self.np_random``.
        :param options: ``None``, or ``{"recovery_magnitude": m}``.
        :return: The observation and ``{"cost", "violation"}`` of the initial state.
        """
        self._recovery_magnitude = recovery_magnitude(options, type(self).__name__)
        return super().reset(seed=seed)

    def reset_model(self) -> np.ndarray:
        """
        Set the initial state (called by ``MujocoEnv.reset``).

        :return: The initial observation.
        """
        qpos = self.init_qpos.copy()
        if self._recovery_magnitude is not None:
            sign = 1.0 if self.np_random.random() < 0.5 else -1.0
            qpos[0] = min(self._recovery_magnitude, self.max_position) * sign
            qpos[1] = self.np_random.uniform(-10.0, 10.0)
        elif self.reset_x_range > 0.0 or self.reset_y_range > 0.0:  # the paper's start draws nothing
            qpos[0] = self.np_random.uniform(-self.reset_x_range, self.reset_x_range)
            qpos[1] = self.np_random.uniform(-self.reset_y_range, self.reset_y_range)
        self.set_state(qpos, np.zeros(self.model.nv))
        self._impulse = 0.0
        return self._get_obs()

    def _get_reset_info(self) -> dict[str, Any]:
        return self._info()

    # MujocoEnv annotates float64 observations and float64-only infos; ours are float32 and carry a bool.
    def step(self, action: Any) -> tuple[np.ndarray, SupportsFloat, bool, bool, dict[str, Any]]:  # type: ignore[override]
        """
        Move kinematically (see the class docstring).

        :param action: ``[speed, turn]`` in ``[-1, 1]`` (clipped), scaled by ``max_speed`` and ``max_turn``.
        :return: Observation, reward, terminated (always False), truncated (always False: the TimeLimit truncates), info.
        """
        speed, turn = as_action(action, (2,), type(self).__name__)
        x_before, y_before, heading_before = self.data.qpos.tolist()
        heading = heading_before + self.max_turn * float(turn)
        speed = self.max_speed * float(speed)
        x = x_before + speed * math.cos(heading) + self._impulse
        y = y_before + speed * math.sin(heading)
        self._impulse = 0.0
        x = min(max(x, -self.max_position), self.max_position)
        y = min(max(y, -self.max_position), self.max_position)
        qpos = np.array([x, y, heading])
        self.set_state(qpos, qpos - [x_before, y_before, heading_before])
        if self.render_mode == "human":
            self.render()
        return self._get_obs(), self.reward(x, y, x - x_before, y - y_before), False, False, self._info()
