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
from scipy.optimize import linprog

from ..exceptions import ConvergenceError, InvalidInputError
from ..model.neck import NeckModel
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
    neck = evaluator.neck
    direction, point = EXERTIONS[exertion]
    q = np.repeat(neck.neutral()[None], 2, axis=0)
    zero = np.zeros_like(q)
    unit = np.stack([np.zeros(3), np.asarray(direction, dtype=float)])
    if point is None:
        loads = evaluator.dynamics.compute(q, zero, zero, external_moment_Nm=unit, external_frame="skull")
    else:
        p = np.asarray(point, dtype=float) * np.asarray(neck.scale_factors["skull"], dtype=float)
        loads = evaluator.dynamics.compute(q, zero, zero, external_force_N=unit, external_point_in_skull_m=p,
                                           external_frame="skull")
    problems = evaluator.frames(q, zero, loads.tau, np.ones((2, evaluator.n_muscle)))
    per_unit = problems.b_Nm[1] - problems.b_Nm[0]
    # what the neck must add at each centre to hold the unit load (= minus the load's moment about it)
    moment = loads.moment_Nm[1] - loads.moment_Nm[0]
    return problems, per_unit, moment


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
    A, b0 = problems.A_muscle[0], problems.b_Nm[0]
    capacity, passive = problems.force_active_N[0], problems.force_passive_N[0]
    n = A.shape[1]
    # variables [a (n), F]; equality A C a - F (b1 - b0) = b0 - A F_passive
    a_eq = np.hstack([A * capacity, -per_unit[:, None]])
    b_eq = b0 - A @ passive
    cost = np.zeros(n + 1)
    cost[-1] = -1.0
    bounds = [(floor, 1.0)] * n + [(0.0, None)]
    res = linprog(cost, A_eq=a_eq, b_eq=b_eq, bounds=bounds, method="highs")
    if res.status == 2:
        raise InvalidInputError("model", f"{exertion}: the muscles cannot hold the neutral posture even without a load"
                                         + (f" (activation floor {floor})" if floor else ""))
    if res.status == 3:
        raise ConvergenceError(f"{exertion}: the load is unbounded (the load does not load the neck?)")
    if res.status != 0:
        raise ConvergenceError(f"{exertion}: HiGHS stopped: {res.message}")
    load = float(res.x[-1])
    k, sign, dof = _AXIS[exertion]
    # the levels whose equilibrium about the exertion's axis binds: the duals of those rows
    duals = np.abs(res.eqlin.marginals).reshape(8, 3)[:, dof]
    limiting = tuple(lvl for lvl, d in zip(model.levels, duals) if d >= _LIMITING * duals.max()) if duals.max() > 0 else ()
    moments = {lvl: float(sign * load * unit_moment[i, k]) for i, lvl in enumerate(model.levels)}
    return StrengthResult(exertion, load, moments, limiting, res.x[:n].copy())


def strength_table(model: NeckModel, *, evaluator: NeckEvaluator | None = None, floor: float = 0.0,
                   exertions: Sequence[str] = tuple(EXERTIONS)) -> dict[str, StrengthResult]:
    """:func:`isometric_strength` for every exertion (one evaluator shared)."""
    ev = evaluator or NeckEvaluator(model)
    return {e: isometric_strength(model, e, evaluator=ev, floor=floor) for e in exertions}
