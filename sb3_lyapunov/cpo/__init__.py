"""CPO: Constrained Policy Optimization (Achiam et al., 2017), the paper's on-policy baseline."""

from sb3_lyapunov.cpo.cpo import CPO
from sb3_lyapunov.cpo.policies import CPOPolicy, MlpPolicy

__all__ = ["CPO", "CPOPolicy", "MlpPolicy"]
