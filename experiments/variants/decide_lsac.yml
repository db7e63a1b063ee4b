# The 5-seed decision between LSAC's default Lyapunov head and softplus, at the final comparison's budgets:
# python -m experiments.run decide-lsac-cartpole | decide-lsac-pointcircle (docs/investigations/lyapunov_head_decision.md).
variants:
  lsac: {base: screen_lsac/lsac}
  lsac_output=softplus: {base: screen_lsac/lsac_output=softplus}
