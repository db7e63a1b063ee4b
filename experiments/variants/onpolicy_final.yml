# The final LCPO vs CPO comparison (claim (b)): python -m experiments.run onpolicy-<task>-final.
# Each variant spells out its form, so that the runs keep it whatever LCPO's defaults become.
variants:
  # LCPO's default, LCPO-T (docs/lcpo.md, "The constraint forms"): the UUB condition summed over each episode.
  lcpo: {base: screen_lcpo_t/lcpo_t}
  # Its control: the same without the Lyapunov boundary terms (CPO on the edge cost with absorbing terminations).
  lcpo_control: {base: screen_lcpo_t/lcpo_t_control}
  cpo: {algo: cpo}
  # LCPO-T with its end term charged in the advantage too (end_term_credit): the fix Point-Circle's mechanism suggests.
  lcpo_end_credit: {base: screen_lcpo_t/lcpo_t_end_credit}
  # Kept for reference, on the paper seeds only (experiments/jobs.py, on_policy_final):
  # the paper's exact LCPO (Algorithm 2, Table 2): every row of D_Delta, constant alpha3 = 0.2, cost candidate;
  lcpo_paper:
    algo: lcpo
    hyperparams: {constraint_form: paper, decrease_rows: all, alpha3_schedule: constant, alpha3: 0.2, lyapunov_candidate: cost}
  # the paper's form on the rows inside Delta with the authors' alpha3 ramp (LCPO's recommendation before LCPO-T).
  lcpo_in_edge:
    algo: lcpo
    hyperparams: {constraint_form: paper, decrease_rows: in_edge, alpha3_schedule: ramp}
