"""Safety evaluation toolkit for any SB3 model: cost-aware evaluation, recovery rates, the UUB certificate."""

from sb3_lyapunov.evaluation.callbacks import SafetyEvalCallback, StopTrainingOnSafeReward, UUBCertificateCallback
from sb3_lyapunov.evaluation.certificate import Interval, UUBCertificate, certify_uub
from sb3_lyapunov.evaluation.monitor import CostMonitor, EpisodeCostInfo
from sb3_lyapunov.evaluation.recovery import RecoveryResult, evaluate_recovery, load_recovery_csv
from sb3_lyapunov.evaluation.safety import SafetyEvalResult, evaluate_safety

__all__ = [
    "CostMonitor",
    "EpisodeCostInfo",
    "Interval",
    "RecoveryResult",
    "SafetyEvalCallback",
    "SafetyEvalResult",
    "StopTrainingOnSafeReward",
    "UUBCertificate",
    "UUBCertificateCallback",
    "certify_uub",
    "evaluate_recovery",
    "evaluate_safety",
    "load_recovery_csv",
]
