"""LCPO: Lyapunov-based Constrained Policy Optimization."""

from sb3_lyapunov.lcpo.lcpo import LCPO, SafeTrustRegionAlgorithm
from sb3_lyapunov.lcpo.policies import LCPOPolicy, MlpPolicy, SafeActorCriticPolicy

__all__ = ["LCPO", "LCPOPolicy", "MlpPolicy", "SafeActorCriticPolicy", "SafeTrustRegionAlgorithm"]
