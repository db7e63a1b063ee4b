# SAC (Stable-Baselines3's own) on the safe tasks: the paper's unconstrained baseline.
# `python -m rl_zoo3.train --algo sac --env <safe env>` reads this file (sb3-lyapunov's hook); on any
# other environment the zoo's own sac.yml is used. Hyperparameters as LSAC's Table 1 where SAC has them
# (one learning rate, 3e-4, for actor and critics: SB3's SAC has no separate actor learning rate).
# CostLoggerCallback adds rollout/ep_cost_mean and rollout/ep_violations_mean to SAC's logs.
# n_timesteps: the paper plots these runs against total steps (in thousands) but its text gives no
# budget; 3e5 for CartPole-Safe and Point-Circle, 1e6 for the MuJoCo tasks and Quadrotor are our choice.
# learning_starts (not in the paper): 1000 random steps before the first update.

CartPoleSafe-v0:
  n_timesteps: !!float 3e5
  policy: MlpPolicy
  learning_rate: !!float 3e-4
  batch_size: 256
  tau: 0.005
  gamma: 0.99
  learning_starts: 1000
  target_entropy: -1
  policy_kwargs: "dict(net_arch=[256, 256])"
  callback: sb3_lyapunov.common.logging.CostLoggerCallback
  # Episode cost and violations as columns `ep_cost`, `ep_violations` of the monitor files.
  env_wrapper: sb3_lyapunov.rl_zoo.wrappers.monitor_episode_cost
  monitor_kwargs: dict(info_keywords=("ep_cost", "ep_violations"))

PointCircle-v0:
  n_timesteps: !!float 3e5
  policy: MlpPolicy
  learning_rate: !!float 3e-4
  batch_size: 256
  tau: 0.005
  gamma: 0.99
  learning_starts: 1000
  target_entropy: -2
  policy_kwargs: "dict(net_arch=[256, 256])"
  callback: sb3_lyapunov.common.logging.CostLoggerCallback
  # Episode cost and violations as columns `ep_cost`, `ep_violations` of the monitor files.
  env_wrapper: sb3_lyapunov.rl_zoo.wrappers.monitor_episode_cost
  monitor_kwargs: dict(info_keywords=("ep_cost", "ep_violations"))

HalfCheetahSafe-v0:
  n_timesteps: !!float 1e6
  policy: MlpPolicy
  learning_rate: !!float 3e-4
  batch_size: 256
  tau: 0.005
  gamma: 0.99
  learning_starts: 1000
  target_entropy: -6
  policy_kwargs: "dict(net_arch=[256, 256])"
  callback: sb3_lyapunov.common.logging.CostLoggerCallback
  # Episode cost and violations as columns `ep_cost`, `ep_violations` of the monitor files.
  env_wrapper: sb3_lyapunov.rl_zoo.wrappers.monitor_episode_cost
  monitor_kwargs: dict(info_keywords=("ep_cost", "ep_violations"))

AntSafe-v0:
  n_timesteps: !!float 1e6
  policy: MlpPolicy
  learning_rate: !!float 3e-4
  batch_size: 256
  tau: 0.005
  gamma: 0.99
  learning_starts: 1000
  target_entropy: -8
  policy_kwargs: "dict(net_arch=[256, 256])"
  callback: sb3_lyapunov.common.logging.CostLoggerCallback
  # Episode cost and violations as columns `ep_cost`, `ep_violations` of the monitor files.
  env_wrapper: sb3_lyapunov.rl_zoo.wrappers.monitor_episode_cost
  monitor_kwargs: dict(info_keywords=("ep_cost", "ep_violations"))

QuadrotorSafe-v0:
  n_timesteps: !!float 1e6
  policy: MlpPolicy
  learning_rate: !!float 3e-4
  batch_size: 256
  tau: 0.005
  gamma: 0.99
  learning_starts: 1000
  target_entropy: -6
  policy_kwargs: "dict(net_arch=[256, 256])"
  callback: sb3_lyapunov.common.logging.CostLoggerCallback
  # Episode cost and violations as columns `ep_cost`, `ep_violations` of the monitor files.
  env_wrapper: sb3_lyapunov.rl_zoo.wrappers.monitor_episode_cost
  monitor_kwargs: dict(info_keywords=("ep_cost", "ep_violations"))
