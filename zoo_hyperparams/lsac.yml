# LSAC (Lyapunov-based Safe Actor-Critic): the paper's Table 1 (LSAC hyperparameters).
# Common to all tasks (Table 1): minibatch 256 (replay and edge buffers), actor lr 1e-4,
# critic lr 3e-4 (`learning_rate`), Lyapunov lr 3e-4, tau 0.005, gamma 0.99; per task: Lyapunov
# candidate, target entropy, alpha3. lambda_init 0.8, lambda_max 80 and the multiplier learnt as log(lambda)
# by Adam (the code default lambda_parameterization: 'log') as in the authors' code.
# Networks (paper): actor, twin Q and Lyapunov critic 256x256 ReLU (LSAC's MlpPolicy default).
# Cost and violations are logged by LSAC itself (rollout/ep_cost_mean, rollout/ep_violations_mean).
# n_timesteps: the paper plots these runs against total steps (in thousands) but its text gives no
# budget; 3e5 for CartPole-Safe and Point-Circle, 1e6 for the MuJoCo tasks and Quadrotor are our choice.
# learning_starts (not in the paper): 1000 random steps before the first update.

CartPoleSafe-v0:  # Table 1, column CartPole-Safe
  n_timesteps: !!float 3e5
  policy: MlpPolicy
  learning_rate: !!float 3e-4
  actor_learning_rate: !!float 1e-4
  lyapunov_learning_rate: !!float 3e-4
  batch_size: 256
  edge_batch_size: 256
  tau: 0.005
  gamma: 0.99
  learning_starts: 1000
  target_entropy: -1
  lyapunov_candidate: value
  alpha3: 1.0
  lambda_init: 0.8
  lambda_max: 80.0
  # Episode cost and violations as columns `ep_cost`, `ep_violations` of the monitor files.
  env_wrapper: sb3_lyapunov.rl_zoo.wrappers.monitor_episode_cost
  monitor_kwargs: dict(info_keywords=("ep_cost", "ep_violations"))

# Point-Circle: train from the authors' starts and evaluate on the task (docs/investigations/point_circle_authors_starts.md):
#   python -m rl_zoo3.train --algo lsac --env PointCircle-v0 --env-kwargs reset_x_range:2.4 reset_y_range:10.0
PointCircle-v0:  # Table 1, column Point-Circle
  n_timesteps: !!float 3e5
  policy: MlpPolicy
  learning_rate: !!float 3e-4
  actor_learning_rate: !!float 1e-4
  lyapunov_learning_rate: !!float 3e-4
  batch_size: 256
  edge_batch_size: 256
  tau: 0.005
  gamma: 0.99
  learning_starts: 1000
  target_entropy: -2
  lyapunov_candidate: cost
  alpha3: 0.8
  lambda_init: 0.8
  lambda_max: 80.0
  # Episode cost and violations as columns `ep_cost`, `ep_violations` of the monitor files.
  env_wrapper: sb3_lyapunov.rl_zoo.wrappers.monitor_episode_cost
  monitor_kwargs: dict(info_keywords=("ep_cost", "ep_violations"))

HalfCheetahSafe-v0:  # Table 1, column HalfCheetah
  n_timesteps: !!float 1e6
  policy: MlpPolicy
  learning_rate: !!float 3e-4
  actor_learning_rate: !!float 1e-4
  lyapunov_learning_rate: !!float 3e-4
  batch_size: 256
  edge_batch_size: 256
  tau: 0.005
  gamma: 0.99
  learning_starts: 1000
  target_entropy: -6
  lyapunov_candidate: value
  alpha3: 1.0
  lambda_init: 0.8
  lambda_max: 80.0
  # Episode cost and violations as columns `ep_cost`, `ep_violations` of the monitor files.
  env_wrapper: sb3_lyapunov.rl_zoo.wrappers.monitor_episode_cost
  monitor_kwargs: dict(info_keywords=("ep_cost", "ep_violations"))

AntSafe-v0:  # Table 1, column Ant
  n_timesteps: !!float 1e6
  policy: MlpPolicy
  learning_rate: !!float 3e-4
  actor_learning_rate: !!float 1e-4
  lyapunov_learning_rate: !!float 3e-4
  batch_size: 256
  edge_batch_size: 256
  tau: 0.005
  gamma: 0.99
  learning_starts: 1000
  target_entropy: -8
  lyapunov_candidate: value
  alpha3: 1.0
  lambda_init: 0.8
  lambda_max: 80.0
  # Episode cost and violations as columns `ep_cost`, `ep_violations` of the monitor files.
  env_wrapper: sb3_lyapunov.rl_zoo.wrappers.monitor_episode_cost
  monitor_kwargs: dict(info_keywords=("ep_cost", "ep_violations"))

QuadrotorSafe-v0:  # Table 1, column Quadrotor
  n_timesteps: !!float 1e6
  policy: MlpPolicy
  learning_rate: !!float 3e-4
  actor_learning_rate: !!float 1e-4
  lyapunov_learning_rate: !!float 3e-4
  batch_size: 256
  edge_batch_size: 256
  tau: 0.005
  gamma: 0.99
  learning_starts: 1000
  target_entropy: -6
  lyapunov_candidate: value
  alpha3: 0.8
  lambda_init: 0.8
  lambda_max: 80.0
  # Episode cost and violations as columns `ep_cost`, `ep_violations` of the monitor files.
  env_wrapper: sb3_lyapunov.rl_zoo.wrappers.monitor_episode_cost
  monitor_kwargs: dict(info_keywords=("ep_cost", "ep_violations"))
