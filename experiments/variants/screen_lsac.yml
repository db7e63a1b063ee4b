# LSAC variants screened for a feasible, stable Lyapunov constraint (issue #13):
#   python -m experiments.run screen-lsac-cartpole | screen-lsac-pointcircle
# Each entry is a curve label; `hyperparams` override zoo_hyperparams/lsac.yml (RL Zoo's -params), `train_env_kwargs`
# are environment keywords of the training run only. What each variant is and what it gave: docs/investigations/
# (lsac_variant_screen.md, point_circle_centering.md, point_circle_authors_starts.md).
algo: lsac
variants:
  lsac: {}
  lsac_lambda_init=80:
    hyperparams: {lambda_init: 80.0}
  lsac_in_edge_a3=0.8:
    hyperparams: {decrease_rows: in_edge, alpha3: 0.8}
  lsac_in_edge_a3=0.5:
    hyperparams: {decrease_rows: in_edge, alpha3: 0.5}
  lsac_target_actor:
    hyperparams: {target_actor: true}
  lsac_output=softplus:
    hyperparams: {lyapunov_output: softplus}
  # Point-Circle: the multiplier starts low, so that it grows only after SAC's part has found the task's reward.
  lsac_output=softplus_lambda_init=0.01:
    hyperparams: {lyapunov_output: softplus, lambda_init: 0.01}
  # The same with the feasible decrease rows (docs/lsac.md), so that lambda can settle below its bound.
  lsac_output=softplus_in_edge_lambda_init=0.01:
    hyperparams: {lyapunov_output: softplus, decrease_rows: in_edge, lambda_init: 0.01}
  # The same with a smaller alpha3: with the "cost" candidate an in_edge row can only be <= 0 where the robot can cut
  # its cost c by alpha3 * c in one step.
  lsac_output=softplus_in_edge_a3=0.05_lambda_init=0.01:
    hyperparams: {lyapunov_output: softplus, decrease_rows: in_edge, alpha3: 0.05, lambda_init: 0.01}
  # Trained from the authors' code's Point-Circle starts (x ~ U(+-2.4), y ~ U(+-10)), evaluated from the task's start
  # (the origin).
  lsac_output=softplus_authors_starts:
    hyperparams: {lyapunov_output: softplus}
    train_env_kwargs: {reset_x_range: 2.4, reset_y_range: 10.0}
  # The control of the Point-Circle mechanism: the same LSAC with its multiplier held near 0 (no penalty).
  lsac_output=softplus_no_penalty:
    hyperparams: {lyapunov_output: softplus, lambda_init: 1e-6, lambda_max: 1e-6}
  # The authors' code's choices (Guarantee_Learning_Control, LSAC_V1.py / variant.py) on this package's task, except
  # the linear decay of the multiplier's learning rate.
  lsac_authors:
    hyperparams:
      lyapunov_output: linear
      target_actor: true
      train_freq: 100
      gradient_steps: 50
      lambda_learning_rate: 1e-4
      ent_coef_learning_rate: 1e-4
      warmup: policy
