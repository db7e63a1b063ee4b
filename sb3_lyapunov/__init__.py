"""sb3-lyapunov: Lyapunov-certified safe reinforcement learning on Stable-Baselines3."""

from pathlib import Path

from sb3_lyapunov.cpo import CPO
from sb3_lyapunov.envs import register_envs
from sb3_lyapunov.evaluation import SafetyEvalCallback, UUBCertificateCallback, certify_uub, evaluate_recovery, evaluate_safety
from sb3_lyapunov.lcpo import LCPO
from sb3_lyapunov.lsac import LSAC
from sb3_lyapunov.ssac import SSAC

__version__ = (Path(__file__).parent / "version.txt").read_text(encoding="utf-8").strip()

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
