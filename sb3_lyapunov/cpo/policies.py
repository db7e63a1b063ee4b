"""Policies of CPO: LCPO's actor and value network with a cost value function as the safety critic."""

from __future__ import annotations

from typing import Any

from sb3_lyapunov.common.policies import SafeActorCriticPolicy


class CPOPolicy(SafeActorCriticPolicy):
    """
    CPO's networks: the same actor and value network as :class:`LCPOPolicy`, with a cost value function
    ``V_c(s)`` (256, 128) ReLU and a linear output as the safety critic.

    See :class:`SafeActorCriticPolicy` for the parameters; ``safety_*`` configure ``V_c``.
    """

    def __init__(self, *args: Any, **kwargs: Any) -> None:
        kwargs.setdefault("safety_net_arch", [256, 128])
        kwargs.setdefault("safety_output", "linear")
        super().__init__(*args, **kwargs)


MlpPolicy = CPOPolicy
