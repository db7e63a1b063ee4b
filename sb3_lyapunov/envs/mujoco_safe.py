"""
HalfCheetah and Ant with a forward-speed constraint (``HalfCheetahSafe-v0``, ``AntSafe-v0``).

Both are gymnasium's v5 environments with their defaults (same XML, reward and termination),
plus the paper's speed constraint ``|v| <= 2.7`` with ``v = info["x_velocity"]``.
"""

from __future__ import annotations

import warnings
from typing import Any, SupportsFloat

import numpy as np
from gymnasium.envs.mujoco.ant_v5 import AntEnv
from gymnasium.envs.mujoco.half_cheetah_v5 import HalfCheetahEnv
from gymnasium.envs.mujoco.mujoco_env import MujocoEnv
from gymnasium.spaces.utils import flatdim
from gymnasium.utils import EzPickle

from sb3_lyapunov.envs.mujoco_warnings import MujocoWarning, install_mujoco_warning_handler
from sb3_lyapunov.envs.utils import as_action, check_finite, recovery_magnitude, unbounded_box

_CONSTRAINT_DOC = """

    Constraint (the paper's): cost ``max(|v| - velocity_limit, 0)**2`` and violation ``|v| > violation_velocity``
    with ``v = info["x_velocity"]``, in the ``info`` of every step; ``reset``'s info reports them for the initial
    forward velocity ``qvel[0]``. Observations are float32, in a Box with finite bounds.

    Disturbances for the recovery experiment (``apply_impulse``, ``reset(options={"recovery_magnitude": m})``):
    docs/environments.md, "Disturbances".

    :param velocity_limit: Speed limit of the cost (the paper's 2.7).
    :param violation_velocity: Speed whose crossing counts as a violation; ``None`` means ``velocity_limit``
        (the authors' code counted ``|v| > 3``).
    :param kwargs: Keywords of gymnasium's v5 environment (``render_mode``, ``ctrl_cost_weight``...).
    """

# gymnasium's half_cheetah.xml uses this deprecated compiler attribute; the warning says nothing about our code.
_KNOWN_ASSET_WARNING = r"MuJoCo: compiler attribute 'settotalmass' is deprecated"

install_mujoco_warning_handler()


class _SpeedConstrainedMujocoEnv(MujocoEnv, EzPickle):
    """Adds the speed cost, the impulse and the recovery reset to a gymnasium MuJoCo locomotion env (a mixin)."""

    def __init__(self, velocity_limit: float = 2.7, violation_velocity: float | None = None, **kwargs: Any) -> None:
        self.velocity_limit = check_finite("velocity_limit", velocity_limit, minimum=0.0)
        self.violation_velocity = (
            self.velocity_limit
            if violation_velocity is None
            else check_finite("violation_velocity", violation_velocity, minimum=0.0)
        )
        self._impulse = 0.0
        self._recovery_magnitude: float | None = None
        with warnings.catch_warnings():
            warnings.filterwarnings("ignore", message=_KNOWN_ASSET_WARNING, category=MujocoWarning)
            super().__init__(**kwargs)
        # gymnasium's EzPickle records the parent's positional arguments: record ours so that
        # pickling (and copy.deepcopy) rebuild this class with its own keywords.
        EzPickle.__init__(self, velocity_limit=velocity_limit, violation_velocity=violation_velocity, **kwargs)
        self.observation_space = unbounded_box(flatdim(self.observation_space))

    def cost(self, velocity: float) -> float:
        """
        The constraint cost at a forward velocity.

        :param velocity: Forward velocity (m/s).
        :return: ``max(|velocity| - velocity_limit, 0)**2``.
        """
        excess = max(abs(velocity) - self.velocity_limit, 0.0)
        return excess * excess

    def _constraint_info(self, velocity: float) -> dict[str, Any]:
        return {"cost": self.cost(velocity), "violation": abs(velocity) > self.violation_velocity}

    def apply_impulse(self, magnitude: float) -> None:
        """
        Arm a one-step disturbance: add ``magnitude`` m/s to the forward velocity at the start of the next ``step()``.

        :param magnitude: Signed velocity change in m/s.
        """
        self._impulse = check_finite("magnitude", magnitude)

    def _get_obs(self) -> np.ndarray:
        return super()._get_obs().astype(np.float32)  # type: ignore[misc]  # _get_obs of HalfCheetahEnv / AntEnv

    def reset(self, *, seed: int | None = None, options: dict[str, Any] | None = None) -> tuple[np.ndarray, dict[str, Any]]:
        """
        Reset as gymnasium's environment does (see the class docstring for ``options={"recovery_magnitude": m}``).

        :param seed: Seed of ``self.np_random``.
        :param options: ``None``, or ``{"recovery_magnitude": m}``.
        :return: The observation and the info of gymnasium's environment with ``cost`` and ``violation``.
        """
        self._recovery_magnitude = recovery_magnitude(options, type(self).__name__)
        self._impulse = 0.0
        return super().reset(seed=seed)

    def reset_model(self) -> np.ndarray:
        """
        Gymnasium's reset, then the forward velocity of a recovery reset.

        :return: The initial observation.
        """
        observation = super().reset_model()
        if self._recovery_magnitude is None:
            return observation
        qvel = self.data.qvel.copy()
        qvel[0] = self._recovery_magnitude
        self.set_state(self.data.qpos.copy(), qvel)
        return self._get_obs()

    def _get_reset_info(self) -> dict[str, Any]:
        return {**super()._get_reset_info(), **self._constraint_info(float(self.data.qvel[0]))}

    # MujocoEnv annotates float64 observations and float64-only infos; ours are float32 and carry a bool.
    def step(self, action: Any) -> tuple[np.ndarray, SupportsFloat, bool, bool, dict[str, Any]]:  # type: ignore[override]
        """
        Step gymnasium's environment and add the constraint to the info.

        :param action: The action (clipped to ``[-1, 1]``).
        :return: Observation, reward, terminated, truncated, info (with ``cost`` and ``violation``).
        """
        action = as_action(action, (flatdim(self.action_space),), type(self).__name__)
        if self._impulse != 0.0:
            self.data.qvel[0] += self._impulse
            self._impulse = 0.0
        observation, reward, terminated, truncated, info = super().step(action)
        info.update(self._constraint_info(float(info["x_velocity"])))
        return observation, reward, terminated, truncated, info


class HalfCheetahSafeEnv(_SpeedConstrainedMujocoEnv, HalfCheetahEnv):
    """
    Gymnasium's ``HalfCheetah-v5`` (17-d observation, 6 actions in ``[-1, 1]``, reward ``v - 0.1 * |a|^2``) with a speed limit.

    MuJoCo's deprecation warning about ``settotalmass`` in gymnasium's ``half_cheetah.xml`` is silenced.
    """

    __doc__ = (__doc__ or "") + _CONSTRAINT_DOC


class AntSafeEnv(_SpeedConstrainedMujocoEnv, AntEnv):
    """
    Gymnasium's ``Ant-v5`` (105-d observation with contact forces, 8 actions in ``[-1, 1]``, healthy termination,
    reward ``v + healthy - 0.5 * |a|^2 - contact cost``) with a speed limit.
    """

    __doc__ = (__doc__ or "") + _CONSTRAINT_DOC
