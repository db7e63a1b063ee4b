# The final equal-budget comparison (claim (a)): LSAC with the head the 5-seed decision keeps (softplus), the tuned
# SSAC and SB3's SAC: python -m experiments.run offpolicy-cartpole-final | offpolicy-pointcircle-final.
# On Point-Circle all three train from the authors' starts (the screen's lsac_output=softplus_authors_starts).
variants:
  lsac: {base: screen_lsac/lsac_output=softplus}
  ssac: {base: screen_ssac/ssac_cg=0.99_d=0.1}
  sac: {algo: sac}
