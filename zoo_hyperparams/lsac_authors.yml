# LSAC as the authors' code ran it (RLControlTheoreticGuarantee/Guarantee_Learning_Control, variant.py and
# LSAC/LSAC_V1.py), for `-conf`, together with their CartPole variant of the task:
#
#   python -m rl_zoo3.train --algo lsac --env CartPoleSafe-v0 -conf zoo_hyperparams/lsac_authors.yml
#
# (env_kwargs below; `--env-kwargs` on the command line overrides them.) Where the paper's text and their code differ,
# this file follows the code:
# - their CartPole: cost max(|x| - 4, 0)^2 / 5 (the edge set is the violation region), force noise N(0, 1),
#   reset noise 0.2, the track ends at x = -1 on the left;
# - 50 gradient steps every 100 environment steps, 1000 steps of warm-up with the initial policy, 6e5 steps;
# - every learning rate decays linearly to 0 over the run (actor, critic, Lyapunov, multiplier, entropy coefficient);
#   the multiplier and the entropy coefficient learn at the actor's rate 1e-4, the Lyapunov critic at the critic's;
# - the next actions of the Q and Lyapunov targets come from a Polyak copy of the actor;
# - a linear Lyapunov head (no non-negative output);
# - the decrease condition over the transitions that reach the edge set, without edge flags
#   (decrease_rows: to_edge; docs/lsac.md, "Feasibility": at alpha3 = 1 it cannot hold, so lambda rises to 80).
# Not reproduced: their clip of exp(log lambda) (this package clamps the parameter itself, no wind-up).

CartPoleSafe-v0:
  n_timesteps: !!float 6e5
  policy: MlpPolicy
  env_kwargs:
    cost_start: 1.0
    force_noise_std: 1.0
    reset_noise: 0.2
    x_min: -1.0
  learning_rate: lin_3e-4
  actor_learning_rate: lin_1e-4
  lyapunov_learning_rate: lin_3e-4
  lambda_learning_rate: lin_1e-4
  ent_coef_learning_rate: lin_1e-4
  batch_size: 256
  edge_batch_size: 256
  buffer_size: 1000000
  tau: 0.005
  gamma: 0.99
  learning_starts: 1000
  warmup: policy
  train_freq: 100
  gradient_steps: 50
  target_entropy: -1
  lyapunov_candidate: value
  lyapunov_output: linear
  decrease_rows: to_edge
  target_actor: true
  alpha3: 1.0
  lambda_init: 0.8
  lambda_max: 80.0
  env_wrapper: sb3_lyapunov.rl_zoo.wrappers.monitor_episode_cost
  monitor_kwargs: dict(info_keywords=("ep_cost", "ep_violations"))
