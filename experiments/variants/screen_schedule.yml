# The authors' update schedule, 50 gradient steps every 100 environment steps, for the three off-policy learners:
# python -m experiments.run screen-schedule-cartpole | screen-schedule-pointcircle (docs/investigations/update_schedule.md).
variants:
  lsac_gs50_tf100:
    algo: lsac
    hyperparams: {train_freq: 100, gradient_steps: 50}
  lsac_output=softplus_gs50_tf100:
    algo: lsac
    hyperparams: {lyapunov_output: softplus, train_freq: 100, gradient_steps: 50}
  ssac_gs50_tf100:
    algo: ssac
    hyperparams: {train_freq: 100, gradient_steps: 50}
  sac_gs50_tf100:
    algo: sac
    hyperparams: {train_freq: 100, gradient_steps: 50}
