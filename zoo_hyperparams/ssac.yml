# SSAC (safe SAC, Lagrangian cost critic): the paper's off-policy baseline.
# Optimisation hyperparameters as LSAC's Table 1 (minibatch 256, actor lr 1e-4, critic lr 3e-4,
# tau 0.005, gamma 0.99, per-task target entropy) so that the comparison differs only in the safety
# mechanism; safety discount 0.5 and cost limit d = 0.5 as the authors' SSAC baseline; the multiplier is
# learnt as log(lambda) by Adam (the code default lambda_parameterization: 'log'), the same rule as LSAC's.
# Cost and violations are logged by SSAC itself.
# n_timesteps: the paper plots these runs against total steps (in thousands) but its text gives no
# budget; 3e5 for CartPole-Safe and Point-Circle, 1e6 for the MuJoCo tasks and Quadrotor are our choice.
# learning_starts (not in the paper): 1000 random steps before the first update.

CartPoleSafe-v0:
  n_timesteps: !!float 3e5
  policy: MlpPolicy
  learning_rate: !!float 3e-4
  actor_learning_rate: !!float 1e-4
  batch_size: 256
  tau: 0.005
  gamma: 0.99
  learning_starts: 1000
  target_entropy: -1
  cost_gamma: 0.5
  cost_limit: 0.5
  lambda_init: 0.8
  lambda_max: 80.0
  # Episode cost and violations as columns `ep_cost`, `ep_violations` of the monitor files.
  env_wrapper: sb3_lyapunov.rl_zoo.wrappers.monitor_episode_cost
  monitor_kwargs: dict(info_keywords=("ep_cost", "ep_violations"))

PointCircle-v0:
  n_timesteps: !!float 3e5
  policy: MlpPolicy
  learning_rate: !!float 3e-4
  actor_learning_rate: !!float 1e-4
  batch_size: 256
  tau: 0.005
  gamma: 0.99
  learning_starts: 1000
  target_entropy: -2
  cost_gamma: 0.5
  cost_limit: 0.5
  lambda_init: 0.8
  lambda_max: 80.0
  # Episode cost and violations as columns `ep_cost`, `ep_violations` of the monitor files.
  env_wrapper: sb3_lyapunov.rl_zoo.wrappers.monitor_episode_cost
  monitor_kwargs: dict(info_keywords=("ep_cost", "ep_violations"))

HalfCheetahSafe-v0:
  n_timesteps: !!float 1e6
  policy: MlpPolicy
  learning_rate: !!float 3e-4
  actor_learning_rate: !!float 1e-4
  batch_size: 256
  tau: 0.005
  gamma: 0.99
  learning_starts: 1000
  target_entropy: -6
  cost_gamma: 0.5
  cost_limit: 0.5
  lambda_init: 0.8
  lambda_max: 80.0
  # Episode cost and violations as columns `ep_cost`, `ep_violations` of the monitor files.
  env_wrapper: sb3_lyapunov.rl_zoo.wrappers.monitor_episode_cost
  monitor_kwargs: dict(info_keywords=("ep_cost", "ep_violations"))

AntSafe-v0:
  n_timesteps: !!float 1e6
  policy: MlpPolicy
  learning_rate: !!float 3e-4
  actor_learning_rate: !!float 1e-4
  batch_size: 256
  tau: 0.005
  gamma: 0.99
  learning_starts: 1000
  target_entropy: -8
  cost_gamma: 0.5
  cost_limit: 0.5
  lambda_init: 0.8
  lambda_max: 80.0
  # Episode cost and violations as columns `ep_cost`, `ep_violations` of the monitor files.
  env_wrapper: sb3_lyapunov.rl_zoo.wrappers.monitor_episode_cost
  monitor_kwargs: dict(info_keywords=("ep_cost", "ep_violations"))

QuadrotorSafe-v0:
  n_timesteps: !!float 1e6
  policy: MlpPolicy
  learning_rate: !!float 3e-4
  actor_learning_rate: !!float 1e-4
  batch_size: 256
  tau: 0.005
  gamma: 0.99
  learning_starts: 1000
  target_entropy: -6
  cost_gamma: 0.5
  cost_limit: 0.5
  lambda_init: 0.8
  lambda_max: 80.0
  # Episode cost and violations as columns `ep_cost`, `ep_violations` of the monitor files.
  env_wrapper: sb3_lyapunov.rl_zoo.wrappers.monitor_episode_cost
  monitor_kwargs: dict(info_keywords=("ep_cost", "ep_violations"))
