"""The trust-region core of LCPO and CPO: conjugate gradient, Fisher-vector products, every case of the dual, line search."""

import math

import numpy as np
import pytest
import torch as th
from sb3_contrib.common.utils import conjugate_gradient_solver

from sb3_lyapunov.common.trust_region import (
    DualCase,
    LineSearchPoint,
    assign_flat_parameters,
    backtracking_line_search,
    fisher_vector_product_fn,
    line_search_acceptance,
    solve_fisher_system,
    solve_trust_region_dual,
)

DELTA = 0.01
RADIUS = math.sqrt(2 * DELTA)  # trust region 1/2 x^T x <= delta with H = I


def _solve(g, b, h, hess, delta=DELTA):
    g, b, hess = (th.tensor(v, dtype=th.float64) for v in (g, b, hess))
    hinv = th.linalg.inv(hess)
    return solve_trust_region_dual(g, b, h, hinv @ g, hinv @ b, delta)


def _geometric_optimum(g, b, h, hess, delta=DELTA):
    """Optimum by geometry, independent of the dual: whiten (y = H^1/2 x), then a ball cut by a half-space."""
    g, b, hess = (np.asarray(v, dtype=np.float64) for v in (g, b, hess))
    evals, evecs = np.linalg.eigh(hess)
    h_inv_sqrt = evecs @ np.diag(evals**-0.5) @ evecs.T  # x = H^-1/2 y
    gt, bt = h_inv_sqrt @ g, h_inv_sqrt @ b
    rho = math.sqrt(2 * delta)
    y = rho * gt / np.linalg.norm(gt)
    if bt @ y + h > 0:  # the unconstrained optimum breaks the constraint: optimum on the cut circle
        centre = -h * bt / (bt @ bt)
        u = gt - (gt @ bt) / (bt @ bt) * bt
        y = centre + math.sqrt(rho**2 - centre @ centre) * u / np.linalg.norm(u)
    return h_inv_sqrt @ y


def _grid_optimum(g, b, h, hess, delta=DELTA, n=600):
    """Brute force over a fine polar grid of the (2-d) trust region: best feasible objective, or None."""
    g, b, hess = (np.asarray(v, dtype=np.float64) for v in (g, b, hess))
    chol_t_inv = np.linalg.inv(np.linalg.cholesky(hess).T)
    angles = np.linspace(0, 2 * np.pi, n, endpoint=False)
    radii = np.sqrt(np.linspace(0, 1, n)) * math.sqrt(2 * delta)
    y = np.stack([np.outer(radii, np.cos(angles)).ravel(), np.outer(radii, np.sin(angles)).ravel()], axis=1)
    x = y @ chol_t_inv.T
    feasible = x @ b + h <= 0
    return None if not feasible.any() else float((x[feasible] @ g).max())


def test_conjugate_gradient_on_a_known_spd_system():
    a = th.tensor([[4.0, 1.0, 0.0], [1.0, 3.0, 1.0], [0.0, 1.0, 2.0]], dtype=th.float64)
    rhs = th.tensor([1.0, 2.0, 3.0], dtype=th.float64)
    x = conjugate_gradient_solver(lambda v: a @ v, rhs, max_iter=10)
    expected = th.tensor([2.0, 1.0, 13.0], dtype=th.float64) / 9.0  # by hand (Cramer's rule, det = 18)
    assert th.allclose(x, expected, atol=1e-6)
    assert th.allclose(a @ x, rhs, atol=1e-6)


def test_fisher_system_solve_is_accurate_for_a_tiny_right_hand_side():
    a = th.tensor([[4.0, 1.0, 0.0], [1.0, 3.0, 1.0], [0.0, 1.0, 2.0]], dtype=th.float64)
    rhs = 1e-7 * th.tensor([1.0, 2.0, 3.0], dtype=th.float64)
    x = solve_fisher_system(lambda v: a @ v, rhs, max_iter=10)
    assert th.allclose(x, 1e-7 * th.tensor([2.0, 1.0, 13.0], dtype=th.float64) / 9.0, rtol=1e-6, atol=0)
    assert th.equal(solve_fisher_system(lambda v: a @ v, th.zeros(3, dtype=th.float64), 10), th.zeros(3, dtype=th.float64))


def test_small_constraint_gradient_is_not_degenerate_with_zero_tolerance():
    # b^T b = 1e-10: CPO's tolerance calls it zero, a zero tolerance solves the (well-defined) problem
    b = [0.0, 1e-5]
    assert _solve([1.0, 0.0], b, 1e-7, np.eye(2)).case == DualCase.ZERO_CONSTRAINT_GRADIENT
    g, b_t = th.tensor([1.0, 0.0], dtype=th.float64), th.tensor(b, dtype=th.float64)  # H = I: H^-1 g = g
    sol = solve_trust_region_dual(g, b_t, 1e-7, g, b_t, DELTA, zero_gradient_eps=0.0)
    assert sol.case == DualCase.PARTLY_FEASIBLE_INFEASIBLE_START  # feasible for x2 <= -0.01
    assert np.allclose(sol.step.numpy(), _geometric_optimum([1.0, 0.0], b, 1e-7, np.eye(2)), atol=1e-9)


def test_fisher_vector_product_is_hessian_times_vector_plus_damping():
    a = th.tensor([[2.0, 0.5], [0.5, 1.0]])
    theta = th.nn.Parameter(th.tensor([0.3, -0.2]))
    kl = 0.5 * theta @ a @ theta  # Hessian a
    fvp = fisher_vector_product_fn(kl, [theta], damping=0.1)
    v = th.tensor([1.0, -2.0])
    assert th.allclose(fvp(v), a @ v + 0.1 * v, atol=1e-6)
    # the same closure serves a second solve
    assert th.allclose(fvp(th.tensor([0.0, 1.0])), a[:, 1] + th.tensor([0.0, 0.1]), atol=1e-6)


def test_whole_trust_region_feasible_gives_the_trpo_step():
    sol = _solve([1.0, 0.0], [0.0, 1.0], -1.0, np.eye(2))  # max of b^T x + h over the region is -1 + 0.14 < 0
    assert sol.case == DualCase.TRUST_REGION_FEASIBLE
    assert np.allclose(sol.step.numpy(), [RADIUS, 0.0])  # sqrt(2 delta / q) H^-1 g, q = 1
    assert sol.constraint_multiplier == 0.0


def test_partly_feasible_with_inactive_constraint_is_the_trpo_step():
    sol = _solve([1.0, 0.0], [0.0, 1.0], -0.05, np.eye(2))  # h^2 / s = 0.0025 < 2 delta: partly feasible
    assert sol.case == DualCase.PARTLY_FEASIBLE
    assert sol.constraint_multiplier == 0.0
    assert np.allclose(sol.step.numpy(), [RADIUS, 0.0])


def test_partly_feasible_with_active_constraint():
    b = np.array([1.0, 1.0]) / math.sqrt(2)
    sol = _solve([1.0, 0.0], b, -0.05, np.eye(2))  # the TRPO step would give b^T x + h = 0.1 - 0.05 > 0
    assert sol.case == DualCase.PARTLY_FEASIBLE
    assert sol.constraint_multiplier > 0
    # by hand: x1 + x2 = 0.05 sqrt(2), x1^2 + x2^2 = 0.02, largest x1
    line = 0.05 * math.sqrt(2)
    x1 = (line + math.sqrt(2 * 0.02 - line**2)) / 2
    assert np.allclose(sol.step.numpy(), [x1, line - x1], atol=1e-9)
    assert sol.step.numpy() @ b - 0.05 == pytest.approx(0.0, abs=1e-9)  # on the constraint's boundary


def test_partly_feasible_from_an_infeasible_start():
    sol = _solve([1.0, 0.0], [0.0, 1.0], 0.05, np.eye(2))  # violated now, feasible for x2 <= -0.05
    assert sol.case == DualCase.PARTLY_FEASIBLE_INFEASIBLE_START
    assert np.allclose(sol.step.numpy(), [math.sqrt(0.02 - 0.05**2), -0.05], atol=1e-9)
    assert sol.constraint_multiplier > 0


def test_infeasible_problem_gives_the_recovery_step():
    sol = _solve([1.0, 0.0], [0.0, 1.0], 0.5, np.eye(2))  # min of b^T x + h over the region: 0.5 - 0.14 > 0
    assert sol.case == DualCase.RECOVERY
    assert _grid_optimum([1.0, 0.0], [0.0, 1.0], 0.5, np.eye(2)) is None  # brute force: no feasible point
    assert np.allclose(sol.step.numpy(), [0.0, -RADIUS])  # -sqrt(2 delta / s) H^-1 b
    hess = np.array([[2.0, 0.5], [0.5, 1.0]])
    b = np.array([1.0, -2.0])
    sol = _solve([0.3, 0.7], b, 1.0, hess)
    hinv_b = np.linalg.solve(hess, b)
    assert sol.case == DualCase.RECOVERY
    assert np.allclose(sol.step.numpy(), -math.sqrt(2 * DELTA / (b @ hinv_b)) * hinv_b)
    # the recovery step is the constraint's minimiser on the trust region: KL exactly delta
    assert 0.5 * sol.step.numpy() @ hess @ sol.step.numpy() == pytest.approx(DELTA)


@pytest.mark.parametrize("h", [-0.3, 0.0, 0.3])
def test_zero_constraint_gradient_gives_the_trpo_step(h):
    hess = np.array([[2.0, 0.5], [0.5, 1.0]])
    g = np.array([1.0, 1.0])
    sol = _solve(g, [0.0, 0.0], h, hess)
    assert sol.case == DualCase.ZERO_CONSTRAINT_GRADIENT
    hinv_g = np.linalg.solve(hess, g)
    assert np.allclose(sol.step.numpy(), math.sqrt(2 * DELTA / (g @ hinv_g)) * hinv_g)


@pytest.mark.parametrize(
    ("g", "b", "h", "case"),
    [
        ([1.0, 0.5, -0.2], [0.2, -1.0, 0.3], -2.0, DualCase.TRUST_REGION_FEASIBLE),
        ([1.0, 0.5, -0.2], [0.2, -1.0, 0.3], -0.01, DualCase.PARTLY_FEASIBLE),
        ([1.0, 0.5, -0.2], [1.0, 0.4, 0.0], -0.01, DualCase.PARTLY_FEASIBLE),
        ([1.0, 0.5, -0.2], [1.0, 0.4, 0.0], 0.05, DualCase.PARTLY_FEASIBLE_INFEASIBLE_START),
        ([-1.0, 0.5, 0.2], [1.0, 0.4, 0.0], 0.05, DualCase.PARTLY_FEASIBLE_INFEASIBLE_START),
    ],
)
def test_three_dims_against_the_geometric_optimum(g, b, h, case):
    hess = np.array([[2.0, 0.5, 0.0], [0.5, 1.0, 0.2], [0.0, 0.2, 1.5]])
    sol = _solve(g, b, h, hess)
    assert sol.case == case
    x = sol.step.numpy()
    assert 0.5 * x @ hess @ x <= DELTA * (1 + 1e-9)
    assert np.asarray(b) @ x + h <= 1e-9
    assert np.allclose(x, _geometric_optimum(g, b, h, hess), atol=1e-8)


def _random_problem(rng: np.random.Generator, dim: int, h_scales: tuple[float, ...]):
    """A random dual problem: objective and constraint gradients, constraint value and a positive-definite Hessian."""
    m = rng.normal(size=(dim, dim))
    hess = m @ m.T + 0.3 * np.eye(dim)
    g, b = rng.normal(size=dim), rng.normal(size=dim)
    return g, b, float(rng.normal() * rng.choice(h_scales)), hess


def test_random_two_dim_problems_against_brute_force():
    rng = np.random.default_rng(0)
    seen = set()
    for _ in range(200):
        g, b, h, hess = _random_problem(rng, 2, (0.01, 0.1, 0.5))
        sol = _solve(g, b, h, hess)
        seen.add(sol.case)
        best = _grid_optimum(g, b, h, hess, n=300)
        x = sol.step.numpy()
        if best is None:
            assert sol.case == DualCase.RECOVERY
            continue
        assert sol.case != DualCase.RECOVERY
        assert 0.5 * x @ hess @ x <= DELTA * (1 + 1e-9)
        assert b @ x + h <= 1e-9
        assert g @ x >= best - 1e-6  # at least as good as every feasible grid point
    assert seen == {DualCase.RECOVERY, DualCase.PARTLY_FEASIBLE_INFEASIBLE_START, DualCase.PARTLY_FEASIBLE,
                    DualCase.TRUST_REGION_FEASIBLE}  # fmt: skip


def test_signs_of_the_step_in_each_case():
    """From a feasible policy the step never lowers the objective; from a violating one it lowers the constraint."""
    rng = np.random.default_rng(1)
    seen = set()
    for _ in range(300):
        g, b, h, hess = _random_problem(rng, 3, (0.01, 0.1, 1.0))
        sol = _solve(g, b, h, hess)
        seen.add(sol.case)
        x = sol.step.numpy()
        if h <= 0:  # x = 0 is feasible, so the optimum gains at least 0
            assert g @ x >= -1e-12 and sol.case in (DualCase.PARTLY_FEASIBLE, DualCase.TRUST_REGION_FEASIBLE)
        else:  # recovery or infeasible start: the linearised constraint falls by at least h
            assert b @ x <= -min(h, math.sqrt(2 * DELTA * (b @ np.linalg.solve(hess, b)))) + 1e-9
            assert sol.case in (DualCase.RECOVERY, DualCase.PARTLY_FEASIBLE_INFEASIBLE_START)
    assert len(seen) == 4


def test_objective_parallel_to_constraint_stops_on_the_boundary():
    sol = _solve([2.0, 0.0], [1.0, 0.0], -0.05, np.eye(2))
    assert sol.case == DualCase.PARTLY_FEASIBLE
    assert np.allclose(sol.step.numpy(), [0.05, 0.0], atol=1e-9)


def test_constraint_gradient_of_negligible_h_norm_counts_as_zero():
    # b^T b > eps but b^T H^-1 b <= eps: the constraint cannot change within the trust region
    sol = _solve([1.0, 0.0], [0.0, 1e-3], 0.3, np.diag([1.0, 1e3]))
    assert sol.case == DualCase.ZERO_CONSTRAINT_GRADIENT
    assert np.allclose(sol.step.numpy(), [RADIUS, 0.0])


def test_dual_rejects_bad_input():
    z = th.zeros(2)
    with pytest.raises(ValueError, match="NaN"):
        solve_trust_region_dual(th.tensor([math.nan, 0.0]), z, 0.0, z, z, DELTA)
    with pytest.raises(ValueError, match="shape"):
        solve_trust_region_dual(th.zeros(3), z, 0.0, z, z, DELTA)
    with pytest.raises(ValueError, match="target_kl"):
        solve_trust_region_dual(z, z, 0.0, z, z, 0.0)
    with pytest.raises(ValueError, match="finite"):
        solve_trust_region_dual(z, z, math.inf, z, z, DELTA)
    one = th.tensor([1.0, 0.0])
    with pytest.raises(ValueError, match="not positive definite"):
        solve_trust_region_dual(one, one, 0.0, one, -one, DELTA)


def test_line_search_accepts_the_first_feasible_step():
    tried = []

    def evaluate(coefficient):
        tried.append(coefficient)
        # objective improves with the step, KL fine, constraint broken for coefficients > 0.5
        return LineSearchPoint(objective=coefficient, kl=0.001, constraint=coefficient - 0.5)

    accept = line_search_acceptance(DualCase.PARTLY_FEASIBLE, objective_before=0.0, constraint_before=-0.5, target_kl=DELTA)
    result = backtracking_line_search(evaluate, accept, shrinking_factor=0.8, max_iter=10)
    assert result.success
    assert result.n_steps == 5  # 1, 0.8, 0.64, 0.512 violate; 0.4096 is the first feasible
    assert result.coefficient == pytest.approx(0.8**4)
    assert tried == pytest.approx([1.0, 0.8, 0.64, 0.512, 0.4096])


def test_line_search_checks_kl_and_objective_and_can_fail():
    accept = line_search_acceptance(DualCase.TRUST_REGION_FEASIBLE, 0.0, -1.0, DELTA)
    assert not accept(LineSearchPoint(objective=1.0, kl=2 * DELTA, constraint=-1.0))
    assert not accept(LineSearchPoint(objective=-1.0, kl=0.0, constraint=-1.0))
    assert not accept(LineSearchPoint(objective=1.0, kl=math.nan, constraint=-1.0))
    assert accept(LineSearchPoint(objective=1.0, kl=DELTA, constraint=0.0))
    result = backtracking_line_search(lambda c: LineSearchPoint(-c, 0.0, -1.0), accept, 0.5, 3)
    assert not result.success and result.coefficient == 0.0 and result.n_steps == 3


def test_recovery_line_search_needs_a_decrease_only():
    accept = line_search_acceptance(DualCase.RECOVERY, objective_before=0.0, constraint_before=0.4, target_kl=DELTA)
    assert accept(LineSearchPoint(objective=-5.0, kl=0.005, constraint=0.3))  # objective may get worse
    assert not accept(LineSearchPoint(objective=5.0, kl=0.005, constraint=0.4))
    zero_grad = line_search_acceptance(DualCase.ZERO_CONSTRAINT_GRADIENT, 0.0, 0.4, DELTA)
    assert zero_grad(LineSearchPoint(objective=1.0, kl=0.005, constraint=0.4))
    assert not zero_grad(LineSearchPoint(objective=1.0, kl=0.005, constraint=0.41))


def test_line_search_rejects_bad_settings():
    with pytest.raises(ValueError, match="shrinking_factor"):
        backtracking_line_search(lambda c: LineSearchPoint(0, 0, 0), lambda p: True, 1.0, 3)
    with pytest.raises(ValueError, match="max_iter"):
        backtracking_line_search(lambda c: LineSearchPoint(0, 0, 0), lambda p: True, 0.5, 0)


def test_assign_flat_parameters_copies_in_place():
    params = [th.nn.Parameter(th.zeros(2, 2)), th.nn.Parameter(th.zeros(3))]
    storages = [p.data_ptr() for p in params]
    flat = th.arange(7.0)
    assign_flat_parameters(params, flat)
    assert th.equal(params[0], th.tensor([[0.0, 1.0], [2.0, 3.0]])) and th.equal(params[1], th.tensor([4.0, 5.0, 6.0]))
    assert [p.data_ptr() for p in params] == storages  # same tensors, not views into flat
    flat[0] = 100.0
    assert params[0][0, 0] == 0.0
    with pytest.raises(ValueError, match="7 entries"):
        assign_flat_parameters(params[:1], flat)
