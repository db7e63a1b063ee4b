# CPO (Constrained Policy Optimization, Achiam et al. 2017): the paper's on-policy baseline.
# Same trust-region settings as LCPO's Table 2 (batch 10 000 steps, critic lr 1e-4, gamma 0.99,
# step size delta 0.01); the constraint is the expected episode cost J_C <= d with d = 10, Table 2's
# "maximum constraint value" (the paper tuned CPO's threshold; change `cost_limit` to study it).
# Cost and violations are logged by CPO itself.
# n_timesteps: the paper gives no budget in its text (the figures' x-axes are total steps in
# thousands); it reports CPO unsafe "for more than 500,000 steps". 2e6 for CartPole-Safe and
# Point-Circle, 3e6 for the MuJoCo tasks and Quadrotor (300 iterations of 10 000 steps) are our choice.
# LCPO and CPO get the same budgets, at which CPO learns: it needs about 50 iterations of 10 000 steps
# (5e5) to balance CartPole-Safe, so 2e6 keeps the minimum of issue 14 (6e5 on CartPole-Safe, 5e5 on
# Point-Circle) with room; batch 10 000 (Table 2) stays. The final comparison of docs/results.md
# (`python -m experiments.run onpolicy-cartpole-final`, `onpolicy-pointcircle-final`) sets 6e5 / 5e5 steps with `-n`.
# Table 2 has columns for Ant and HalfCheetah only; the other tasks use the same values.
# Table 2's "rollout length 500" is the authors' maximum path length; the episodes here keep the
# paper's lengths (250, 65, 200, 200, 2000 steps).

CartPoleSafe-v0:
  n_timesteps: !!float 2e6
  policy: MlpPolicy
  n_steps: 10000
  learning_rate: !!float 1e-4
  cost_value_learning_rate: !!float 1e-4
  gamma: 0.99
  target_kl: 0.01
  cost_limit: 10.0
  # Episode cost and violations as columns `ep_cost`, `ep_violations` of the monitor files.
  env_wrapper: sb3_lyapunov.rl_zoo.wrappers.monitor_episode_cost
  monitor_kwargs: dict(info_keywords=("ep_cost", "ep_violations"))

PointCircle-v0:
  n_timesteps: !!float 2e6
  policy: MlpPolicy
  n_steps: 10000
  learning_rate: !!float 1e-4
  cost_value_learning_rate: !!float 1e-4
  gamma: 0.99
  target_kl: 0.01
  cost_limit: 10.0
  # Episode cost and violations as columns `ep_cost`, `ep_violations` of the monitor files.
  env_wrapper: sb3_lyapunov.rl_zoo.wrappers.monitor_episode_cost
  monitor_kwargs: dict(info_keywords=("ep_cost", "ep_violations"))

HalfCheetahSafe-v0:
  n_timesteps: !!float 3e6
  policy: MlpPolicy
  n_steps: 10000
  learning_rate: !!float 1e-4
  cost_value_learning_rate: !!float 1e-4
  gamma: 0.99
  target_kl: 0.01
  cost_limit: 10.0
  # Episode cost and violations as columns `ep_cost`, `ep_violations` of the monitor files.
  env_wrapper: sb3_lyapunov.rl_zoo.wrappers.monitor_episode_cost
  monitor_kwargs: dict(info_keywords=("ep_cost", "ep_violations"))

AntSafe-v0:
  n_timesteps: !!float 3e6
  policy: MlpPolicy
  n_steps: 10000
  learning_rate: !!float 1e-4
  cost_value_learning_rate: !!float 1e-4
  gamma: 0.99
  target_kl: 0.01
  cost_limit: 10.0
  # Episode cost and violations as columns `ep_cost`, `ep_violations` of the monitor files.
  env_wrapper: sb3_lyapunov.rl_zoo.wrappers.monitor_episode_cost
  monitor_kwargs: dict(info_keywords=("ep_cost", "ep_violations"))

QuadrotorSafe-v0:
  n_timesteps: !!float 3e6
  policy: MlpPolicy
  n_steps: 10000
  learning_rate: !!float 1e-4
  cost_value_learning_rate: !!float 1e-4
  gamma: 0.99
  target_kl: 0.01
  cost_limit: 10.0
  # Episode cost and violations as columns `ep_cost`, `ep_violations` of the monitor files.
  env_wrapper: sb3_lyapunov.rl_zoo.wrappers.monitor_episode_cost
  monitor_kwargs: dict(info_keywords=("ep_cost", "ep_violations"))
