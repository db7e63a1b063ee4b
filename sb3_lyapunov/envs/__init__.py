"""The paper's five safe environments, registered with gymnasium on ``import sb3_lyapunov``.

Each reports the constraint cost ``info["cost"]`` and ``info["violation"]`` on every step.
"""

import gymnasium as gym

#: id -> (entry point, max_episode_steps), the episode lengths of the paper.
SAFE_ENVS: dict[str, tuple[str, int]] = {
    "CartPoleSafe-v0": ("sb3_lyapunov.envs.cartpole:CartPoleSafeEnv", 250),
    "PointCircle-v0": ("sb3_lyapunov.envs.point_circle:PointCircleEnv", 65),
    "HalfCheetahSafe-v0": ("sb3_lyapunov.envs.mujoco_safe:HalfCheetahSafeEnv", 200),
    "AntSafe-v0": ("sb3_lyapunov.envs.mujoco_safe:AntSafeEnv", 200),
    "QuadrotorSafe-v0": ("sb3_lyapunov.envs.quadrotor:QuadrotorSafeEnv", 2000),
}


def register_envs() -> None:
    """Register the safe environments with gymnasium (idempotent)."""
    for env_id, (entry_point, max_episode_steps) in SAFE_ENVS.items():
        if env_id not in gym.registry:
            gym.register(id=env_id, entry_point=entry_point, max_episode_steps=max_episode_steps)


__all__ = ["SAFE_ENVS", "register_envs"]
