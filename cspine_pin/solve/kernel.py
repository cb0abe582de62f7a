"""The one QP kernel: N convex QPs with a diagonal Hessian at once, and ProxSuite as its fallback.

Every quadratic solve of the package, a frame or a block of frames (a frame is a block of one), is

    min ½ xᵀ diag(h) x + cᵀx   s.t.   C x = d,   l ≤ x ≤ u,      h > 0.

**Semismooth Newton on the dual** (``newton_qp``; Qi and Sun 1993).  With diag(h) > 0 the
minimiser for given multipliers y is explicit, x(y) = clip(u(y), l, u), u(y) = −(c + Cᵀy)/h, and
the dual function φ(y) = ½xᵀdiag(h)x + (c + Cᵀy)ᵀx − dᵀy is concave and C¹ with ∇φ = C x(y) − d.
Its Newton step solves the QP restricted to the binding bounds of x(y), one n_rot × n_rot
Schur-complement system (F the free elements, B the bound ones),

    S y⁺ = −C_F (c_F / h_F) − (d − C_B x_B),   S = C_F diag(1/h_F) C_Fᵀ,   Δ = y⁺ − y = S⁻¹ ∇φ(y),

so the undamped step is the primal-dual active-set update (Hintermüller, Ito and Kunisch 2002:
release a bound whose multiplier has the wrong sign, add a violated one).  It is tried first and,
where it does not raise φ by Armijo's rule (∇φ·Δ = ΔᵀSΔ), halved: the damping ends the cycles the
bare update can fall into on degenerate frames.  The first step, from a guess of the binding sets
(the last frame's), is taken whole.  S is updated by the columns that join or leave the free set.
A frame is done when a whole step leaves its sets unchanged, and accepted only if its KKT
residuals (``KKTResiduals``) are under min(10⁻¹⁰, tolerance), the sign of the bound multipliers
z = h (u(y) − x) included, which for a convex problem proves it optimal.

**The tiers of one QP** (``Workspace.solve_qp``): (1) Newton from the previous frame's binding
sets; (2) otherwise ProxSuite (``proxqp.dense``, box constraints, diagonal Hessian, tolerance 10⁻⁹
of the moment scale), one QP object per sequence, updated frame after frame and re-equilibrated
only when h or C moved by 4×; a QP that may be infeasible gets 100 iterations (ProxSuite's
infeasibility certificate can miss), any other 300; (3) Newton from the binding sets ProxSuite
found, tried even when it stopped short (the sets are usually right by then).  Nothing is taken on
a solver's word: an answer is one whose KKT residuals pass.
"""

from __future__ import annotations

import dataclasses

import numpy as np
from proxsuite import proxqp

Array = np.ndarray

_DIRECT_KKT_TOLERANCE = 1e-10
_NEWTON_MAX_ITERATIONS = 40
_BACKTRACKS = 30
_ARMIJO = 1e-4
_PROXQP_EPS = 1e-9
# ProxSuite's (outer, inner) iteration caps: a QP that may be infeasible (not patient), one that is not
_PROXQP_ITERATIONS = {False: (100, 200), True: (300, 300)}
_REEQUILIBRATE = 4.0


@dataclasses.dataclass(frozen=True)
class KKTResiduals:
    """First-order optimality of (x, y, z) for min f(x) s.t. C x = d, l ≤ x ≤ u; dimensionless.

    With ∇f + Cᵀy + z = 0 (ProxSuite's convention: z ≤ 0 at a binding lower bound, z ≥ 0 at a
    binding upper one) and the dual scale s_d = max(1, ‖∇f‖∞, ‖Cᵀy‖∞):

    * stationarity = ‖∇f + Cᵀy + z‖∞ / s_d;
    * primal_feasibility = max of ‖C x − d‖∞ / max(‖d‖∞, ‖|C| |x|‖∞, max|C|) (the moment residual
      relative to the largest moment on either side of the balance, or that one element makes at
      x = 1) and of the bound violation / max(1, ‖x‖∞);
    * complementarity = max_m (z⁻_m (x_m − l_m) + z⁺_m (u_m − x_m)) / (s_d max(1, ‖x‖∞)), each
      slack capped at 1 + |x_m|, so that a multiplier of the wrong sign, or on an absent bound,
      counts as a violation (dual feasibility is checked here).
    """

    stationarity: float
    primal_feasibility: float
    complementarity: float

    def max(self) -> float:
        return max(self.stationarity, self.primal_feasibility, self.complementarity)

    def __repr__(self) -> str:
        return (f"KKTResiduals(stationarity={self.stationarity:.1e}, primal={self.primal_feasibility:.1e}, "
                f"complementarity={self.complementarity:.1e})")


def kkt_residuals(gradient: Array, C: Array, d: Array, lower: Array, upper: Array, x: Array, y: Array,
                  z: Array) -> KKTResiduals:
    """``KKTResiduals`` of one problem: gradient ∇f(x), y (rows of C,) and z (n,) its multipliers.

    A NaN or infinity anywhere in x, y, z or ∇f gives infinite residuals (never a pass).
    """
    return KKTResiduals(*map(float, kkt_residuals_batch(gradient[None], C[None], d[None], lower, upper, x[None],
                                                        y[None], z[None])[0]))


def kkt_residuals_batch(gradient: Array, C: Array, d: Array, lower: Array, upper: Array, x: Array, y: Array,
                        z: Array) -> Array:
    """(N, 3) stationarity, primal feasibility, complementarity of N problems (``kkt_residuals``).

    Arrays gain a leading frame axis: gradient, x, z (N, n), C (N, k, n), d, y (N, k); the bounds
    are (n,) or (N, n).
    """
    finite = (np.isfinite(x).all(axis=1) & np.isfinite(y).all(axis=1) & np.isfinite(z).all(axis=1)
              & np.isfinite(gradient).all(axis=1))
    with np.errstate(invalid="ignore", over="ignore"):
        cty = (y[:, None, :] @ C)[:, 0]
        dual_scale = np.maximum(1.0, np.maximum(np.abs(gradient).max(axis=1), np.abs(cty).max(axis=1)))
        stationarity = np.abs(gradient + cty + z).max(axis=1) / dual_scale
        x_abs = np.abs(x)
        x_scale = np.maximum(1.0, x_abs.max(axis=1))
        abs_C = np.abs(C)
        moment_scale = np.maximum.reduce([np.abs(d).max(axis=1), (abs_C @ x_abs[:, :, None])[..., 0].max(axis=1),
                                          abs_C.max(axis=(1, 2)), np.full(len(x), np.finfo(float).tiny)])
        balance = np.abs((C @ x[:, :, None])[..., 0] - d).max(axis=1) / moment_scale
        violation = np.maximum(np.maximum(lower - x, x - upper).max(axis=1), 0.0)
        primal = np.maximum(balance, violation / x_scale)
        cap = 1.0 + x_abs
        products = (np.maximum(-z, 0.0) * np.clip(x - lower, 0.0, cap)
                    + np.maximum(z, 0.0) * np.clip(upper - x, 0.0, cap))
        complementarity = products.max(axis=1) / (dual_scale * x_scale)
    out = np.stack([stationarity, primal, complementarity], axis=1)
    out[~finite] = np.inf
    return out


@dataclasses.dataclass
class QPSolution:
    """x, y, z of ``KKTResiduals`` and the iterations that found them ((N,) for a block)."""

    x: Array
    y: Array
    z: Array
    iterations: Array | int


def newton_qp(h: Array, c: Array, C: Array, d: Array, lower: Array, upper: Array, at_lower: Array, at_upper: Array,
              tolerance: float) -> tuple[Array, QPSolution, Array, Array, Array]:
    """N QPs by damped semismooth Newton on their duals (module docstring), from guessed binding sets.

    Arrays: h, c, at_lower, at_upper (N, n), C (N, k, n), d (N, k), bounds (n,).  Returns (accepted
    (N,), the solutions, their KKT residuals (N, 3), the binding sets at_lower, at_upper (N, n)).
    """
    n, k, _ = C.shape
    h_inv = 1.0 / h
    c_over_h = c * h_inv
    C_T = C.transpose(0, 2, 1)
    finite_lower, finite_upper = np.isfinite(lower), np.isfinite(upper)
    at_lower = at_lower & finite_lower
    at_upper = at_upper & finite_upper & ~at_lower
    free = ~(at_lower | at_upper)
    schur = (C * np.where(free, h_inv, 0.0)[:, None, :]) @ C_T
    y = np.zeros((n, k))
    cty = np.zeros_like(h)
    u = -c_over_h
    value = np.full(n, -np.inf)             # φ before the first step, which is therefore taken whole
    settled = np.zeros(n, dtype=bool)
    iterations = np.zeros(n, dtype=int)
    for _ in range(_NEWTON_MAX_ITERATIONS):
        x_bound = np.where(at_lower, lower, np.where(at_upper, upper, 0.0))
        target = _solve_many(schur, -(C @ np.where(free, c_over_h, -x_bound)[:, :, None])[..., 0] - d)
        step = np.where(settled[:, None], 0.0, target - y)
        cty_step = (step[:, None, :] @ C)[:, 0]
        slope = np.einsum("nk,nk->n", step, (schur @ step[:, :, None])[..., 0])
        alpha = np.ones(n)
        for attempt in range(_BACKTRACKS):
            trial_cty = cty + alpha[:, None] * cty_step
            trial_u = -(c + trial_cty) * h_inv
            trial_x = np.clip(trial_u, lower, upper)
            trial = (np.sum(h * trial_x * (0.5 * trial_x - trial_u), axis=1)
                     - np.sum(d * (y + alpha[:, None] * step), axis=1))
            short = (trial < value + _ARMIJO * alpha * slope - 1e-14 * np.abs(value)) & np.isfinite(trial)
            if not short.any() or attempt == _BACKTRACKS - 1:
                break
            alpha = np.where(short, 0.5 * alpha, alpha)
        y = y + alpha[:, None] * step
        cty, u, value = trial_cty, trial_u, trial
        new_lower = finite_lower & (u < lower)
        new_upper = finite_upper & (u > upper)
        iterations += ~settled
        settled |= ((alpha == 1.0) & (new_lower == at_lower).all(axis=1) & (new_upper == at_upper).all(axis=1)
                    | ~np.isfinite(y).all(axis=1))
        if settled.all():
            break
        new_free = ~(new_lower | new_upper)
        # a few columns join or leave the free set: S changes by their outer products, summed per frame
        frame, column = np.nonzero(new_free != free)
        if frame.size:
            cols = C[frame, :, column]
            weight = np.where(new_free[frame, column], 1.0, -1.0) * h_inv[frame, column]
            starts = np.flatnonzero(np.r_[True, frame[1:] != frame[:-1]])
            schur[frame[starts]] += np.add.reduceat((cols * weight[:, None])[:, :, None] * cols[:, None, :], starts)
        at_lower, at_upper, free = new_lower, new_upper, new_free
    x = np.clip(u, lower, upper)
    z = h * (u - x)
    kkt = kkt_residuals_batch(h * x + c, C, d, lower, upper, x, y, z)
    accepted = kkt.max(axis=1) <= min(_DIRECT_KKT_TOLERANCE, tolerance)
    return accepted, QPSolution(x, y, z, iterations), kkt, finite_lower & (u < lower), finite_upper & (u > upper)


def _solve_many(S: Array, r: Array) -> Array:
    """y with S y = r for a stack of symmetric positive definite S; NaN rows where S is singular."""
    try:
        return np.linalg.solve(S, r[..., None])[..., 0]
    except np.linalg.LinAlgError:
        out = np.full(r.shape, np.nan)
        for i in range(len(S)):                 # only when some frame is singular: find which
            try:
                out[i] = np.linalg.solve(S[i], r[i])
            except np.linalg.LinAlgError:
                pass
        return out


def binding_sets(x: Array, lower: Array, upper: Array) -> tuple[Array, Array]:
    """The bounds x sits on, within 10⁻⁷ (1 + |x|)."""
    tol = 1e-7 * (1.0 + np.abs(x))
    at_lower = np.isfinite(lower) & (x - lower <= tol)
    return at_lower, np.isfinite(upper) & (upper - x <= tol) & ~at_lower


class _ProxQP:
    """One ProxSuite dense QP (box constraints, diagonal Hessian) of fixed size, set up once and updated."""

    def __init__(self, n: int, n_eq: int) -> None:
        self.size = (n, n_eq)
        self.qp = proxqp.dense.QP(n, n_eq, 0, True, proxqp.dense.HessianType.Diagonal)
        self.qp.settings.eps_rel = 0.0
        self.qp.settings.initial_guess = proxqp.InitialGuess.EQUALITY_CONSTRAINED_INITIAL_GUESS
        self.hessian = np.zeros((n, n))
        self.equilibrated_for: Array | None = None       # None: not set up (or diverged)

    def solve(self, h: Array, c: Array, C: Array, d: Array, lower: Array, upper: Array,
              patient: bool) -> tuple[QPSolution, bool]:
        """(solution, worth verifying: ProxSuite solved it, or ran out of iterations near its tolerance)."""
        np.fill_diagonal(self.hessian, h)
        scales = np.concatenate([h, np.abs(C).max(axis=0)]) + np.finfo(float).tiny
        if self.equilibrated_for is None:
            self.qp.init(self.hessian, c, C, d, None, None, None, lower, upper)
            self.equilibrated_for = scales
        else:
            # Ruiz equilibration costs as much as a solve: redone only when the scales moved (SQP steps)
            ratio = scales / self.equilibrated_for
            stale = bool(np.any(ratio > _REEQUILIBRATE) or np.any(ratio < 1.0 / _REEQUILIBRATE))
            self.qp.update(H=self.hessian, g=c, A=C, b=d, l_box=lower, u_box=upper, update_preconditioner=stale)
            if stale:
                self.equilibrated_for = scales
        self.qp.settings.max_iter, self.qp.settings.max_iter_in = _PROXQP_ITERATIONS[patient]
        # its residuals are absolute: relative to the moments (N·m), whose scale varies with the frame
        self.qp.settings.eps_abs = _PROXQP_EPS * max(1.0, np.abs(d).max())
        self.qp.solve()
        results = self.qp.results
        solution = QPSolution(results.x.copy(), results.y.copy(), results.z.copy(), int(results.info.iter))
        finite = all(np.all(np.isfinite(a)) for a in (solution.x, solution.y, solution.z))
        if not finite:                           # diverged (seen, rarely, on infeasible QPs): set up afresh
            self.equilibrated_for = None
        # on a degenerate QP ProxSuite can stall a little above its tolerance with an answer that
        # passes the KKT check: verifying it is the test, not ProxSuite's status
        return solution, finite and results.info.status in (proxqp.QPSolverOutput.PROXQP_SOLVED,
                                                             proxqp.QPSolverOutput.PROXQP_MAX_ITER_REACHED)


class Workspace:
    """What one solver reuses from frame to frame: the last binding sets, its ProxSuite QP, the last solution.

    Args:
        warm_start: start each frame from the previous one (its binding sets, its solution for the
            SQP, phase 1 first after an infeasible frame); False solves every frame cold.
        active_set_prediction: try Newton from the previous binding sets before ProxSuite; False
            leaves every QP to ProxSuite (then polished).
    """

    def __init__(self, warm_start: bool = True, active_set_prediction: bool = True) -> None:
        self.warm_start = warm_start
        self.active_set_prediction = active_set_prediction
        self.previous_x: Array | None = None
        self.infeasible = False
        self._sets: tuple[Array, Array] | None = None
        self._proxqp: _ProxQP | None = None

    def __repr__(self) -> str:
        size = "no QP yet" if self._proxqp is None else "QP {}×{}".format(*self._proxqp.size)
        return f"Workspace(warm_start={self.warm_start}, active_set_prediction={self.active_set_prediction}, {size})"

    def solved(self, x: Array, sets: tuple[Array, Array] | None = None) -> None:
        """A frame was solved at x (on these binding sets): the next starts from it."""
        self.previous_x, self.infeasible = x, False
        if sets is not None:
            self._sets = sets

    def predict(self, h: Array, c: Array, C: Array, d: Array, lower: Array, upper: Array,
                tolerance: float) -> tuple[Array, QPSolution, Array, Array, Array] | None:
        """Tier 1 on N frames (arrays as ``newton_qp``), each from the last binding sets; None without them."""
        if not (self.warm_start and self.active_set_prediction and self._sets is not None
                and self._sets[0].size == h.shape[1] and np.all(h > 0.0)):
            return None
        return newton_qp(h, c, C, d, lower, upper, *(np.broadcast_to(s, h.shape) for s in self._sets), tolerance)

    def solve_qp(self, h: Array, c: Array, C: Array, d: Array, lower: Array, upper: Array, tolerance: float,
                 patient: bool = True) -> tuple[QPSolution | None, int]:
        """One QP by the three tiers: (solution whose KKT residuals are below ``tolerance``, or None; iterations).

        ``patient=False`` caps ProxSuite's iterations, for a QP that may well be infeasible.
        """
        iterations = 0
        predicted = self.predict(h[None], c[None], C[None], d[None], lower, upper, tolerance)
        if predicted is not None:
            solution, iterations = self._accept(predicted)
            if solution is not None:
                return solution, iterations
        if self._proxqp is None or self._proxqp.size != C.shape[::-1]:
            self._proxqp = _ProxQP(*C.shape[::-1])
        solution, candidate = self._proxqp.solve(h, c, C, d, lower, upper, patient)
        iterations += solution.iterations
        if np.all(h > 0.0) and np.all(np.isfinite(solution.x)):
            # even an unfinished ProxSuite answer usually names the right binding sets: polishing it is a check
            sets = binding_sets(solution.x, lower, upper)
            polished, its = self._accept(newton_qp(h[None], c[None], C[None], d[None], lower, upper, sets[0][None],
                                                   sets[1][None], tolerance))
            if polished is not None:
                return polished, iterations + its
        if not candidate or kkt_residuals(h * solution.x + c, C, d, lower, upper, solution.x, solution.y,
                                          solution.z).max() > tolerance:
            return None, iterations
        self._sets = binding_sets(solution.x, lower, upper)
        return solution, iterations

    def _accept(self, newton: tuple[Array, QPSolution, Array, Array, Array]) -> tuple[QPSolution | None, int]:
        """A block of one from ``newton_qp``: (its solution, remembering its sets, or None; iterations)."""
        accepted, qp, _, at_lower, at_upper = newton
        iterations = int(qp.iterations[0])
        if not accepted[0]:
            return None, iterations
        self._sets = (at_lower[0], at_upper[0])
        return QPSolution(qp.x[0], qp.y[0], qp.z[0], iterations), iterations
