"""The thesis's way, for verification: each frame's program by scipy's generic solvers, cold.

The thesis used CVXPY.  Here the minimal residual comes from ``lsq_linear``'s trust-region
reflective method (BVLS if that fails), an interior method where the fast path uses an active-set
one; the cost from ``minimize(method="SLSQP")`` with the balance as an equality constraint, or,
in soft mode or where SLSQP misses the balance, from ``method="trust-constr"`` with the exact
Hessian (in soft mode on a slab of 10⁻⁹ of the moments around the minimal residual's).  The
variables are scaled to a unit Hessian at the start point, where SLSQP's first quasi-Newton
matrix, the identity, is then exact (for the quadratic costs everywhere: two iterations).  The
multipliers are least-squares estimates from the free elements.
"""

from __future__ import annotations

import numpy as np
from scipy import optimize, sparse

from ..exceptions import ConvergenceError
from .kernel import Solution, binding_sets, kkt_residuals_batch
from .program import Options, Program

Array = np.ndarray


def reference_solve(program: Program, options: Options) -> Solution:
    """One frame (a program without frame axis) the generic way; ConvergenceError where scipy fails
    (gains spread over more than two decades defeat both methods, not the fast path)."""
    cost, w = program.cost, program.model_weight
    C, d, lower, upper = program.C, program.d, program.lower, program.upper
    x0 = np.clip(np.full(w.size, 1.0 if program.is_gain else 0.5), lower, upper)
    D = 1.0 / np.sqrt(w * cost.curvature(x0))
    CD = C * D
    c_scale = np.abs(CD).max()

    def objective(v: Array) -> float:
        return float(np.sum(w * cost.value(D * v)))

    def gradient(v: Array) -> Array:
        return w * cost.gradient(D * v) * D

    out = optimize.minimize(
        objective, x0 / D, jac=gradient, method="SLSQP",
        constraints=[dict(type="eq", fun=lambda v: (CD @ v - d) / c_scale, jac=lambda v: CD / c_scale)],
        bounds=optimize.Bounds(lower / D, upper / D), options=dict(ftol=1e-13, maxiter=3000))
    status = "solved"
    x = np.clip(out.x * D, lower, upper)
    # SLSQP ends on "positive directional derivative" when ftol is below what it can resolve: the
    # answer stands if it meets the balance and its (estimated) KKT conditions
    if not (np.abs(C @ x - d).max() <= options.moment_tolerance_Nm
            and (out.success or _frame(status, program, x, d, 0).kkt.max() <= 1e-8)):
        lsq = optimize.lsq_linear(C, d, bounds=(lower, upper), method="trf", tol=1e-13, lsq_solver="exact",
                                  max_iter=10000)
        if lsq.status < 1:
            lsq = optimize.lsq_linear(C, d, bounds=(lower, upper), method="bvls", tol=1e-13, lsq_solver="exact")
        slab = 0.0
        if np.abs(C @ lsq.x - d).max() > options.moment_tolerance_Nm:
            if not options.soft:
                return _frame("infeasible", program, lsq.x, C @ lsq.x, 0)
            status, d = "soft", C @ lsq.x
            slab = 1e-9 * max(np.abs(d).max(), 1.0)
        # SLSQP stalls on a degenerate set (the minimal-residual face of the box in soft mode, a
        # strongly curved symmetric cost): an interior point then
        out = optimize.minimize(
            objective, x0 / D, jac=gradient, hess=lambda v: sparse.diags(w * cost.curvature(D * v) * D * D).tocsr(),
            method="trust-constr", constraints=[optimize.LinearConstraint(sparse.csr_matrix(CD), d - slab, d + slab)],
            bounds=optimize.Bounds(lower / D, upper / D, keep_feasible=cost.positive_domain),
            options=dict(gtol=1e-12, xtol=1e-14, barrier_tol=1e-12, maxiter=5000))
        if out.status not in (1, 2):
            raise ConvergenceError(f"reference {program.solver}: {out.message}")
        x = np.clip(out.x * D, lower, upper)
    return _frame(status, program, x, d, out.nit)


def _frame(status: str, program: Program, x: Array, d: Array, iterations: int) -> Solution:
    """The frame at x with multipliers estimated by least squares on the free elements (balance C x = d)."""
    C, gradient = program.C, program.gradient(x)
    at_lower, at_upper = binding_sets(x, program.lower, program.upper)
    free = ~(at_lower | at_upper)
    y = np.linalg.lstsq(C[:, free].T, -gradient[free], rcond=None)[0]
    z = np.where(free, 0.0, -(gradient + C.T @ y))
    kkt = kkt_residuals_batch(gradient[None], C[None], d[None], program.lower, program.upper, x[None], y[None],
                              z[None])[0]
    return Solution(x, y, z, iterations, 1, status, kkt)
