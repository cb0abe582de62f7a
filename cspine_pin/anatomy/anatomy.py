"""The anatomical dataset on a NeckModel: muscle and ligament elements as paths, and the discs.

Reads ``models/anatomy/`` (format in ``models/anatomy/FORMAT.md``): landmarks (segments.yaml,
landmarks.yaml), muscles.yaml (left side, mirrored to the right), ligaments.yaml and discs.yaml,
and passive_calibration.yaml (issue 16: the ligament slack lengths and the disc coefficients
fitted by scripts/calibrate_passive.py to the in-vitro ranges of motion, Tables 2.14-2.16).
Every point is scaled with its segment's eq 3.1 factors and becomes a Pinocchio frame of the
anatomy's own copy of the model (the NeckModel stays untouched).  Elements are stored as arrays
(struct of arrays), muscles first, then ligaments, so one :class:`~cspine_pin.anatomy.paths.PathSet`
evaluates them all per frame.
"""

from __future__ import annotations

import dataclasses
import functools
from pathlib import Path
from typing import Any, Mapping

import numpy as np
import pinocchio as pin

from ..exceptions import ModelBuildError
from ..names import SIDES
from ..model.neck import LEVEL_CHILD, LEVEL_PARENT, NeckModel
from .paths import PathPoint, PathSet
from ..model.range_of_motion import LEVELS
from ..resources import FrozenDict, anatomy as load_yaml
from ..model.scaling import SEGMENTS
from .opensim_forces import osim_forces
from .tissues import DiscLaw, HillParameters, LigamentLaw, active_force_length

#: Pinocchio body joint of each segment in the fixed-base model (T1 is the root body).
SEGMENT_JOINT = {"T1": "universe", **{seg: f"{lvl.replace('-', '_')}_axial_rotation"
                                      for lvl, seg in LEVEL_CHILD.items()}}
SEGMENT_ORDER = {seg: i for i, seg in enumerate(SEGMENTS)}   # T1 = 0 ... skull = 8
#: The passive-tissue calibration (scripts/calibrate_passive.py) in models/anatomy/.
CALIBRATION_FILE = "passive_calibration.yaml"
#: Which passive tissues an Anatomy takes: the calibration (default) or the thesis's (eq 3.12's
#: slack 1.05 × neutral length, Table 3.4's discs at every level).
PASSIVE_TISSUES: tuple[str, ...] = ("calibrated", "thesis")
#: The thesis's ligament slack length over the neutral length (section 3.2.1).
THESIS_SLACK_FACTOR = 1.05
#: Eq 3.13's directions, as discs.yaml and the calibration name them.
DISC_DIRECTIONS: tuple[str, ...] = ("flexion", "extension", "lateral_bending", "axial_rotation")
#: Muscle groups without a passive force (issue 16 item 3).  The hyoid is fixed in C3 here (FORMAT.md),
#: but in life it "does not articulate with any other bone", suspended by its muscles (thesis section
#: 2.1.1): it moves to where their pulls balance.  Fixed, it makes a 45° head rotation stretch the
#: 4-5 cm mandible-to-hyoid muscles by half their length, and their passive pull alone (4.7 N·m of
#: axial rotation at C0-C1 with 30° of extension) is more than the other muscles can turn against.
#: Their active force, which the thesis needed (section 4.4.4), stays.
NO_PASSIVE_GROUPS: tuple[str, ...] = ("suprahyoid", "infrahyoid")
#: Eq 3.12's factors where the data give none.
UNIT_FACTORS: Mapping[str, float] = FrozenDict(a_force=1.0, a_disp=1.0)


def mirror_name(name: str) -> str:
    if name.endswith("_left"):
        return name[:-5] + "_right"
    if name.endswith("_right"):
        return name[:-6] + "_left"
    return name


@functools.lru_cache(maxsize=None)
def landmarks_mm() -> Mapping[str, Mapping[str, np.ndarray]]:
    """Every landmark of every segment, both sides, mm, unscaled: segments.yaml + landmarks.yaml.

    Shared by every caller, hence read-only (FrozenDicts of read-only arrays).
    """
    out: dict[str, dict[str, np.ndarray]] = {}
    for seg, entry in load_yaml("segments.yaml")["segments"].items():
        out[seg] = {k: np.asarray(v, dtype=float) for k, v in entry["landmarks_mm"].items()}
    for seg, marks in load_yaml("landmarks.yaml").items():
        if seg not in out:
            raise ModelBuildError(f"landmarks.yaml: unknown segment {seg!r}")
        for name, spec in marks.items():
            if name in out[seg]:
                raise ModelBuildError(f"landmarks.yaml: {seg}.{name} already defined in segments.yaml")
            p = np.asarray(spec["p_mm"], dtype=float)
            out[seg][name] = p
            if name.endswith("_left"):
                out[seg][mirror_name(name)] = p * [1.0, -1.0, 1.0]
    for marks in out.values():
        for p in marks.values():
            p.flags.writeable = False
    return FrozenDict({seg: FrozenDict(marks) for seg, marks in out.items()})


def resolve_point(spec: Any, mirror: bool = False) -> tuple[str, np.ndarray]:
    """(segment, p_mm) of a point reference (FORMAT.md), mirrored to the right side if asked."""
    marks = landmarks_mm()
    if isinstance(spec, str):
        seg, _, name = spec.partition(".")
        spec = {"segment": seg, "landmark": name}
    seg = spec.get("segment")
    if seg not in marks:
        raise ModelBuildError(f"point {spec!r}: unknown segment {seg!r}")
    if "p_mm" in spec:
        p = np.asarray(spec["p_mm"], dtype=float)
    else:
        name = spec["landmark"]
        if name not in marks[seg]:
            raise ModelBuildError(f"point {spec!r}: {seg} has no landmark {name!r}")
        p = marks[seg][name] + np.asarray(spec.get("offset_mm", (0.0, 0.0, 0.0)), dtype=float)
    if mirror:
        p = p * [1.0, -1.0, 1.0]
    return seg, p


def levels_crossed(segments: list[str]) -> list[str]:
    """Levels between the lowest and highest segment of a path, top to bottom."""
    lo = min(SEGMENT_ORDER[s] for s in segments)
    hi = max(SEGMENT_ORDER[s] for s in segments)
    return [lvl for lvl in LEVELS if lo <= SEGMENT_ORDER[LEVEL_PARENT[lvl]] < hi]


@dataclasses.dataclass(frozen=True)
class MuscleTable:
    """Muscles (one per side) and their elements, as arrays.

    names/sides: per muscle; element_*: per element.  pcsa_cm2 is the muscle's; an element's
    share is pcsa_cm2 / elements.  actions: per muscle, the expected moment signs (for tests).
    specific_tension_N_cm2: per muscle, its σ_max (F_max = σ_max · PCSA); flexor: per muscle,
    whether its actions include flexion (the group a separate flexors' σ_max applies to).
    element_passive: per element, whether it has a passive force (not in NO_PASSIVE_GROUPS).
    """

    names: tuple[str, ...]
    sides: tuple[str, ...]
    pcsa_cm2: np.ndarray
    groups: tuple[str, ...]
    actions: tuple[tuple[dict, ...], ...]
    element_names: tuple[str, ...]
    element_muscle: np.ndarray
    element_pcsa_cm2: np.ndarray
    element_f_max_N: np.ndarray
    element_levels: tuple[tuple[str, ...], ...]
    specific_tension_N_cm2: np.ndarray
    flexor: np.ndarray
    element_passive: np.ndarray

    @property
    def n_elements(self) -> int:
        return len(self.element_names)


@dataclasses.dataclass(frozen=True)
class LigamentTable:
    """Ligaments (per level) and their elements; ``law`` holds the eq 3.11-3.12 arrays."""

    names: tuple[str, ...]
    levels: tuple[str, ...]
    element_names: tuple[str, ...]
    element_ligament: np.ndarray
    law: LigamentLaw

    @property
    def n_elements(self) -> int:
        return len(self.element_names)


def _level_factors(parameters: Mapping[str, Any], key: str, level: str) -> Mapping[str, float]:
    """Eq 3.12's a_force, a_disp of a ligament type at a level: 1 for a type without level factors
    (those outside Table 3.3), an error for a level that a type with level factors leaves out."""
    if "level_factors" not in parameters:
        return UNIT_FACTORS
    if level not in parameters["level_factors"]:
        raise ModelBuildError(f"ligaments.yaml: parameters {key!r} have level_factors but none for {level}")
    return parameters["level_factors"][level]


class Anatomy:
    """Muscles, ligaments and discs of one NeckModel, with their paths.

    Attributes:
        neck: the NeckModel.
        model: a copy of ``neck.model`` with a frame for every path point.
        muscles, ligaments: element tables; muscle elements come first in ``paths``.
        paths: one PathSet over all elements (muscles then ligaments): a description, shared;
            evaluate it in a workspace of your own (``paths.create_data()``).
        rest_length_m: neutral lengths of all elements (muscle rest length; a ligament's slack length is a factor of it).
        discs: DiscLaw (eq 3.13); disc_levels: the levels it acts at, the discs' (C2-C3 ... C7-T1) and,
            calibrated, the upper-cervical articulations' (C0-C1, C1-C2: the same law for their joints);
            disc_index: their rotary q indices.
        hill: Hill parameters (Table 3.6), σ_max the NeckModel's unless given.
        passive: "calibrated" (the default: passive_calibration.yaml's slack lengths and discs) or
            "thesis" (slack 1.05 × neutral length, Table 3.4 at every level).
    """

    def __init__(self, neck: NeckModel, hill: HillParameters | None = None, passive: str = "calibrated") -> None:
        if passive not in PASSIVE_TISSUES:
            raise ModelBuildError(f"passive must be one of {', '.join(PASSIVE_TISSUES)}, got {passive!r}")
        self.neck = neck
        self.passive = passive
        # σ_max is the subject's (NeckModel.specific_tension_N_cm2) unless explicit Hill parameters say otherwise
        self.hill = hill if hill is not None else HillParameters(sigma_max_N_cm2=neck.specific_tension_N_cm2)
        self.model = pin.Model(neck.model)
        joint_of = {seg: self.model.getJointId(j) if j != "universe" else 0 for seg, j in SEGMENT_JOINT.items()}
        paths: list[list[PathPoint]] = []
        names: list[str] = []

        def point(spec: Any, mirror: bool) -> tuple[str, PathPoint]:
            seg, p_mm = resolve_point(spec, mirror)
            p_m = tuple(float(v) for v in p_mm * neck.scale_factors[seg] * 1e-3)
            return seg, PathPoint(joint_of[seg], p_m)

        self.muscles = self._load_muscles(point, paths, names)
        self.ligaments = self._load_ligaments(point, paths, names, neck)
        self.paths = PathSet(self.model, paths, names)
        self.rest_length_m = self.paths.lengths(self.paths.create_data(), neck.neutral())
        if np.any(self.rest_length_m <= 1e-4):
            bad = self.paths.names[int(np.argmin(self.rest_length_m))]
            raise ModelBuildError(f"element {bad} has a neutral length under 0.1 mm")
        n_muscle = self.muscles.n_elements
        lig = self.ligaments.law
        calibration = load_yaml(CALIBRATION_FILE) if passive == "calibrated" else None
        factor = np.full(self.ligaments.n_elements, THESIS_SLACK_FACTOR)
        if calibration is not None:
            slack = calibration.get("slack_factor", {})
            for i, (name, level) in enumerate(zip(self.ligaments.names, self.ligaments.levels)):
                key = f"{name}@{level}"
                if key not in slack:
                    raise ModelBuildError(f"{CALIBRATION_FILE}: slack_factor has no entry {key!r}")
                factor[self.ligaments.element_ligament == i] = float(slack[key])
        self.ligaments = dataclasses.replace(
            self.ligaments, law=dataclasses.replace(lig, slack_length_m=factor * self.rest_length_m[n_muscle:]))
        self._load_discs(calibration)

    # --- loading ---------------------------------------------------------------------------
    def _load_muscles(self, point, paths, names) -> MuscleTable:
        data = load_yaml("muscles.yaml")
        m_names, m_sides, m_pcsa, m_groups, m_actions = [], [], [], [], []
        e_names, e_muscle, e_pcsa, e_levels = [], [], [], []
        for entry in data["muscles"]:
            elements = entry["elements"]
            for side in SIDES:
                mi = len(m_names)
                m_names.append(entry["name"])
                m_sides.append(side)
                m_pcsa.append(float(entry["pcsa_cm2"]))
                m_groups.append(entry.get("group", ""))
                m_actions.append(tuple(entry.get("actions", ())))
                for el in elements:
                    segs, pts = zip(*(point(s, side == "right") for s in el["path"]))
                    name = f"{entry['name']}_{el['name']}_{side}"
                    paths.append(list(pts))
                    names.append(name)
                    e_names.append(name)
                    e_muscle.append(mi)
                    e_pcsa.append(float(entry["pcsa_cm2"]) / len(elements))
                    e_levels.append(tuple(levels_crossed(list(segs))))
        e_pcsa_arr = np.array(e_pcsa)
        flexor = np.array([any(a["dof"] == "flexion" and a["sign"] > 0 for a in acts) for acts in m_actions])
        sigma = np.full(len(m_names), self.hill.sigma_max_N_cm2)
        if self.neck.flexor_specific_tension_N_cm2 is not None:
            sigma[flexor] = self.neck.flexor_specific_tension_N_cm2
        e_muscle_arr = np.array(e_muscle, dtype=int)
        passive = np.array([m_groups[m] not in NO_PASSIVE_GROUPS for m in e_muscle_arr])
        return MuscleTable(tuple(m_names), tuple(m_sides), np.array(m_pcsa), tuple(m_groups), tuple(m_actions),
                           tuple(e_names), e_muscle_arr, e_pcsa_arr, sigma[e_muscle_arr] * e_pcsa_arr,
                           tuple(e_levels), sigma, flexor, passive)

    def _load_ligaments(self, point, paths, names, neck: NeckModel) -> LigamentTable:
        data = load_yaml("ligaments.yaml")
        params = data["parameters"]
        if neck.sex not in data["sex_factors"]:
            raise ModelBuildError(f"ligaments.yaml: sex_factors has no entry for {neck.sex!r} (an empty one means 1)")
        sex = data["sex_factors"][neck.sex]
        l_names, l_levels = [], []
        e_names, e_lig, k, sig, mu, af, ad, n = [], [], [], [], [], [], [], []
        for entry in data["ligaments"]:
            key = entry["parameters"]
            if key not in params:
                raise ModelBuildError(f"ligament {entry['name']} {entry['level']}: no parameters {key!r}")
            par = params[key]
            level_f = _level_factors(par, key, entry["level"])
            sex_f = sex.get(key, UNIT_FACTORS)             # FORMAT.md: a type a sex does not list keeps 1
            specs = [(el, False) for el in entry["elements"]]
            if entry.get("mirror"):
                specs += [(el, True) for el in entry["elements"]]
            li = len(l_names)
            l_names.append(entry["name"])
            l_levels.append(entry["level"])
            for idx, (el, mirrored) in enumerate(specs):
                pts = [point(s, mirrored)[1] for s in el]
                side = ("_right" if mirrored else "_left") if entry.get("mirror") else ""
                name = f"{entry['name']}_{entry['level']}_{idx % len(entry['elements'])}{side}"
                paths.append(pts)
                names.append(name)
                e_names.append(name)
                e_lig.append(li)
                k.append(par["k_N_per_mm"])
                sig.append(par["sigma_mm"])
                mu.append(par["mu_mm"])
                af.append(level_f["a_force"] * sex_f["a_force"])
                ad.append(level_f["a_disp"] * sex_f["a_disp"])
                n.append(len(specs))
        law = LigamentLaw(np.array(k, float), np.array(sig, float), np.array(mu, float), np.array(af, float),
                          np.array(ad, float), np.array(n, float), np.zeros(len(k)))
        return LigamentTable(tuple(l_names), tuple(l_levels), tuple(e_names), np.array(e_lig, dtype=int), law)

    def _load_discs(self, calibration: Mapping[str, Any] | None) -> None:
        d = load_yaml("discs.yaml")
        self.disc_levels = tuple(d["levels"])
        nd = len(self.disc_levels)
        a = {k: np.full(nd, float(d["A_per_deg"][k])) for k in DISC_DIRECTIONS}
        b = {k: np.full(nd, float(d["B_Nm"][k])) for k in DISC_DIRECTIONS}
        if calibration is not None:
            for i, level in enumerate(self.disc_levels):
                entry = calibration.get("discs", {}).get(level)
                if entry is None:
                    raise ModelBuildError(f"{CALIBRATION_FILE}: discs has no level {level!r}")
                for k in DISC_DIRECTIONS:
                    a[k][i], b[k][i] = float(entry["A_per_deg"][k]), float(entry["B_Nm"][k])
            # the upper-cervical articulations, which have no disc, in the same law (eq 3.13)
            extra = calibration.get("articulations", {})
            self.disc_levels += tuple(extra)
            for k in DISC_DIRECTIONS:
                a[k] = np.r_[a[k], [float(extra[lvl]["A_per_deg"][k]) for lvl in extra]]
                b[k] = np.r_[b[k], [float(extra[lvl]["B_Nm"][k]) for lvl in extra]]
        self.discs = DiscLaw(*(a[k] for k in DISC_DIRECTIONS), *(b[k] for k in DISC_DIRECTIONS))
        rows = [LEVELS.index(lvl) for lvl in self.disc_levels]
        self.disc_index = self.neck.rotational_index[rows]          # (discs, 3)

    # --- queries ---------------------------------------------------------------------------
    @property
    def n_muscle_elements(self) -> int:
        return self.muscles.n_elements

    @property
    def n_ligament_elements(self) -> int:
        return self.ligaments.n_elements

    def muscle_slice(self) -> slice:
        return slice(0, self.muscles.n_elements)

    def ligament_slice(self) -> slice:
        return slice(self.muscles.n_elements, self.paths.n_paths)

    def disc_moments_Nm(self, q: np.ndarray) -> np.ndarray:
        """Disc restoring moments (..., discs, 3) at q (..., 48) (eq 3.13)."""
        return self.discs.moment_Nm(np.asarray(q)[..., self.disc_index])

    def moment_arms_mm(self, q: np.ndarray | None = None) -> np.ndarray:
        """(muscle elements, 8, 3) moment arms −∂ℓ/∂q on the rotary DOF, mm; + = flexion, left bending, left rotation."""
        q = self.neck.neutral() if q is None else q
        jac = self.paths.evaluate(self.paths.create_data(), q).jacobian[self.muscle_slice()]
        return -jac[:, self.neck.rotational_index] * 1e3

    def to_osim(self, path: str | Path, **kwargs: Any) -> Path:
        """Write the subject's whole neck as an OpenSim 4 model: the NeckModel's bodies and joints
        (:meth:`NeckModel.to_osim`, ``kwargs`` go there) and every muscle element, ligament element
        and disc as OpenSim forces (:mod:`cspine_pin.anatomy.opensim_forces`).  Returns the path written."""
        return self.neck.to_osim(path, osim_forces(self), **kwargs)

    def __repr__(self) -> str:
        return (f"Anatomy({len(self.muscles.names)} muscles / {self.muscles.n_elements} elements, "
                f"{len(self.ligaments.names)} ligaments / {self.ligaments.n_elements} elements, "
                f"{len(self.disc_levels)} eq 3.13 springs: discs and articulations)")


def muscle_summary(anat: Anatomy, q: np.ndarray | None = None) -> list[dict[str, Any]]:
    """Per muscle: name, side, elements, PCSA, F_max and moment arms by level (mm).

    A muscle's moment arm at a level is the PCSA-weighted mean over its elements that cross that
    level (an element that does not cross it has no arm there, and would only dilute the mean).
    """
    arms = anat.moment_arms_mm(q)
    t = anat.muscles
    out = []
    for mi, (name, side) in enumerate(zip(t.names, t.sides)):
        idx = np.flatnonzero(t.element_muscle == mi)
        levels = sorted({lvl for i in idx for lvl in t.element_levels[i]}, key=LEVELS.index)
        arm = {}
        for lvl in levels:
            li = LEVELS.index(lvl)
            crossing = np.array([i for i in idx if lvl in t.element_levels[i]])
            w = t.element_pcsa_cm2[crossing]
            mean = (w[:, None] * arms[crossing, li, :]).sum(axis=0) / w.sum()
            arm[lvl] = {"flexion": float(mean[0]), "lateral_bending": float(mean[1]), "axial_rotation": float(mean[2])}
        out.append({"name": name, "side": side, "elements": int(len(idx)), "pcsa_cm2": float(t.pcsa_cm2[mi]),
                    "f_max_N": float(t.specific_tension_N_cm2[mi] * t.pcsa_cm2[mi]), "moment_arm_mm": arm})
    return out


def capacity_Nm(anat: Anatomy, q: np.ndarray | None = None) -> dict[str, dict[str, float]]:
    """Maximal isometric moment per level and direction with every muscle fully active.

    Each element contributes F_max · f_l(ℓ/ℓ_rest) (velocity 0, activation 1) times its moment arm
    where that arm has the direction's sign.  Directions: flexion, extension, left/right bending,
    left/right rotation.
    """
    q = anat.neck.neutral() if q is None else q
    st = anat.paths.evaluate(anat.paths.create_data(), q)
    sl = anat.muscle_slice()
    force = anat.muscles.element_f_max_N * active_force_length(st.length_m[sl] / anat.rest_length_m[sl], anat.hill)
    arms = -st.jacobian[sl][:, anat.neck.rotational_index]                # m, (E, 8, 3)
    out = {}
    for li, lvl in enumerate(LEVELS):
        row = {}
        for k, (pos, neg) in enumerate([("flexion", "extension"), ("left_bending", "right_bending"),
                                        ("left_rotation", "right_rotation")]):
            a = arms[:, li, k]
            row[pos] = float(np.sum(force * np.maximum(a, 0.0)))
            row[neg] = float(np.sum(force * np.maximum(-a, 0.0)))
        out[lvl] = row
    return out
