"""LCPO's policy: :class:`~sb3_lyapunov.common.policies.SafeActorCriticPolicy` with the paper's Lyapunov network."""

from __future__ import annotations

from typing import Any

from sb3_lyapunov.common.policies import (
    SAFETY_CRITIC_OUTPUTS,
    SafeActorCriticPolicy,
    SafetyCritic,
    SplitActivationMlpExtractor,
)

__all__ = [
    "SAFETY_CRITIC_OUTPUTS",
    "LCPOPolicy",
    "MlpPolicy",
    "SafeActorCriticPolicy",
    "SafetyCritic",
    "SplitActivationMlpExtractor",
]


class LCPOPolicy(SafeActorCriticPolicy):
    """
    LCPO's networks (paper, "Algorithm hyperparameters"): Gaussian policy (64, 32) tanh, value (256, 128) ReLU,
    Lyapunov function ``L(s)`` (256, 256) ReLU with a non-negative output.

    The output transform defaults to a softplus, not the paper's ReLU, by measurement: after fitting ``L`` to the
    cost candidate on a 2048-step rollout of the initial policy (10 epochs, lr 1e-4, 3 seeds), a ReLU output was
    exactly 0 (dead, zero gradient) on 100 % of the positive-cost states of CartPoleSafe-v0 and 33 % of
    PointCircle-v0, which makes the decrease condition impossible to act on (``g_L = 0``); the softplus was dead on
    none and fitted the positive costs best (MSE 0.0023 vs 0.0031 ReLU on CartPoleSafe, 0.62 vs 1.76 on
    PointCircle); the sum of squares (LAC) started far off (MSE 10.5 and 83). ``safety_output="relu"`` gives the
    paper's choice.

    See :class:`SafeActorCriticPolicy` for the parameters; ``safety_*`` configure ``L``.
    """

    def __init__(self, *args: Any, **kwargs: Any) -> None:
        kwargs.setdefault("safety_net_arch", [256, 256])
        kwargs.setdefault("safety_output", "softplus")
        if kwargs["safety_output"] == "linear":
            raise ValueError("the Lyapunov function must be non-negative: safety_output 'linear' is not allowed for LCPO")
        super().__init__(*args, **kwargs)


MlpPolicy = LCPOPolicy
