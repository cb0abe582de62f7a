"""The thesis's way, for verification: each frame's program by scipy's generic solvers, cold.

The thesis used CVXPY; here the minimal residual comes from ``scipy.optimize.lsq_linear`` (its
trust-region reflective method, BVLS if that fails) and the cost from ``minimize(method="SLSQP")``
on the costs written anew from their definitions (not the kernel's), the moment balance an equality
constraint; in soft mode, or where SLSQP does not meet the balance, from ``minimize(method=
"trust-constr")`` with the exact Hessian (in soft mode the balance held within 10⁻⁹ of the moment
scale of its minimal-residual value).  The variables are scaled to a unit Hessian at the start
point, where SLSQP's first quasi-Newton matrix, the identity, is then exact (for the quadratic
costs everywhere: two iterations).  The multipliers are least-squares estimates from the free
elements.  Slow and independent: what the fast path is verified against.
"""

from __future__ import annotations

import numpy as np
from scipy import optimize, sparse

from ..exceptions import ConvergenceError
from .kernel import binding_sets, kkt_residuals_batch
from .program import Frame, Options, Program

Array = np.ndarray


def _symmetric_curvature(g: Array) -> Array:
    return np.where(g < 1, 6 / g**4 - 4 / g**3, 2.0)


#: φ, φ', φ'' by cost name, from the definitions
_COSTS = {
    "(1 - g)^2": (lambda g: (1 - g) ** 2, lambda g: -2 * (1 - g), lambda g: 2 + 0 * g),
    "max{(1 - g)^2, (1 - 1/g)^2}": (lambda g: np.maximum((1 - g) ** 2, (1 - 1 / g) ** 2),
                                    lambda g: np.where(g < 1, 2 * (1 - 1 / g) / g**2, -2 * (1 - g)),
                                    _symmetric_curvature),
    "a^2": (lambda a: a**2, lambda a: 2 * a, lambda a: 2 + 0 * a),
    "a^3": (lambda a: np.abs(a) ** 3, lambda a: 3 * a * np.abs(a), lambda a: 6 * np.abs(a)),
}


def reference_solve(program: Program, options: Options) -> Frame:
    """One frame (a program without frame axis) the generic way (module docstring).

    Raises ConvergenceError when scipy does not converge (gains spread over more than two decades
    defeat both methods; the fast path is fine there).
    """
    phi, dphi, d2phi = _COSTS[program.cost.name]
    w = program.model_weight
    C, d, lower, upper = program.C, program.d, program.lower, program.upper
    x0 = np.clip(np.full(w.size, 1.0 if program.is_gain else 0.5), lower, upper)
    D = 1.0 / np.sqrt(w * d2phi(x0))
    CD = C * D
    c_scale = np.abs(CD).max()

    def objective(v: Array) -> float:
        return float(np.sum(w * phi(D * v)))

    def gradient(v: Array) -> Array:
        return w * dphi(D * v) * D

    out = optimize.minimize(
        objective, x0 / D, jac=gradient, method="SLSQP",
        constraints=[dict(type="eq", fun=lambda v: (CD @ v - d) / c_scale, jac=lambda v: CD / c_scale)],
        bounds=optimize.Bounds(lower / D, upper / D), options=dict(ftol=1e-13, maxiter=3000))
    status = "solved"
    x = np.clip(out.x * D, lower, upper)
    # SLSQP ends on "positive directional derivative" when ftol is below what it can resolve: the
    # answer stands if it meets the balance and its (estimated) KKT conditions
    met = np.abs(C @ x - d).max() <= options.moment_tolerance_Nm and (
        out.success or _frame(status, program, x, w * dphi(x), d, 0).kkt.max() <= 1e-8)
    if not met:
        # an interior method here, where the fast path uses an active-set one (BVLS)
        lsq = optimize.lsq_linear(C, d, bounds=(lower, upper), method="trf", tol=1e-13, lsq_solver="exact",
                                  max_iter=10000)
        if lsq.status < 1:
            lsq = optimize.lsq_linear(C, d, bounds=(lower, upper), method="bvls", tol=1e-13, lsq_solver="exact")
        slab = 0.0
        if np.abs(C @ lsq.x - d).max() > options.moment_tolerance_Nm:
            if not options.soft:
                return _frame("infeasible", program, lsq.x, w * dphi(lsq.x), C @ lsq.x, 0)
            status, d = "soft", C @ lsq.x
            slab = 1e-9 * max(np.abs(d).max(), 1.0)
        # SLSQP stalls on a degenerate set (the minimal-residual face of the box in soft mode, a
        # strongly curved symmetric cost): an interior point then, on a slab of 10⁻⁹ of the moments
        out = optimize.minimize(
            objective, x0 / D, jac=gradient, hess=lambda v: sparse.diags(w * d2phi(D * v) * D * D).tocsr(),
            method="trust-constr", constraints=[optimize.LinearConstraint(sparse.csr_matrix(CD), d - slab, d + slab)],
            bounds=optimize.Bounds(lower / D, upper / D, keep_feasible=program.cost.positive_domain),
            options=dict(gtol=1e-12, xtol=1e-14, barrier_tol=1e-12, maxiter=5000))
        if out.status not in (1, 2):
            raise ConvergenceError(f"reference {program.solver}: {out.message}")
        x = np.clip(out.x * D, lower, upper)
    return _frame(status, program, x, w * dphi(x), d, out.nit)


def _frame(status: str, program: Program, x: Array, gradient: Array, d: Array, iterations: int) -> Frame:
    """The frame at x, its multipliers estimated by least squares on the free elements (balance C x = d)."""
    C = program.C
    at_lower, at_upper = binding_sets(x, program.lower, program.upper)
    free = ~(at_lower | at_upper)
    y = np.linalg.lstsq(C[:, free].T, -gradient[free], rcond=None)[0]
    z = np.where(free, 0.0, -(gradient + C.T @ y))
    kkt = kkt_residuals_batch(gradient[None], C[None], d[None], program.lower, program.upper, x[None], y[None],
                              z[None])[0]
    return Frame(status, x, y, kkt, iterations, 1)
