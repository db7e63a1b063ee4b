"""RL Zoo hyperparameter files of sb3-lyapunov, installed as ``sb3_lyapunov.zoo_hyperparams`` (see setup.py)."""
