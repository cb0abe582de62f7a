"""Muscle forces from net moments: the indeterminacy solvers of section 3.4 (eq 3.29-3.31).

Every solver answers one question per frame: which muscle element forces balance the moments the
muscles must supply on the rotary DOF (eq 3.30)?

    A f = b,   A = −(∂ℓ/∂q_rot)ᵀ   (n_rot × n_m, N·m per N of tension: the rotational rows of −J_mᵀ),
               b = τ_rot − τ_lig,rot − τ_disc   (N·m)

The solvers, chosen by name (the qpsolvers way: adding one adds a function to ``SOLVERS``):

=============================  =================================================================
``emg_assisted``               min Σ (1 − g_m)² F_m  s.t.  A (g ∘ F) = b, g ≥ 0          (eq 3.31)
``emg_assisted_bounded``       the same with 0.5 ≤ g ≤ 1.5 (Gagnon et al. 2011, section 3.4.1)
``emg_assisted_symmetric``     min Σ F_m max{(1 − g_m)², (1 − 1/g_m)²}             (section 4.4.2)
``static_optimization``        min Σ (f_m / F_max,m)²  s.t.  A f = b, 0 ≤ f ≤ F_max    (no EMG)
``static_optimization_cubic``  min Σ (f_m / PCSA_m)³  s.t.  A f = b, f ≥ 0 (Crowninshield-Brand)
=============================  =================================================================

F is the EMG-predicted force of each element (N).  With ``gain_active_only=True`` the gain scales
only its active part: f = g ∘ F_active + F_passive, and the weights are F_active.

**One program.**  All five are the separable convex program, in a dimensionless variable x (the
gains, or f / F_max for static optimisation):

    min Σ_m w_m φ(x_m)   s.t.   C x = d,   l ≤ x ≤ u,      C = A diag(s),   d = b − A f₀,

with s the force per unit of x (F, F_active or F_max), f₀ the force x does not scale (0 or
F_passive), w the weights (F, F_active or 1) and φ the per-muscle cost.  An element with w_m = 0
has a zero column in C: it is decoupled, and its gain is φ's minimiser, 1.

**Quadratic costs** (eq 3.31, bounded gains, Σ a²) are one QP with a diagonal Hessian:

    min ½ xᵀ diag(h) x + cᵀx   s.t.   C x = d,   l ≤ x ≤ u       (h = 2w, c = −2w or 0).

A ``Workspace`` (one per frame sequence, held by ``Solver``) solves it in three tiers:

1. *the previous frame's active set* (warm start): with diag(h) > 0, the QP restricted to a guess
   of the binding bounds is one n_rot × n_rot Schur-complement solve,

       S = C_F diag(1/h_F) C_Fᵀ,   S y = −C_F (c_F / h_F) − d',   x_F = −(c_F + C_Fᵀ y) / h_F,

   (F the free elements, d' the moment left after the bound elements), followed by at most
   eight primal-dual active-set updates (Hintermüller, Ito and Kunisch 2002: release a bound
   whose multiplier has the wrong sign, add a violated one).  The answer is kept only if its KKT
   residuals (below) are under 1e-10, the sign of the bound multipliers included, which for a
   convex problem proves it optimal;
2. otherwise *ProxSuite* (``proxqp.dense``, box constraints, diagonal Hessian, tolerance 1e-9 of
   the moment scale): one QP object per problem size, built once and updated frame after frame
   (``qp.update``, re-equilibrated only when h or C moved by 4×), warm-started from its previous
   solution when that is the previous QP's (frames-old iterates are a bad start: a cold start
   then); a QP that may be infeasible gets 100 iterations (ProxSuite's infeasibility certificate
   can miss), any other 300;
3. ProxSuite's answer is *polished* by the same direct solve on the active set it identified
   (tried even when ProxSuite stopped short: the active set is usually right by then).

A frame is "solved" only if the KKT residuals of its own problem are below ``kkt_tolerance`` and
its moment residual below ``moment_tolerance_Nm``; nothing is taken on a solver's word.

**Many frames at once** (``Solver.solve_batch``, what ``run_trial`` uses): tier 1 vectorised over
blocks of ten frames, each frame started from the binding set of the last frame before its block
(the Schur complements updated by the columns that change); the frames on which those updates
cycle go to a damped Newton method on the dual, which converges where they do not (with diag(h) > 0
the primal point of given multipliers is explicit, ``_dual_newton_batch``); only a frame neither
settles goes through tiers 2-3 and the infeasible and soft paths one by one.

**The symmetric cost** (section 4.4.2).  Since (1 − 1/g)² = (1 − g)²/g², the second term dominates
exactly when g < 1:

    φ(g) = (1 − g)²  for g ≥ 1,     φ(g) = (1/g − 1)²  for 0 < g < 1,     φ(1/g) = φ(g);
    φ'(g) = 2(g − 1)  or  2(g − 1)/g³     (both 0 at g = 1: φ is C¹),
    φ''(g) = 2        or  (6 − 4g)/g⁴     (both 2 at g = 1: φ is C², φ'' Lipschitz).

(6 − 4g)/g⁴ decreases on (0, 1) (its derivative is (12g − 24)/g⁵ < 0), so φ'' ≥ 2 on g > 0: φ is
strongly convex (modulus 2) even though (1 − 1/g)² alone is not convex beyond g = 3/2, and it grows
as 1/g² as g → 0⁺, so g ≥ 0 never binds and every gain stays positive.  The weighted sum is
strongly convex under linear constraints: the minimiser is unique.  It is found by Newton's method
with exact Hessian (SQP): each step minimises the second-order model subject to the exact moment
balance and bounds (a QP of the same structure, solved by the same three tiers), with a
multiplicative trust region x ≥ x_k/4, because the model underestimates the cost of lowering a gain
and its step could cross zero, then Armijo backtracking.  The first step, from g = 1 (or the
previous frame's gains), is the eq 3.31 QP itself (the model at g = 1 is (1 − g)²) within the trust
region (without it if that is infeasible) and makes the iterate feasible; every later iterate is
feasible, the model Hessian is ≥ 2 diag(w) and bounded on the level set (φ → ∞ at 0), so the
iteration converges globally, and quadratically near the solution (exact, Lipschitz Hessian).  It
stops when the KKT residuals of the symmetric problem itself, with the multipliers of the last QP,
are below 1e-2 of the tolerance.  g is kept ≥ 1e-6 (a cost of 10¹² F_m there): a bound that never
binds in practice.

**The cubic cost** (Crowninshield and Brand 1981).  F_max = σ_max PCSA with one σ_max for every
muscle (Table 3.6), so Σ (f/PCSA)³ = σ_max³ Σ (f/F_max)³: the variable is a = f/F_max and the
reported objective Σ a³.  a³ is convex on a ≥ 0 and C², but φ'' = 6a vanishes at 0, so the
model's curvature is floored at 6·10⁻³ (the QPs stay strictly convex and well scaled; the floor
shapes the steps of elements below a = 10⁻³, not the KKT test that ends the iteration).  The
same SQP, started cold from the Σ a² solution.

**Infeasible frames.**  When the moment balance cannot be met within the bounds (no QP answer
passes the KKT check), the minimal residual is computed:

    phase 1:   min ½‖r‖²  s.t.  C x − r = d,  l ≤ x ≤ u         (r unique: a convex projection)

a bounded-variable least-squares problem, solved by active-set iterations from the previous
phase-1 point or else by Stark and Parker's BVLS (``_minimal_residual``), and checked by its KKT
conditions (y = r, z = −Cᵀr of the right sign on the bound elements).

If that residual is below ``moment_tolerance_Nm`` the frame is feasible after all: it is solved
again cold with a patient ProxSuite, and a ConvergenceError raised if that fails too.  Otherwise
the status is "infeasible" and the result holds the phase-1 point x₁ and its true residual.
With ``soft=True`` a second phase minimises the cost among the points of that residual
(lexicographic, two stages):

    phase 2:   min Σ w φ(x)  s.t.  C x = C x₁,  l ≤ x ≤ u,

written without its degeneracy: the elements whose phase-1 multiplier z_m is nonzero sit on
their bound in every minimal-residual point and are pinned there, and the equality is taken on
an orthonormal basis of the range of the other columns (see ``_lexicographic``).  The status is
then "soft".  After an infeasible frame a warm-started solver computes phase 1 first, and the
hard problem only if phase 1 finds the balance feasible: ProxSuite spends most of an infeasible
frame's time proving infeasibility (and, rarely, diverges while at it: a diverged QP, NaN
included, never passes the KKT check and is set up afresh).

**KKT residuals** (``KKTResiduals``) are reported for the problem actually solved (the hard
problem, phase 1 or phase 2), in ProxSuite's sign convention ∇f + Cᵀy + z = 0 with z ≤ 0 where a
lower bound binds and z ≥ 0 where an upper one does, and are relative (see the class).

``reference_solve`` solves the same problems with scipy (SLSQP, ``trust-constr`` in soft mode,
``lsq_linear``'s trust-region reflective method for the minimal residual), the generic solvers
the thesis used CVXPY for: the reference the fast path is verified against.
"""

from __future__ import annotations

import dataclasses
import inspect
from typing import Any, Callable

import numpy as np
import scipy.linalg
from proxsuite import proxqp
from scipy import optimize, sparse

from ..exceptions import ConvergenceError, InvalidInputError

Array = np.ndarray

#: A frame's status; "failed" only from ``Solver.solve_batch`` (and run_trial): the solver did not finish it.
STATUSES = ("solved", "infeasible", "soft", "failed")
GAGNON_GAIN_BOUNDS = (0.5, 1.5)
SYMMETRIC_GAIN_FLOOR = 1e-6
CUBIC_CURVATURE_FLOOR = 1e-3
_DIRECT_KKT_TOLERANCE = 1e-10
_ACTIVE_SET_MAX_ITERATIONS = 8
_PROXQP_EPS = 1e-9
# (outer, inner) iteration caps: a QP that may be infeasible, one that is not; a warm start
_PROXQP_ITERATIONS = {False: (100, 200), True: (300, 300)}
_PROXQP_WARM_ITERATIONS = (10, 10)
_SQP_MAX_ITERATIONS = 200
_TRUST_REGION_FACTOR = 0.25
_REEQUILIBRATE = 4.0
_ARMIJO = 1e-4


@dataclasses.dataclass(frozen=True)
class KKTResiduals:
    """First-order optimality of (x, y, z) for min f(x) s.t. C x = d, l ≤ x ≤ u; dimensionless.

    With ∇f + Cᵀy + z = 0 (z ≤ 0 at a binding lower bound, z ≥ 0 at a binding upper bound) and
    the dual scale s_d = max(1, ‖∇f‖∞, ‖Cᵀy‖∞):

    * stationarity = ‖∇f + Cᵀy + z‖∞ / s_d;
    * primal_feasibility = max of ‖C x − d‖∞ / max(‖d‖∞, ‖|C| |x|‖∞, max|C|) (the moment residual
      relative to the largest moment on either side of the balance, or that one element makes at
      x = 1) and of the bound violation / max(1, ‖x‖∞);
    * complementarity = max_m (z⁻_m (x_m − l_m) + z⁺_m (u_m − x_m)) / (s_d max(1, ‖x‖∞)), with each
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


@dataclasses.dataclass
class SolverResult:
    """The answer of one frame.

    Attributes:
        solver: the solver's name.
        status: "solved" (moment balance met, KKT verified), "infeasible" (the balance cannot be met
            within the bounds: the fields hold the minimal-residual point) or "soft" (the same,
            then the cost minimised among the minimal-residual points).
        gain: (n_m,) gains g (None for static optimisation).
        force_N: (n_m,) muscle element forces f (N), passive part included.
        moment_residual_Nm: (n_rot,) A f − b (N·m), of the forces returned.
        objective: the cost at the solution (N for the EMG-assisted costs, dimensionless for
            static optimisation).
        iterations: ProxSuite iterations over all QPs of the frame; a direct solve on the
            predicted active set counts as one.
        qp_solves: number of QPs solved (1 for the quadratic costs, one per Newton step otherwise).
        kkt: the KKT residuals of the problem solved.
        moment_multiplier: (n_rot,) the multipliers y of the moment balance (∂ objective / ∂ b up
            to sign: −y is the marginal cost of one more N·m on each DOF).
    """

    solver: str
    status: str
    gain: np.ndarray | None
    force_N: np.ndarray
    moment_residual_Nm: np.ndarray
    objective: float
    iterations: int
    qp_solves: int
    kkt: KKTResiduals
    moment_multiplier: np.ndarray

    @property
    def moment_residual_max_Nm(self) -> float:
        """max |A f − b| (N·m)."""
        return float(np.max(np.abs(self.moment_residual_Nm), initial=0.0))

    @property
    def solved(self) -> bool:
        return self.status == "solved"

    def __repr__(self) -> str:
        gains = "" if self.gain is None else f", gains {self.gain.min():.3g}..{self.gain.max():.3g}"
        return (f"SolverResult({self.solver}: {self.status}, {self.force_N.size} elements, "
                f"Σf = {self.force_N.sum():.1f} N{gains}, residual {self.moment_residual_max_Nm:.1e} N·m, "
                f"objective {self.objective:.6g}, {self.iterations} iterations in {self.qp_solves} QP)")


class _Cost:
    """A per-muscle convex cost φ(x): value, gradient, model curvature (all vectorised)."""

    name = "cost"
    quadratic = False
    positive_domain = False
    minimiser = 0.0

    def value(self, x: np.ndarray) -> np.ndarray:
        raise NotImplementedError

    def gradient(self, x: np.ndarray) -> np.ndarray:
        raise NotImplementedError

    def curvature(self, x: np.ndarray) -> np.ndarray:
        raise NotImplementedError


class _GainDeviation(_Cost):
    """(1 − g)² (eq 3.31)."""

    name = "(1 - g)^2"
    quadratic = True
    minimiser = 1.0

    def value(self, x: np.ndarray) -> np.ndarray:
        return (1.0 - x) ** 2

    def gradient(self, x: np.ndarray) -> np.ndarray:
        return 2.0 * (x - 1.0)

    def curvature(self, x: np.ndarray) -> np.ndarray:
        return np.full_like(x, 2.0)


class _SymmetricGainDeviation(_Cost):
    """max{(1 − g)², (1 − 1/g)²} (section 4.4.2): (1 − g)² above 1, (1/g − 1)² below."""

    name = "max{(1 - g)^2, (1 - 1/g)^2}"
    positive_domain = True
    minimiser = 1.0

    def value(self, x: np.ndarray) -> np.ndarray:
        with np.errstate(divide="ignore"):
            below = (1.0 / x - 1.0) ** 2
        return np.where(x >= 1.0, (1.0 - x) ** 2, np.where(x > 0.0, below, np.inf))

    def gradient(self, x: np.ndarray) -> np.ndarray:
        xs = np.maximum(x, SYMMETRIC_GAIN_FLOOR)
        return np.where(x >= 1.0, 2.0 * (x - 1.0), 2.0 * (xs - 1.0) / xs**3)

    def curvature(self, x: np.ndarray) -> np.ndarray:
        xs = np.maximum(x, SYMMETRIC_GAIN_FLOOR)
        return np.where(x >= 1.0, 2.0, (6.0 - 4.0 * xs) / xs**4)


class _SquaredFraction(_Cost):
    """a², a = f / F_max (static optimisation)."""

    name = "a^2"
    quadratic = True

    def value(self, x: np.ndarray) -> np.ndarray:
        return x * x

    def gradient(self, x: np.ndarray) -> np.ndarray:
        return 2.0 * x

    def curvature(self, x: np.ndarray) -> np.ndarray:
        return np.full_like(x, 2.0)


class _CubedFraction(_Cost):
    """a³ on a ≥ 0 (Crowninshield and Brand 1981, up to σ_max³)."""

    name = "a^3"

    def value(self, x: np.ndarray) -> np.ndarray:
        return np.where(x >= 0.0, x**3, np.inf)

    def gradient(self, x: np.ndarray) -> np.ndarray:
        return 3.0 * x * x

    def curvature(self, x: np.ndarray) -> np.ndarray:
        return 6.0 * np.maximum(x, CUBIC_CURVATURE_FLOOR)


@dataclasses.dataclass
class _Program:
    """min Σ w φ(x) s.t. C x = d, lower ≤ x ≤ upper; force = offset + scale ∘ x (see module)."""

    cost: _Cost
    weight: np.ndarray
    C: np.ndarray
    d: np.ndarray
    lower: np.ndarray
    upper: np.ndarray
    scale: np.ndarray
    offset: np.ndarray
    moment_arm_m: np.ndarray
    target_moment_Nm: np.ndarray
    is_gain: bool
    companion: _Cost | None = None

    @property
    def model_weight(self) -> np.ndarray:
        # w = 0 only for decoupled elements (zero column of C): any weight gives them x = minimiser
        return np.where(self.weight > 0.0, self.weight, 1.0)

    def objective(self, x: np.ndarray) -> float:
        return float(np.sum(self.weight * self.cost.value(x)))

    def gradient(self, x: np.ndarray) -> np.ndarray:
        return self.model_weight * self.cost.gradient(x)

    def force_N(self, x: np.ndarray) -> np.ndarray:
        return self.offset + self.scale * x


def kkt_residuals(gradient: np.ndarray, C: np.ndarray, d: np.ndarray, lower: np.ndarray, upper: np.ndarray,
                  x: np.ndarray, y: np.ndarray, z: np.ndarray) -> KKTResiduals:
    """The scaled KKT residuals of ``KKTResiduals`` for min f s.t. C x = d, lower ≤ x ≤ upper.

    Args:
        gradient: ∇f(x); y: (rows of C,) equality multipliers; z: (n,) bound multipliers.
    A NaN or infinity anywhere in x, y, z or ∇f gives infinite residuals (never a pass).
    """
    out = kkt_residuals_batch(gradient[None], C[None], d[None], lower, upper, x[None], y[None], z[None])[0]
    return KKTResiduals(float(out[0]), float(out[1]), float(out[2]))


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
        slack_lower = np.clip(x - lower, 0.0, cap)
        slack_upper = np.clip(upper - x, 0.0, cap)
        products = np.maximum(-z, 0.0) * slack_lower + np.maximum(z, 0.0) * slack_upper
        complementarity = products.max(axis=1) / (dual_scale * x_scale)
    out = np.stack([stationarity, primal, complementarity], axis=1)
    out[~finite] = np.inf
    return out


def _solve_on_active_set(h: Array, c: Array, C: Array, d: Array, lower: Array, upper: Array, at_lower: Array,
                         at_upper: Array) -> tuple[Array, Array, Array] | None:
    """The QP min ½xᵀdiag(h)x + cᵀx s.t. Cx = d with the given bounds binding: one Schur solve.

    Returns (x, y, z), or None when the free columns do not span the constraints.
    """
    fixed = at_lower | at_upper
    free = ~fixed
    x = np.where(at_lower, lower, np.where(at_upper, upper, 0.0))
    c_free = C[:, free]
    h_inv = 1.0 / h[free]
    d_free = d - C[:, fixed] @ x[fixed]
    schur = (c_free * h_inv) @ c_free.T
    try:
        factor = scipy.linalg.cho_factor(schur, check_finite=False)
    except np.linalg.LinAlgError:
        return None
    y = scipy.linalg.cho_solve(factor, -(c_free @ (h_inv * c[free])) - d_free, check_finite=False)
    x[free] = -(c[free] + c_free.T @ y) * h_inv
    z = -(h * x + c + C.T @ y)
    z[free] = 0.0
    return x, y, z


@dataclasses.dataclass
class _QPSolution:
    x: np.ndarray
    y: np.ndarray
    z: np.ndarray
    iterations: int


class _ProxQP:
    """One ProxSuite dense QP (box constraints, diagonal Hessian) of fixed size, reused."""

    def __init__(self, n: int, n_eq: int) -> None:
        self.qp = proxqp.dense.QP(n, n_eq, 0, True, proxqp.dense.HessianType.Diagonal)
        self.qp.settings.eps_rel = 0.0
        self.hessian = np.zeros((n, n))
        self.diagonal = np.arange(n)
        self.initialised = False
        self.trusted = False
        self.equilibrated_for: np.ndarray | None = None

    def solve(self, h: Array, c: Array, C: Array, d: Array, lower: Array, upper: Array, warm: bool,
              patient: bool) -> tuple[_QPSolution, bool]:
        """(solution, worth verifying): ProxSuite solved it, or ran out of iterations near 1e-9.

        A warm start (from the previous QP's iterates) gets few iterations: when it goes wrong
        ProxSuite's inner loop can run 10⁴ iterations (seen on SQP steps of the symmetric cost),
        so it is abandoned early for a cold start on a fresh set-up.
        """
        iterations = 0
        if warm and self.trusted:
            solution, candidate = self._run(h, c, C, d, lower, upper, True, _PROXQP_WARM_ITERATIONS)
            if self.trusted:
                return solution, True
            iterations = solution.iterations
            self.initialised = False
        solution, candidate = self._run(h, c, C, d, lower, upper, False, _PROXQP_ITERATIONS[patient])
        solution.iterations += iterations
        return solution, candidate

    def _run(self, h: Array, c: Array, C: Array, d: Array, lower: Array, upper: Array, warm: bool,
             caps: tuple[int, int]) -> tuple[_QPSolution, bool]:
        self.hessian[self.diagonal, self.diagonal] = h
        # Ruiz equilibration costs as much as a solve: redo it only when the scales moved (SQP steps)
        scales = np.concatenate([h, np.abs(C).max(axis=0)]) + np.finfo(float).tiny
        if not self.initialised:
            self.qp.init(self.hessian, c, C, d, None, None, None, lower, upper)
            self.initialised = True
            self.equilibrated_for = scales
        else:
            ratio = scales / self.equilibrated_for
            stale = bool(np.any(ratio > _REEQUILIBRATE) or np.any(ratio < 1.0 / _REEQUILIBRATE))
            self.qp.update(H=self.hessian, g=c, A=C, b=d, l_box=lower, u_box=upper, update_preconditioner=stale)
            if stale:
                self.equilibrated_for = scales
        self.qp.settings.initial_guess = (proxqp.InitialGuess.WARM_START_WITH_PREVIOUS_RESULT if warm
                                          else proxqp.InitialGuess.EQUALITY_CONSTRAINED_INITIAL_GUESS)
        self.qp.settings.max_iter, self.qp.settings.max_iter_in = caps
        # its residuals are absolute: relative to the moments (N·m), whose scale varies with the frame
        self.qp.settings.eps_abs = _PROXQP_EPS * max(1.0, np.abs(d).max())
        self.qp.solve()
        results = self.qp.results
        status = results.info.status
        solution = _QPSolution(results.x.copy(), results.y.copy(), results.z.copy(), int(results.info.iter))
        finite = bool(np.all(np.isfinite(solution.x)) and np.all(np.isfinite(solution.y))
                      and np.all(np.isfinite(solution.z)))
        # iterates of a failed solve are no start for the next one
        self.trusted = finite and status == proxqp.QPSolverOutput.PROXQP_SOLVED
        # a QP that diverged (seen, rarely, on infeasible and degenerate ones) is set up afresh next time
        self.initialised = self.initialised and finite
        # on a degenerate QP ProxSuite can stall a little above its tolerance with an answer that
        # passes the KKT check: verifying it is the test, not ProxSuite's status
        candidate = finite and (self.trusted or status == proxqp.QPSolverOutput.PROXQP_MAX_ITER_REACHED)
        return solution, candidate


class Workspace:
    """What one solver reuses from frame to frame, for one sequence of frames.

    ProxSuite QP objects by problem size, the last active set of each size, the last solution and
    phase-1 point, and whether the last frame was infeasible.

    Args:
        warm_start: start each QP from the previous solution (ProxSuite's warm start, the
            predicted active set, the previous gains for the Newton iterations); False solves
            every frame cold, as a generic solver would.
        active_set_prediction: try the previous active set (and a few primal-dual active-set
            updates of it) before ProxSuite; False leaves every QP to ProxSuite (then polished).
    """

    def __init__(self, warm_start: bool = True, active_set_prediction: bool = True) -> None:
        self.warm_start = warm_start
        self.active_set_prediction = active_set_prediction
        self._qps: dict[tuple[int, int], _ProxQP] = {}
        self._active: dict[tuple[int, int], tuple[np.ndarray, np.ndarray]] = {}
        self.previous_x: dict[str, np.ndarray] = {}
        self.infeasible: dict[str, bool] = {}
        self.phase1_x: dict[tuple[int, int], np.ndarray] = {}

    def __repr__(self) -> str:
        sizes = ", ".join(f"{n}×{m}" for n, m in self._qps) or "none yet"
        return (f"Workspace(warm_start={self.warm_start}, active_set_prediction={self.active_set_prediction}, "
                f"QPs: {sizes})")

    def solve_qp(self, h: Array, c: Array, C: Array, d: Array, lower: Array, upper: Array, tolerance: float,
                 patient: bool = True, warm: bool = True) -> tuple[_QPSolution | None, int]:
        """min ½xᵀdiag(h)x + cᵀx s.t. Cx = d, lower ≤ x ≤ upper: (solution or None, iterations).

        A solution is returned only if its KKT residuals are below ``tolerance``; ``patient=False``
        caps ProxSuite's iterations, for a QP that may well be infeasible; ``warm=False`` starts
        this one cold whatever the workspace does.
        """
        key = (h.size, C.shape[0])
        direct = bool(np.all(h > 0.0))
        warm = warm and self.warm_start
        iterations = 0
        if direct and warm and self.active_set_prediction and key in self._active:
            candidate, iterations = self._active_set_solve(h, c, C, d, lower, upper, *self._active[key],
                                                           tolerance=tolerance)
            if candidate is not None:
                if key in self._qps:
                    # ProxSuite's last iterates are now frames old: started from them it can take
                    # 10⁴ iterations (seen on the neck model's trials), so its next start is cold
                    self._qps[key].trusted = False
                return candidate, iterations
        solution, ok = self.proxsuite(h, c, C, d, lower, upper, warm, patient)
        iterations += solution.iterations
        # even an unfinished ProxSuite answer usually names the right active set: polishing it is a check
        if direct and np.all(np.isfinite(solution.x)):
            polished, its = self._active_set_solve(h, c, C, d, lower, upper, *_active_set(solution.x, lower, upper),
                                                   tolerance=tolerance)
            if polished is not None:
                return polished, iterations + its
        if not ok:
            return None, iterations
        kkt = kkt_residuals(h * solution.x + c, C, d, lower, upper, solution.x, solution.y, solution.z)
        if kkt.max() > tolerance:
            return None, iterations
        self._active[key] = _active_set(solution.x, lower, upper)
        return solution, iterations

    def proxsuite(self, h: Array, c: Array, C: Array, d: Array, lower: Array, upper: Array, warm: bool,
                  patient: bool) -> tuple[_QPSolution, bool]:
        """ProxSuite alone, on this workspace's QP object of that size: (solution, worth verifying)."""
        key = (h.size, C.shape[0])
        qp = self._qps.get(key)
        if qp is None:
            qp = self._qps[key] = _ProxQP(*key)
        return qp.solve(h, c, C, d, lower, upper, warm, patient)

    def _active_set_solve(self, h: Array, c: Array, C: Array, d: Array, lower: Array, upper: Array,
                          at_lower: Array, at_upper: Array, tolerance: float) -> tuple[_QPSolution | None, int]:
        """Primal-dual active-set iterations (Hintermüller, Ito and Kunisch 2002) from a guess.

        Each iteration is one direct solve on the guess; a bound whose multiplier has the wrong
        sign is released, a violated bound is added.  The answer is kept only if its KKT
        residuals are below 1e-10; None after ``_ACTIVE_SET_MAX_ITERATIONS`` or a singular
        Schur complement.
        """
        finite_lower, finite_upper = np.isfinite(lower), np.isfinite(upper)
        for iteration in range(1, _ACTIVE_SET_MAX_ITERATIONS + 1):
            out = _solve_on_active_set(h, c, C, d, lower, upper, at_lower, at_upper)
            if out is None:
                return None, iteration
            x, y, z = out
            free = ~(at_lower | at_upper)
            new_lower = (at_lower & (z < 0.0)) | (free & finite_lower & (x < lower))
            new_upper = (at_upper & (z > 0.0)) | (free & finite_upper & (x > upper))
            if np.array_equal(new_lower, at_lower) and np.array_equal(new_upper, at_upper):
                kkt = kkt_residuals(h * x + c, C, d, lower, upper, x, y, z)
                if kkt.max() > min(_DIRECT_KKT_TOLERANCE, tolerance):
                    return None, iteration
                self._active[(h.size, C.shape[0])] = (at_lower, at_upper)
                return _QPSolution(x, y, z, iteration), iteration
            at_lower, at_upper = new_lower, new_upper
        return None, _ACTIVE_SET_MAX_ITERATIONS


def _active_set(x: np.ndarray, lower: np.ndarray, upper: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    tol = 1e-7 * (1.0 + np.abs(x))
    at_lower = np.isfinite(lower) & (x - lower <= tol)
    at_upper = np.isfinite(upper) & (upper - x <= tol) & ~at_lower
    return at_lower, at_upper


@dataclasses.dataclass
class _Space:
    """The constraints of one solve: C x = d, lower ≤ x ≤ upper."""

    C: np.ndarray
    d: np.ndarray
    lower: np.ndarray
    upper: np.ndarray


@dataclasses.dataclass
class _Minimum:
    x: np.ndarray
    qp: _QPSolution
    iterations: int
    solves: int


def _newton(program: _Program, space: _Space, workspace: Workspace, x0: np.ndarray, feasible: bool,
            kkt_tolerance: float) -> _Minimum | None:
    """SQP with exact Hessian for min Σ w φ(x) on the space (module docstring); None if infeasible.

    From an infeasible x0 the first step is the QP model at x0 (for a positive domain with the
    trust region x ≥ x0/4, then without it if that is infeasible); from then on every iterate is
    feasible and the steps are damped by Armijo backtracking.
    """
    cost = program.cost
    w = program.model_weight
    x = np.clip(x0, space.lower, space.upper)
    iterations = solves = 0

    def value(v: np.ndarray) -> float:
        return float(np.sum(w * cost.value(v)))

    for _ in range(_SQP_MAX_ITERATIONS):
        g = w * cost.gradient(x)
        h = w * cost.curvature(x)
        c = g - h * x
        lower = np.maximum(space.lower, _TRUST_REGION_FACTOR * x) if cost.positive_domain else space.lower
        # at a feasible x the QP is feasible (x is a point of it): a failure is a convergence failure
        qp, its = workspace.solve_qp(h, c, space.C, space.d, lower, space.upper, kkt_tolerance, patient=feasible)
        iterations, solves = iterations + its, solves + 1
        if qp is None and not feasible and cost.positive_domain:
            qp, its = workspace.solve_qp(h, c, space.C, space.d, space.lower, space.upper, kkt_tolerance,
                                         patient=False)
            iterations, solves = iterations + its, solves + 1
        if qp is None:
            if feasible:
                raise ConvergenceError(f"SQP on {cost.name}: the QP model at a feasible point failed")
            return None
        step = qp.x - x
        if not feasible:
            x, feasible = qp.x, True
            continue
        slope = float(g @ step)
        f0 = value(x)
        alpha = 1.0
        # near the solution the decrease is below the rounding of f: the full step is then the Newton step
        if slope < -1e-14 * (1.0 + abs(f0)):
            while value(x + alpha * step) > f0 + _ARMIJO * alpha * slope and alpha > 1e-10:
                alpha *= 0.5
        x = x + alpha * step
        if alpha == 1.0:
            kkt = kkt_residuals(w * cost.gradient(x), space.C, space.d, space.lower, space.upper, x, qp.y, qp.z)
            if kkt.max() <= 1e-2 * kkt_tolerance or not np.any(step):
                return _Minimum(x, qp, iterations, solves)
    kkt = kkt_residuals(w * cost.gradient(x), space.C, space.d, space.lower, space.upper, x, qp.y, qp.z)
    if kkt.max() <= kkt_tolerance:
        return _Minimum(x, qp, iterations, solves)
    raise ConvergenceError(f"SQP on {cost.name}: no convergence in {_SQP_MAX_ITERATIONS} Newton steps ({kkt})")


def _minimise(program: _Program, space: _Space, workspace: Workspace, x0: np.ndarray, feasible: bool,
              kkt_tolerance: float, companion_start: bool = False) -> _Minimum | None:
    """The program's cost on a space: one QP for quadratic costs, SQP otherwise; None if infeasible.

    With ``companion_start`` the SQP starts from the solution of the program's quadratic companion.
    """
    cost = program.cost
    if cost.quadratic:
        w = program.model_weight
        h = w * cost.curvature(np.zeros_like(w))
        c = w * cost.gradient(np.zeros_like(w))
        qp, its = workspace.solve_qp(h, c, space.C, space.d, space.lower, space.upper, kkt_tolerance,
                                     patient=feasible)
        return None if qp is None else _Minimum(qp.x, qp, its, 1)
    iterations = solves = 0
    if companion_start and program.companion is not None:
        start = _minimise(dataclasses.replace(program, cost=program.companion), space, workspace, x0, feasible,
                          kkt_tolerance)
        if start is None:
            return None
        x0, feasible, iterations, solves = start.x, True, start.iterations, start.solves
    out = _newton(program, space, workspace, x0, feasible, kkt_tolerance)
    if out is not None:
        out.iterations, out.solves = out.iterations + iterations, out.solves + solves
    return out


def _solve(name: str, program: _Program, workspace: Workspace | None, soft: bool, kkt_tolerance: float,
           moment_tolerance_Nm: float) -> SolverResult:
    workspace = workspace or Workspace(warm_start=False)
    n = program.weight.size
    hard = _Space(program.C, program.d, program.lower, program.upper)
    iterations = solves = 0
    phase1 = None
    if workspace.warm_start and workspace.infeasible.get(name, False):
        # within a stretch of frames beyond the muscles' reach the minimal residual comes first:
        # the hard QP would only spend ProxSuite's iterations on proving infeasibility again
        phase1, x1, iterations, solves = _minimal_residual(name, program, workspace, kkt_tolerance)
    if phase1 is None or np.abs(program.C @ x1 - program.d).max() <= moment_tolerance_Nm:
        previous = workspace.previous_x.get(name)
        cold = not (workspace.warm_start and previous is not None and previous.size == n)
        x0 = np.full(n, program.cost.minimiser) if cold else previous
        out = _minimise(program, hard, workspace, x0, False, kkt_tolerance,
                        companion_start=cold and not program.cost.positive_domain)
        if out is not None:
            iterations, solves = iterations + out.iterations, solves + out.solves
            result = _result(name, "solved", program, out, hard, iterations, solves)
            if _verified(result, kkt_tolerance, moment_tolerance_Nm):
                workspace.previous_x[name] = out.x
                workspace.infeasible[name] = False
                return result
        else:
            solves += 1
        if phase1 is None:
            phase1, x1, its, qps = _minimal_residual(name, program, workspace, kkt_tolerance)
            iterations, solves = iterations + its, solves + qps
    if np.abs(program.C @ x1 - program.d).max() <= moment_tolerance_Nm:
        # the balance can be met: the hard solve failed on its own; once more, cold and patient
        out = _minimise(program, hard, Workspace(warm_start=False), x1, True, kkt_tolerance, companion_start=True)
        if out is not None:
            result = _result(name, "solved", program, out, hard, iterations + out.iterations, solves + out.solves)
            if _verified(result, kkt_tolerance, moment_tolerance_Nm):
                workspace.previous_x[name] = out.x
                workspace.infeasible[name] = False
                return result
        raise ConvergenceError(f"{name}: the moment balance can be met but no solution passed the KKT check")
    workspace.infeasible[name] = True
    if not soft:
        return _result(name, "infeasible", program, _Minimum(x1, phase1, 0, 0), hard, iterations, solves,
                       kkt=_phase1_kkt(program, phase1))
    # phase 2: the cost among the points of that residual (lexicographic)
    x2, qp2, kkt, its, qps = _lexicographic(name, program, x1, kkt_tolerance)
    return _result(name, "soft", program, _Minimum(x2, qp2, 0, 0), hard, iterations + its, solves + qps, kkt=kkt)


def _extended(program: _Program) -> tuple[_Space, np.ndarray]:
    """Phase 1's variables (x, r), constraints C x − r = d, and Hessian diag(0, 1)."""
    n, k = program.weight.size, program.d.size
    space = _Space(np.hstack([program.C, -np.eye(k)]), program.d,
                   np.concatenate([program.lower, np.full(k, -np.inf)]),
                   np.concatenate([program.upper, np.full(k, np.inf)]))
    return space, np.concatenate([np.zeros(n), np.ones(k)])


def _minimal_residual(name: str, program: _Program, workspace: Workspace,
                      kkt_tolerance: float) -> tuple[_QPSolution, np.ndarray, int, int]:
    """Phase 1: (solution in (x, r), x₁ within the bounds, iterations, solves).

    Warm-started, the active-set iteration of ``_polish_minimal_residual`` from the previous
    phase-1 point (0.6 ms on the neck model); otherwise, or if that does not close, bounded-variable
    least squares from scratch (Stark and Parker's active-set method, scipy's ``bvls``: exact,
    6 ms).  ProxSuite is not used here: on this QP without curvature in x it took 30-45 ms and
    was right to ~1e-7 only.
    """
    key = (program.weight.size, program.d.size)
    previous = workspace.phase1_x.get(key) if workspace.warm_start else None
    phase1 = None if previous is None else _polish_minimal_residual(program.C, program.d, program.lower,
                                                                     program.upper, previous)
    solves = 1
    if phase1 is None:
        lsq = optimize.lsq_linear(program.C, program.d, bounds=(program.lower, program.upper), method="bvls",
                                  tol=1e-13, lsq_solver="exact")
        # the polish only confirms BVLS's face (and gives its multipliers) or sharpens it
        phase1 = _polish_minimal_residual(program.C, program.d, program.lower, program.upper, lsq.x)
        if phase1 is None:
            x = np.clip(lsq.x, program.lower, program.upper)
            r = program.C @ x - program.d
            fixed = np.logical_or(*_active_set(x, program.lower, program.upper))
            z = np.concatenate([np.where(fixed, -(program.C.T @ r), 0.0), np.zeros(r.size)])
            phase1 = _QPSolution(np.concatenate([x, r]), r, z, 0)
            if not _phase1_kkt(program, phase1).max() <= kkt_tolerance:
                raise ConvergenceError(f"{name}: the minimal-residual problem (phase 1) failed")
        phase1.iterations += int(lsq.nit)
        solves = 2 if previous is not None else 1
    x1 = np.clip(phase1.x[:key[0]], program.lower, program.upper)
    workspace.phase1_x[key] = x1
    return phase1, x1, phase1.iterations, solves


def _phase1_kkt(program: _Program, phase1: _QPSolution) -> KKTResiduals:
    extended, h = _extended(program)
    return kkt_residuals(h * phase1.x, extended.C, extended.d, extended.lower, extended.upper, phase1.x,
                         phase1.y, phase1.z)


def _lexicographic(name: str, program: _Program, x1: np.ndarray,
                   kkt_tolerance: float) -> tuple[np.ndarray, _QPSolution, KKTResiduals, int, int]:
    """Phase 2: min Σ w φ(x) over the points x of minimal residual, x₁ one of them.

    The minimal residual r* = C x₁ − d is unique, so is the multiplier of phase 1, y = r*, and so
    z = −Cᵀr*: an element with z_m ≠ 0 sits on its bound in every minimal-residual point
    (complementarity) and is pinned there.  The others move subject to C_F x_F = C_F x₁_F, written
    on an orthonormal basis Q of range(C_F) (Qᵀ C_F x_F = Qᵀ C_F x₁_F: as many rows as the rank,
    independent, where C x = C x₁ itself is degenerate).  The residual stays r* exactly.

    Returns (x, QP solution with the multipliers on the DOF, KKT residuals of this problem,
    iterations, QP solves).
    """
    n, k = x1.size, program.d.size
    g = program.C.T @ (program.C @ x1 - program.d)
    free = np.abs(g) <= 1e-8 * np.abs(g).max()
    c_free = program.C[:, free]
    basis, singular, _ = np.linalg.svd(c_free, full_matrices=False)
    basis = basis[:, singular > 1e-12 * max(singular.max(initial=0.0), np.finfo(float).tiny)]
    x = x1.copy()
    if not np.any(free) or basis.shape[1] == 0:
        x[free] = np.clip(program.cost.minimiser, program.lower[free], program.upper[free])
        return x, _QPSolution(x, np.zeros(k), np.zeros(n), 0), KKTResiduals(0.0, 0.0, 0.0), 0, 0
    sub_C = basis.T @ c_free
    sub = dataclasses.replace(program, weight=program.weight[free], C=sub_C, d=sub_C @ x1[free],
                              lower=program.lower[free], upper=program.upper[free], scale=program.scale[free],
                              offset=program.offset[free], moment_arm_m=program.moment_arm_m[:, free])
    space = _Space(sub.C, sub.d, sub.lower, sub.upper)
    # a QP of this frame's own size: a passing workspace, lest one ProxSuite QP per size pile up
    out = _minimise(sub, space, Workspace(warm_start=False), x1[free], True, kkt_tolerance, companion_start=True)
    if out is None:
        raise ConvergenceError(f"{name}: phase 2 of the soft solve failed")
    sub_x = np.clip(out.x, sub.lower, sub.upper)
    x[free] = sub_x
    kkt = kkt_residuals(sub.gradient(sub_x), sub.C, sub.d, sub.lower, sub.upper, sub_x, out.qp.y, out.qp.z)
    return x, _QPSolution(x, basis @ out.qp.y, np.zeros(n), out.qp.iterations), kkt, out.iterations, out.solves


def _polish_minimal_residual(C: Array, d: Array, lower: Array, upper: Array, x: Array) -> _QPSolution | None:
    """Phase 1 exactly, by active-set iterations from a guess x of its solution.

    On a face of the box (its bound elements fixed) the minimal residual is the part of d' out of
    the range of the free columns, a least-squares projection; the least-norm correction of x keeps
    the free elements near it.  With y = r and z = −Cᵀr the KKT conditions of phase 1 say whether
    the face is optimal: a bound element with z of the wrong sign is released, a free one out of
    its bounds is fixed, and again (at most ``_ACTIVE_SET_MAX_ITERATIONS``).  None if that does not
    end on KKT residuals below 1e-10.  Returns the solution in (x, r), with its iteration count.
    """
    n, k = C.shape[1], C.shape[0]
    x = np.clip(x, lower, upper)
    at_lower, at_upper = _active_set(x, lower, upper)
    extended = np.hstack([C, -np.eye(k)])
    extended_lower = np.concatenate([lower, np.full(k, -np.inf)])
    extended_upper = np.concatenate([upper, np.full(k, np.inf)])
    for iteration in range(1, _ACTIVE_SET_MAX_ITERATIONS + 1):
        fixed = at_lower | at_upper
        x = np.where(at_lower, lower, np.where(at_upper, upper, x))
        if np.any(~fixed):
            x[~fixed] += np.linalg.lstsq(C[:, ~fixed], d - C @ x, rcond=None)[0]
        r = C @ x - d
        g = C.T @ r
        new_lower = (at_lower & (g > 0.0)) | (~fixed & (x < lower))
        new_upper = (at_upper & (g < 0.0)) | (~fixed & (x > upper))
        if np.array_equal(new_lower, at_lower) and np.array_equal(new_upper, at_upper):
            z = np.concatenate([np.where(fixed, -g, 0.0), np.zeros(k)])
            xr = np.concatenate([x, r])
            kkt = kkt_residuals(np.concatenate([np.zeros(n), r]), extended, d, extended_lower, extended_upper, xr,
                                r, z)
            return _QPSolution(xr, r, z, iteration) if kkt.max() <= _DIRECT_KKT_TOLERANCE else None
        at_lower, at_upper = new_lower, new_upper
        x = np.clip(x, lower, upper)
    return None


def _verified(result: SolverResult, kkt_tolerance: float, moment_tolerance_Nm: float) -> bool:
    return result.kkt.max() <= kkt_tolerance and result.moment_residual_max_Nm <= moment_tolerance_Nm


def _result(name: str, status: str, program: _Program, minimum: _Minimum, space: _Space, iterations: int,
            solves: int, kkt: KKTResiduals | None = None) -> SolverResult:
    # ProxSuite's answers (those not polished) may cross a bound by its tolerance: no pushing muscle
    x, qp = np.clip(minimum.x, program.lower, program.upper), minimum.qp
    force = program.force_N(x)
    if kkt is None:
        kkt = kkt_residuals(program.gradient(x), space.C, space.d, space.lower, space.upper, x, qp.y, qp.z)
    return SolverResult(
        solver=name, status=status, gain=x.copy() if program.is_gain else None, force_N=force,
        moment_residual_Nm=program.moment_arm_m @ force - program.target_moment_Nm,
        objective=program.objective(x), iterations=iterations, qp_solves=solves, kkt=kkt,
        moment_multiplier=qp.y[:program.d.size].copy())


def _array(value: Any, field: str, shape: tuple[int, ...] | None = None) -> np.ndarray:
    a = np.asarray(value, dtype=float)
    if shape is not None and a.shape != shape:
        raise InvalidInputError(field, f"shape {a.shape}, expected {shape}")
    if not np.all(np.isfinite(a)):
        raise InvalidInputError(field, "contains NaN or infinite values")
    return a


def _bounds(bounds: tuple[Any, Any], n: int) -> tuple[np.ndarray, np.ndarray]:
    try:
        lo, hi = bounds
    except (TypeError, ValueError):
        raise InvalidInputError("bounds", f"expected (lower, upper), got {bounds!r}") from None
    lower = np.broadcast_to(np.asarray(lo, dtype=float), (n,)).copy()
    upper = np.broadcast_to(np.asarray(hi, dtype=float), (n,)).copy()
    if np.any(np.isnan(lower)) or np.any(np.isnan(upper)) or np.any(lower > upper):
        raise InvalidInputError("bounds", "need lower ≤ upper for every element")
    if np.any(lower < 0.0):
        raise InvalidInputError("bounds", "a negative lower bound would let a muscle push")
    return lower, upper


def _moment_problem(moment_arm_m: Any, target_moment_Nm: Any) -> tuple[np.ndarray, np.ndarray]:
    A = _array(moment_arm_m, "moment_arm_m")
    if A.ndim != 2 or 0 in A.shape:
        raise InvalidInputError("moment_arm_m", f"expected (n_rot, n_muscle), got shape {A.shape}")
    b = _array(target_moment_Nm, "target_moment_Nm", (A.shape[0],))
    return A, b


def _forces(value: Any, field: str, n: int) -> np.ndarray:
    if value is None:
        raise InvalidInputError(field, "required by this solver")
    f = _array(value, field, (n,))
    if np.any(f < 0.0):
        raise InvalidInputError(field, "muscle forces must be ≥ 0")
    return f


def _emg_program(moment_arm_m: Any, target_moment_Nm: Any, force_N: Any, passive_force_N: Any, gain_active_only: bool,
                 bounds: tuple[Any, Any], cost: _Cost, companion: _Cost | None = None) -> _Program:
    A, b = _moment_problem(moment_arm_m, target_moment_Nm)
    n = A.shape[1]
    total = _forces(force_N, "force_N", n)
    passive = None if passive_force_N is None else _forces(passive_force_N, "passive_force_N", n)
    if passive is not None and np.any(passive > total * (1 + 1e-12) + 1e-12):
        raise InvalidInputError("passive_force_N", "exceeds force_N (the total) for some elements")
    if gain_active_only:
        if passive is None:
            raise InvalidInputError("passive_force_N", "gain_active_only needs the passive part of force_N")
        gained, fixed = np.maximum(total - passive, 0.0), passive
    else:
        gained, fixed = total, np.zeros(n)
    lower, upper = _bounds(bounds, n)
    if cost.positive_domain:
        lower = np.maximum(lower, SYMMETRIC_GAIN_FLOOR)
        if np.any(lower > upper):
            raise InvalidInputError("bounds", f"the symmetric cost needs gains ≥ {SYMMETRIC_GAIN_FLOOR}")
    return _Program(cost=cost, weight=gained, C=A * gained, d=b - A @ fixed, lower=lower, upper=upper,
                    scale=gained, offset=fixed, moment_arm_m=A, target_moment_Nm=b, is_gain=True,
                    companion=companion)


def _static_program(moment_arm_m: Any, target_moment_Nm: Any, max_force_N: Any, passive_force_N: Any,
                    bounds: tuple[Any, Any], cost: _Cost, companion: _Cost | None = None) -> _Program:
    A, b = _moment_problem(moment_arm_m, target_moment_Nm)
    n = A.shape[1]
    f_max = _forces(max_force_N, "max_force_N", n)
    fixed = np.zeros(n) if passive_force_N is None else _forces(passive_force_N, "passive_force_N", n)
    lower, upper = _bounds(bounds, n)
    return _Program(cost=cost, weight=np.ones(n), C=A * f_max, d=b - A @ fixed, lower=lower, upper=upper,
                    scale=f_max, offset=fixed, moment_arm_m=A, target_moment_Nm=b, is_gain=False,
                    companion=companion)


_GAIN = _GainDeviation()
_SYMMETRIC = _SymmetricGainDeviation()
_SQUARED = _SquaredFraction()
_CUBED = _CubedFraction()


def emg_assisted(moment_arm_m: np.ndarray, target_moment_Nm: np.ndarray, force_N: np.ndarray | None = None,
                 max_force_N: np.ndarray | None = None, *, passive_force_N: np.ndarray | None = None,
                 gain_active_only: bool = False, bounds: tuple[Any, Any] = (0.0, np.inf), soft: bool = False,
                 workspace: Workspace | None = None, kkt_tolerance: float = 1e-7,
                 moment_tolerance_Nm: float = 1e-6) -> SolverResult:
    """Generalized EMG-assisted optimisation (eq 3.31): min Σ (1 − g_m)² F_m s.t. A (g ∘ F) = b, g ≥ 0.

    The weight of each element is the force its gain scales (F, or F_active with
    ``gain_active_only``), as the thesis relaxes Cholewicki and McGill's moment weighting (3.4.1).

    Args:
        moment_arm_m: A (n_rot, n_m), moment of each element on each rotary DOF per N (m).
        target_moment_Nm: b (n_rot,), the moments the muscles must supply (N·m).
        force_N: F (n_m,), EMG-predicted element forces, passive part included (N).
        max_force_N: unused (the common signature).
        passive_force_N: F_passive (n_m,), the passive part of force_N (N); without
            ``gain_active_only`` it is part of F and scaled with it.
        gain_active_only: f = g ∘ (F − F_passive) + F_passive instead of f = g ∘ F.
        bounds: (lower, upper) on the gains, scalars or (n_m,) arrays.
        soft: on an infeasible frame, minimise the residual then the cost (status "soft").
        workspace: the frame-to-frame state (``Solver`` holds one); None solves cold.
        kkt_tolerance: the relative KKT residual below which a frame is "solved".
        moment_tolerance_Nm: the moment residual above which a frame is infeasible (N·m).
    """
    program = _emg_program(moment_arm_m, target_moment_Nm, force_N, passive_force_N, gain_active_only, bounds, _GAIN)
    return _solve("emg_assisted", program, workspace, soft, kkt_tolerance, moment_tolerance_Nm)


def emg_assisted_bounded(moment_arm_m: np.ndarray, target_moment_Nm: np.ndarray, force_N: np.ndarray | None = None,
                         max_force_N: np.ndarray | None = None, *, passive_force_N: np.ndarray | None = None,
                         gain_active_only: bool = False, bounds: tuple[Any, Any] = GAGNON_GAIN_BOUNDS,
                         soft: bool = False, workspace: Workspace | None = None, kkt_tolerance: float = 1e-7,
                         moment_tolerance_Nm: float = 1e-6) -> SolverResult:
    """Eq 3.31 with the gains within bounds, by default Gagnon et al. (2011)'s ±50 %: 0.5 ≤ g ≤ 1.5.

    Arguments as ``emg_assisted``.
    """
    program = _emg_program(moment_arm_m, target_moment_Nm, force_N, passive_force_N, gain_active_only, bounds, _GAIN)
    return _solve("emg_assisted_bounded", program, workspace, soft, kkt_tolerance, moment_tolerance_Nm)


def emg_assisted_symmetric(moment_arm_m: np.ndarray, target_moment_Nm: np.ndarray,
                           force_N: np.ndarray | None = None, max_force_N: np.ndarray | None = None, *,
                           passive_force_N: np.ndarray | None = None, gain_active_only: bool = False,
                           bounds: tuple[Any, Any] = (0.0, np.inf), soft: bool = False,
                           workspace: Workspace | None = None, kkt_tolerance: float = 1e-7,
                           moment_tolerance_Nm: float = 1e-6) -> SolverResult:
    """Section 4.4.2's symmetric cost: min Σ F_m max{(1 − g_m)², (1 − 1/g_m)²} s.t. A (g ∘ F) = b.

    A gain of 1/3 costs what a gain of 3 costs.  Solved exactly by SQP (module docstring: φ is
    C² and strongly convex on g > 0); the first step is the eq 3.31 QP (the model at g = 1) or,
    warm-started, the model at the previous frame's gains.  Arguments as ``emg_assisted``.
    """
    program = _emg_program(moment_arm_m, target_moment_Nm, force_N, passive_force_N, gain_active_only, bounds,
                           _SYMMETRIC, companion=_GAIN)
    return _solve("emg_assisted_symmetric", program, workspace, soft, kkt_tolerance, moment_tolerance_Nm)


def static_optimization(moment_arm_m: np.ndarray, target_moment_Nm: np.ndarray, force_N: np.ndarray | None = None,
                        max_force_N: np.ndarray | None = None, *, passive_force_N: np.ndarray | None = None,
                        bounds: tuple[Any, Any] = (0.0, 1.0), soft: bool = False, workspace: Workspace | None = None,
                        kkt_tolerance: float = 1e-7, moment_tolerance_Nm: float = 1e-6) -> SolverResult:
    """Static optimisation without EMG: min Σ (f_m / F_max,m)² s.t. A f = b, 0 ≤ f ≤ F_max.

    The variable is a = f / F_max, within ``bounds`` (default [0, 1]); f = F_passive + a ∘ F_max
    when ``passive_force_N`` is given (a muscle's passive tension is not optimised away).

    Args:
        force_N: unused (the common signature: static optimisation needs no EMG).
        max_force_N: F_max (n_m,), the force at full activation (N).
        Others as ``emg_assisted``.
    """
    program = _static_program(moment_arm_m, target_moment_Nm, max_force_N, passive_force_N, bounds, _SQUARED)
    return _solve("static_optimization", program, workspace, soft, kkt_tolerance, moment_tolerance_Nm)


def static_optimization_cubic(moment_arm_m: np.ndarray, target_moment_Nm: np.ndarray,
                              force_N: np.ndarray | None = None, max_force_N: np.ndarray | None = None, *,
                              passive_force_N: np.ndarray | None = None, bounds: tuple[Any, Any] = (0.0, np.inf),
                              soft: bool = False, workspace: Workspace | None = None, kkt_tolerance: float = 1e-7,
                              moment_tolerance_Nm: float = 1e-6) -> SolverResult:
    """Crowninshield and Brand (1981): min Σ (f_m / PCSA_m)³ s.t. A f = b, f ≥ 0.

    With F_max = σ_max PCSA (one σ_max, Table 3.6) the cost is σ_max³ Σ (f/F_max)³; the variable
    is a = f / F_max, unbounded above by default as in the original (pass ``bounds=(0, 1)`` to cap
    it), and the reported objective is Σ a³.  Solved exactly by SQP from the Σ a² solution.
    Arguments as ``static_optimization``.
    """
    program = _static_program(moment_arm_m, target_moment_Nm, max_force_N, passive_force_N, bounds, _CUBED,
                              companion=_SQUARED)
    return _solve("static_optimization_cubic", program, workspace, soft, kkt_tolerance, moment_tolerance_Nm)


SolverFunction = Callable[..., SolverResult]

SOLVERS: dict[str, SolverFunction] = {
    "emg_assisted": emg_assisted,
    "emg_assisted_bounded": emg_assisted_bounded,
    "emg_assisted_symmetric": emg_assisted_symmetric,
    "static_optimization": static_optimization,
    "static_optimization_cubic": static_optimization_cubic,
}


def _solver_function(name: str) -> SolverFunction:
    try:
        return SOLVERS[name]
    except KeyError:
        raise InvalidInputError("solver", f"unknown solver {name!r}; known: {', '.join(SOLVERS)}") from None


def solve(name: str, moment_arm_m: np.ndarray, target_moment_Nm: np.ndarray, force_N: np.ndarray | None = None,
          max_force_N: np.ndarray | None = None, **options: Any) -> SolverResult:
    """Solve one frame with the solver called ``name`` (a key of ``SOLVERS``); options as its function."""
    return _solver_function(name)(moment_arm_m, target_moment_Nm, force_N, max_force_N, **options)


class Solver:
    """A named solver and its workspace, for a sequence of frames (warm-started frame to frame).

    >>> solver = Solver("emg_assisted", bounds=(0.0, 3.0))
    >>> results = [solver.solve(A_k, b_k, F_k) for A_k, b_k, F_k in frames]   # doctest: +SKIP

    Args:
        name: a key of ``SOLVERS``.
        warm_start: reuse the previous frame's solution (False: every frame cold).
        active_set_prediction: see ``Workspace``.
        options: keyword options of the solver function (bounds, soft, gain_active_only, ...).
    """

    def __init__(self, name: str, *, warm_start: bool = True, active_set_prediction: bool = True,
                 **options: Any) -> None:
        self.name = name
        self.function = _solver_function(name)
        parameters = inspect.signature(self.function).parameters
        for key in options:
            if key not in parameters or key in ("moment_arm_m", "target_moment_Nm", "workspace"):
                raise InvalidInputError(key, f"not an option of {name}")
        self.options = options
        # every option's value, defaults included (solve_batch reads them)
        self._all_options = {key: p.default for key, p in parameters.items()
                             if p.default is not inspect.Parameter.empty}
        self._all_options.update(options)
        self.workspace = Workspace(warm_start, active_set_prediction)

    def solve(self, moment_arm_m: np.ndarray, target_moment_Nm: np.ndarray, force_N: np.ndarray | None = None,
              max_force_N: np.ndarray | None = None, *, passive_force_N: np.ndarray | None = None) -> SolverResult:
        """One frame; arrays as the solver function's."""
        options = dict(self.options)
        if passive_force_N is not None:
            options["passive_force_N"] = passive_force_N
        return self.function(moment_arm_m, target_moment_Nm, force_N, max_force_N, workspace=self.workspace,
                             **options)

    def solve_batch(self, moment_arm_m: np.ndarray, target_moment_Nm: np.ndarray, force_N: np.ndarray | None = None,
                    max_force_N: np.ndarray | None = None, *, passive_force_N: np.ndarray | None = None) -> BatchSolution:
        """N consecutive frames: arrays as :meth:`solve` with a leading frame axis (max_force_N (n_m,) or (N, n_m)).

        The same answers as N calls of :meth:`solve`, faster.  For the quadratic costs
        (``emg_assisted``, ``emg_assisted_bounded``, ``static_optimization``) the frames go in
        blocks of ``_BATCH_FRAMES``, each frame of a block starting from the binding set of the
        last frame before the block: the workspace's first tier (the direct solve on that set and
        the primal-dual active-set updates) vectorised over the block, accepted only under the
        same KKT and moment tests.  A frame it does not settle goes through :meth:`solve`
        (ProxSuite, infeasibility, soft mode), warm-started from the frame before it.  A frame
        whose solve raises ConvergenceError is "failed" (NaN) and the workspace starts afresh.
        """
        A = np.asarray(moment_arm_m, dtype=float)
        b = np.asarray(target_moment_Nm, dtype=float)
        if A.ndim != 3 or b.shape != A.shape[:2]:
            raise InvalidInputError("moment_arm_m", f"expected (N, n_rot, n_m) and (N, n_rot), got {A.shape} and {b.shape}")
        n, k, m = A.shape
        F = None if force_N is None else np.asarray(force_N, dtype=float)
        f_max = None if max_force_N is None else np.asarray(max_force_N, dtype=float)
        passive = None if passive_force_N is None else np.asarray(passive_force_N, dtype=float)
        is_gain = self.name.startswith("emg")
        out = BatchSolution(self.name, np.full(n, "failed", dtype=object), np.full((n, m), np.nan) if is_gain else None,
                          np.full((n, m), np.nan), np.full((n, k), np.nan), np.full(n, np.nan), np.zeros(n, dtype=int),
                          np.zeros(n, dtype=int), np.full((n, 3), np.nan), np.full((n, k), np.nan))
        options = self._all_options
        ws = self.workspace
        key = (m, k)
        programs = None
        if self.name in _BATCHED and ws.warm_start and ws.active_set_prediction and not options["soft"]:
            programs = _batch_programs(self.name, A, b, F, f_max, passive, options)
        if programs is None:
            for i in range(n):
                self._solve_frame(out, i, A, b, F, f_max, passive)
            return out
        C, d, h, c, lower, upper, scale, offset, weight = programs
        for first in range(0, n, _BATCH_FRAMES):
            block = slice(first, min(first + _BATCH_FRAMES, n))
            if key not in ws._active:
                self._solve_frame(out, first, A, b, F, f_max, passive)   # its set seeds the block
                block = slice(first + 1, block.stop)
                if key not in ws._active:                # no set to start from: frame by frame
                    for i in range(block.start, block.stop):
                        self._solve_frame(out, i, A, b, F, f_max, passive)
                    continue
                if block.start >= block.stop:
                    continue
            guess_lower, guess_upper = (np.broadcast_to(s, (block.stop - block.start, m)) for s in ws._active[key])
            accepted, x, y, z, its, kkt, at_lower, at_upper = _active_set_batch(
                C[block], d[block], h[block], c[block], lower, upper, guess_lower, guess_upper, options["kkt_tolerance"])
            hard = np.flatnonzero(~accepted)
            if hard.size:
                # frames the active-set updates cycle on: damped Newton on the dual, from where they got to
                sub = hard + block.start
                ok, x_h, y_h, z_h, its_h, kkt_h = _dual_newton_batch(
                    C[sub], d[sub], h[sub], c[sub], lower, upper, y[hard], options["kkt_tolerance"])
                won = hard[ok]
                x[won], y[won], z[won], kkt[won] = x_h[ok], y_h[ok], z_h[ok], kkt_h[ok]
                its[hard] += its_h
                accepted[won] = True
                at_lower[won] = np.isfinite(lower) & (x[won] <= lower)
                at_upper[won] = np.isfinite(upper) & (x[won] >= upper) & ~at_lower[won]
            force = offset[block] + scale[block] * x
            residual = (A[block] @ force[:, :, None])[..., 0] - b[block]
            accepted &= np.abs(residual).max(axis=1) <= options["moment_tolerance_Nm"]
            idx = np.flatnonzero(accepted)
            if idx.size and key in ws._qps:
                # ProxSuite's last iterates are now frames old: a warm start from them can take
                # hundreds of iterations (as Workspace.solve_qp says), so its next start is cold
                ws._qps[key].trusted = False
            at = idx + block.start
            out.status[at] = "solved"
            out.force_N[at], out.moment_residual_Nm[at] = force[idx], residual[idx]
            if is_gain:
                out.gain[at] = x[idx]
                out.objective[at] = np.sum(weight[block][idx] * (1.0 - x[idx]) ** 2, axis=1)
            else:
                out.objective[at] = np.sum(x[idx] ** 2, axis=1)
            out.iterations[at], out.qp_solves[at] = its[idx], 1
            out.kkt[at] = kkt[idx]                 # x is within its bounds: the clipped x of solve
            out.moment_multiplier[at] = y[idx]
            for j in np.flatnonzero(~accepted):
                if j > 0 and accepted[j - 1]:
                    # the frame before was solved in the block: the workspace starts from it
                    ws.previous_x[self.name] = x[j - 1]
                    ws.infeasible[self.name] = False
                    ws._active[key] = (at_lower[j - 1], at_upper[j - 1])
                self._solve_frame(out, block.start + j, A, b, F, f_max, passive)
            if accepted[-1]:
                ws.previous_x[self.name] = x[-1]
                ws.infeasible[self.name] = False
                ws._active[key] = (at_lower[-1], at_upper[-1])
        return out

    def _solve_frame(self, out: BatchSolution, i: int, A: Array, b: Array, F: Array | None, f_max: Array | None,
                     passive: Array | None) -> None:
        f_max_i = None if f_max is None else (f_max if f_max.ndim == 1 else f_max[i])
        try:
            res = self.solve(A[i], b[i], None if F is None else F[i], f_max_i,
                             passive_force_N=None if passive is None else passive[i])
        except ConvergenceError:
            self.reset()
            return
        out.status[i] = res.status
        if out.gain is not None and res.gain is not None:
            out.gain[i] = res.gain
        out.force_N[i], out.moment_residual_Nm[i], out.objective[i] = res.force_N, res.moment_residual_Nm, res.objective
        out.iterations[i], out.qp_solves[i] = res.iterations, res.qp_solves
        out.kkt[i] = (res.kkt.stationarity, res.kkt.primal_feasibility, res.kkt.complementarity)
        out.moment_multiplier[i] = res.moment_multiplier

    def reset(self) -> None:
        """Forget the previous frames (the next solve is cold)."""
        self.workspace = Workspace(self.workspace.warm_start, self.workspace.active_set_prediction)

    def __repr__(self) -> str:
        options = ", ".join(f"{k}={v!r}" for k, v in self.options.items())
        return f"Solver({self.name!r}{', ' + options if options else ''}; {self.workspace!r})"


@dataclasses.dataclass
class BatchSolution:
    """The answers of N frames as arrays (``Solver.solve_batch``); ``result[i]`` is frame i's SolverResult.

    Fields as ``SolverResult`` with a leading frame axis; ``kkt`` is (N, 3) (stationarity,
    primal feasibility, complementarity); ``gain`` is None for static optimisation.  A frame the
    solver could not finish has status "failed" and NaN everywhere.
    """

    solver: str
    status: np.ndarray
    gain: np.ndarray | None
    force_N: np.ndarray
    moment_residual_Nm: np.ndarray
    objective: np.ndarray
    iterations: np.ndarray
    qp_solves: np.ndarray
    kkt: np.ndarray
    moment_multiplier: np.ndarray

    def __len__(self) -> int:
        return len(self.status)

    def __getitem__(self, i: int) -> SolverResult:
        return SolverResult(self.solver, str(self.status[i]), None if self.gain is None else self.gain[i],
                            self.force_N[i], self.moment_residual_Nm[i], float(self.objective[i]),
                            int(self.iterations[i]), int(self.qp_solves[i]), KKTResiduals(*map(float, self.kkt[i])),
                            self.moment_multiplier[i])

    def __repr__(self) -> str:
        solved = int(np.sum(self.status == "solved"))
        return f"BatchSolution({self.solver}: {len(self)} frames, {solved} solved)"


#: Frames ``Solver.solve_batch`` solves together: a block starts from the set of the frame before it.
_BATCH_FRAMES = 10
#: Solvers whose frames ``Solver.solve_batch`` can solve together (one QP with diagonal Hessian each).
_BATCHED = ("emg_assisted", "emg_assisted_bounded", "static_optimization")


def _batch_programs(name: str, A: Array, b: Array, F: Array | None, f_max: Array | None, passive: Array | None,
                    options: dict[str, Any]) -> tuple[Array, ...] | None:
    """The N QPs of a quadratic solver at once: (C, d, h, c, lower, upper, scale, offset, weight).

    None when an input would be refused: the frame-by-frame path then raises the precise error.
    """
    n, _, m = A.shape
    arrays = [A, b] + [a for a in (F, f_max, passive) if a is not None]
    # a sum is finite only if every term is (an overflow only sends the frames the careful way)
    if not all(np.isfinite(np.sum(a)) for a in arrays):
        return None
    try:
        lower, upper = _bounds(options["bounds"], m)
    except InvalidInputError:
        return None
    if name.startswith("emg"):
        if F is None or F.shape != (n, m) or np.any(F < 0.0):
            return None
        if passive is not None and (passive.shape != (n, m) or np.any(passive < 0.0)
                                    or np.any(passive > F * (1 + 1e-12) + 1e-12)):
            return None
        if options["gain_active_only"]:
            if passive is None:
                return None
            gained, fixed = np.maximum(F - passive, 0.0), passive
        else:
            gained, fixed = F, None
        weight = gained
        scale = gained
        c_unit = -2.0                      # ∇(1 − g)² at g = 0
    else:
        f_max = np.broadcast_to(f_max, (n, m)) if f_max is not None else None
        if f_max is None or np.any(f_max < 0.0) or (passive is not None and np.any(passive < 0.0)):
            return None
        fixed = passive
        weight = np.ones((n, m))
        scale = f_max
        c_unit = 0.0
    C = A * scale[:, None, :]
    d = b - np.einsum("nkm,nm->nk", A, fixed) if fixed is not None else b.copy()
    model_weight = np.where(weight > 0.0, weight, 1.0)
    offset = np.zeros((n, m)) if fixed is None else fixed
    return C, d, 2.0 * model_weight, c_unit * model_weight, lower, upper, scale, offset, weight


def _active_set_batch(C: Array, d: Array, h: Array, c: Array, lower: Array, upper: Array, at_lower: Array,
                      at_upper: Array, tolerance: float,
                      max_iterations: int = 3 * _ACTIVE_SET_MAX_ITERATIONS) -> tuple[Array, ...]:
    """``Workspace._active_set_solve`` on N QPs at once: (accepted (N,), x, y, z, iterations, kkt (N, 3),
    the binding sets at_lower, at_upper).

    Every frame starts from its own guess of the binding bounds and iterates until its set
    settles; a frame is accepted only when its KKT residuals are below min(1e-10, tolerance), the
    test of the frame-by-frame path.  A block starts further from most of its frames than the
    previous frame would, hence more iterations than frame by frame (each far cheaper).
    """
    n = C.shape[0]
    finite_lower, finite_upper = np.isfinite(lower), np.isfinite(upper)
    has_upper = bool(finite_upper.any())
    at_lower, at_upper = at_lower.copy(), at_upper.copy()
    h_inv = 1.0 / h
    c_over_h = c * h_inv
    C_T = C.transpose(0, 2, 1)
    settled = np.zeros(n, dtype=bool)
    iterations = np.zeros(n, dtype=int)
    x = y = z = None
    free = ~(at_lower | at_upper)
    schur = (C * np.where(free, h_inv, 0.0)[:, None, :]) @ C_T          # S = C_F diag(1/h_F) C_Fᵀ
    for _ in range(max_iterations):
        x_bound = np.where(at_lower, lower, np.where(at_upper, upper, 0.0)) if has_upper else np.where(at_lower, lower, 0.0)
        # S y = −C_F (c_F / h_F) − (d − C_B x_B)
        y = _solve_many(schur, -(C @ np.where(free, c_over_h, -x_bound)[:, :, None])[..., 0] - d)
        cty = (y[:, None, :] @ C)[:, 0]
        x = np.where(free, -(c + cty) * h_inv, x_bound)
        z = np.where(free, 0.0, -(h * x + c + cty))
        iterations[~settled] += 1
        new_lower = (at_lower & (z < 0.0)) | (free & finite_lower & (x < lower))
        settled_now = (new_lower == at_lower).all(axis=1)
        if has_upper:
            new_upper = (at_upper & (z > 0.0)) | (free & finite_upper & (x > upper))
            settled_now &= (new_upper == at_upper).all(axis=1)
        else:
            new_upper = at_upper
        settled |= settled_now | ~np.isfinite(y).all(axis=1)
        if settled.all():
            break
        moving = ~settled
        at_lower[moving], at_upper[moving] = new_lower[moving], new_upper[moving]
        new_free = ~(at_lower | at_upper)
        # a few columns join or leave the free set: S changes by their outer products
        frame, column = np.nonzero(new_free != free)
        cols = C[frame, :, column]                                       # (changes, k)
        weight = np.where(new_free[frame, column], 1.0, -1.0) * h_inv[frame, column]
        if frame.size:                          # pairs come frame by frame (row-major): sum per frame
            starts = np.flatnonzero(np.r_[True, frame[1:] != frame[:-1]])
            schur[frame[starts]] += np.add.reduceat((cols * weight[:, None])[:, :, None] * cols[:, None, :], starts)
        free = new_free
    settled &= np.isfinite(y).all(axis=1)
    kkt = np.full((n, 3), np.inf)
    if settled.all():                          # the usual case: no copies of C
        kkt = kkt_residuals_batch(h * x + c, C, d, lower, upper, x, y, z)
    elif settled.any():
        kkt[settled] = kkt_residuals_batch(h[settled] * x[settled] + c[settled], C[settled], d[settled], lower, upper,
                                           x[settled], y[settled], z[settled])
    accepted = settled & (kkt.max(axis=1) <= min(_DIRECT_KKT_TOLERANCE, tolerance))
    return accepted, x, y, z, iterations, kkt, at_lower, at_upper


def _dual_newton_batch(C: Array, d: Array, h: Array, c: Array, lower: Array, upper: Array, y: Array,
                       tolerance: float, max_iterations: int = 40) -> tuple[Array, ...]:
    """The QPs of ``_active_set_batch`` by damped Newton on their dual, for the frames its updates cycle on.

    With diag(h) > 0 the minimiser for given multipliers y is explicit, x(y) = clip(−(c + Cᵀy)/h,
    l, u), and the dual function φ(y) = ½xᵀdiag(h)x + (c + Cᵀy)ᵀx − dᵀy is concave and C¹ with
    ∇φ = C x(y) − d.  The primal-dual active-set update is Newton's method on ∇φ = 0 without a
    step rule (it can cycle on degenerate frames); here each Newton step Δ = S⁻¹∇φ (S the Schur
    complement of the free set) is an ascent direction and is damped by Armijo backtracking on φ,
    which makes the iteration converge (semismooth Newton, Qi and Sun 1993).  The bound
    multipliers z = −(h x + c + Cᵀy) have the right signs by construction.  Returns (accepted,
    x, y, z, iterations, kkt) with the same KKT test as ``_active_set_batch``.
    """
    n, k, _ = C.shape
    y = np.where(np.isfinite(y), y, 0.0)
    h_inv = 1.0 / h
    C_T = C.transpose(0, 2, 1)
    iterations = np.zeros(n, dtype=int)
    scale = np.maximum(1.0, np.abs(d).max(axis=1))

    def primal(y_: Array) -> tuple[Array, Array, Array]:
        cty_ = (y_[:, None, :] @ C)[:, 0]
        u_ = -(c + cty_) * h_inv
        return np.clip(u_, lower, upper), u_, cty_

    def dual_value(y_: Array) -> Array:
        x_, _, cty_ = primal(y_)
        return np.sum(0.5 * h * x_ * x_ + (c + cty_) * x_, axis=1) - np.sum(d * y_, axis=1)

    active = np.ones(n, dtype=bool)
    for _ in range(max_iterations):
        x, u, _ = primal(y)
        g = (C @ x[:, :, None])[..., 0] - d
        active &= np.abs(g).max(axis=1) > 1e-13 * scale
        if not active.any():
            break
        free = (u > lower) & (u < upper)
        schur = (C * np.where(free, h_inv, 0.0)[:, None, :]) @ C_T
        # a free set that does not span the balance: a ridge keeps the step defined (the KKT test decides)
        ridge = 1e-12 * np.maximum(np.trace(schur, axis1=1, axis2=2), 1e-300)[:, None, None] * np.eye(k)
        step = _solve_many(schur + ridge, g)
        step[~active] = 0.0
        slope = np.sum(g * step, axis=1)
        base = dual_value(y)
        alpha = np.ones(n)
        searching = active.copy()
        for _ in range(30):                       # Armijo backtracking, frame by frame in the batch
            trial = dual_value(y + alpha[:, None] * step)
            ok = trial >= base + 1e-4 * alpha * slope - 1e-14 * np.abs(base)
            searching &= ~ok
            if not searching.any():
                break
            alpha = np.where(searching, 0.5 * alpha, alpha)
        y = y + np.where(active, alpha, 0.0)[:, None] * step
        iterations[active] += 1
    x, u, cty = primal(y)
    z = -(h * x + c + cty)
    z = np.where((u > lower) & (u < upper), 0.0, z)
    kkt = kkt_residuals_batch(h * x + c, C, d, lower, upper, x, y, z)
    accepted = kkt.max(axis=1) <= min(_DIRECT_KKT_TOLERANCE, tolerance)
    return accepted, x, y, z, iterations, kkt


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


def _reference_costs(name: str) -> tuple[Callable, Callable, Callable]:
    """φ, φ', φ'' written from the definitions, independently of the fast path's cost classes."""
    if name in ("emg_assisted", "emg_assisted_bounded"):
        return (lambda g: (1 - g) ** 2, lambda g: -2 * (1 - g), lambda g: 2 + 0 * g)
    if name == "emg_assisted_symmetric":
        def d2(g: np.ndarray) -> np.ndarray:
            return np.where(g < 1, 6 / g**4 - 4 / g**3, 2.0)
        return (lambda g: np.maximum((1 - g) ** 2, (1 - 1 / g) ** 2),
                lambda g: np.where(g < 1, 2 * (1 - 1 / g) / g**2, -2 * (1 - g)), d2)
    if name == "static_optimization":
        return (lambda a: a**2, lambda a: 2 * a, lambda a: 2 + 0 * a)
    if name == "static_optimization_cubic":
        return (lambda a: np.abs(a) ** 3, lambda a: 3 * a * np.abs(a), lambda a: 6 * np.abs(a))
    raise InvalidInputError("solver", f"unknown solver {name!r}")


def reference_solve(name: str, moment_arm_m: np.ndarray, target_moment_Nm: np.ndarray,
                    force_N: np.ndarray | None = None, max_force_N: np.ndarray | None = None, *,
                    passive_force_N: np.ndarray | None = None, gain_active_only: bool = False,
                    bounds: tuple[Any, Any] | None = None, soft: bool = False,
                    moment_tolerance_Nm: float = 1e-6) -> SolverResult:
    """The same problems with scipy, the generic way (the thesis used CVXPY): the verification reference.

    The minimal residual comes from ``scipy.optimize.lsq_linear`` (its trust-region reflective method,
    BVLS if that fails); the cost from ``minimize(method="SLSQP")`` on the cost functions written anew
    from their definitions, the moment balance an equality constraint; in soft mode, or where SLSQP does
    not meet the balance, from ``minimize(method="trust-constr")`` with the exact Hessian (in soft mode
    the balance held within 10⁻⁹ of the moment scale of its minimal-residual value).  The variables are
    scaled to a unit Hessian at the start point, where SLSQP's first quasi-Newton matrix, the identity,
    is then exact (for the quadratic costs everywhere: two iterations).  No warm start, no workspace:
    slow and independent.  The multipliers of the result are least-squares estimates from the solution's
    free elements.  Raises ConvergenceError when scipy does not converge (gains spread over more than
    two decades defeat both methods; the fast path is fine there).
    """
    function = _solver_function(name)
    bounds = inspect.signature(function).parameters["bounds"].default if bounds is None else bounds
    if name.startswith("emg"):
        program = _emg_program(moment_arm_m, target_moment_Nm, force_N, passive_force_N, gain_active_only,
                               bounds, _SYMMETRIC if name == "emg_assisted_symmetric" else _GAIN)
    else:
        program = _static_program(moment_arm_m, target_moment_Nm, max_force_N, passive_force_N, bounds,
                                  _CUBED if name == "static_optimization_cubic" else _SQUARED)
    phi, dphi, d2phi = _reference_costs(name)
    w = program.model_weight
    C, d, lower, upper = program.C, program.d, program.lower, program.upper
    x0 = np.clip(np.full(w.size, 1.0 if program.is_gain else 0.5), lower, upper)
    D = 1.0 / np.sqrt(w * d2phi(x0))
    CD = C * D
    c_scale = np.abs(CD).max()

    def objective(v: np.ndarray) -> float:
        return float(np.sum(w * phi(D * v)))

    def gradient(v: np.ndarray) -> np.ndarray:
        return w * dphi(D * v) * D

    out = optimize.minimize(
        objective, x0 / D, jac=gradient, method="SLSQP",
        constraints=[dict(type="eq", fun=lambda v: (CD @ v - d) / c_scale, jac=lambda v: CD / c_scale)],
        bounds=optimize.Bounds(lower / D, upper / D), options=dict(ftol=1e-13, maxiter=3000))
    status = "solved"
    x = np.clip(out.x * D, lower, upper)
    # SLSQP ends on "positive directional derivative" when ftol is below what it can resolve: the
    # answer stands if it meets the balance and its (estimated) KKT conditions
    met = np.abs(C @ x - d).max() <= moment_tolerance_Nm and (
        out.success or _reference_result(name, status, program, x, dphi, w, d, 0).kkt.max() <= 1e-8)
    if not met:
        # an interior method here, where the fast path uses an active-set one (BVLS)
        lsq = optimize.lsq_linear(C, d, bounds=(lower, upper), method="trf", tol=1e-13, lsq_solver="exact",
                                  max_iter=10000)
        if lsq.status < 1:
            lsq = optimize.lsq_linear(C, d, bounds=(lower, upper), method="bvls", tol=1e-13, lsq_solver="exact")
        slab = 0.0
        if np.abs(C @ lsq.x - d).max() > moment_tolerance_Nm:
            if not soft:
                return _reference_result(name, "infeasible", program, lsq.x, dphi, w, C @ lsq.x, 0)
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
            raise ConvergenceError(f"reference {name}: {out.message}")
        x = np.clip(out.x * D, lower, upper)
    return _reference_result(name, status, program, x, dphi, w, d, out.nit)


def _reference_result(name: str, status: str, program: _Program, x: np.ndarray, dphi: Callable, w: np.ndarray,
                      d: np.ndarray, iterations: int) -> SolverResult:
    C, lower, upper = program.C, program.lower, program.upper
    gradient = w * dphi(x)
    at_lower, at_upper = _active_set(x, lower, upper)
    free = ~(at_lower | at_upper)
    y = np.linalg.lstsq(C[:, free].T, -gradient[free], rcond=None)[0]
    z = -(gradient + C.T @ y)
    z[free] = 0.0
    force = program.force_N(x)
    return SolverResult(solver=f"reference:{name}", status=status, gain=x.copy() if program.is_gain else None,
                        force_N=force, moment_residual_Nm=program.moment_arm_m @ force - program.target_moment_Nm,
                        objective=program.objective(x), iterations=iterations, qp_solves=1,
                        kkt=kkt_residuals(gradient, C, d, lower, upper, x, y, z), moment_multiplier=y)
