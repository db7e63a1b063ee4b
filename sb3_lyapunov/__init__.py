"""sb3-lyapunov: Lyapunov-certified safe reinforcement learning on Stable-Baselines3."""

import os

from sb3_lyapunov.cpo import CPO
from sb3_lyapunov.envs import register_envs
from sb3_lyapunov.evaluation import SafetyEvalCallback, UUBCertificateCallback, certify_uub, evaluate_recovery, evaluate_safety
from sb3_lyapunov.lcpo import LCPO
from sb3_lyapunov.lsac import LSAC
from sb3_lyapunov.ssac import SSAC

# Read version from file
version_file = os.path.join(os.path.dirname(__file__), "version.txt")
with open(version_file) as file_handler:
    __version__ = file_handler.read().strip()

register_envs()

__all__ = [
    "CPO",
    "LCPO",
    "LSAC",
    "SSAC",
    "SafetyEvalCallback",
    "UUBCertificateCallback",
    "__version__",
    "certify_uub",
    "evaluate_recovery",
    "evaluate_safety",
    "register_envs",
]
