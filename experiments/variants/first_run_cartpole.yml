# README's main job (examples/train_lsac_cartpole.py) at its budget on CartPole-Safe: the LSAC settings screened for
# it beside the tuned SSAC and SAC: python -m experiments.run first-run-cartpole (docs/investigations/main_job_budget.md).
# `lsac_lambda_lr=3e-3` is the main job's setting (tests/test_examples.py checks that the two agree).
variants:
  lsac: {algo: lsac}
  lsac_lambda_init=80:
    algo: lsac
    hyperparams: {lambda_init: 80.0}
  lsac_lambda_lr=3e-3:
    algo: lsac
    hyperparams: {lambda_learning_rate: 3e-3}
  ssac: {base: offpolicy_final/ssac}
  sac: {algo: sac}
