"""LCPO: Lyapunov-based Constrained Policy Optimization (the paper's on-policy algorithm, Algorithm 2).

The trust-region core shared with CPO is :class:`~sb3_lyapunov.common.safe_trust_region.SafeTrustRegionAlgorithm`;
LCPO says what its constraint is (the UUB decrease condition on the rollout's edge set) and what its Lyapunov
network learns.
"""

from __future__ import annotations

from typing import Any, ClassVar, TypeVar

import numpy as np
import torch as th
from stable_baselines3.common.policies import BasePolicy
from stable_baselines3.common.type_aliases import GymEnv, MaybeCallback, Schedule

from sb3_lyapunov.common.policies import SafeActorCriticPolicy
from sb3_lyapunov.common.rollout_buffers import CostRolloutBuffer, CostRolloutBufferSamples
from sb3_lyapunov.common.safe_trust_region import Constraint, SafeTrustRegionAlgorithm
from sb3_lyapunov.common.validation import (
    check_choice,
    check_interval,
    check_non_negative,
    check_positive,
    check_unit_interval,
)
from sb3_lyapunov.lcpo.policies import LCPOPolicy

SelfLCPO = TypeVar("SelfLCPO", bound="LCPO")

#: The rows of D_Delta the decrease condition is taken over: ``"all"`` (Algorithm 2) or ``"in_edge"`` (rows with e = 1).
DECREASE_ROWS = ("all", "in_edge")
#: ``"constant"``: alpha3 throughout; ``"ramp"``: the authors' schedule (see :meth:`LCPO._ramp_alpha3`).
ALPHA3_SCHEDULES = ("constant", "ramp")
#: The authors' alpha3 ramp: start, factor while the last episode had a cost, factor otherwise.
ALPHA3_RAMP_START, ALPHA3_RAMP_UP_COSTLY, ALPHA3_RAMP_UP_SAFE = 1e-9, 1.5, 1.01
#: The constraint: ``"paper"`` (the decrease condition on D_Delta), ``"telescoped"`` (LCPO-T: its episode sum with
#: trajectory credit, an absorbing termination and a tolerance) or ``"edge_cost"`` (LCPO-T's control: no boundary terms).
CONSTRAINT_FORMS = ("paper", "telescoped", "edge_cost")


class LCPO(SafeTrustRegionAlgorithm):
    """
    Lyapunov-based Constrained Policy Optimization (LCPO), the on-policy algorithm of the paper.

    The constraint is the data-based UUB decrease condition on the edge buffer D_Delta of the rollout::

        J_L(theta) = mean_{D_Delta}[ rho_theta * L(s') * e' - (L(s) - alpha3 * c) * e ] <= 0

    with ``rho_theta = pi_theta(a|s) / pi_k(a|s)``, ``e = [s in Delta]``, ``e' = [s' in Delta]``, ``c`` the step's cost
    and ``L`` the Lyapunov network, fitted to its candidate before the constraint is computed. An empty D_Delta makes
    the constraint trivially satisfied: the update is then a plain TRPO step (dual case 4). That is
    ``constraint_form="paper"``. The default, ``"telescoped"`` (LCPO-T), and its control ``"edge_cost"`` take the
    condition's episode sum in cost units instead, on every row of the rollout, as CPO takes its episode cost.
    The constraints, the forms, why ``decrease_rows="all"`` is infeasible for episodes that enter Delta from outside,
    and the defaults (Table 2 of the paper): docs/lcpo.md and docs/investigations/lcpo_feasibility.md.

    :param policy: The policy (``"MlpPolicy"``: :class:`~sb3_lyapunov.lcpo.policies.LCPOPolicy`).
    :param env: The environment (must report ``info["cost"]``).
    :param learning_rate: Learning rate of the value network.
    :param lyapunov_learning_rate: Learning rate of the Lyapunov network.
    :param n_steps: Steps per environment and iteration.
    :param batch_size: Minibatch size of the critic updates.
    :param gamma: Discount of the reward.
    :param gae_lambda: GAE lambda of the reward.
    :param alpha3: ``alpha3 > 0`` of the decrease condition (the cap of the ``"ramp"`` schedule).
    :param decrease_rows: With ``constraint_form="paper"``: ``"all"`` (the paper: every row of D_Delta) or
        ``"in_edge"`` (the rows with ``e = 1``).
    :param alpha3_schedule: With ``constraint_form="paper"``: ``"constant"`` (the paper) or ``"ramp"`` (the authors'
        code: alpha3 from 1e-9, times 1.5 after an iteration whose last episode had a cost, times 1.01 otherwise,
        capped at ``alpha3``).
    :param lyapunov_candidate: With ``constraint_form="paper"``, ``L``'s target: ``"cost"`` (``c``) or ``"value"``
        (the TD(``safety_gae_lambda``) cost return discounted by ``safety_gamma``, bootstrapped with ``L``, as the
        authors' code).
    :param safety_gamma: Discount of the ``"value"`` candidate's cost return, in ``[0, 1)``.
    :param eta: Edge-set threshold ``eta >= 0``.
    :param target_kl: Trust-region size ``delta``.
    :param cg_max_steps: Maximum conjugate-gradient iterations per solve.
    :param cg_damping: Damping of the Fisher-vector product.
    :param line_search_shrinking_factor: Step fraction between two line-search candidates.
    :param line_search_max_iter: Maximum number of line-search candidates.
    :param n_critic_updates: Epochs of critic updates per iteration.
    :param normalize_advantage: Whether to normalise the reward advantages.
    :param stats_window_size: Episodes averaged in the rollout logs.
    :param tensorboard_log: Tensorboard log folder.
    :param policy_kwargs: Keyword arguments of the policy.
    :param verbose: Verbosity (2 prints the dual case of each update).
    :param seed: Random seed.
    :param device: PyTorch device.
    :param _init_setup_model: Whether to build the networks at construction.
    :param constraint_form: ``"telescoped"`` (LCPO-T, the default), ``"edge_cost"`` (LCPO-T without the boundary
        terms) or ``"paper"`` (Algorithm 2 as written: the decrease condition on D_Delta, with ``decrease_rows``,
        ``alpha3_schedule`` and ``lyapunov_candidate``).
    :param edge_budget: Tolerance ``d_Delta >= 0`` on the episode's UUB excess (``"telescoped"``, ``"edge_cost"``).
    :param absorbing_gamma: ``gamma_a`` in ``[0, 1)`` of the absorbing cost ``kappa_abs = gamma_a / (1 - gamma_a)`` of a
        termination inside Delta (0 switches it off).
    :param edge_gamma: Discount of the edge cost's GAE (the Lyapunov network's targets in those forms).
    :param edge_gae_lambda: GAE lambda of the edge cost.
    :param excess_contraction: ``kappa`` in ``(0, 1]`` or ``None`` (off): with a positive excess ``E = mean[u] - d/T``
        the constraint asks the new excess to be ``<= (1 - kappa) E`` (``h = kappa E``); with ``E <= 0``, ``<= 0``.
    :param safety_gae_lambda: TD lambda of the ``"value"`` candidate's cost return (Table 2's "safety discount" 0.5 as
        the authors' ``safety_gae_lamda``; ``safety_gamma=0.5, safety_gae_lambda=1`` reads it as a discount instead).
    :param end_term_credit: ``"telescoped"`` only: also charge each episode's end term ``(1/alpha3) c_T e'_T`` in the
        edge cost's GAE, at the episode's last step (not at a rollout's cut), so that the constraint's gradient ``b``
        includes the end term that ``h`` holds.
    """

    policy_aliases: ClassVar[dict[str, type[BasePolicy]]] = {"MlpPolicy": LCPOPolicy}
    _safety_loss_key: ClassVar[str] = "train/lyapunov_loss"
    _safety_critic_learning_rate_name: ClassVar[str] = "lyapunov_learning_rate"

    def __init__(
        self,
        policy: str | type[SafeActorCriticPolicy],
        env: GymEnv | str,
        learning_rate: float | Schedule = 1e-4,
        lyapunov_learning_rate: float | Schedule = 1e-4,
        n_steps: int = 10_000,
        batch_size: int = 250,
        gamma: float = 0.99,
        gae_lambda: float = 0.95,
        alpha3: float = 0.2,
        decrease_rows: str = "all",
        alpha3_schedule: str = "constant",
        lyapunov_candidate: str = "cost",
        safety_gamma: float = 0.99,
        eta: float = 0.0,
        target_kl: float = 0.01,
        cg_max_steps: int = 15,
        cg_damping: float = 0.1,
        line_search_shrinking_factor: float = 0.8,
        line_search_max_iter: int = 10,
        n_critic_updates: int = 10,
        normalize_advantage: bool = True,
        stats_window_size: int = 100,
        tensorboard_log: str | None = None,
        policy_kwargs: dict[str, Any] | None = None,
        verbose: int = 0,
        seed: int | None = None,
        device: th.device | str = "auto",
        _init_setup_model: bool = True,
        constraint_form: str = "telescoped",
        edge_budget: float = 1.0,
        absorbing_gamma: float = 0.99,
        edge_gamma: float = 0.99,
        edge_gae_lambda: float = 0.95,
        excess_contraction: float | None = None,
        safety_gae_lambda: float = 0.5,
        end_term_credit: bool = False,
    ) -> None:
        name = type(self).__name__
        self.constraint_form = check_choice(name, "constraint_form", constraint_form, CONSTRAINT_FORMS)
        self.edge_budget = check_non_negative(name, "edge_budget", edge_budget)
        self.absorbing_gamma = check_unit_interval(name, "absorbing_gamma", absorbing_gamma, open_high=True)
        self.edge_gamma = check_unit_interval(name, "edge_gamma", edge_gamma)
        self.edge_gae_lambda = check_unit_interval(name, "edge_gae_lambda", edge_gae_lambda)
        self.end_term_credit = bool(end_term_credit)
        self.excess_contraction = (
            None
            if excess_contraction is None
            else check_interval(name, "excess_contraction", excess_contraction, 0.0, 1.0, open_low=True)
        )
        self.alpha3 = check_positive(name, "alpha3", alpha3)
        self.lyapunov_candidate = check_choice(name, "lyapunov_candidate", lyapunov_candidate, ("cost", "value"))
        self.safety_gamma = check_unit_interval(name, "safety_gamma", safety_gamma, open_high=True)
        self.safety_gae_lambda = check_unit_interval(name, "safety_gae_lambda", safety_gae_lambda)
        self.decrease_rows = check_choice(name, "decrease_rows", decrease_rows, DECREASE_ROWS)
        self.alpha3_schedule = check_choice(name, "alpha3_schedule", alpha3_schedule, ALPHA3_SCHEDULES)
        self._check_form_options()
        #: The alpha3 of the next update (below ``alpha3`` while the ``"ramp"`` schedule climbs).
        self.alpha3_current = ALPHA3_RAMP_START if alpha3_schedule == "ramp" else self.alpha3
        super().__init__(
            policy,
            env,
            learning_rate=learning_rate,
            safety_critic_learning_rate=lyapunov_learning_rate,
            n_steps=n_steps,
            batch_size=batch_size,
            gamma=gamma,
            gae_lambda=gae_lambda,
            # The buffer's cost returns are the Lyapunov network's targets: with the "paper" form, the "value"
            # candidate's TD(safety_gae_lambda) cost return; otherwise the GAE returns of the edge cost.
            cost_gamma=self.safety_gamma if self.constraint_form == "paper" else self.edge_gamma,
            cost_gae_lambda=self.safety_gae_lambda if self.constraint_form == "paper" else self.edge_gae_lambda,
            target_kl=target_kl,
            cg_max_steps=cg_max_steps,
            cg_damping=cg_damping,
            line_search_shrinking_factor=line_search_shrinking_factor,
            line_search_max_iter=line_search_max_iter,
            n_critic_updates=n_critic_updates,
            normalize_advantage=normalize_advantage,
            eta=eta,
            stats_window_size=stats_window_size,
            tensorboard_log=tensorboard_log,
            policy_kwargs=policy_kwargs,
            verbose=verbose,
            seed=seed,
            device=device,
            _init_setup_model=_init_setup_model,
        )

    def _check_form_options(self) -> None:
        """
        Refuse an option of one constraint form given with another (a non-default value).

        :raises ValueError: Naming the option and the form it belongs to.
        """
        name = type(self).__name__
        paper = {"decrease_rows": "all", "alpha3_schedule": "constant", "lyapunov_candidate": "cost"}
        telescoped = {
            "edge_budget": 1.0,
            "absorbing_gamma": 0.99,
            "edge_gamma": 0.99,
            "edge_gae_lambda": 0.95,
            "excess_contraction": None,
            "end_term_credit": False,
        }
        if self.end_term_credit and self.constraint_form != "telescoped":
            raise ValueError(
                f"{name}: end_term_credit=True applies to constraint_form='telescoped'; constraint_form="
                f"{self.constraint_form!r} has no end term"
            )
        if self.constraint_form == "paper":
            for option, default in telescoped.items():
                if getattr(self, option) != default:
                    raise ValueError(
                        f"{name}: {option}={getattr(self, option)!r} applies to constraint_form='telescoped' or 'edge_cost', "
                        "not to constraint_form='paper' (the paper's decrease condition has no tolerance, absorbing "
                        "cost or edge credit)"
                    )
            return
        for option, choice in paper.items():
            if getattr(self, option) != choice:
                raise ValueError(
                    f"{name}: {option}={getattr(self, option)!r} belongs to constraint_form='paper'; constraint_form="
                    f"{self.constraint_form!r} takes every row of the rollout, L(s) = c(s) for its boundary terms and "
                    f"the Lyapunov network as the edge cost's value: leave {option} at {choice!r}"
                )

    @property
    def absorbing_coefficient(self) -> float:
        """``kappa_abs = absorbing_gamma / (1 - absorbing_gamma)``: the charge per unit ``c_t`` of a termination in Delta."""
        return self.absorbing_gamma / (1.0 - self.absorbing_gamma)

    @property
    def lyapunov_learning_rate(self) -> float | Schedule:
        """Learning rate (or schedule) of the Lyapunov network."""
        return self.safety_critic_learning_rate

    def _safety_critic_targets(self, samples: CostRolloutBufferSamples) -> th.Tensor:
        if self.constraint_form != "paper":
            return samples.cost_returns  # the value of the edge cost plus the absorbing cost
        return samples.costs if self.lyapunov_candidate == "cost" else samples.cost_returns

    def _needs_cost_values(self) -> bool:
        # the edge cost's GAE, and the "value" candidate's TD(lambda < 1) return, are taken against L at every step
        if self.constraint_form != "paper":
            return True
        return self.lyapunov_candidate == "value" and self.safety_gae_lambda < 1.0

    def _cost_signal(self, rollout_buffer: CostRolloutBuffer, dones: np.ndarray) -> np.ndarray | None:
        if self.constraint_form == "paper":
            return None
        # with end_term_credit, the end term (1/alpha3) c(s_T) e'_T of u, charged where the episode truly ends
        ends = episode_ends(rollout_buffer.episode_starts, dones) if self.end_term_credit else None
        return edge_cost_signal(
            rollout_buffer.costs, rollout_buffer.in_edge, rollout_buffer.next_in_edge, rollout_buffer.terminations,
            self.absorbing_coefficient, ends, 1.0 / self.alpha3_current,
        )  # fmt: skip

    def uub_signal(self, samples: CostRolloutBufferSamples) -> th.Tensor:
        """
        The UUB signal ``u_t`` of every row (``"telescoped"``; ``"edge_cost"``: without the boundary terms), in cost units.

        :param samples: Rows of the rollout.
        :return: ``u_t``, shape ``(n,)``.
        """
        absorbing = self.absorbing_coefficient * samples.costs * samples.next_in_edge * samples.terminations
        signal = samples.costs * samples.in_edge + absorbing
        if self.constraint_form == "telescoped":
            # L(s) = c(s): c(s_{t+1}) = c_t; c(s_t) is the previous step's cost, or reset's on an episode's first row
            boundary = samples.costs * samples.next_in_edge * samples.segment_ends
            boundary = boundary - samples.state_costs * samples.in_edge * samples.segment_starts
            signal = signal + boundary / self.alpha3_current
        return signal

    def _telescoped_constraint(self, samples: CostRolloutBufferSamples) -> Constraint:
        """The constraint of ``"telescoped"`` and ``"edge_cost"``: CPO's form on the UUB signal, per step."""
        _, episode_length = self.episode_cost_estimate()
        u = self.uub_signal(samples)
        u_mean = float(u.mean().item())
        excess = u_mean - self.edge_budget / episode_length
        # with excess_contraction kappa, a positive excess must fall to <= (1 - kappa) * excess
        h = self.excess_contraction * excess if self.excess_contraction is not None and excess > 0 else excess
        n_edge = int((samples.edge_mask > 0.5).sum().item())
        info = {
            "uub_excess": u_mean * episode_length,
            "episode_length_estimate": episode_length,
            "edge_set_size": float(n_edge),
            "edge_set_fraction": n_edge / max(len(u), 1),
            "alpha3": self.alpha3_current,
        }
        advantages = samples.cost_advantages

        def value_fn(ratio: th.Tensor) -> th.Tensor:
            return h + ((ratio - 1.0) * advantages).mean()

        return Constraint(value_fn, info)

    def _constraint(self, samples: CostRolloutBufferSamples) -> Constraint:
        if self.constraint_form != "paper":
            return self._telescoped_constraint(samples)
        edge = samples.edge_mask > 0.5
        in_set = edge & (samples.in_edge > 0.5) if self.decrease_rows == "in_edge" else edge  # the decrease rows
        n_edge = int(edge.sum().item())
        n_rows = int(in_set.sum().item())
        info = {
            "edge_set_size": float(n_edge),
            "edge_set_fraction": n_edge / max(len(in_set), 1),
            "decrease_rows": float(n_rows),
            "alpha3": self.alpha3_current,
        }
        if n_rows == 0:
            # Empty D_Delta (or no row in Delta): the decrease condition holds trivially (h = 0, g_L = 0).
            return Constraint(lambda ratio: th.zeros((), device=ratio.device), info, zero_gradient=True)
        with th.no_grad():
            lyapunov_next = self.policy.predict_safety_critic(samples.next_observations[in_set])
            lyapunov_now = self.policy.predict_safety_critic(samples.observations[in_set])
        weights = th.full((n_rows,), 1.0 / n_rows, device=in_set.device)  # the mean over the decrease rows
        # Per row: rho * L(s') e' - (L(s) - alpha3 c) e, split into the part rho multiplies and the constant part
        moved = lyapunov_next * samples.next_in_edge[in_set]
        constant = (self.alpha3_current * samples.costs[in_set] - lyapunov_now) * samples.in_edge[in_set]
        weighted_moved = weights * moved
        offset = (weights * constant).sum()
        info["lyapunov_edge_mean"] = float(lyapunov_now.mean().item())

        def value_fn(ratio: th.Tensor) -> th.Tensor:
            return (ratio[in_set] * weighted_moved).sum() + offset

        return Constraint(value_fn, info)

    def _after_update(self) -> None:
        if self.alpha3_schedule == "ramp":
            self.alpha3_current = self._ramp_alpha3(self.alpha3_current, self._last_episode_had_cost())

    def _last_episode_had_cost(self) -> bool:
        """
        :return: Whether the last episode that ended in this rollout had a positive cost (when none ended: whether a
            running episode has had one so far).
        """
        if self._rollout_episode_costs:
            return self._rollout_episode_costs[-1] > 0
        assert self._episode_cost_acc is not None
        return bool((self._episode_cost_acc > 0).any())

    def _ramp_alpha3(self, alpha3: float, costly: bool) -> float:
        """
        One step of the authors' alpha3 schedule.

        :param alpha3: The alpha3 of the update just taken.
        :param costly: Whether the rollout's last episode had a cost.
        :return: ``min(alpha3 * 1.5, cap)`` if costly, else ``min(alpha3 * 1.01, cap)``.
        """
        return min(alpha3 * (ALPHA3_RAMP_UP_COSTLY if costly else ALPHA3_RAMP_UP_SAFE), self.alpha3)

    def _recovery_hint(self) -> str:
        if self.constraint_form != "paper":
            return (
                f"LCPO's constraint_form={self.constraint_form!r} (edge_budget={self.edge_budget:g}, absorbing_gamma="
                f"{self.absorbing_gamma:g}) is likely out of reach of one trust-region step: the episodes' UUB excess "
                "(train/uub_excess) is far above edge_budget. Use a larger edge_budget or excess_contraction < 1."
            )
        setting = (
            f"LCPO's decrease condition (decrease_rows={self.decrease_rows!r}, alpha3={self.alpha3_current:g}, "
            f"lyapunov_candidate={self.lyapunov_candidate!r})"
        )
        if self.decrease_rows == "all":
            return (
                f"{setting} is likely infeasible for this start distribution: over an episode's part of D_Delta its "
                "terms telescope to L(s_{N+1}) e'_N - L(s_0) e_0 + alpha3 * sum_t c_t e_t, >= 0 for every episode "
                "that starts outside Delta, so only recovery steps are taken and the return is ignored. Use "
                "alpha3_schedule='ramp' (with decrease_rows='in_edge', a decrease while in Delta); see "
                "docs/investigations/lcpo_feasibility.md."
            )
        return (
            f"{setting} is likely out of reach of one trust-region step: each edge run s_a ... s_b sums to "
            "L(s_{b+1}) e'_b - L(s_a) + alpha3 * sum_t c_t, > 0 while the policy stays in Delta longer than "
            "L(s_a) / (alpha3 c) steps or episodes end inside Delta, and one action barely changes L(s'). Use "
            "alpha3_schedule='ramp' or a smaller alpha3; see docs/investigations/lcpo_feasibility.md."
        )

    def lyapunov_value(self, observation: np.ndarray) -> np.ndarray:
        """
        The learned Lyapunov function ``L(s)`` on a batch of observations (for the UUB certificate).

        With ``constraint_form="telescoped"`` or ``"edge_cost"`` it is the network fitted as the value of the edge cost
        plus the absorbing cost (the certificate then estimates its alpha1 and alpha2, as for the value candidate).

        Observations are used as given: when training used ``VecNormalize``, pass normalised observations.

        :param observation: Shape ``(n, *obs_shape)``.
        :return: ``L(s) >= 0``, shape ``(n,)``.
        """
        observation = np.asarray(observation)
        obs_shape = tuple(self.observation_space.shape or ())
        if observation.ndim != len(obs_shape) + 1 or observation.shape[1:] != obs_shape:
            raise ValueError(
                f"lyapunov_value expects a batch of shape (n, {', '.join(map(str, obs_shape))}), got {observation.shape}"
            )
        if not np.isfinite(observation).all():
            raise ValueError("lyapunov_value got observations with NaN or infinite entries")
        self.policy.set_training_mode(False)
        return self._safety_critic_numpy(observation.astype(np.float32, copy=False))

    def learn(
        self: SelfLCPO,
        total_timesteps: int,
        callback: MaybeCallback = None,
        log_interval: int = 1,
        tb_log_name: str = "LCPO",
        reset_num_timesteps: bool = True,
        progress_bar: bool = False,
    ) -> SelfLCPO:
        return super().learn(
            total_timesteps=total_timesteps,
            callback=callback,
            log_interval=log_interval,
            tb_log_name=tb_log_name,
            reset_num_timesteps=reset_num_timesteps,
            progress_bar=progress_bar,
        )


def episode_ends(episode_starts: np.ndarray, last_dones: np.ndarray) -> np.ndarray:
    """
    The last step of each episode inside a rollout (terminated or truncated), without the rollout's cut.

    :param episode_starts: SB3's ``episode_starts``, shape ``(n_steps, n_envs)``.
    :param last_dones: Whether the rollout's last step ended its episode, shape ``(n_envs,)``.
    :return: 1 on those rows, 0 elsewhere, shape of ``episode_starts``.
    """
    ends = np.zeros_like(episode_starts, dtype=np.float32)
    ends[:-1] = episode_starts[1:]
    ends[-1] = np.asarray(last_dones, dtype=np.float32).reshape(-1)
    return ends


def edge_cost_signal(
    costs: np.ndarray,
    in_edge: np.ndarray,
    next_in_edge: np.ndarray,
    terminations: np.ndarray,
    absorbing: float,
    episode_ends: np.ndarray | None = None,
    end_weight: float = 0.0,
) -> np.ndarray:
    """
    The per-step cost of the telescoped forms whose value the Lyapunov network learns: ``c_t e_t + kappa_abs c_t e'_t
    term_t``, plus ``end_weight c_t e'_t`` on each episode's last step where ``episode_ends`` is given.

    :param costs: ``c_t``.
    :param in_edge: ``e_t``.
    :param next_in_edge: ``e'_t``.
    :param terminations: 1 where the step truly terminated its episode.
    :param absorbing: ``kappa_abs``.
    :param episode_ends: 1 on each episode's last step (:func:`episode_ends`), or None for no end term.
    :param end_weight: The end term's weight ``1 / alpha3``.
    :return: The signal, of the shape of ``costs``.
    """
    signal = costs * in_edge + absorbing * costs * next_in_edge * terminations
    if episode_ends is not None:
        signal = signal + end_weight * costs * next_in_edge * episode_ends
    return signal.astype(np.float32)
