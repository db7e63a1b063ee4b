"""LCPO's policy: :class:`~sb3_lyapunov.common.policies.SafeActorCriticPolicy` with the paper's Lyapunov network."""

from __future__ import annotations

from typing import Any

from sb3_lyapunov.common.policies import SafeActorCriticPolicy


class LCPOPolicy(SafeActorCriticPolicy):
    """
    LCPO's networks (paper, "Algorithm hyperparameters"): Gaussian policy (64, 32) tanh, value (256, 128) ReLU,
    Lyapunov function ``L(s)`` (256, 256) ReLU with a non-negative output.

    The output transform defaults to a softplus, not the paper's ReLU: a ReLU output fitted to the cost candidate is
    often exactly 0 (dead, zero gradient) on the costly states, which makes the decrease condition impossible to act on
    (``g_L = 0``); see docs/investigations/lcpo-lyapunov-output.md. ``safety_output="relu"`` gives the paper's choice.

    See :class:`SafeActorCriticPolicy` for the parameters; ``safety_*`` configure ``L``.
    """

    def __init__(self, *args: Any, **kwargs: Any) -> None:
        kwargs.setdefault("safety_net_arch", [256, 256])
        kwargs.setdefault("safety_output", "softplus")
        if kwargs["safety_output"] == "linear":
            raise ValueError("the Lyapunov function must be non-negative: safety_output 'linear' is not allowed for LCPO")
        super().__init__(*args, **kwargs)


MlpPolicy = LCPOPolicy
