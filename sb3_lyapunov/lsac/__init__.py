"""LSAC: Lyapunov-based Safe Actor-Critic."""

from sb3_lyapunov.lsac.lsac import LSAC
from sb3_lyapunov.lsac.policies import LSACPolicy, LyapunovCritic, MlpPolicy

__all__ = ["LSAC", "LSACPolicy", "LyapunovCritic", "MlpPolicy"]
