"""The passive neck, level by level, against the in-vitro moment-angle data (issue 16, item 1).

A motion segment tested in vitro (Tables 2.14-2.16 of the thesis) is one level loaded by a pure
moment with its neighbours fixed and its muscles gone: what resists is its ligaments and its
disc.  :func:`passive_moment_Nm` gives the model's counterpart: the moment about a level's own
rotation axis that holds that level at an angle, every other level neutral, muscles off,

    M(θ) = −τ_tissue,dof(q),   τ_tissue = −J_lᵀ F_l(ℓ(q)) + τ_disc(q)   (eq 3.11-3.13, 3.30),

so M > 0 resists a positive rotation (flexion, left bending, left rotation).  The ligaments that
span several levels (the nuchal ligament, the upper-cervical membranes) count where they cross;
the level's translations stay at zero (DESIGN.md), where a specimen's centre of rotation is free
to move: part of what the comparison measures.  :func:`passive_angle_deg` inverts M(θ) for a
test moment, and :func:`in_vitro_comparison` sets the model's range of motion under each study's
test moment (both directions: flexion + extension, left + right) beside the study's mean and SD.

The in-vitro data (:data:`IN_VITRO_ROM`) are the thesis's Tables 2.14 (flexion/extension), 2.15
(axial rotation) and 2.16 (lateral bending), each row with its study and test moment; a study
that reports one value for several levels (Moroney et al. 1988a,b) is taken once per level, as
the table prints it; Wen et al. 1993, whose test moment the tables leave blank, is left out.
"""

from __future__ import annotations

import dataclasses
import math
from collections.abc import Sequence

import numpy as np
from scipy.optimize import brentq

from ..exceptions import InvalidInputError
from ..names import LEVELS
from .anatomy import Anatomy

#: The six directions of a level's rotation: its rotary DOF and the sign of the rotation.
DIRECTIONS: dict[str, tuple[str, float]] = {
    "flexion": ("flexion", 1.0), "extension": ("flexion", -1.0),
    "lateral_left": ("lateral_bending", 1.0), "lateral_right": ("lateral_bending", -1.0),
    "rotation_left": ("axial_rotation", 1.0), "rotation_right": ("axial_rotation", -1.0),
}
#: The motions the in-vitro tables report (a range of motion: both directions together).
MOTIONS: dict[str, tuple[str, str]] = {
    "flexion_extension": ("flexion", "extension"),
    "lateral_bending": ("lateral_left", "lateral_right"),
    "axial_rotation": ("rotation_left", "rotation_right"),
}
#: The largest angle (°) a level is searched to for its test moment: beyond any in-vitro range.
SEARCH_LIMIT_DEG = 90.0

_L = LEVELS
# (study, test moment N·m, {level: (ROM mean °, SD ° or None)}) per motion; thesis Tables 2.14-2.16.
_TABLE_2_14 = [
    ("Goel et al. 1984", 0.3, {"C5-C6": (10.1, 2.3)}),
    ("Goel et al. 1988a", 0.3, {"C0-C1": (23.0, 2.0), "C1-C2": (10.1, 2.5)}),
    ("Goel et al. 1988b", 0.3, {"C3-C4": (6.4, 1.2), "C4-C5": (6.2, 1.2), "C5-C6": (5.2, 1.1), "C6-C7": (5.7, 1.3),
                                "C7-T1": (2.3, 0.7)}),
    ("Moroney et al. 1988b", 1.8, {lvl: (9.1, 1.9) for lvl in _L[2:]}),
    ("Panjabi et al. 1988", 1.5, {"C0-C1": (24.5, 1.4), "C1-C2": (22.4, 1.6)}),
    ("Schulte et al. 1989", 0.45, {"C4-C5": (6.5, 1.6), "C5-C6": (4.5, 1.8), "C6-C7": (4.4, 1.5), "C7-T1": (5.2, 1.7)}),
    ("Panjabi et al. 1991c", 1.5, {"C0-C1": (28.8, 3.2), "C1-C2": (33.2, 4.2)}),
    ("Camacho et al. 1997", 1.5, dict(zip(_L[:7], ((28.3, None), (11.8, None), (10.4, None), (10.6, None),
                                                   (10.8, None), (8.3, None), (5.9, None))))),
    ("Richter et al. 2000", 2.5, {"C5-C6": (13.4, 3.1)}),
    ("Winkelstein et al. 2000", 1.5, {"C3-C4": (11.6, 2.0), "C5-C6": (9.8, 1.2)}),
    ("Panjabi and Courtney 2001", 1.0, dict(zip(_L[:7], ((27.4, 3.7), (24.4, 4.8), (6.2, 1.2), (7.7, 2.5),
                                                         (10.1, 2.5), (9.9, 2.7), (7.1, 2.0))))),
    ("Nightingale et al. 2002", 1.5, {"C0-C1": (58.4, 10.7), "C1-C2": (20.8, 3.0), "C2-C3": (22.8, 2.3),
                                      "C4-C5": (13.8, 2.8)}),
    ("Puttlitz et al. 2004", 1.0, {"C4-C5": (9.4, 2.2)}),
    ("Wheeldon et al. 2006", 2.0, dict(zip(_L[2:], ((14.1, None), (12.9, None), (12.7, None), (14.5, None),
                                                    (14.3, None), (7.6, None))))),
    ("Nightingale et al. 2007", 1.5, {"C0-C1": (51.4, 9.3), "C1-C2": (17.3, 3.9), "C2-C3": (14.6, 5.8)}),
    ("Ivancic 2013", 1.5, dict(zip(_L, ((18.6, 5.9), (12.0, 4.3), (6.4, 4.4), (7.9, 4.5), (8.1, 2.1), (9.9, 4.1),
                                        (8.8, 2.7), (5.3, 1.3))))),
]
_TABLE_2_15 = [
    ("Goel et al. 1984", 0.3, {"C4-C5": (3.6, 1.3), "C5-C6": (2.8, 0.8)}),
    ("Goel et al. 1988a", 0.3, {"C0-C1": (4.8, 1.2), "C1-C2": (46.6, 11.2)}),
    ("Goel et al. 1988b", 0.3, {"C3-C4": (4.6, 1.8), "C4-C5": (4.6, 1.3), "C5-C6": (4.6, 1.0), "C6-C7": (3.4, 1.4),
                                "C7-T1": (2.8, 0.8)}),
    ("Moroney et al. 1988a", 1.8, {lvl: (8.4, 1.38) for lvl in _L[3:]}),
    ("Panjabi et al. 1988", 1.5, {"C0-C1": (14.5, 0.7), "C1-C2": (77.8, 1.7)}),
    ("Schulte et al. 1989", 0.45, {"C4-C5": (5.0, 1.8), "C5-C6": (2.6, 0.8), "C6-C7": (2.2, 0.9), "C7-T1": (4.2, 1.6)}),
    ("Panjabi et al. 1991b", 1.5, {"C0-C1": (9.3, 3.6), "C1-C2": (71.4, 9.4)}),
    ("Chang et al. 1992", 2.0, {"C1-C2": (74.8, 5.9)}),
    ("Richter et al. 2000", 2.5, {"C5-C6": (8.6, 2.4)}),
    ("Panjabi and Courtney 2001", 1.0, dict(zip(_L[:7], ((9.9, 3.0), (56.7, 4.8), (3.3, 0.8), (5.1, 1.2), (6.8, 1.3),
                                                         (5.0, 1.0), (2.9, 0.8))))),
    ("Puttlitz et al. 2004", 1.0, {"C4-C5": (9.9, 2.1)}),
    ("Ivancic 2013", 1.5, dict(zip(_L, ((10.2, 4.0), (62.9, 13.1), (5.8, 4.1), (7.4, 5.7), (7.5, 2.6), (7.2, 2.3),
                                        (6.1, 3.0), (6.6, 3.6))))),
]
_TABLE_2_16 = [
    ("Goel et al. 1984", 0.3, {"C4-C5": (5.4, 1.1), "C5-C6": (4.6, 1.4)}),
    ("Goel et al. 1988a", 0.3, {"C0-C1": (6.8, 2.8), "C1-C2": (8.4, 2.8)}),
    ("Goel et al. 1988b", 0.3, {"C3-C4": (6.4, 1.8), "C4-C5": (7.2, 2.4), "C5-C6": (4.8, 1.3), "C6-C7": (3.6, 1.1),
                                "C7-T1": (3.0, 0.9)}),
    ("Moroney et al. 1988a", 1.8, {lvl: (9.4, 3.0) for lvl in _L[2:]}),
    ("Panjabi et al. 1988", 1.5, {"C0-C1": (11.0, 0.9), "C1-C2": (13.4, 1.5)}),
    ("Schulte et al. 1989", 0.45, {"C4-C5": (6.0, 1.6), "C5-C6": (2.4, 0.9), "C6-C7": (2.8, 0.9), "C7-T1": (3.6, 0.9)}),
    ("Panjabi et al. 1991c", 1.5, {"C0-C1": (10.7, 2.5), "C1-C2": (10.5, 5.8)}),
    ("Richter et al. 2000", 2.5, {"C5-C6": (9.9, 2.4)}),
    ("Panjabi et al. 2001b", 1.0, dict(zip(_L[:7], ((9.1, 1.5), (6.5, 2.3), (9.6, 1.8), (9.0, 1.9), (9.3, 1.7),
                                                    (6.5, 1.5), (5.4, 1.5))))),
    ("Puttlitz et al. 2004", 1.0, {"C4-C5": (13.0, 3.6)}),
    ("Ivancic 2013", 1.5, dict(zip(_L, ((6.8, 2.3), (6.2, 4.6), (4.6, 3.4), (4.0, 2.8), (4.5, 1.6), (3.9, 1.8),
                                        (4.0, 2.0), (4.5, 2.0))))),
]


@dataclasses.dataclass(frozen=True)
class InVitroRom:
    """One study's range of motion of one level in one motion (both directions), in vitro.

    Attributes:
        study: the study, as the thesis cites it; table: the thesis's table.
        moment_Nm: the pure test moment.
        level, motion: the level and a key of :data:`MOTIONS`.
        rom_deg, sd_deg: the mean range of motion and its SD (None where the table gives none).
    """

    study: str
    table: str
    moment_Nm: float
    level: str
    motion: str
    rom_deg: float
    sd_deg: float | None


#: Every (study, level, motion) of Tables 2.14-2.16.
IN_VITRO_ROM: tuple[InVitroRom, ...] = tuple(
    InVitroRom(study, table, moment, level, motion, rom, sd)
    for table, motion, rows in (("2.14", "flexion_extension", _TABLE_2_14), ("2.15", "axial_rotation", _TABLE_2_15),
                                ("2.16", "lateral_bending", _TABLE_2_16))
    for study, moment, levels in rows for level, (rom, sd) in levels.items())


def _check(level: str, direction: str) -> None:
    if level not in LEVELS:
        raise InvalidInputError("level", f"unknown level {level!r}; known: {', '.join(LEVELS)}")
    if direction not in DIRECTIONS:
        raise InvalidInputError("direction", f"unknown direction {direction!r}; known: {', '.join(DIRECTIONS)}")


def passive_moment_Nm(anatomy: Anatomy, level: str, direction: str, angles_deg: Sequence[float] | np.ndarray
                      ) -> np.ndarray:
    """The moment (N·m, ≥ 0 when the tissues resist) that holds ``level`` at ``angles_deg`` (≥ 0)
    in ``direction`` (a key of :data:`DIRECTIONS`), every other level neutral, muscles off.

    Vectorised over the angles: one batched path evaluation for all of them (module docstring).
    """
    _check(level, direction)
    theta = np.atleast_1d(np.asarray(angles_deg, dtype=float))
    if not np.all(np.isfinite(theta)):
        raise InvalidInputError("angles_deg", "must be finite")
    dof, sign = DIRECTIONS[direction]
    neck = anatomy.neck
    index = neck.dof_index(level, dof)
    q = np.repeat(neck.neutral()[None], len(theta), axis=0)
    q[:, index] = sign * np.radians(theta)
    batch = anatomy.paths.evaluate_batch(anatomy.paths.create_data(), q)
    ligaments = anatomy.ligament_slice()
    force = anatomy.ligaments.law.force_N(batch.length_m[:, ligaments])
    tau = -batch.transpose_product(force, ligaments)[:, index]
    if len(anatomy.disc_levels):
        disc = anatomy.disc_moments_Nm(q).reshape(len(theta), -1)
        tau = tau + disc[:, np.flatnonzero(anatomy.disc_index.ravel() == index)].sum(axis=1)
    # the tissues' generalized force opposes the rotation: the moment that holds it is its negative,
    # given in the direction's own sense
    return -sign * tau


def passive_angle_deg(anatomy: Anatomy, level: str, direction: str, moment_Nm: float,
                      limit_deg: float = SEARCH_LIMIT_DEG) -> float:
    """The angle (°) at which ``level`` holds ``moment_Nm`` in ``direction`` (:func:`passive_moment_Nm`
    inverted; the passive moment rises with the angle), or inf when even ``limit_deg`` holds less."""
    if not (math.isfinite(moment_Nm) and moment_Nm > 0):
        raise InvalidInputError("moment_Nm", f"must be a positive number, got {moment_Nm!r}")
    grid = np.linspace(0.0, limit_deg, 91)
    m = passive_moment_Nm(anatomy, level, direction, grid)
    above = np.flatnonzero(m >= moment_Nm)
    if not len(above):
        return math.inf
    hi = int(above[0])
    if hi == 0:
        return 0.0
    return float(brentq(lambda t: float(passive_moment_Nm(anatomy, level, direction, [t])[0]) - moment_Nm,
                        grid[hi - 1], grid[hi], xtol=1e-6))


@dataclasses.dataclass(frozen=True)
class PassiveComparison:
    """The model beside one :class:`InVitroRom` row.

    Attributes:
        target: the in-vitro row.
        angles_deg: {direction: the model's angle under the test moment} for the motion's two directions.
        model_rom_deg: their sum, the model's range of motion under that moment (inf if a side never holds it).
        within_2sd: whether it lies within the study's mean ± 2 SD (None where the study gives no SD).
    """

    target: InVitroRom
    angles_deg: dict[str, float]
    model_rom_deg: float
    within_2sd: bool | None

    @property
    def ratio(self) -> float:
        """Model over in-vitro range of motion."""
        return self.model_rom_deg / self.target.rom_deg


def in_vitro_comparison(anatomy: Anatomy, targets: Sequence[InVitroRom] = IN_VITRO_ROM) -> list[PassiveComparison]:
    """The model's range of motion under every target's test moment, beside the target (module docstring)."""
    cache: dict[tuple[str, str, float], float] = {}
    out = []
    for t in targets:
        angles = {}
        for direction in MOTIONS[t.motion]:
            key = (t.level, direction, t.moment_Nm)
            if key not in cache:
                cache[key] = passive_angle_deg(anatomy, t.level, direction, t.moment_Nm)
            angles[direction] = cache[key]
        rom = sum(angles.values())
        within = None if t.sd_deg is None else bool(abs(rom - t.rom_deg) <= 2.0 * t.sd_deg)
        out.append(PassiveComparison(t, angles, rom, within))
    return out


__all__ = ["DIRECTIONS", "IN_VITRO_ROM", "InVitroRom", "MOTIONS", "PassiveComparison", "in_vitro_comparison",
           "passive_angle_deg", "passive_moment_Nm"]
