"""Isometric neck strength of the model: the largest load on the head its muscles can hold.

A strength test (Vasavada et al. 2001; Fice et al. 2014; the MVC trials of thesis §4.2.4) holds
the head in the neutral posture against a pad and records the force the subject exerts on it.
The model's strength in an exertion is the largest such load for which every one of its 24
rotational equilibria (eq 3.30, all eight levels at once) can be met with activations in
[floor, 1]:

    maximise F  subject to  A (F_passive + C a) = b₀ + F (b₁ − b₀),  floor ≤ a ≤ 1,  F ≥ 0

with A the muscle moment arms, C = F_max f_L f_V the active capacity at full activation, and b
the moment the muscles must supply (RNEA minus ligaments and discs) without the load (b₀) and
with a unit load (b₁): b is affine in F because the posture is fixed.  A linear programme,
solved by HiGHS (``scipy.optimize.linprog``).  Which levels limit it is read from the duals of
their equilibrium rows.

Unlike :func:`cspine_pin.anatomy.anatomy.capacity_Nm` (each level alone, every muscle that acts in the
direction fully active) the muscles here must balance all levels together, as in a subject: de
Bruijn et al. 2016 (Multibody Syst Dyn 36:339) found that this lowers a neck model's flexion
strength by 46 % against an equilibrium at C7-T1 alone.
"""

from __future__ import annotations

import dataclasses
from collections.abc import Sequence

import numpy as np
from scipy.optimize import linprog, minimize_scalar

from ..exceptions import ConvergenceError, InvalidInputError
from ..io.trial import Trial
from ..model.neck import MAX_SPECIFIC_TENSION_N_CM2, SPECIFIC_TENSION_RANGE_N_CM2, NeckModel
from ..pipeline import FrameProblem, NeckEvaluator

#: The exertions: the load the pad exerts ON the head, in the skull frame (x anterior, y left,
#: z up), and its point (m, unscaled, from the C0-C1 centre; scaled with the skull): pushing the
#: forehead forward (flexion) meets a force backward on the forehead, and so on.  The rotations
#: are pure moments about the skull's z axis (N·m per unit load; no point).
EXERTIONS: dict[str, tuple[tuple[float, float, float], tuple[float, float, float] | None]] = {
    "flexion": ((-1.0, 0.0, 0.0), (0.09, 0.0, 0.09)),
    "extension": ((1.0, 0.0, 0.0), (-0.08, 0.0, 0.06)),
    "lateral_right": ((0.0, 1.0, 0.0), (0.015, -0.08, 0.09)),
    "lateral_left": ((0.0, -1.0, 0.0), (0.015, 0.08, 0.09)),
    "rotation_left": ((0.0, 0.0, -1.0), None),
    "rotation_right": ((0.0, 0.0, 1.0), None),
}
#: Per exertion: the component of the neck's net moment that measures it (level frame: flexion
#: about +y, left bending about -x, left rotation about +z), its sign, and the rotational DOF of
#: each level (0 flexion, 1 lateral bending, 2 axial rotation) whose equilibrium rows it loads.
_AXIS = {"flexion": (1, 1.0, 0), "extension": (1, -1.0, 0), "lateral_right": (0, 1.0, 1),
         "lateral_left": (0, -1.0, 1), "rotation_left": (2, 1.0, 2), "rotation_right": (2, -1.0, 2)}
#: Levels whose equilibrium dual is at least this fraction of the largest count as limiting.
_LIMITING = 0.05


@dataclasses.dataclass(frozen=True)
class StrengthResult:
    """The model's strength in one exertion.

    Attributes:
        exertion: a key of :data:`EXERTIONS`.
        load: the largest load held: N for a pad force, N·m for a rotation moment.
        moment_Nm: {level: N·m} the moment the neck exerts at each level's centre to hold that
            load (minus the load's moment about the centre), along the exertion's anatomical axis,
            positive in the exertion's sense: what a strength study reports about its reference.
        limiting_levels: the levels whose equilibrium about the exertion's axis binds at the
            maximum (duals of those rows at least 5 % of the largest).
        element_activation: (E_m,) activations of the muscle elements at the maximum.
    """

    exertion: str
    load: float
    moment_Nm: dict[str, float]
    limiting_levels: tuple[str, ...]
    element_activation: np.ndarray


def _check(exertion: str) -> None:
    if exertion not in EXERTIONS:
        raise InvalidInputError("exertion", f"unknown exertion {exertion!r}; one of {', '.join(EXERTIONS)}")


def load_problem(evaluator: NeckEvaluator, exertion: str) -> tuple[FrameProblem, np.ndarray, np.ndarray]:
    """(problems without and with a unit load, b₁ − b₀, and the unit load's (8, 3) net joint moment).

    The unit load's generalized forces and net joint moments (level frames) come from RNEA with
    and without it: exact, RNEA being affine in the external load at a fixed posture.
    """
    _check(exertion)
    direction, point = EXERTIONS[exertion]
    scale = np.asarray(evaluator.neck.scale_factors["skull"], dtype=float)
    return _unit_load_problem(evaluator, np.asarray(direction, dtype=float),
                              None if point is None else np.asarray(point, dtype=float) * scale)


def _unit_load_problem(evaluator: NeckEvaluator, direction: np.ndarray, point_in_skull_m: np.ndarray | None
                       ) -> tuple[FrameProblem, np.ndarray, np.ndarray]:
    """:func:`load_problem` of a unit load along ``direction`` (skull frame) at ``point_in_skull_m``
    (m), or a unit moment about ``direction`` when the point is None."""
    neck = evaluator.neck
    q = np.repeat(neck.neutral()[None], 2, axis=0)
    zero = np.zeros_like(q)
    unit = np.stack([np.zeros(3), direction])
    if point_in_skull_m is None:
        loads = evaluator.dynamics.compute(q, zero, zero, external_moment_Nm=unit, external_frame="skull")
    else:
        loads = evaluator.dynamics.compute(q, zero, zero, external_force_N=unit,
                                           external_point_in_skull_m=point_in_skull_m, external_frame="skull")
    problems = evaluator.frames(q, zero, loads.tau, np.ones((2, evaluator.n_muscle)))
    per_unit = problems.b_Nm[1] - problems.b_Nm[0]
    # what the neck must add at each centre to hold the unit load (= minus the load's moment about it)
    moment = loads.moment_Nm[1] - loads.moment_Nm[0]
    return problems, per_unit, moment


def _largest_load(problems: FrameProblem, per_unit: np.ndarray, floor: float, tension_scale: float = 1.0):
    """The LP of the module docstring (HiGHS's result), the muscles' forces scaled by ``tension_scale``
    (σ_max over the model's: F_max, hence the active capacity and the passive force, is ∝ σ_max)."""
    A, b0 = problems.A_muscle[0], problems.b_Nm[0]
    capacity = tension_scale * problems.force_active_N[0]
    passive = tension_scale * problems.force_passive_N[0]
    n = A.shape[1]
    # variables [a (n), F]; equality A C a - F (b1 - b0) = b0 - A F_passive
    a_eq = np.hstack([A * capacity, -per_unit[:, None]])
    b_eq = b0 - A @ passive
    cost = np.zeros(n + 1)
    cost[-1] = -1.0
    bounds = [(floor, 1.0)] * n + [(0.0, None)]
    return linprog(cost, A_eq=a_eq, b_eq=b_eq, bounds=bounds, method="highs")


def isometric_strength(model: NeckModel, exertion: str, *, evaluator: NeckEvaluator | None = None,
                       floor: float = 0.0) -> StrengthResult:
    """The largest load of ``exertion`` the model holds in the neutral posture (module docstring).

    Args:
        model: the subject's NeckModel (its helmet, if any, is part of the head).
        exertion: a key of :data:`EXERTIONS`.
        evaluator: a NeckEvaluator of ``model`` to reuse (built if not given).
        floor: the lowest activation of every muscle (co-contraction), in [0, 1).
    """
    if not 0.0 <= floor < 1.0:
        raise InvalidInputError("floor", f"must lie in [0, 1), got {floor!r}")
    ev = evaluator or NeckEvaluator(model)
    problems, per_unit, unit_moment = load_problem(ev, exertion)
    res = _largest_load(problems, per_unit, floor)
    if res.status == 2:
        raise InvalidInputError("model", f"{exertion}: the muscles cannot hold the neutral posture even without a load"
                                         + (f" (activation floor {floor})" if floor else ""))
    if res.status == 3:
        raise ConvergenceError(f"{exertion}: the load is unbounded (the load does not load the neck?)")
    if res.status != 0:
        raise ConvergenceError(f"{exertion}: HiGHS stopped: {res.message}")
    n = problems.A_muscle.shape[2]
    load = float(res.x[-1])
    k, sign, dof = _AXIS[exertion]
    # the levels whose equilibrium about the exertion's axis binds: the duals of those rows
    duals = np.abs(res.eqlin.marginals).reshape(8, 3)[:, dof]
    limiting = tuple(lvl for lvl, d in zip(model.levels, duals) if d >= _LIMITING * duals.max()) if duals.max() > 0 else ()
    moments = {lvl: float(sign * load * unit_moment[i, k]) for i, lvl in enumerate(model.levels)}
    return StrengthResult(exertion, load, moments, limiting, res.x[:n].copy())


#: The window over which an MVC trial's force is averaged for its peak (s): the largest mean over any
#: window this long, as strength studies report a sustained maximum rather than a spike.
MVC_WINDOW_S = 0.5
#: σ_max the calibration searches (N/cm²): the model's accepted range.
CALIBRATION_BOUNDS_N_CM2 = (1.0, MAX_SPECIFIC_TENSION_N_CM2)


@dataclasses.dataclass(frozen=True)
class MvcForce:
    """An MVC trial's peak force on the head: its mean over the strongest :data:`MVC_WINDOW_S`.

    Attributes:
        trial: the trial's name.
        peak_N: the magnitude of the mean force over the window.
        direction: (3,) its unit direction, skull frame; point_in_skull_m: (3,) its mean point (m).
        window_s: (start, end) of the window on the trial's clock.
    """

    trial: str
    peak_N: float
    direction: np.ndarray
    point_in_skull_m: np.ndarray
    window_s: tuple[float, float]


def mvc_force(trial: Trial) -> MvcForce:
    """The peak of an MVC trial's load-cell force (:class:`MvcForce`); InvalidInputError naming the
    field when the trial has no load cell, no load point, or is shorter than the window."""
    name = trial.name or "trial"
    if trial.external_force_N is None:
        raise InvalidInputError(f"{name}: external_force_N", "an MVC trial needs its load cell's force (a "
                                "manifest's force column, or LC_Fx/LC_Fy/LC_Fz in its C3D file)")
    if trial.external_point_in_skull_m is None:
        raise InvalidInputError(f"{name}: external_point_in_skull_m", "an MVC trial needs the point the load "
                                "cell pushes on (the manifest's load_point_x_m/y_m/z_m)")
    if trial.external_frame != "skull":
        raise InvalidInputError(f"{name}: external_frame", f"the calibration takes the force in the skull frame, "
                                                           f"not {trial.external_frame!r}")
    force = np.asarray(trial.external_force_N, dtype=float)
    width = max(1, int(round(MVC_WINDOW_S * trial.rate_hz)))
    if len(force) < width:
        raise InvalidInputError(f"{name}: external_force_N", f"{len(force)} frames, shorter than the "
                                                             f"{MVC_WINDOW_S:g} s window of a peak")
    if not np.all(np.isfinite(force)):
        raise InvalidInputError(f"{name}: external_force_N", "NaN in the load cell's force")
    kernel = np.ones(width) / width
    mean = np.stack([np.convolve(force[:, k], kernel, mode="valid") for k in range(3)], axis=1)
    start = int(np.argmax(np.linalg.norm(mean, axis=1)))
    peak = mean[start]
    size = float(np.linalg.norm(peak))
    if size <= 0.0:
        raise InvalidInputError(f"{name}: external_force_N", "the load cell's force is zero throughout")
    point = np.asarray(trial.external_point_in_skull_m, dtype=float)[start:start + width].mean(axis=0)
    t = trial.time_s
    return MvcForce(name, size, peak / size, point, (float(t[start]), float(t[start + width - 1])))


@dataclasses.dataclass(frozen=True)
class StrengthCalibration:
    """σ_max fitted so that the model's strength matches a subject's MVC forces (:func:`calibrate_strength`).

    Attributes:
        specific_tension_N_cm2: the fitted σ_max (one value, every muscle).
        model_specific_tension_N_cm2: the σ_max of the model it was fitted on.
        forces: the MVC peaks it was fitted to.
        model_load_N: the calibrated model's strength along each MVC force (same order).
        within_literature: whether σ_max lies within Table 3.6's 25-100 N/cm².
    """

    specific_tension_N_cm2: float
    model_specific_tension_N_cm2: float
    forces: tuple[MvcForce, ...]
    model_load_N: tuple[float, ...]
    within_literature: bool

    @property
    def relative_error(self) -> np.ndarray:
        """Calibrated model strength over MVC force, minus 1, per trial."""
        return np.array(self.model_load_N) / np.array([f.peak_N for f in self.forces]) - 1.0

    def report(self) -> str:
        """The calibrated value, its bounds check and the per-trial fit, as lines of text."""
        lo, hi = SPECIFIC_TENSION_RANGE_N_CM2
        check = "within" if self.within_literature else "OUTSIDE"
        lines = [f"specific tension σ_max = {self.specific_tension_N_cm2:.1f} N/cm² ({check} Table 3.6's "
                 f"{lo:g}-{hi:g}; the model had {self.model_specific_tension_N_cm2:g})",
                 f"{'MVC trial':36s} {'MVC N':>8s} {'model N':>8s} {'error':>7s}"]
        for f, load, err in zip(self.forces, self.model_load_N, self.relative_error):
            lines.append(f"{f.trial:36s} {f.peak_N:8.1f} {load:8.1f} {100 * err:+6.1f} %")
        return "\n".join(lines)


def calibrate_strength(model: NeckModel, mvc_trials: Sequence[Trial], *, evaluator: NeckEvaluator | None = None,
                       floor: float = 0.0) -> StrengthCalibration:
    """The σ_max (one value for every muscle) with which the model's isometric strength, every level
    balanced, matches the subject's MVC forces: least squares of the relative errors.

    Each trial's peak force (:func:`mvc_force`: its direction, point and size) is held by the model in
    the neutral posture; the model's strength along it is the LP of :func:`isometric_strength`, in
    which the muscles' forces scale with σ_max, so one set of frame problems per trial serves every
    σ_max tried.  Build the calibrated model with ``NeckModel.build(...,
    specific_tension_N_cm2=result.specific_tension_N_cm2)``.

    Raises InvalidInputError for a trial without a load cell (naming it) or no trials, and
    ConvergenceError when no σ_max in (0, 200] N/cm² fits (the MVC forces beyond what the model can
    hold at 200, or a load the model cannot hold at any).
    """
    trials = list(mvc_trials)
    if not trials:
        raise InvalidInputError("mvc_trials", "no MVC trials to calibrate on")
    if not 0.0 <= floor < 1.0:
        raise InvalidInputError("floor", f"must lie in [0, 1), got {floor!r}")
    forces = tuple(mvc_force(t) for t in trials)
    ev = evaluator or NeckEvaluator(model)
    sigma0 = model.specific_tension_N_cm2
    problems = [_unit_load_problem(ev, f.direction, f.point_in_skull_m)[:2] for f in forces]

    def loads(sigma: float) -> np.ndarray:
        out = []
        for pr, per_unit in problems:
            res = _largest_load(pr, per_unit, floor, sigma / sigma0)
            out.append(float(res.x[-1]) if res.status == 0 else 0.0)   # infeasible: holds nothing
        return np.array(out)

    peaks = np.array([f.peak_N for f in forces])
    lo, hi = CALIBRATION_BOUNDS_N_CM2
    fit = minimize_scalar(lambda sigma: float(np.sum((loads(sigma) / peaks - 1.0) ** 2)), bounds=(lo, hi),
                          method="bounded", options={"xatol": 1e-3})
    sigma = float(fit.x)
    held = loads(sigma)
    if not fit.success or sigma > hi - 1e-2 or sigma < lo + 1e-2 or not np.all(held > 0):
        raise ConvergenceError(f"specific_tension: no σ_max in ({lo:g}, {hi:g}] N/cm² makes the model as strong as "
                               f"the MVC forces ({', '.join(f'{p:.0f} N' for p in peaks)}); the best, "
                               f"{sigma:.1f} N/cm², holds {', '.join(f'{h:.0f} N' for h in held)}")
    lit_lo, lit_hi = SPECIFIC_TENSION_RANGE_N_CM2
    return StrengthCalibration(sigma, sigma0, forces, tuple(float(h) for h in held), lit_lo <= sigma <= lit_hi)


def strength_table(model: NeckModel, *, evaluator: NeckEvaluator | None = None, floor: float = 0.0,
                   exertions: Sequence[str] = tuple(EXERTIONS)) -> dict[str, StrengthResult]:
    """:func:`isometric_strength` for every exertion (one evaluator shared)."""
    ev = evaluator or NeckEvaluator(model)
    return {e: isometric_strength(model, e, evaluator=ev, floor=floor) for e in exertions}
