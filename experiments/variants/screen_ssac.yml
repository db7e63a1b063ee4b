# SSAC settings swept so that the tuned baseline's constraint is active (with the authors' cost discount 0.5 and
# d = 0.5 its multiplier sat at its floor on CartPole-Safe): python -m experiments.run screen-ssac-cartpole.
# docs/investigations/ssac_cost_limit.md. `ssac_cg=0.99_d=0.1` is the tuned SSAC of the final comparison.
algo: ssac
variants:
  ssac: {}
  ssac_d=0.05:
    hyperparams: {cost_limit: 0.05}
  ssac_cg=0.99_d=1:
    hyperparams: {cost_gamma: 0.99, cost_limit: 1.0}
  ssac_cg=0.99_d=0.1:
    hyperparams: {cost_gamma: 0.99, cost_limit: 0.1}
