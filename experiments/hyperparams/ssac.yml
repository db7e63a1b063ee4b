# RL Zoo --conf-file of the third-party tasks (issue #28): Bullet-Safety-Gym's SafetyBallRun-v0 and SafetyCarRun-v0.
# The package's defaults apart from the budget and the warm-up (as its MuJoCo entries); experiments.run passes
# this file with -conf for these tasks. The final comparison adds its variants' -params (variants/offpolicy_final.yml).
SafetyBallRun-v0:
  n_timesteps: !!float 5e4
  policy: MlpPolicy
  learning_starts: 1000
  batch_size: 256
  env_wrapper: sb3_lyapunov.rl_zoo.wrappers.monitor_episode_cost
  monitor_kwargs: dict(info_keywords=("ep_cost", "ep_violations"))
SafetyCarRun-v0:
  n_timesteps: !!float 5e4
  policy: MlpPolicy
  learning_starts: 1000
  batch_size: 256
  env_wrapper: sb3_lyapunov.rl_zoo.wrappers.monitor_episode_cost
  monitor_kwargs: dict(info_keywords=("ep_cost", "ep_violations"))
