# The final LCPO vs CPO comparison (claim (b)): python -m experiments.run onpolicy-cartpole-final | onpolicy-pointcircle-final.
variants:
  # LCPO's recommended formulation (docs/lcpo.md), spelled out so that the runs keep it whatever LCPO's defaults become.
  lcpo:
    algo: lcpo
    hyperparams: {decrease_rows: in_edge, alpha3_schedule: ramp}
  cpo: {algo: cpo}
  # The paper's exact LCPO (Algorithm 2, Table 2): every row of D_Delta, constant alpha3 = 0.2, cost candidate.
  lcpo_paper:
    algo: lcpo
    hyperparams: {decrease_rows: all, alpha3_schedule: constant, alpha3: 0.2, lyapunov_candidate: cost}
  # Issue #27: LCPO-T and its control (docs/lcpo.md, "The constraint forms") at the paper's batch, beside CPO.
  lcpo_t:
    base: screen_lcpo_t/lcpo_t
  lcpo_t_control:
    base: screen_lcpo_t/lcpo_t_control
