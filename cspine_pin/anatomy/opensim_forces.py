"""The anatomy's tissues as OpenSim force elements: muscles, ligaments, discs (for ``Anatomy.to_osim``).

Every law is written as an OpenSim ``ExpressionBasedFunction`` (Lepton) of the law itself, so the
laws map exactly but for two details OpenSim imposes (the passive clamp and the ligament's slack
below, both measured):

* **Muscle elements → ``RigidTendonMuscle``**, the path the element's own points (origin, via
  points, insertion) on the same bodies.  Our musculotendon is a contractile element whose rest
  length is its neutral length, without tendon (tissues.muscle_force_N), which is OpenSim's rigid
  tendon with ``tendon_slack_length`` = 0 and ``optimal_fiber_length`` = the rest length ℓ_rest:
  OpenSim's normalised fiber length is then our l̃ = ℓ/ℓ_rest (plus SimTK::Eps, 2e-16 m).
  ``max_isometric_force`` = F_max = σ_max · PCSA of the element; ``max_contraction_velocity`` =
  v_max (rest lengths per second), so OpenSim's normalised fiber velocity is ℓ̇/(ℓ_rest v_max),
  our shortening velocity with its sign turned.  The curves are eq 3.15 (active), eq 3.14 in its
  Thelen form (passive) and eq 3.16-3.17 (force-velocity) with the element's HillParameters.
  OpenSim's force is F_max (a f_l f_v + f_PE), ours too: activation is the muscle's control (no
  activation dynamics in either), pennation 0.  The one difference: OpenSim's RigidTendonMuscle
  clamps f_PE to [0, 10] (RigidTendonMuscle::calcMuscleLengthInfo), which our law reaches at
  l̃ = 1 + l_max ln(1 + 10 (e^{k_PE} − 1))/k_PE = 2.05 rest lengths (:data:`PASSIVE_CLAMP`);
  beyond it OpenSim's passive force stays at 10 F_max where ours grows on.  Random postures within
  the joint limits stretch 0-5 of the 220 elements that far (tests/test_osim.py); the seven postures
  of §4.2.1 stretch none beyond 1.83 rest lengths (rot45ext30).
* **Ligament elements → ``Ligament``** with ``pcsa_force`` 1 N and the force-length curve eq 3.11-3.12
  (erf) in newtons of λ = ℓ/``resting_length``.  OpenSim's Ligament gives no force at or below
  its resting length; eq 3.11 never quite reaches 0 below slack, so ``resting_length`` is put
  where eq 3.11's toe has fallen to (k σ/√2π) e^{−50} of its scale (μ + ξ = −10 σ) or, if that
  is shorter, at 10 % of the slack length: :func:`ligament_cutoff_force_N` is the force left out
  there (4e-19 N at most for this anatomy).
* **Discs → ``ExpressionBasedCoordinateForce``** on each rotation of a disc level, eq 3.13 in
  degrees of the coordinate (rad in OpenSim), the same restoring sign.
"""

from __future__ import annotations

import math
import xml.etree.ElementTree as ET
from typing import TYPE_CHECKING

import numpy as np

from ..model.neck import LEVEL_CHILD
from ..model.opensim_model import body_path, coordinate_name, number, numbers, sub
from ..names import ROTATIONS, SEGMENTS
from .tissues import SQRT_2PI, HillParameters

if TYPE_CHECKING:                   # the anatomy is only an argument here; anatomy imports this module
    from .anatomy import Anatomy

#: OpenSim's RigidTendonMuscle clamps the passive force-length multiplier to this (of F_max).
PASSIVE_CLAMP = 10.0
#: Where the resting length of an exported ligament sits below its slack length, in σ of eq 3.11.
LIGAMENT_CUTOFF_SIGMAS = 10.0
#: The shortest resting length of an exported ligament, as a fraction of its slack length.
LIGAMENT_MIN_RESTING_FRACTION = 0.1


def _function(parent: ET.Element, name: str, expression: str) -> None:
    f = sub(parent, "ExpressionBasedFunction", name=name)
    sub(f, "expression", expression)
    sub(f, "variables", "x")


def hill_expressions(hill: HillParameters) -> dict[str, str]:
    """The three curves of a RigidTendonMuscle in Lepton, x OpenSim's normalised fiber length or velocity.

    active: exp(−S_K (x − l_0)²) (eq 3.15); passive: (e^{k_PE max(x − 1, 0)/l_max} − 1)/(e^{k_PE} − 1)
    (eq 3.14, Thelen form); force-velocity of the lengthening velocity x (= −our shortening
    velocity): max((1 + x)/(1 − x/a_f), 0) shortening (eq 3.16), (1 + x α/β)/(1 + x/β) lengthening
    (eq 3.17), written as the sum of the two branches at max(x, 0) and min(x, 0) less 1.
    """
    n = number
    return {
        "active_force_length_curve": f"exp(-{n(hill.s_k)}*(x-{n(hill.l_opt)})^2)",
        "passive_force_length_curve": (f"(exp({n(hill.k_pe)}*max(x-1,0)/{n(hill.l_max)})-1)"
                                       f"/{n(math.expm1(hill.k_pe))}"),
        # ecc(max(x, 0)) + conc(min(x, 0)) - 1: each branch is 1 on the other side, and no
        # denominator can vanish (OpenSim's Lepton has no select())
        "force_velocity_curve": (f"(1+max(x,0)*{n(hill.alpha)}/{n(hill.beta)})/(1+max(x,0)/{n(hill.beta)})"
                                 f"+max((1+min(x,0))/(1-min(x,0)/{n(hill.a_f)}),0)-1"),
    }


def ligament_resting_length_m(slack_length_m: np.ndarray, sigma_mm: np.ndarray, mu_mm: np.ndarray,
                              a_disp: np.ndarray) -> np.ndarray:
    """The exported ligaments' OpenSim ``resting_length`` (m): where μ + ξ = −10 σ, at least 10 % of the slack length."""
    cutoff = slack_length_m + (-LIGAMENT_CUTOFF_SIGMAS * sigma_mm - mu_mm) / (1e3 * a_disp)
    return np.maximum(cutoff, LIGAMENT_MIN_RESTING_FRACTION * slack_length_m)


def ligament_cutoff_force_N(anatomy: "Anatomy") -> np.ndarray:
    """Per ligament element, eq 3.12's force at the exported resting length: what OpenSim leaves out below it."""
    law = anatomy.ligaments.law
    rest = ligament_resting_length_m(law.slack_length_m, law.sigma_mm, law.mu_mm, law.a_disp)
    return law.force_N(rest)


def _path(parent: ET.Element, name: str, points: list[tuple[str, np.ndarray]]) -> None:
    path = sub(parent, "GeometryPath", name="path")
    point_set = sub(sub(path, "PathPointSet"), "objects")
    for k, (segment, p) in enumerate(points):
        point = sub(point_set, "PathPoint", name=f"{name}-P{k + 1}")
        sub(point, "socket_parent_frame", body_path(segment))
        sub(point, "location", numbers(p))


def _element_points(anatomy: "Anatomy") -> list[list[tuple[str, np.ndarray]]]:
    """Every element's points as (segment, position in its frame, m), in the PathSet's order."""
    model = anatomy.model
    segment_of = {0: SEGMENTS[0]}                   # T1 is the fixed model's root body
    for level, child in LEVEL_CHILD.items():
        segment_of[model.getJointId(coordinate_name(level, ROTATIONS[-1]))] = child
    paths = anatomy.paths
    points = [(segment_of[int(j)], p) for j, p in zip(paths.point_joint, paths.point_local)]
    out: list[list[tuple[str, np.ndarray]]] = [[] for _ in range(paths.n_paths)]
    # a path's segments are consecutive, each starting where the one before ends
    for a, b, path in zip(paths.seg_a, paths.seg_b, paths.seg_path):
        if not out[path]:
            out[path].append(points[a])
        out[path].append(points[b])
    return out


def muscle_elements(anatomy: "Anatomy") -> list[ET.Element]:
    """Every muscle element as a RigidTendonMuscle (module docstring)."""
    hill = anatomy.hill
    curves = hill_expressions(hill)
    points = _element_points(anatomy)
    passive = anatomy.muscles.element_passive
    out = []
    for e, name in enumerate(anatomy.muscles.element_names):
        muscle = ET.Element("RigidTendonMuscle", name=name)
        _path(muscle, name, points[e])
        sub(muscle, "max_isometric_force", number(anatomy.muscles.element_f_max_N[e]))
        sub(muscle, "optimal_fiber_length", number(anatomy.rest_length_m[e]))
        sub(muscle, "tendon_slack_length", "0")
        sub(muscle, "pennation_angle_at_optimal", "0")
        sub(muscle, "max_contraction_velocity", number(hill.v_max))
        sub(muscle, "ignore_tendon_compliance", "true")
        sub(muscle, "ignore_activation_dynamics", "true")
        for curve, expression in curves.items():
            if curve == "passive_force_length_curve" and not passive[e]:
                expression = "0*x"                  # the hyoid muscles' (anatomy.NO_PASSIVE_GROUPS)
            _function(muscle, curve, expression)
        out.append(muscle)
    return out


def ligament_elements(anatomy: "Anatomy") -> list[ET.Element]:
    """Every ligament element as a Ligament with eq 3.11-3.12 as its curve (module docstring)."""
    law = anatomy.ligaments.law
    rest = ligament_resting_length_m(law.slack_length_m, law.sigma_mm, law.mu_mm, law.a_disp)
    points = _element_points(anatomy)[anatomy.muscles.n_elements:]
    n = number
    out = []
    for e, name in enumerate(anatomy.ligaments.element_names):
        k, sigma, mu = law.k_N_mm[e], law.sigma_mm[e], law.mu_mm[e]
        # s = μ + ξ with ξ = a_disp (λ r − ℓ_0) in mm, λ = ℓ/r OpenSim's argument
        s = (f"({n(mu)}+{n(law.a_disp[e] * 1e3)}*(x*{n(rest[e])}-{n(law.slack_length_m[e])}))")
        curve = (f"{n(law.a_force[e] / law.n[e])}*({n(k * sigma / SQRT_2PI)}*exp(-{s}^2/{n(2 * sigma ** 2)})"
                 f"+{n(0.5 * k)}*{s}*(erf({s}/{n(math.sqrt(2.0) * sigma)})+1))")
        ligament = ET.Element("Ligament", name=name)
        _path(ligament, name, points[e])
        sub(ligament, "resting_length", n(rest[e]))
        sub(ligament, "pcsa_force", "1")
        _function(ligament, "force_length_curve", curve)
        out.append(ligament)
    return out


def disc_elements(anatomy: "Anatomy") -> list[ET.Element]:
    """Eq 3.13 on each rotation of each disc level as an ExpressionBasedCoordinateForce of q (rad)."""
    d = anatomy.discs
    n = number
    out = []
    for i, level in enumerate(anatomy.disc_levels):
        # each direction's branch on its side of 0, where the other branch is 0 (Lepton has no select())
        def two_sided(b_pos: float, a_pos: float, b_neg: float, a_neg: float) -> str:
            return (f"-{n(b_pos)}*(exp({n(a_pos * 180.0 / math.pi)}*max(q,0))-1)"
                    f"+{n(b_neg)}*(exp(-{n(a_neg * 180.0 / math.pi)}*min(q,0))-1)")
        expressions = (two_sided(d.b_flexion[i], d.a_flexion[i], d.b_extension[i], d.a_extension[i]),
                       two_sided(d.b_lateral[i], d.a_lateral[i], d.b_lateral[i], d.a_lateral[i]),
                       two_sided(d.b_axial[i], d.a_axial[i], d.b_axial[i], d.a_axial[i]))
        for rotation, expression in zip(ROTATIONS, expressions):
            force = ET.Element("ExpressionBasedCoordinateForce", name=f"disc_{coordinate_name(level, rotation)}")
            sub(force, "coordinate", coordinate_name(level, rotation))
            sub(force, "expression", expression)
            out.append(force)
    return out


def osim_forces(anatomy: "Anatomy") -> list[ET.Element]:
    """The anatomy's muscles, ligaments and discs as OpenSim force elements, in that order."""
    return muscle_elements(anatomy) + ligament_elements(anatomy) + disc_elements(anatomy)


__all__ = ["PASSIVE_CLAMP", "disc_elements", "hill_expressions", "ligament_cutoff_force_N", "ligament_elements",
           "ligament_resting_length_m", "muscle_elements", "osim_forces"]
