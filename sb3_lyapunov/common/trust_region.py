"""The trust-region core shared by LCPO and CPO: Fisher-vector products, the analytic dual, the line search.

Each update solves the linearised problem of CPO (Achiam et al., 2017, section 6.1 and appendix 10.2)::

    max_x  g^T x    s.t.   b^T x + h <= 0,   1/2 x^T H x <= delta

with ``x = theta - theta_k``, ``g`` the gradient of the surrogate objective, ``b`` the gradient of the
constraint, ``h`` its value at ``theta_k`` and ``H`` the Fisher matrix of the KL divergence. With
``q = g^T H^-1 g``, ``r = g^T H^-1 b`` and ``s = b^T H^-1 b`` the dual is

    max_{lam >= 0, nu >= 0}  -1/(2 lam) (q - 2 nu r + nu^2 s) + nu h - lam delta

and the step ``x* = (H^-1 g - nu* H^-1 b) / lam*``. ``lam`` is the multiplier of the trust region (the
paper's ``beta``), ``nu`` that of the constraint (the paper's ``lambda``). :func:`solve_trust_region_dual`
returns the step of each case of :class:`DualCase`; :func:`backtracking_line_search` with
:func:`line_search_acceptance` then shrinks it until the sample KL and the sample constraint hold.
"""

from __future__ import annotations

import math
from collections.abc import Callable, Sequence
from dataclasses import dataclass
from enum import IntEnum

import torch as th
from sb3_contrib.common.utils import conjugate_gradient_solver, flat_grad
from torch import nn


class DualCase(IntEnum):
    """
    Which case of the dual an update took (logged as ``train/dual_case``; the codes of Achiam's reference code).

    When each case applies and which step it takes: docs/lcpo.md, "The dual cases".
    """

    RECOVERY = 0  # h > 0 and h^2 / s > 2 delta: no feasible point in the trust region; step -sqrt(2 delta / s) H^-1 b
    PARTLY_FEASIBLE_INFEASIBLE_START = 1  # h > 0, part of the trust region feasible: the dual's step
    PARTLY_FEASIBLE = 2  # h <= 0, part of the trust region infeasible: the dual's step
    TRUST_REGION_FEASIBLE = 3  # h < 0 and h^2 / s >= 2 delta: the TRPO step sqrt(2 delta / q) H^-1 g
    ZERO_CONSTRAINT_GRADIENT = 4  # b (or s = b^T H^-1 b) numerically zero, e.g. an empty edge set: the TRPO step


@dataclass(frozen=True)
class DualSolution:
    """
    Solution of the linearised trust-region problem.

    :param step: The proposed step ``x* = theta - theta_k`` (full length, before the line search).
    :param case: The case of the dual.
    :param kl_multiplier: ``lam*``, the multiplier of the trust region (``nan`` for a recovery step).
    :param constraint_multiplier: ``nu* >= 0``, the multiplier of the constraint (``nan`` for a recovery step).
    """

    step: th.Tensor
    case: DualCase
    kl_multiplier: float
    constraint_multiplier: float


def _check_dual_inputs(g: th.Tensor, b: th.Tensor, hinv_g: th.Tensor, hinv_b: th.Tensor, h: float, target_kl: float) -> None:
    for name, vec in (("g", g), ("b", b), ("hinv_g", hinv_g), ("hinv_b", hinv_b)):
        if vec.ndim != 1:
            raise ValueError(f"{name} must be a flat vector, got shape {tuple(vec.shape)}")
        if vec.shape != g.shape:
            raise ValueError(f"{name} has shape {tuple(vec.shape)}, expected {tuple(g.shape)} like g")
        if not bool(th.isfinite(vec).all()):
            raise ValueError(f"{name} contains NaN or infinite entries")
    if not math.isfinite(h):
        raise ValueError(f"the constraint value h must be finite, got {h}")
    if not (math.isfinite(target_kl) and target_kl > 0):
        raise ValueError(f"the trust-region size target_kl must be > 0, got {target_kl}")


def solve_trust_region_dual(
    g: th.Tensor,
    b: th.Tensor,
    h: float,
    hinv_g: th.Tensor,
    hinv_b: th.Tensor,
    target_kl: float,
    eps: float = 1e-8,
    zero_gradient_eps: float = 1e-8,
) -> DualSolution:
    """
    Solve ``max g^T x  s.t.  b^T x + h <= 0,  1/2 x^T H x <= target_kl`` analytically (CPO's case analysis).

    :param g: Gradient of the objective (to be increased).
    :param b: Gradient of the constraint function.
    :param h: Value of the constraint function at ``theta_k`` (``<= 0`` means satisfied).
    :param hinv_g: ``H^-1 g`` (conjugate gradient solution).
    :param hinv_b: ``H^-1 b``.
    :param target_kl: Trust-region size ``delta``.
    :param eps: Numerical tolerance: ``q <= eps`` counts as a zero objective gradient (zero step when the constraint
        allows it), ``A <= eps * max(q, 1)`` as an objective gradient parallel to ``b``.
    :param zero_gradient_eps: ``b^T b <= zero_gradient_eps`` or ``s = b^T H^-1 b <= zero_gradient_eps`` counts as a
        zero constraint gradient (case 4). The default 1e-8 is the value of Achiam's reference code, meant for
        constraints of order 1; ``0.0`` treats only an exactly zero gradient as degenerate (small but non-zero
        gradients are then handled by the other cases, which stay well defined for any ``s > 0``).
    :return: The step, the case and the multipliers.
    """
    _check_dual_inputs(g, b, hinv_g, hinv_b, h, target_kl)
    delta = float(target_kl)
    q = float(g @ hinv_g)
    zero = th.zeros_like(g)

    def trpo_step(case: DualCase) -> DualSolution:
        if q <= eps:
            return DualSolution(zero, case, 0.0, 0.0)
        lam = math.sqrt(q / (2.0 * delta))
        return DualSolution(hinv_g / lam, case, lam, 0.0)

    if float(b @ b) <= zero_gradient_eps:
        return trpo_step(DualCase.ZERO_CONSTRAINT_GRADIENT)
    r = float(g @ hinv_b)
    s = float(b @ hinv_b)
    if s < -zero_gradient_eps:
        raise ValueError(f"b^T H^-1 b = {s} < 0: the Fisher-vector product (or its inverse) is not positive definite")
    if s <= zero_gradient_eps:
        # The constraint can change by at most sqrt(2 delta s) inside the trust region: numerically constant.
        return trpo_step(DualCase.ZERO_CONSTRAINT_GRADIENT)
    slack = 2.0 * delta - h**2 / s  # "B" of Achiam's appendix: > 0 iff the constraint's boundary cuts the region

    if h > 0 and slack <= 0:
        # Infeasible (or a single feasible point, reached by the same step): minimise the constraint.
        return DualSolution(-math.sqrt(2.0 * delta / s) * hinv_b, DualCase.RECOVERY, math.nan, math.nan)
    if h < 0 and slack <= 0:
        return trpo_step(DualCase.TRUST_REGION_FEASIBLE)

    case = DualCase.PARTLY_FEASIBLE_INFEASIBLE_START if h > 0 else DualCase.PARTLY_FEASIBLE
    a_term = max(q - r**2 / s, 0.0)  # "A" of Achiam's appendix, >= 0 by Cauchy-Schwarz

    # Dual in lam, with nu eliminated: f_a where nu* = (lam h + r) / s > 0 (the constraint is active), f_b where
    # nu* = 0. Both are concave on lam > 0; their unconstrained maximisers are projected on their domains.
    a_is_zero = a_term <= eps * max(q, 1.0)  # g parallel to b: the optimum lies on the constraint's boundary

    def f_a(lam: float) -> float:
        if lam <= 0:
            return r * h / s if a_is_zero else -math.inf
        return -a_term / (2.0 * lam) - lam * slack / 2.0 + r * h / s

    def f_b(lam: float) -> float:
        if lam <= 0:
            return 0.0 if q <= eps else -math.inf
        return -q / (2.0 * lam) - lam * delta

    lam_a = math.sqrt(a_term / slack)
    lam_b = math.sqrt(q / (2.0 * delta))
    if h == 0.0:
        # lam h + r > 0 for every lam iff r > 0
        lam = lam_a if r > 0 else lam_b
    else:
        lam_mid = -r / h  # where lam h + r changes sign
        a_is_low = h < 0  # h < 0: domain of f_a is [0, lam_mid); h > 0: domain of f_a is (lam_mid, inf)
        if lam_mid <= 0:
            lam = lam_b if a_is_low else lam_a
        else:
            if a_is_low:
                lam_a, lam_b = min(lam_a, lam_mid), max(lam_b, lam_mid)
            else:
                lam_a, lam_b = max(lam_a, lam_mid), min(lam_b, lam_mid)
            lam = lam_a if f_a(lam_a) >= f_b(lam_b) else lam_b
    if lam * h + r > 0:
        # Constraint active: nu* = (lam h + r) / s, and x* = (H^-1 g - nu* H^-1 b) / lam written without cancellation.
        nu = (lam * h + r) / s
        boundary = -(h / s) * hinv_b
        if a_is_zero or lam <= 0:
            return DualSolution(boundary, case, lam, nu)
        return DualSolution((hinv_g - (r / s) * hinv_b) / lam + boundary, case, lam, nu)
    if lam <= 0:  # zero objective gradient, constraint inactive: nothing to gain
        return DualSolution(zero, case, lam, 0.0)
    return DualSolution(hinv_g / lam, case, lam, 0.0)


def fisher_vector_product_fn(
    kl: th.Tensor, params: Sequence[nn.Parameter], damping: float
) -> Callable[[th.Tensor], th.Tensor]:
    """
    The closure ``v -> (H + damping I) v`` with ``H`` the Hessian of ``kl`` (the Fisher matrix at ``theta_k``).

    The gradient of the KL is computed once, with its graph; every call differentiates ``grad_kl . v``
    again, so one closure serves all conjugate-gradient solves of an update.

    :param kl: Mean KL divergence between the current policy and a detached copy of it.
    :param params: The parameters of the actor.
    :param damping: Damping added to the diagonal (``cg_damping``).
    :return: The Fisher-vector product.
    """
    grad_kl = flat_grad(kl, params, create_graph=True, retain_graph=True)

    def fvp(vector: th.Tensor) -> th.Tensor:
        return flat_grad((grad_kl * vector).sum(), params, retain_graph=True) + damping * vector

    return fvp


def assign_flat_parameters(params: Sequence[nn.Parameter], flat: th.Tensor) -> None:
    """
    Copy a flat vector into parameters, in place (``torch.nn.utils.vector_to_parameters`` would make each
    parameter a view into ``flat``'s storage).

    :param params: The parameters, in the order of ``flat``.
    :param flat: Their new values, concatenated.
    """
    if flat.numel() != sum(p.numel() for p in params):
        raise ValueError(f"flat vector has {flat.numel()} entries, the parameters {sum(p.numel() for p in params)}")
    with th.no_grad():
        for param, chunk in zip(params, th.split(flat, [p.numel() for p in params]), strict=True):
            param.copy_(chunk.view_as(param))


def solve_fisher_system(fvp: Callable[[th.Tensor], th.Tensor], vector: th.Tensor, max_iter: int) -> th.Tensor:
    """
    ``H^-1 vector`` by sb3-contrib's conjugate gradient, solved for the unit vector and scaled back.

    sb3-contrib starts CG from ``1e-4 * randn`` noise, which would swamp a right-hand side of small norm (the
    gradient of a constraint measured in small costs); the system is linear, so solving for ``vector / |vector|``
    loses nothing.

    :param fvp: The Fisher-vector product (see :func:`fisher_vector_product_fn`).
    :param vector: Right-hand side.
    :param max_iter: Maximum CG iterations (``cg_max_steps``).
    :return: The approximate solution (zeros for a zero right-hand side).
    """
    norm = float(th.linalg.vector_norm(vector))
    if norm == 0.0:
        return th.zeros_like(vector)
    return conjugate_gradient_solver(fvp, vector / norm, max_iter=max_iter) * norm


@dataclass(frozen=True)
class LineSearchPoint:
    """
    Sample estimates at a candidate of the line search.

    :param objective: Surrogate objective.
    :param kl: Mean KL divergence to the policy of the rollout.
    :param constraint: Sample constraint value (``<= 0`` means satisfied).
    """

    objective: float
    kl: float
    constraint: float


@dataclass(frozen=True)
class LineSearchResult:
    """
    Outcome of :func:`backtracking_line_search`.

    :param success: Whether a candidate was accepted.
    :param coefficient: The accepted step fraction (``0.0`` when none was).
    :param n_steps: Number of candidates evaluated.
    :param point: The estimates at the accepted candidate (at the last one tried when none was accepted).
    """

    success: bool
    coefficient: float
    n_steps: int
    point: LineSearchPoint | None


def line_search_acceptance(
    case: DualCase, objective_before: float, constraint_before: float, target_kl: float
) -> Callable[[LineSearchPoint], bool]:
    """
    The acceptance test of the line search for an update of this case.

    Every candidate needs a finite sample KL ``<= target_kl``. The constraint: from a policy that satisfies it
    (``constraint_before <= 0``) the candidate must satisfy it too; from one that violates it, a recovery or
    infeasible-start step (cases 0 and 1) must decrease it; with a zero constraint gradient (case 4) it must not
    end above ``max(constraint_before, 0)``. The objective must improve except in cases 0 and 1 (where the
    constraint comes first).

    :param case: Case of the dual.
    :param objective_before: Surrogate objective at ``theta_k``.
    :param constraint_before: Constraint value ``h`` at ``theta_k``.
    :param target_kl: Trust-region size ``delta``.
    :return: The predicate on a :class:`LineSearchPoint`.
    """
    restoring = case in (DualCase.RECOVERY, DualCase.PARTLY_FEASIBLE_INFEASIBLE_START)

    def accept(point: LineSearchPoint) -> bool:
        if not (math.isfinite(point.kl) and point.kl <= target_kl):
            return False
        if not math.isfinite(point.constraint):
            return False
        if restoring and constraint_before > 0:
            constraint_ok = point.constraint < constraint_before
        else:
            constraint_ok = point.constraint <= max(constraint_before, 0.0)
        if not constraint_ok:
            return False
        return restoring or point.objective > objective_before

    return accept


def backtracking_line_search(
    evaluate: Callable[[float], LineSearchPoint],
    accept: Callable[[LineSearchPoint], bool],
    shrinking_factor: float,
    max_iter: int,
) -> LineSearchResult:
    """
    Try the step fractions ``1, f, f^2, ...`` (``f = shrinking_factor``) until one is accepted.

    :param evaluate: Puts the parameters at ``theta_k + coefficient * step`` and returns the sample estimates there.
    :param accept: The acceptance test (see :func:`line_search_acceptance`).
    :param shrinking_factor: Factor in ``(0, 1)`` between two candidates.
    :param max_iter: Maximum number of candidates.
    :return: The outcome; the caller restores ``theta_k`` when it is not a success.
    """
    if not 0.0 < shrinking_factor < 1.0:
        raise ValueError(f"line_search_shrinking_factor must be in (0, 1), got {shrinking_factor}")
    if max_iter < 1:
        raise ValueError(f"line_search_max_iter must be >= 1, got {max_iter}")
    coefficient = 1.0
    point: LineSearchPoint | None = None
    for n_steps in range(1, max_iter + 1):
        point = evaluate(coefficient)
        if accept(point):
            return LineSearchResult(True, coefficient, n_steps, point)
        coefficient *= shrinking_factor
    return LineSearchResult(False, 0.0, max_iter, point)
