# LSAC and SSAC investigations, evaluated as the main runs (docs/investigations/): python -m experiments.run
# investigate-lambda-linear | investigate-lambda-lr | investigate-lyapunov-output[-pc] | investigate-ssac-fixed-lambda-<task>.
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
