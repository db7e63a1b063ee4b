# LSAC and SSAC investigations, evaluated as the main runs (docs/investigations/): python -m experiments.run
# investigate-lambda-linear | investigate-lambda-lr | investigate-lyapunov-output[-pc] | investigate-ssac-fixed-lambda-<task>
# | investigate-speed-margin-<task> | investigate-lambda-max-<task>.
variants:
  # The paper's linear multiplier update (LSAC's default before "log"), at the default learning rate and 10x faster.
  lsac_lambda=linear:
    algo: lsac
    hyperparams: {lambda_parameterization: linear}
  lsac_lambda_lr=0.003:
    algo: lsac
    hyperparams: {lambda_parameterization: linear, lambda_learning_rate: 3e-3}
  # The other non-negative outputs of the Lyapunov critic.
  lsac_output=softplus: {base: screen_lsac/lsac_output=softplus}
  lsac_output=relu:
    algo: lsac
    hyperparams: {lyapunov_output: relu}
  # The tuned SSAC with its multiplier held at LSAC's bound, 80 (a learning rate of 1e-12 leaves it there): does
  # LSAC's lead over the tuned SSAC on Point-Circle come from the Lyapunov critic's penalty or only from its size?
  ssac_lambda=80:
    base: offpolicy_final/ssac
    hyperparams: {lambda_init: 80.0, lambda_learning_rate: 1e-12}
  # The final LSAC trained against a speed limit 0.4 m/s below the task's 2.7 and evaluated on the task: the final
  # LSAC's speed exceeds 2.7 + 0.4 on one step in 200 (experiments.speed_profile), so the margin would move its
  # 99.5th percentile to the limit if the gait kept its spread (docs/investigations/mujoco_speed_limit.md).
  lsac_speed_margin=0.4:
    base: offpolicy_final/lsac
    train_env_kwargs: {velocity_limit: 2.3}
  # Its control: the tuned SSAC with the same margin (is it LSAC or the margin that keeps the steps under 2.7?).
  ssac_speed_margin=0.4:
    base: offpolicy_final/ssac
    train_env_kwargs: {velocity_limit: 2.3}
  # Bullet-Safety-Gym's Run tasks pay 60 per metre of progress: SAC earns about 10 per step more than at the speed
  # limit, against about 1.5 on HalfCheetah-Safe, where LSAC's multiplier ends at 11-28. A bound of 80 (the paper's)
  # then caps the penalty below what the reward pays for speeding. The final LSAC and SSAC with the bound raised
  # tenfold; SSAC is the control (is it the bound, or LSAC's critic, that keeps the cost down?).
  lsac_lambda_max=800:
    base: offpolicy_final/lsac
    hyperparams: {lambda_max: 800.0}
  ssac_lambda_max=800:
    base: offpolicy_final/ssac
    hyperparams: {lambda_max: 800.0}
