"""Muscle forces from net moments: the indeterminacy solvers of section 3.4 (eq 3.29-3.31), by name.

Every solver answers one question per frame: which muscle element forces balance the moments the
muscles must supply on the rotary DOF (eq 3.29-3.30)?

    A f = b,   A = −(∂ℓ/∂q_rot)ᵀ   (n_rot × n_m, N·m per N of tension: the rotational rows of −J_mᵀ),
               b = τ_rot − τ_lig,rot − τ_disc   (N·m)

``SOLVERS`` holds one ``SolverSpec`` per solver (the qpsolvers way: a solver is an entry, not a
branch); ``solve`` and ``Solver`` take one set of arrays whatever the solver:

=============================  =================================================================
``emg_assisted``               min Σ (1 − g_m)² F_m  s.t.  A (g ∘ F) = b, g ≥ 0          (eq 3.31)
``emg_assisted_bounded``       the same with 0.5 ≤ g ≤ 1.5 (Gagnon et al. 2011, section 3.4.1)
``emg_assisted_symmetric``     min Σ F_m max{(1 − g_m)², (1 − 1/g_m)²}             (section 4.4.2)
``static_optimization``        min Σ (f_m / F_max,m)²  s.t.  A f = b, 0 ≤ f ≤ F_max    (no EMG)
``static_optimization_cubic``  min Σ (f_m / PCSA_m)³  s.t.  A f = b, f ≥ 0 (Crowninshield-Brand)
``<any of them>_reference``    the same program by scipy's generic solvers (``reference``)
=============================  =================================================================

F is the EMG-predicted force of each element (N); the weight of each element is the force its gain
scales, as the thesis relaxes Cholewicki and McGill's moment weighting (3.4.1).  With
``gain_active_only=True`` the gain scales only the active part: f = g ∘ F_active + F_passive.  For
static optimisation the variable is a = f / F_max and f = F_passive + a ∘ F_max when the passive
forces are given; the cubic cost's variable is unbounded above, as in the original.

All of them are one program (``program``): a frame is "solved" only if the KKT residuals of its own
problem (``kernel.KKTResiduals``) are below ``kkt_tolerance`` and its moment residual below
``moment_tolerance_Nm``, "infeasible" (the minimal-residual point) or "soft" otherwise.  Many frames
at once (``Solver.solve_batch``, what ``run_trial`` uses): for the quadratic costs the frames go in
blocks of ten through the kernel, each from the binding sets of the last frame before its block; a
frame it does not settle goes through the tiers, phase 1 and soft mode one by one.
"""

from __future__ import annotations

import dataclasses
from typing import Any

import numpy as np

from ..exceptions import ConvergenceError, InvalidInputError
from .kernel import KKTResiduals, Workspace
from .program import (CUBED_FRACTION, GAIN_DEVIATION, SQUARED_FRACTION, SYMMETRIC_GAIN_DEVIATION, Cost, Options,
                      Program, build_program, solve_frame)
from .reference import reference_solve

Array = np.ndarray

#: A frame's status; "failed" only from ``Solver.solve_batch`` (and run_trial): the solver did not finish it.
STATUSES = ("solved", "infeasible", "soft", "failed")
GAGNON_GAIN_BOUNDS = (0.5, 1.5)
#: Frames ``Solver.solve_batch`` solves together: a block starts from the sets of the frame before it.
_BATCH_FRAMES = 10


@dataclasses.dataclass(frozen=True)
class SolverSpec:
    """A solver: its cost, its variable, its default bounds and how a frame is solved.

    Attributes:
        variable: "gain" (f = f₀ + g ∘ F: needs the EMG-predicted forces F) or "activation"
            (a = f / F_max: needs F_max).
        companion: the quadratic cost whose solution starts a non-quadratic cost's SQP.
        reference: scipy's generic solvers, frame by frame and cold (the thesis's way), instead of
            the kernel.
    """

    name: str
    cost: Cost
    variable: str
    bounds: tuple[float, float]
    companion: Cost | None = None
    reference: bool = False

    @property
    def needs_emg(self) -> bool:
        return self.variable == "gain"

    @property
    def reference_name(self) -> str:
        """The name of the entry that solves this program by the reference method."""
        return self.name if self.reference else f"{self.name}_reference"


_KERNEL_SOLVERS = (
    SolverSpec("emg_assisted", GAIN_DEVIATION, "gain", (0.0, np.inf)),
    SolverSpec("emg_assisted_bounded", GAIN_DEVIATION, "gain", GAGNON_GAIN_BOUNDS),
    SolverSpec("emg_assisted_symmetric", SYMMETRIC_GAIN_DEVIATION, "gain", (0.0, np.inf), GAIN_DEVIATION),
    SolverSpec("static_optimization", SQUARED_FRACTION, "activation", (0.0, 1.0)),
    SolverSpec("static_optimization_cubic", CUBED_FRACTION, "activation", (0.0, np.inf), SQUARED_FRACTION),
)
SOLVERS: dict[str, SolverSpec] = {spec.name: spec for kernel in _KERNEL_SOLVERS for spec in (
    kernel, dataclasses.replace(kernel, name=kernel.reference_name, reference=True))}


def solver_spec(name: str) -> SolverSpec:
    """The entry of ``SOLVERS`` called ``name``; InvalidInputError if there is none."""
    try:
        return SOLVERS[name]
    except KeyError:
        raise InvalidInputError("solver", f"unknown solver {name!r}; known: {', '.join(SOLVERS)}") from None


@dataclasses.dataclass
class SolverResult:
    """The answer of one frame (fields as ``BatchSolution`` without its frame axis).

    ``objective`` is in N for the EMG-assisted costs, dimensionless for static optimisation;
    ``iterations`` counts a Newton step or a ProxSuite iteration as one; ``kkt`` is of the problem
    solved (the hard one, phase 1 or phase 2); −``moment_multiplier`` is the marginal cost of one
    more N·m on each DOF.
    """

    solver: str
    status: str
    gain: Array | None
    force_N: Array
    moment_residual_Nm: Array
    objective: float
    iterations: int
    qp_solves: int
    kkt: KKTResiduals
    moment_multiplier: Array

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


@dataclasses.dataclass
class BatchSolution:
    """The answers of N frames as arrays; ``result[i]`` is frame i's ``SolverResult``.

    Attributes:
        status: (N,) "solved" (moment balance met, KKT verified), "infeasible" (the balance cannot
            be met within the bounds: the minimal-residual point), "soft" (then the cost minimised
            among the minimal-residual points) or "failed" (NaN everywhere).
        gain: (N, n_m) gains, None for static optimisation; force_N: (N, n_m) element forces (N),
            passive part included; moment_residual_Nm: (N, n_rot) A f − b; objective: (N,) the cost;
        iterations, qp_solves: (N,); kkt: (N, 3) stationarity, primal feasibility, complementarity;
        moment_multiplier: (N, n_rot) the multipliers y of the balance.
    """

    solver: str
    status: Array
    gain: Array | None
    force_N: Array
    moment_residual_Nm: Array
    objective: Array
    iterations: Array
    qp_solves: Array
    kkt: Array
    moment_multiplier: Array

    @classmethod
    def failed(cls, solver: str, n: int, k: int, m: int, gain: bool) -> BatchSolution:
        """N frames, each "failed" until written."""
        return cls(solver, np.full(n, "failed", dtype=object), np.full((n, m), np.nan) if gain else None,
                   np.full((n, m), np.nan), np.full((n, k), np.nan), np.full(n, np.nan), np.zeros(n, dtype=int),
                   np.zeros(n, dtype=int), np.full((n, 3), np.nan), np.full((n, k), np.nan))

    def write(self, frames: Any, program: Program, status: str, x: Array, y: Array, kkt: Array, iterations: Any,
              qp_solves: Any) -> None:
        """The answers at x of ``frames`` (an index, or indices with a leading axis on everything else)."""
        x = np.clip(x, program.lower, program.upper)
        self.status[frames] = status
        if self.gain is not None:
            self.gain[frames] = x
        self.force_N[frames] = program.force_N(x)
        self.moment_residual_Nm[frames] = program.moment_residual_Nm(x)
        self.objective[frames] = program.objective(x)
        self.iterations[frames], self.qp_solves[frames] = iterations, qp_solves
        self.kkt[frames], self.moment_multiplier[frames] = kkt, y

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


class Solver:
    """A solver of ``SOLVERS`` and its workspace, for a sequence of frames (warm-started frame to frame).

    >>> solver = Solver("emg_assisted", bounds=(0.0, 3.0))
    >>> results = [solver.solve(A_k, b_k, force_N=F_k) for A_k, b_k, F_k in frames]   # doctest: +SKIP

    Args:
        name: a key of ``SOLVERS``.
        warm_start, active_set_prediction: see ``kernel.Workspace``.
        options: the fields of ``program.Options`` (bounds, soft, gain_active_only, tolerances).
    """

    def __init__(self, name: str, *, warm_start: bool = True, active_set_prediction: bool = True,
                 **options: Any) -> None:
        self.spec = solver_spec(name)
        fields = {f.name for f in dataclasses.fields(Options)} - (set() if self.spec.needs_emg else {"gain_active_only"})
        for key in options:
            if key not in fields:
                raise InvalidInputError(key, f"not an option of {name}")
        self.options = Options(**options)
        if self.options.bounds is None:
            self.options = dataclasses.replace(self.options, bounds=self.spec.bounds)
        self.workspace = Workspace(warm_start, active_set_prediction)

    @property
    def name(self) -> str:
        return self.spec.name

    def solve(self, moment_arm_m: Any, target_moment_Nm: Any, *, force_N: Any = None, max_force_N: Any = None,
              passive_force_N: Any = None) -> SolverResult:
        """One frame: A (n_rot, n_m), b (n_rot,), the forces (n_m,); ConvergenceError if it cannot be finished.

        force_N is the EMG-predicted force F (N) a gain solver needs, max_force_N the F_max (N) static
        optimisation needs; passive_force_N the passive part of either.
        """
        A = np.asarray(moment_arm_m, dtype=float)
        if A.ndim != 2:
            raise InvalidInputError("moment_arm_m", f"expected (n_rot, n_muscle), got shape {A.shape}")
        frame = [None if a is None else np.asarray(a, dtype=float)[None]
                 for a in (target_moment_Nm, force_N, max_force_N, passive_force_N)]
        return self._run(A[None], *frame, strict=True)[0]

    def solve_batch(self, moment_arm_m: Any, target_moment_Nm: Any, *, force_N: Any = None, max_force_N: Any = None,
                    passive_force_N: Any = None) -> BatchSolution:
        """N consecutive frames: arrays as :meth:`solve` with a leading frame axis (max_force_N (n_m,) or (N, n_m)).

        The same answers as N calls of :meth:`solve`.  A frame whose solve raises ConvergenceError is
        "failed" (NaN) and the workspace starts afresh.
        """
        return self._run(moment_arm_m, target_moment_Nm, force_N, max_force_N, passive_force_N, strict=False)

    def _run(self, A: Any, b: Any, force_N: Any, max_force_N: Any, passive_force_N: Any,
             strict: bool) -> BatchSolution:
        spec, options = self.spec, self.options
        program = build_program(spec.name, spec.cost, spec.companion, spec.needs_emg, A, b,
                                force_N if spec.needs_emg else max_force_N, passive_force_N, options)
        n, k, m = program.C.shape
        out = BatchSolution.failed(spec.name, n, k, m, spec.needs_emg)
        blocks = spec.cost.quadratic and not spec.reference and not options.soft
        h, c = program.quadratic() if blocks else (None, None)
        i = 0
        while i < n:
            block = slice(i, min(i + _BATCH_FRAMES, n))
            predicted = self.workspace.predict(h[block], c[block], program.C[block], program.d[block], program.lower,
                                               program.upper, options.kkt_tolerance) if blocks else None
            if predicted is None:         # no binding sets to start from: this frame's own solve gives them
                self._frame(out, program, i, strict)
                i += 1
                continue
            accepted, qp, kkt, at_lower, at_upper = predicted
            rows = program[block]
            accepted &= np.abs(rows.moment_residual_Nm(qp.x)).max(axis=1) <= options.moment_tolerance_Nm
            done = np.flatnonzero(accepted)
            out.write(done + i, rows[done], "solved", qp.x[done], qp.y[done], kkt[done], qp.iterations[done], 1)
            for j in range(block.stop - i):
                if not accepted[j]:
                    self._frame(out, program, i + j, strict)
                elif j + 1 == block.stop - i or not accepted[j + 1]:
                    # the frame before the next one solved alone (or the next block) starts from this one
                    self.workspace.solved(qp.x[j], (at_lower[j], at_upper[j]))
            i = block.stop
        return out

    def _frame(self, out: BatchSolution, program: Program, i: int, strict: bool) -> None:
        try:
            frame = (reference_solve(program[i], self.options) if self.spec.reference
                     else solve_frame(program[i], self.options, self.workspace))
        except ConvergenceError:
            if strict:
                raise
            self.reset()
            return
        out.write(i, program[i], *frame)

    def reset(self) -> None:
        """Forget the previous frames (the next solve is cold)."""
        self.workspace = Workspace(self.workspace.warm_start, self.workspace.active_set_prediction)

    def __repr__(self) -> str:
        options = ", ".join(f"{f.name}={getattr(self.options, f.name)!r}" for f in dataclasses.fields(Options))
        return f"Solver({self.name!r}, {options}; {self.workspace!r})"


def solve(name: str, moment_arm_m: Any, target_moment_Nm: Any, *, force_N: Any = None, max_force_N: Any = None,
          passive_force_N: Any = None, workspace: Workspace | None = None, **options: Any) -> SolverResult:
    """One frame with the solver called ``name`` (arrays as :meth:`Solver.solve`, options as ``Solver``).

    Cold, unless ``workspace`` carries the state of the frames before (``Solver`` holds one).
    """
    solver = Solver(name, warm_start=False, **options)
    if workspace is not None:
        solver.workspace = workspace
    return solver.solve(moment_arm_m, target_moment_Nm, force_N=force_N, max_force_N=max_force_N,
                        passive_force_N=passive_force_N)
