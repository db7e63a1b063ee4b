# Issue #27's screen of LCPO-T (docs/lcpo.md, "The constraint forms") against its control and CPO, at a reduced batch:
# python -m experiments.run screen-lcpo-t-cartpole | screen-lcpo-t-pointcircle (experiments/jobs.py, screen_lcpo_t,
# adds n_steps: 4000 on CartPole-Safe, 5000 on Point-Circle). `hyperparams` go over the zoo files (Table 2).
algo: lcpo
variants:
  # LCPO-T: the UUB condition summed over each episode, edge budget 1, absorbing termination 0.99, credit 0.99 / 0.95.
  lcpo_t:
    hyperparams: {constraint_form: telescoped, edge_budget: 1.0, absorbing_gamma: 0.99, edge_gamma: 0.99, edge_gae_lambda: 0.95}
  # The control: the same without the Lyapunov boundary terms (CPO on the edge cost, limit edge_budget per episode).
  lcpo_t_control:
    base: screen_lcpo_t/lcpo_t
    hyperparams: {constraint_form: edge_cost}
  # LCPO-T asking a positive excess to halve at each update.
  lcpo_t_kappa=0.5:
    base: screen_lcpo_t/lcpo_t
    hyperparams: {excess_contraction: 0.5}
  # The zoo's CPO (Table 2's d = 10).
  cpo: {algo: cpo}
  # The sweep of the tolerance once LCPO-T passed (issue #27): edge_budget 0.3 and 3 beside lcpo_t's 1.
  lcpo_t_budget=0.3:
    base: screen_lcpo_t/lcpo_t
    hyperparams: {edge_budget: 0.3}
  lcpo_t_budget=3:
    base: screen_lcpo_t/lcpo_t
    hyperparams: {edge_budget: 3.0}
  # LCPO-T with its end term charged in the edge cost's GAE too (end_term_credit), the fix Point-Circle's mechanism suggests.
  lcpo_t_end_credit:
    base: screen_lcpo_t/lcpo_t
    hyperparams: {end_term_credit: true}
