# A short screen of LCPO's constraint formulations against CPO (docs/lcpo.md): python -m experiments.lcpo_screen.
# `hyperparams` are constructor keywords over the algorithm's defaults (not over the zoo files).
algo: lcpo
variants:
  # Algorithm 2 with Table 2: every row of D_Delta, alpha3 = 0.2, cost candidate.
  paper: {base: onpolicy_final/lcpo_paper}
  ramp:
    hyperparams: {constraint_form: paper, alpha3_schedule: ramp}
  in_edge:
    hyperparams: {constraint_form: paper, decrease_rows: in_edge}
  in_edge_ramp:
    hyperparams: {constraint_form: paper, decrease_rows: in_edge, alpha3_schedule: ramp}
  CPO: {algo: cpo}
