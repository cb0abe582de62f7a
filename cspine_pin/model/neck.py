"""The neck as a Pinocchio model: xacro → URDF → ``pinocchio.Model`` (DESIGN.md, thesis §3.1).

``NeckModel`` describes one subject (percentile, sex, helmet); it holds the fixed-base model
(root T1 fixed to the thorax, nq = nv = 48), the same tree on a free-flyer root for prescribed
thorax motion, the URDF text and the index bookkeeping of the 48 DOF.  It is immutable after
``build``; algorithms keep their own ``pinocchio.Data`` workspaces.
"""

from __future__ import annotations

import dataclasses
import functools
import xml.etree.ElementTree as ET
from pathlib import Path
from typing import Mapping, Sequence

import numpy as np
import pinocchio as pin
import xacro

from ..exceptions import InvalidInputError, ModelBuildError
from ..names import DOFS, HELMETS, LEVELS, ROTATIONS, SEGMENTS
from ..resources import anatomy, meshes_dir, xacro_path
from .kinematics import posture_from_angles
from .opensim_model import write_osim
from .scaling import format_factors, segment_scale_factors, validate_percentile, validate_sex

#: Superior link of each level.
LEVEL_CHILD: dict[str, str] = {"C0-C1": "skull", "C1-C2": "C1", "C2-C3": "C2", "C3-C4": "C3",
                               "C4-C5": "C4", "C5-C6": "C5", "C6-C7": "C6", "C7-T1": "C7"}
#: Inferior link of each level.
LEVEL_PARENT: dict[str, str] = {"C0-C1": "C1", "C1-C2": "C2", "C2-C3": "C3", "C3-C4": "C4",
                                "C4-C5": "C5", "C5-C6": "C6", "C6-C7": "C7", "C7-T1": "T1"}
GRAVITY_M_S2 = 9.81
#: σ_max, the muscles' maximal isometric stress (N/cm², F_max = σ_max · PCSA, eq 3.17): Table 3.6's 35.
DEFAULT_SPECIFIC_TENSION_N_CM2 = 35.0
#: The largest σ_max accepted (N/cm²): twice Table 3.6's upper bound of 100; a value beyond it is a unit slip.
MAX_SPECIFIC_TENSION_N_CM2 = 200.0
#: Table 3.6's range of σ_max in the literature (N/cm²), for a calibrated value's bounds check.
SPECIFIC_TENSION_RANGE_N_CM2 = (25.0, 100.0)


def validate_specific_tension(value: float, field: str = "specific_tension") -> float:
    """σ_max in N/cm² as a float: a number in (0, :data:`MAX_SPECIFIC_TENSION_N_CM2`]."""
    try:
        number = float(value)
    except (TypeError, ValueError):
        raise InvalidInputError(field, f"must be a number in N/cm², got {value!r}") from None
    if not (0.0 < number <= MAX_SPECIFIC_TENSION_N_CM2):
        raise InvalidInputError(field, f"must lie in (0, {MAX_SPECIFIC_TENSION_N_CM2:g}] N/cm² (Table 3.6: "
                                       f"{SPECIFIC_TENSION_RANGE_N_CM2[0]:g}-{SPECIFIC_TENSION_RANGE_N_CM2[1]:g}), "
                                       f"got {value!r}")
    return number


def validate_helmet(helmet: str) -> str:
    if helmet not in HELMETS:
        raise InvalidInputError("helmet", f"unknown helmet {helmet!r}; known: {', '.join(HELMETS)}")
    return helmet


def joint_name(level: str, dof: str) -> str:
    """URDF joint name ``<LEVEL>_<dof>``, e.g. ``C5_C6_flexion``."""
    return f"{level.replace('-', '_')}_{dof}"


def urdf_text(percentile: float = 50.0, sex: str = "male", helmet: str = "none",
              scale_factors: Mapping[str, Sequence[float]] | None = None,
              mesh_dir: str | None = None) -> str:
    """Run the xacro file with explicit eq 3.1 factors and return the URDF text."""
    validate_percentile(percentile)
    validate_sex(sex)
    validate_helmet(helmet)
    factors = dict(segment_scale_factors(percentile, sex))
    if scale_factors is not None:
        for seg, f in scale_factors.items():
            if seg not in SEGMENTS:
                raise InvalidInputError("scale_factors", f"unknown segment {seg!r}; known: {', '.join(SEGMENTS)}")
            f = np.asarray(f, dtype=float)
            if f.shape != (3,) or not np.all(np.isfinite(f)) or np.any(f <= 0):
                raise InvalidInputError(f"scale_factors[{seg}]", f"must be three positive numbers, got {f!r}")
            factors[seg] = f
    mappings = {"percentile": f"{percentile:g}", "sex": sex, "helmet": helmet,
                "mesh_dir": str(mesh_dir or meshes_dir()), **format_factors(factors)}
    try:
        doc = xacro.process_file(str(xacro_path()), mappings=mappings)
    except Exception as exc:  # xacro raises bare Exceptions with a message
        raise ModelBuildError(f"xacro failed on {xacro_path()}: {exc}") from exc
    return doc.toprettyxml(indent="  ")


@dataclasses.dataclass(frozen=True, repr=False)
class NeckModel:
    """One subject's neck: the Pinocchio models, the URDF and the DOF bookkeeping.

    Attributes:
        model: fixed-base ``pinocchio.Model``, root T1 = thorax frame, nq = nv = 48.
        floating_model: the same tree under a free-flyer root (nq = 55, nv = 54), used when the
            thorax moves (gravity from its orientation, prescribed accelerations).
        urdf: the URDF text the models were built from.
        percentile, sex, helmet: the subject.
        scale_factors: eq 3.1 factors ``{segment: (cx, cy, cz)}``.
        levels: level names from the top, ``("C0-C1", ..., "C7-T1")``.
        specific_tension_N_cm2: the muscles' σ_max (F_max = σ_max · PCSA), which the subject's
            Anatomy takes; not in the URDF, which holds no muscles.
        flexor_specific_tension_N_cm2: σ_max of the flexors alone (the muscles whose actions in
            models/anatomy/muscles.yaml include flexion), or None for the same as every muscle's.
    """

    model: pin.Model
    floating_model: pin.Model
    urdf: str
    percentile: float
    sex: str
    helmet: str
    scale_factors: Mapping[str, np.ndarray]
    levels: tuple[str, ...] = LEVELS
    specific_tension_N_cm2: float = DEFAULT_SPECIFIC_TENSION_N_CM2
    flexor_specific_tension_N_cm2: float | None = None

    @classmethod
    def build(cls, percentile: float = 50.0, sex: str = "male", helmet: str = "none",
              scale_factors: Mapping[str, Sequence[float]] | None = None,
              specific_tension_N_cm2: float = DEFAULT_SPECIFIC_TENSION_N_CM2,
              flexor_specific_tension_N_cm2: float | None = None) -> "NeckModel":
        """Build the neck of a ``percentile`` ``sex`` subject wearing ``helmet``.

        Args:
            percentile: stature percentile in (0, 100) for the scaling of eq 3.1.
            sex: ``"male"`` or ``"female"``.
            helmet: ``"none"``, ``"hOnly"``, ``"hNVG"`` or ``"hCW_NVG"`` (Table 5.1).
            scale_factors: optional explicit ``{segment: (cx, cy, cz)}`` overriding eq 3.1.
            specific_tension_N_cm2: σ_max in (0, 200] N/cm² (default Table 3.6's 35; a subject's own
                from :func:`cspine_pin.study.strength.calibrate_strength`).
            flexor_specific_tension_N_cm2: the flexors' own σ_max, same range (default: σ_max).
        """
        percentile = validate_percentile(percentile)
        specific_tension_N_cm2 = validate_specific_tension(specific_tension_N_cm2)
        if flexor_specific_tension_N_cm2 is not None:
            flexor_specific_tension_N_cm2 = validate_specific_tension(flexor_specific_tension_N_cm2,
                                                                      "flexor_specific_tension")
        text = urdf_text(percentile, sex, helmet, scale_factors)
        try:
            model = pin.buildModelFromXML(text)
            floating = pin.buildModelFromXML(text, pin.JointModelFreeFlyer())
        except Exception as exc:
            raise ModelBuildError(f"Pinocchio could not parse the generated URDF: {exc}") from exc
        factors = dict(segment_scale_factors(percentile, sex))
        if scale_factors is not None:
            factors.update({k: np.asarray(v, dtype=float) for k, v in scale_factors.items()})
        for m in (model, floating):
            m.gravity = pin.Motion(np.array([0.0, 0.0, -GRAVITY_M_S2]), np.zeros(3))
        built = cls(model, floating, text, percentile, sex, helmet,
                    {k: np.asarray(v, dtype=float).copy() for k, v in factors.items()},
                    specific_tension_N_cm2=specific_tension_N_cm2,
                    flexor_specific_tension_N_cm2=flexor_specific_tension_N_cm2)
        if model.nq != 48 or model.nv != 48:
            raise ModelBuildError(f"expected nq = nv = 48, got nq={model.nq}, nv={model.nv}")
        return built

    # --- DOF bookkeeping -------------------------------------------------------------------
    @functools.cached_property
    def dof_names(self) -> tuple[str, ...]:
        """Joint names in the order of q (Pinocchio's depth-first order: C7-T1 first)."""
        names = [""] * self.model.nq
        for jid in range(1, self.model.njoints):
            names[self.model.joints[jid].idx_q] = self.model.names[jid]
        return tuple(names)

    def dof_index(self, level: str, dof: str) -> int:
        """Index in q (and v) of ``dof`` at ``level``."""
        if level not in LEVELS:
            raise InvalidInputError("level", f"unknown level {level!r}; known: {', '.join(LEVELS)}")
        if dof not in DOFS:
            raise InvalidInputError("dof", f"unknown DOF {dof!r}; known: {', '.join(DOFS)}")
        return self.model.joints[self.model.getJointId(joint_name(level, dof))].idx_q

    @functools.cached_property
    def index(self) -> np.ndarray:
        """``index[l, k]``: q index of DOF k (ap_shear, ml_shear, compression, flexion,
        lateral_bending, axial_rotation) at level l (top to bottom), shape (8, 6)."""
        return np.array([[self.dof_index(lvl, d) for d in DOFS] for lvl in LEVELS])

    @property
    def rotational_index(self) -> np.ndarray:
        """(8, 3) q indices of flexion, lateral bending, axial rotation per level (top to bottom)."""
        return self.index[:, 3:]

    @property
    def translational_index(self) -> np.ndarray:
        """(8, 3) q indices of AP shear, ML shear, compression per level (top to bottom)."""
        return self.index[:, :3]

    @functools.cached_property
    def level_joint_ids(self) -> np.ndarray:
        """Pinocchio joint id of each level's first joint (ap_shear), top to bottom."""
        return np.array([self.model.getJointId(joint_name(lvl, "ap_shear")) for lvl in LEVELS])

    @functools.cached_property
    def rotation_limits_rad(self) -> np.ndarray:
        """(8, 3) symmetric limits |angle| of the rotary DOF, from the URDF (Tables 2.14-2.16)."""
        return self.model.upperPositionLimit[self.rotational_index]

    @functools.cached_property
    def partition_coefficients(self) -> np.ndarray:
        """(8, 3) Table 3.2 coefficients per level (top to bottom) for flexion, lateral bending,
        axial rotation (alpha, gamma, beta in the thesis's names), each column normalised to sum
        to 1 (the printed flexion column sums to 1.001, a rounding of the table)."""
        table = anatomy("partition.yaml")["levels"]
        c = np.array([[table[lvl][r] for r in ROTATIONS] for lvl in LEVELS])
        return c / c.sum(axis=0)

    def frame_id(self, name: str) -> int:
        if not self.model.existFrame(name):
            raise InvalidInputError("frame", f"the model has no frame {name!r}")
        return self.model.getFrameId(name)

    @property
    def total_mass_kg(self) -> float:
        """Mass carried by C7-T1: every body above T1 (helmet included)."""
        return float(sum(self.model.inertias[j].mass for j in range(2, self.model.njoints)))

    def neutral(self) -> np.ndarray:
        """The neutral posture, q = 0 (48,)."""
        return pin.neutral(self.model)

    def posture(self, flexion: float = 0.0, lateral_bending: float = 0.0, axial_rotation: float = 0.0,
                exact: bool = False, rom_tolerance_deg: float = 2.0) -> np.ndarray:
        """q (48,) for head-thorax angles in degrees, split over the levels by Table 3.2.

        Flexion, bending to the left and rotation to the left are positive; the angles are the
        decomposition R = R_y(flexion) R_x(-lateral_bending) R_z(axial_rotation) of the head
        relative to the thorax.  ``exact`` refines q by inverse kinematics so that the skull's
        orientation equals that rotation (see kinematics.exact_posture).
        """
        angles = np.array([[flexion, lateral_bending, axial_rotation]], dtype=float)
        return posture_from_angles(self, angles, exact=exact, rom_tolerance_deg=rom_tolerance_deg)[0]

    def to_osim(self, path: str | Path, forces: Sequence[ET.Element] = (), *,
                gravity_m_s2: Sequence[float] | None = None) -> Path:
        """Write this neck as an OpenSim 4 model (``.osim``, meshes in ``Geometry/`` beside it).

        The multibody system only (bodies, joints, coordinates, meshes, helmet:
        :mod:`cspine_pin.model.opensim_model`); ``forces`` are OpenSim force elements for its ForceSet.
        The muscles, ligaments and discs live a layer above: ``Anatomy(neck).to_osim(path)`` writes
        the whole model.  Returns the path written.
        """
        return write_osim(self, path, forces, gravity_m_s2=gravity_m_s2)

    def __repr__(self) -> str:
        tension = ("" if self.specific_tension_N_cm2 == DEFAULT_SPECIFIC_TENSION_N_CM2
                   else f", σ_max {self.specific_tension_N_cm2:g} N/cm²")
        if self.flexor_specific_tension_N_cm2 is not None:
            tension += f", flexors' σ_max {self.flexor_specific_tension_N_cm2:g} N/cm²"
        return (f"NeckModel({self.percentile:g}th-percentile {self.sex}, helmet={self.helmet!r}, "
                f"{len(self.levels)} levels, nq={self.model.nq}, mass above T1 {self.total_mass_kg:.3f} kg{tension})")
