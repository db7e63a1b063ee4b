"""LCPO: Lyapunov-based Constrained Policy Optimization."""

from sb3_lyapunov.common.safe_trust_region import SafeTrustRegionAlgorithm
from sb3_lyapunov.lcpo.lcpo import LCPO
from sb3_lyapunov.lcpo.policies import LCPOPolicy, MlpPolicy, SafeActorCriticPolicy

__all__ = ["LCPO", "LCPOPolicy", "MlpPolicy", "SafeActorCriticPolicy", "SafeTrustRegionAlgorithm"]
