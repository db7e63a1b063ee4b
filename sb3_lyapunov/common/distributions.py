"""SB3's Gaussian action distributions with a per-instance switch for torch's argument checks.

``torch.distributions`` check their arguments (``loc``, ``scale``, the sample of ``log_prob``) unless told not to;
each check reads a tensor on the host, a synchronisation on a GPU. The fast update path of LSAC/SSAC turns the
checks off for its own actor only (``validate_args = False`` during the gradient steps, see
:meth:`~sb3_lyapunov.common.safe_sac.SafeSAC._update_loop`), instead of the process-global
``torch.distributions.Distribution.set_default_validate_args``, which other threads would see.
"""

from __future__ import annotations

import torch as th
from stable_baselines3.common.distributions import (
    Distribution,
    SquashedDiagGaussianDistribution,
    StateDependentNoiseDistribution,
)
from torch.distributions import Normal


class SquashedDiagGaussianSwitch(SquashedDiagGaussianDistribution):
    """SB3's tanh-squashed diagonal Gaussian whose ``Normal`` is built with ``validate_args=self.validate_args``."""

    #: ``None``: torch's default (checks on unless disabled globally); ``False``: no checks.
    validate_args: bool | None = None

    def proba_distribution(self, mean_actions: th.Tensor, log_std: th.Tensor) -> SquashedDiagGaussianSwitch:
        """
        :param mean_actions: Means of the Gaussian before the squashing.
        :param log_std: Log standard deviations.
        :return: self
        """
        action_std = th.ones_like(mean_actions) * log_std.exp()
        self.distribution = Normal(mean_actions, action_std, validate_args=self.validate_args)
        return self


class StateDependentNoiseSwitch(StateDependentNoiseDistribution):
    """SB3's gSDE distribution whose ``Normal`` is built with ``validate_args=self.validate_args``."""

    #: ``None``: torch's default (checks on unless disabled globally); ``False``: no checks.
    validate_args: bool | None = None

    def proba_distribution(
        self, mean_actions: th.Tensor, log_std: th.Tensor, latent_sde: th.Tensor
    ) -> StateDependentNoiseSwitch:
        """
        :param mean_actions: Means of the Gaussian.
        :param log_std: Log standard deviations of the exploration weights.
        :param latent_sde: Features of the state-dependent noise.
        :return: self
        """
        self._latent_sde = latent_sde if self.learn_features else latent_sde.detach()
        variance = th.mm(self._latent_sde**2, self.get_std(log_std) ** 2)
        self.distribution = Normal(mean_actions, th.sqrt(variance + self.epsilon), validate_args=self.validate_args)
        return self


_SWITCHES: dict[type[Distribution], type[Distribution]] = {
    SquashedDiagGaussianDistribution: SquashedDiagGaussianSwitch,
    StateDependentNoiseDistribution: StateDependentNoiseSwitch,
}


def with_arg_check_switch(distribution: Distribution) -> Distribution:
    """
    The same distribution (same attributes) as an instance with the ``validate_args`` switch.

    :param distribution: An actor's action distribution.
    :return: A :class:`SquashedDiagGaussianSwitch` / :class:`StateDependentNoiseSwitch` for SB3's two Gaussian
        distributions of SAC's actor; any other distribution unchanged (its checks then stay on).
    """
    switch = _SWITCHES.get(type(distribution))
    if switch is None:
        return distribution
    switched = switch.__new__(switch)
    switched.__dict__.update(vars(distribution))
    return switched
