"""LCPO: Lyapunov-based Constrained Policy Optimization."""

from sb3_lyapunov.lcpo.lcpo import LCPO
from sb3_lyapunov.lcpo.policies import LCPOPolicy, MlpPolicy

__all__ = ["LCPO", "LCPOPolicy", "MlpPolicy"]
