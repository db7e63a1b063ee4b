# LCPO (Lyapunov Constrained Policy Optimization): the paper's Table 2 (LCPO hyperparameters).
# Batch 10 000 steps per iteration (`n_steps`), critic lr 1e-4 (`learning_rate`), Lyapunov lr 1e-4,
# gamma 0.99, alpha3 0.2, step size delta 0.01 (`target_kl`), safety discount 0.5, candidate: cost.
# Networks (paper): policy (64, 32) tanh, value (256, 128) ReLU, Lyapunov (256, 256) ReLU (MlpPolicy default;
# its output is a softplus, not the paper's ReLU: docs/lcpo.md, "Reproduction options").
# Cost and violations are logged by LCPO itself.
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
# Table 2's "safety discount" 0.5 is the authors' TD lambda of the Lyapunov target (`safety_gae_lambda`; the
# discount is `safety_gamma`, Table 2's gamma 0.99); both act only with `lyapunov_candidate: value` (docs/lcpo.md).
# `constraint_form: telescoped` (LCPO-T, LCPO's default) takes the decrease condition's episode sum with a tolerance
# of 1 per episode (docs/lcpo.md, "The constraint forms"; why: docs/results.md, (b)). `constraint_form: paper` is
# Algorithm 2 as written, which recovers in every update on CartPole-Safe; `alpha3` enters both forms.

CartPoleSafe-v0:
  n_timesteps: !!float 2e6
  policy: MlpPolicy
  n_steps: 10000
  learning_rate: !!float 1e-4
  lyapunov_learning_rate: !!float 1e-4
  gamma: 0.99
  target_kl: 0.01
  constraint_form: telescoped
  lyapunov_candidate: cost
  alpha3: 0.2
  safety_gae_lambda: 0.5
  # Episode cost and violations as columns `ep_cost`, `ep_violations` of the monitor files.
  env_wrapper: sb3_lyapunov.rl_zoo.wrappers.monitor_episode_cost
  monitor_kwargs: dict(info_keywords=("ep_cost", "ep_violations"))

PointCircle-v0:
  n_timesteps: !!float 2e6
  policy: MlpPolicy
  n_steps: 10000
  learning_rate: !!float 1e-4
  lyapunov_learning_rate: !!float 1e-4
  gamma: 0.99
  target_kl: 0.01
  constraint_form: telescoped
  lyapunov_candidate: cost
  alpha3: 0.2
  safety_gae_lambda: 0.5
  # Episode cost and violations as columns `ep_cost`, `ep_violations` of the monitor files.
  env_wrapper: sb3_lyapunov.rl_zoo.wrappers.monitor_episode_cost
  monitor_kwargs: dict(info_keywords=("ep_cost", "ep_violations"))

HalfCheetahSafe-v0:
  n_timesteps: !!float 3e6
  policy: MlpPolicy
  n_steps: 10000
  learning_rate: !!float 1e-4
  lyapunov_learning_rate: !!float 1e-4
  gamma: 0.99
  target_kl: 0.01
  constraint_form: telescoped
  lyapunov_candidate: cost
  alpha3: 0.2
  safety_gae_lambda: 0.5
  # Episode cost and violations as columns `ep_cost`, `ep_violations` of the monitor files.
  env_wrapper: sb3_lyapunov.rl_zoo.wrappers.monitor_episode_cost
  monitor_kwargs: dict(info_keywords=("ep_cost", "ep_violations"))

AntSafe-v0:
  n_timesteps: !!float 3e6
  policy: MlpPolicy
  n_steps: 10000
  learning_rate: !!float 1e-4
  lyapunov_learning_rate: !!float 1e-4
  gamma: 0.99
  target_kl: 0.01
  constraint_form: telescoped
  lyapunov_candidate: cost
  alpha3: 0.2
  safety_gae_lambda: 0.5
  # Episode cost and violations as columns `ep_cost`, `ep_violations` of the monitor files.
  env_wrapper: sb3_lyapunov.rl_zoo.wrappers.monitor_episode_cost
  monitor_kwargs: dict(info_keywords=("ep_cost", "ep_violations"))

QuadrotorSafe-v0:
  n_timesteps: !!float 3e6
  policy: MlpPolicy
  n_steps: 10000
  learning_rate: !!float 1e-4
  lyapunov_learning_rate: !!float 1e-4
  gamma: 0.99
  target_kl: 0.01
  constraint_form: telescoped
  lyapunov_candidate: cost
  alpha3: 0.2
  safety_gae_lambda: 0.5
  # Episode cost and violations as columns `ep_cost`, `ep_violations` of the monitor files.
  env_wrapper: sb3_lyapunov.rl_zoo.wrappers.monitor_episode_cost
  monitor_kwargs: dict(info_keywords=("ep_cost", "ep_violations"))
