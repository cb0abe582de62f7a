"""The program every solver minimises, built for N frames at once, and the solve of one frame.

**One program.**  All solvers are the separable convex program, in a dimensionless variable x
(the gains, or a = f / F_max for static optimisation):

    min Σ_m w_m φ(x_m)   s.t.   C x = d,   l ≤ x ≤ u,      C = A diag(s),   d = b − A f₀,

with s the force per unit of x (F, F_active or F_max), f₀ the force x does not scale (0 or
F_passive), w the weights (F, F_active or 1) and φ the per-muscle cost.  An element with w_m = 0
has a zero column in C: it is decoupled, and its x is φ's minimiser.  The quadratic costs
(eq 3.31, bounded gains, Σ a²) are one QP with h = 2w, c = −2w or 0 (``kernel``).

**The symmetric cost** (section 4.4.2).  Since (1 − 1/g)² = (1 − g)²/g², the second term dominates
exactly when g < 1:

    φ(g) = (1 − g)²  for g ≥ 1,     φ(g) = (1/g − 1)²  for 0 < g < 1,     φ(1/g) = φ(g);
    φ'(g) = 2(g − 1)  or  2(g − 1)/g³     (both 0 at g = 1: φ is C¹),
    φ''(g) = 2        or  (6 − 4g)/g⁴     (both 2 at g = 1: φ is C², φ'' Lipschitz).

(6 − 4g)/g⁴ decreases on (0, 1) (its derivative is (12g − 24)/g⁵ < 0), so φ'' ≥ 2 on g > 0: φ is
strongly convex (modulus 2) even though (1 − 1/g)² alone is not convex beyond g = 3/2, and it grows
as 1/g² as g → 0⁺, so g ≥ 0 never binds.  The weighted sum is strongly convex under linear
constraints: the minimiser is unique.  It is found by Newton's method with exact Hessian (SQP):
each step minimises the second-order model subject to the exact balance and bounds (a QP of the
kernel's form) within a multiplicative trust region x ≥ x_k/4 (the model underestimates the cost of
lowering a gain), then Armijo backtracking.  The first step, from g = 1 or the previous frame's
gains, is the eq 3.31 QP itself and makes the iterate feasible; every later one is feasible, the
model Hessian is ≥ 2 diag(w) and bounded on the level set, so the iteration converges globally, and
quadratically near the solution.  It stops when the KKT residuals of the symmetric problem, with the
multipliers of the last QP, are below 10⁻² of the tolerance.  g is kept ≥ 10⁻⁶ (never binding).

**The cubic cost** (Crowninshield and Brand 1981).  F_max = σ_max PCSA with one σ_max (Table 3.6),
so Σ (f/PCSA)³ = σ_max³ Σ a³.  a³ is convex and C² on a ≥ 0 but φ'' = 6a vanishes at 0: the
model's curvature is floored at 6·10⁻³ (strictly convex, well-scaled QPs; the floor shapes the
steps, not the KKT test that ends them).  The same SQP, started from the Σ a² solution.

**Infeasible frames.**  When no QP answer passes the KKT check, the minimal residual is computed,

    phase 1:   min ½‖r‖²  s.t.  C x − r = d,  l ≤ x ≤ u         (r unique: a convex projection)

by Stark and Parker's bounded-variable least squares (scipy's ``bvls``), checked by its KKT
conditions (y = r, z = −Cᵀr of the right sign on the bound elements).  If r is within
``moment_tolerance_Nm`` the frame is feasible after all: solved again cold and patient, a
ConvergenceError if that fails too.  Otherwise the status is "infeasible" (the phase-1 point), or
with ``soft=True`` "soft", the cost minimised among the points of that residual (lexicographic):

    phase 2:   min Σ w φ(x)  s.t.  C x = C x₁,  l ≤ x ≤ u,

without its degeneracy (``_lexicographic``).  After an infeasible frame a warm solver computes
phase 1 first: ProxSuite would spend most of the frame's time proving infeasibility again.
"""

from __future__ import annotations

import dataclasses
from typing import Any, Callable, NamedTuple

import numpy as np
from scipy import optimize

from ..exceptions import ConvergenceError, InvalidInputError
from .kernel import QPSolution, Workspace, binding_sets, kkt_residuals, kkt_residuals_batch

Array = np.ndarray

SYMMETRIC_GAIN_FLOOR = 1e-6
CUBIC_CURVATURE_FLOOR = 1e-3
_SQP_MAX_ITERATIONS = 200
_TRUST_REGION_FACTOR = 0.25
_ARMIJO = 1e-4


@dataclasses.dataclass(frozen=True)
class Cost:
    """A per-muscle convex cost φ(x): its value, gradient and model curvature (vectorised)."""

    name: str
    value: Callable[[Array], Array] = dataclasses.field(repr=False)
    gradient: Callable[[Array], Array] = dataclasses.field(repr=False)
    curvature: Callable[[Array], Array] = dataclasses.field(repr=False)
    quadratic: bool = False
    positive_domain: bool = False               # φ → ∞ as x → 0⁺
    minimiser: float = 0.0


def _symmetric_value(x: Array) -> Array:
    with np.errstate(divide="ignore"):
        below = (1.0 / x - 1.0) ** 2
    return np.where(x >= 1.0, (1.0 - x) ** 2, np.where(x > 0.0, below, np.inf))


def _symmetric_derivatives(x: Array, order: int) -> Array:
    xs = np.maximum(x, SYMMETRIC_GAIN_FLOOR)
    return np.where(x >= 1.0, 2.0 * (x - 1.0), 2.0 * (xs - 1.0) / xs**3) if order == 1 else \
        np.where(x >= 1.0, 2.0, (6.0 - 4.0 * xs) / xs**4)


GAIN_DEVIATION = Cost("(1 - g)^2", lambda x: (1.0 - x) ** 2, lambda x: 2.0 * (x - 1.0),
                      lambda x: np.full_like(x, 2.0), quadratic=True, minimiser=1.0)
SYMMETRIC_GAIN_DEVIATION = Cost("max{(1 - g)^2, (1 - 1/g)^2}", _symmetric_value,
                                lambda x: _symmetric_derivatives(x, 1), lambda x: _symmetric_derivatives(x, 2),
                                positive_domain=True, minimiser=1.0)
SQUARED_FRACTION = Cost("a^2", lambda x: x * x, lambda x: 2.0 * x, lambda x: np.full_like(x, 2.0), quadratic=True)
CUBED_FRACTION = Cost("a^3", lambda x: np.where(x >= 0.0, x**3, np.inf), lambda x: 3.0 * x * x,
                      lambda x: 6.0 * np.maximum(x, CUBIC_CURVATURE_FLOOR))


@dataclasses.dataclass(frozen=True)
class Options:
    """A solver's options.

    Attributes:
        bounds: (lower, upper) on the variable, scalars or (n_m,) arrays; None: the solver's default.
        gain_active_only: f = g ∘ (F − F_passive) + F_passive instead of g ∘ F (gain solvers).
        soft: on an infeasible frame, minimise the residual then the cost (status "soft").
        kkt_tolerance: the relative KKT residual below which a frame is "solved".
        moment_tolerance_Nm: the moment residual above which a frame is infeasible (N·m).
    """

    bounds: tuple[Any, Any] | None = None
    gain_active_only: bool = False
    soft: bool = False
    kkt_tolerance: float = 1e-7
    moment_tolerance_Nm: float = 1e-6


_FRAME_FIELDS = ("weight", "C", "d", "scale", "offset", "moment_arm_m", "target_moment_Nm")


@dataclasses.dataclass
class Program:
    """min Σ w φ(x) s.t. C x = d, lower ≤ x ≤ upper, with forces f = offset + scale ∘ x (module docstring).

    The frame arrays (weight, scale, offset (N, n_m), C, moment_arm_m (N, k, n_m), d,
    target_moment_Nm (N, k)) have a leading frame axis, or none for one frame (``program[i]``);
    the bounds are (n_m,).
    """

    solver: str
    cost: Cost
    companion: Cost | None          # the quadratic cost whose solution starts the SQP
    is_gain: bool
    lower: Array
    upper: Array
    weight: Array
    C: Array
    d: Array
    scale: Array
    offset: Array
    moment_arm_m: Array
    target_moment_Nm: Array

    def __getitem__(self, frames: Any) -> Program:
        return dataclasses.replace(self, **{f: getattr(self, f)[frames] for f in _FRAME_FIELDS})

    @property
    def model_weight(self) -> Array:
        # w = 0 only for decoupled elements (zero column of C): any weight gives them x = minimiser
        return np.where(self.weight > 0.0, self.weight, 1.0)

    def quadratic(self) -> tuple[Array, Array]:
        """h, c of a quadratic cost's QP, ½ xᵀdiag(h)x + cᵀx."""
        w, zero = self.model_weight, np.zeros_like(self.weight)
        return w * self.cost.curvature(zero), w * self.cost.gradient(zero)

    def objective(self, x: Array) -> Array:
        return np.sum(self.weight * self.cost.value(x), axis=-1)

    def gradient(self, x: Array) -> Array:
        return self.model_weight * self.cost.gradient(x)

    def force_N(self, x: Array) -> Array:
        return self.offset + self.scale * x

    def moment_residual_Nm(self, x: Array) -> Array:
        return (self.moment_arm_m @ self.force_N(x)[..., None])[..., 0] - self.target_moment_Nm


def _array(value: Any, field: str, shapes: tuple[tuple[int, ...], ...]) -> Array:
    a = np.asarray(value, dtype=float)
    if a.shape not in shapes:
        raise InvalidInputError(field, f"shape {a.shape}, expected {shapes[-1]}")
    if not np.all(np.isfinite(a)):
        raise InvalidInputError(field, "contains NaN or infinite values")
    return np.broadcast_to(a, shapes[-1])


def _forces(value: Any, field: str, n: int, m: int) -> Array:
    if value is None:
        raise InvalidInputError(field, "required by this solver")
    f = _array(value, field, ((m,), (n, m)))
    if np.any(f < 0.0):
        raise InvalidInputError(field, "muscle forces must be ≥ 0")
    return f


def build_program(solver: str, cost: Cost, companion: Cost | None, is_gain: bool, moment_arm_m: Any,
                  target_moment_Nm: Any, force_N: Any, passive_force_N: Any, options: Options) -> Program:
    """N frames' programs: A (N, k, n_m), b (N, k), force_N (the EMG-predicted F of a gain solver, or
    F_max) and passive_force_N ((n_m,) or (N, n_m)); InvalidInputError for what no solver accepts."""
    A = np.asarray(moment_arm_m, dtype=float)
    if A.ndim != 3 or 0 in A.shape:
        raise InvalidInputError("moment_arm_m", f"expected (n_rot, n_muscle) per frame, got shape {A.shape}")
    n, k, m = A.shape
    A = _array(A, "moment_arm_m", (A.shape,))
    b = _array(target_moment_Nm, "target_moment_Nm", ((n, k),))
    total = _forces(force_N, "force_N" if is_gain else "max_force_N", n, m)
    passive = None if passive_force_N is None else _forces(passive_force_N, "passive_force_N", n, m)
    scale, offset, weight = total, np.zeros((n, m)) if passive is None else passive, np.ones((n, m))
    if is_gain:
        if passive is not None and np.any(passive > total * (1 + 1e-12) + 1e-12):
            raise InvalidInputError("passive_force_N", "exceeds force_N (the total) for some elements")
        if options.gain_active_only and passive is None:
            raise InvalidInputError("passive_force_N", "gain_active_only needs the passive part of force_N")
        if options.gain_active_only:
            scale = np.maximum(total - passive, 0.0)
        else:
            offset = np.zeros((n, m))
        weight = scale
    try:
        lo, hi = options.bounds
    except (TypeError, ValueError):
        raise InvalidInputError("bounds", f"expected (lower, upper), got {options.bounds!r}") from None
    lower = np.broadcast_to(np.asarray(lo, dtype=float), (m,)).copy()
    upper = np.broadcast_to(np.asarray(hi, dtype=float), (m,)).copy()
    if np.any(np.isnan(lower)) or np.any(np.isnan(upper)) or np.any(lower > upper):
        raise InvalidInputError("bounds", "need lower ≤ upper for every element")
    if np.any(lower < 0.0):
        raise InvalidInputError("bounds", "a negative lower bound would let a muscle push")
    if cost.positive_domain:
        lower = np.maximum(lower, SYMMETRIC_GAIN_FLOOR)
        if np.any(lower > upper):
            raise InvalidInputError("bounds", f"the symmetric cost needs gains ≥ {SYMMETRIC_GAIN_FLOOR}")
    return Program(solver, cost, companion, is_gain, lower, upper, weight, A * scale[:, None, :],
                   b - (A @ offset[:, :, None])[..., 0], scale, offset, A, b)


class Frame(NamedTuple):
    """One frame's answer in the program's variable: status, x, moment multipliers y, KKT residuals (3,)."""

    status: str
    x: Array
    y: Array
    kkt: Array
    iterations: int
    qp_solves: int


class _Minimum(NamedTuple):
    x: Array
    qp: QPSolution
    iterations: int
    solves: int


def _sqp(program: Program, workspace: Workspace, x: Array, feasible: bool, tolerance: float) -> _Minimum | None:
    """SQP with exact Hessian (module docstring) from x; None if the program is infeasible."""
    cost, w = program.cost, program.model_weight
    x = np.clip(x, program.lower, program.upper)
    iterations = solves = 0

    def kkt(qp: QPSolution) -> float:
        return kkt_residuals(w * cost.gradient(x), program.C, program.d, program.lower, program.upper, x, qp.y,
                             qp.z).max()

    for _ in range(_SQP_MAX_ITERATIONS):
        g, h = w * cost.gradient(x), w * cost.curvature(x)
        # from an infeasible x: the step within the trust region, then (if that is infeasible) without
        for lower in ([np.maximum(program.lower, _TRUST_REGION_FACTOR * x)] if cost.positive_domain else []) + \
                [program.lower]:
            qp, its = workspace.solve_qp(h, g - h * x, program.C, program.d, lower, program.upper, tolerance,
                                         patient=feasible)
            iterations, solves = iterations + its, solves + 1
            if qp is not None or feasible:
                break
        if qp is None:
            if feasible:
                raise ConvergenceError(f"SQP on {cost.name}: the QP model at a feasible point failed")
            return None
        step = qp.x - x
        if not feasible:
            x, feasible = qp.x, True
            continue
        slope = float(g @ step)
        f0 = float(np.sum(w * cost.value(x)))
        alpha = 1.0
        # near the solution the decrease is below the rounding of f: the full step is then the Newton step
        if slope < -1e-14 * (1.0 + abs(f0)):
            while np.sum(w * cost.value(x + alpha * step)) > f0 + _ARMIJO * alpha * slope and alpha > 1e-10:
                alpha *= 0.5
        x = x + alpha * step
        if alpha == 1.0 and (kkt(qp) <= 1e-2 * tolerance or not np.any(step)):
            return _Minimum(x, qp, iterations, solves)
    if kkt(qp) <= tolerance:
        return _Minimum(x, qp, iterations, solves)
    raise ConvergenceError(f"SQP on {cost.name}: no convergence in {_SQP_MAX_ITERATIONS} Newton steps")


def _minimise(program: Program, workspace: Workspace, x0: Array, feasible: bool, tolerance: float,
              companion_start: bool = False) -> _Minimum | None:
    """The program's cost: one QP for a quadratic cost, SQP otherwise (from the companion's solution with
    ``companion_start``); None if infeasible."""
    if program.cost.quadratic:
        qp, its = workspace.solve_qp(*program.quadratic(), program.C, program.d, program.lower, program.upper,
                                     tolerance, patient=feasible)
        return None if qp is None else _Minimum(qp.x, qp, its, 1)
    iterations = solves = 0
    if companion_start and program.companion is not None:
        start = _minimise(dataclasses.replace(program, cost=program.companion), workspace, x0, feasible, tolerance)
        if start is None:
            return None
        x0, feasible, iterations, solves = start.x, True, start.iterations, start.solves
    out = _sqp(program, workspace, x0, feasible, tolerance)
    return None if out is None else out._replace(iterations=out.iterations + iterations, solves=out.solves + solves)


def solve_frame(program: Program, options: Options, workspace: Workspace) -> Frame:
    """One frame (a program without frame axis): "solved", "infeasible" or "soft" (module docstring)."""
    tolerance, n = options.kkt_tolerance, program.weight.size
    # within a stretch of frames beyond the muscles' reach the minimal residual comes first
    phase1 = _minimal_residual(program, tolerance) if workspace.warm_start and workspace.infeasible else None
    if phase1 is None or _balanced(program, phase1, options):
        previous = workspace.previous_x
        cold = not (workspace.warm_start and previous is not None and previous.size == n)
        out = _minimise(program, workspace, np.full(n, program.cost.minimiser) if cold else previous, False,
                        tolerance, companion_start=cold and not program.cost.positive_domain)
        frame = _verified(program, out, options, phase1)
        if frame is not None:
            workspace.solved(frame.x)
            return frame
        phase1 = phase1 or _minimal_residual(program, tolerance)
        phase1 = phase1._replace(qp_solves=phase1.qp_solves + 1)         # with the hard QP that failed
    if _balanced(program, phase1, options):
        # the balance can be met: the hard solve failed on its own; once more, cold and patient
        frame = _verified(program, _minimise(program, Workspace(warm_start=False), phase1.x, True, tolerance,
                                             companion_start=True), options, phase1)
        if frame is None:
            raise ConvergenceError(f"{program.solver}: the moment balance can be met but no solution passed the "
                                   "KKT check")
        workspace.solved(frame.x)
        return frame
    workspace.infeasible = True
    return _lexicographic(program, phase1, tolerance) if options.soft else phase1


def _verified(program: Program, out: _Minimum | None, options: Options, before: Frame | None) -> Frame | None:
    """The solved frame, if its KKT residuals and moment residual pass (counting the work ``before`` it)."""
    if out is None:
        return None
    # ProxSuite's answers (those not polished) may cross a bound by its tolerance: no pushing muscle
    x = np.clip(out.x, program.lower, program.upper)
    kkt = kkt_residuals_batch(program.gradient(x)[None], program.C[None], program.d[None], program.lower,
                              program.upper, x[None], out.qp.y[None], out.qp.z[None])[0]
    if kkt.max() > options.kkt_tolerance or np.abs(program.moment_residual_Nm(x)).max() > options.moment_tolerance_Nm:
        return None
    iterations, solves = (0, 0) if before is None else (before.iterations, before.qp_solves)
    return Frame("solved", x, out.qp.y, kkt, iterations + out.iterations, solves + out.solves)


def _balanced(program: Program, phase1: Frame, options: Options) -> bool:
    return bool(np.abs(program.C @ phase1.x - program.d).max() <= options.moment_tolerance_Nm)


def _minimal_residual(program: Program, tolerance: float) -> Frame:
    """Phase 1 by BVLS: the "infeasible" frame at x₁, y = r, with the KKT residuals of phase 1 in (x, r)."""
    C, d, lower, upper = program.C, program.d, program.lower, program.upper
    k = d.size
    lsq = optimize.lsq_linear(C, d, bounds=(lower, upper), method="bvls", tol=1e-13, lsq_solver="exact")
    x = np.clip(lsq.x, lower, upper)
    r = C @ x - d
    z = np.where(np.logical_or(*binding_sets(x, lower, upper)), -(C.T @ r), 0.0)
    # min ½‖r‖² s.t. C x − r = d: gradient (0, r), multipliers y = r and (z, 0)
    kkt = kkt_residuals_batch(np.concatenate([np.zeros_like(x), r])[None], np.hstack([C, -np.eye(k)])[None], d[None],
                              np.concatenate([lower, np.full(k, -np.inf)]), np.concatenate([upper, np.full(k, np.inf)]),
                              np.concatenate([x, r])[None], r[None], np.concatenate([z, np.zeros(k)])[None])[0]
    if not kkt.max() <= tolerance:
        raise ConvergenceError(f"{program.solver}: the minimal-residual problem (phase 1) failed")
    return Frame("infeasible", x, r, kkt, int(lsq.nit), 1)


def _lexicographic(program: Program, phase1: Frame, tolerance: float) -> Frame:
    """Phase 2: min Σ w φ(x) over the points of minimal residual, x₁ one of them.

    The minimal residual r* = C x₁ − d is unique, so is the multiplier of phase 1, y = r*, and so
    z = −Cᵀr*: an element with z_m ≠ 0 sits on its bound in every minimal-residual point
    (complementarity) and is pinned there.  The others move subject to C_F x_F = C_F x₁_F, written
    on an orthonormal basis Q of range(C_F) (Qᵀ C_F x_F = Qᵀ C_F x₁_F: as many rows as the rank,
    independent, where C x = C x₁ itself is degenerate).  The residual stays r* exactly.
    """
    x1 = phase1.x
    g = program.C.T @ (program.C @ x1 - program.d)
    free = np.abs(g) <= 1e-8 * np.abs(g).max()
    basis, singular, _ = np.linalg.svd(program.C[:, free], full_matrices=False)
    basis = basis[:, singular > 1e-12 * max(singular.max(initial=0.0), np.finfo(float).tiny)]
    x = x1.copy()
    if not np.any(free) or basis.shape[1] == 0:
        x[free] = np.clip(program.cost.minimiser, program.lower[free], program.upper[free])
        return Frame("soft", x, np.zeros(program.d.size), np.zeros(3), phase1.iterations, phase1.qp_solves)
    sub_C = basis.T @ program.C[:, free]
    sub = dataclasses.replace(program, weight=program.weight[free], C=sub_C, d=sub_C @ x1[free],
                              lower=program.lower[free], upper=program.upper[free], scale=program.scale[free],
                              offset=program.offset[free], moment_arm_m=program.moment_arm_m[:, free])
    # a QP of this frame's own size: a passing workspace
    out = _minimise(sub, Workspace(warm_start=False), x1[free], True, tolerance, companion_start=True)
    if out is None:
        raise ConvergenceError(f"{program.solver}: phase 2 of the soft solve failed")
    x[free] = np.clip(out.x, sub.lower, sub.upper)
    kkt = kkt_residuals_batch(sub.gradient(x[free])[None], sub_C[None], sub.d[None], sub.lower, sub.upper,
                              x[free][None], out.qp.y[None], out.qp.z[None])[0]
    return Frame("soft", x, basis @ out.qp.y, kkt, phase1.iterations + out.iterations,
                 phase1.qp_solves + out.solves)
