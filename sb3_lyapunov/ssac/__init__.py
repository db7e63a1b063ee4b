"""SSAC: safe SAC by Lagrangian relaxation of a cost-critic constraint (the paper's off-policy baseline)."""

from sb3_lyapunov.ssac.policies import MlpPolicy, SSACPolicy
from sb3_lyapunov.ssac.ssac import SSAC

__all__ = ["SSAC", "MlpPolicy", "SSACPolicy"]
