"""A trial: what was measured on one subject in one condition, on one time base (§4.2.1).

Kinematics come in one of three forms and are always held as head-thorax angles in degrees,
columns (flexion, lateral_bending, axial_rotation) of :data:`cspine_pin.model.range_of_motion.ROTATIONS`,
flexion, bending to the left and rotation to the left positive (the decomposition of
:func:`cspine_pin.model.kinematics.head_thorax_angles`):

* the angles themselves;
* head and thorax orientations in the lab, (N, 3, 3), columns = body axes (x anterior, y left,
  z superior);
* the markers of §4.2.1, from which both orientations are built (:func:`thorax_rotation_from_markers`,
  :func:`head_rotation_from_markers`).

EMG has its own rate and clock (:class:`~cspine_pin.emg.EmgRecording`); the MVE trials that
normalise it travel with the trial.  The helmet, an optional external load on the head and the
subject (percentile, sex) complete it.
"""

from __future__ import annotations

import dataclasses
from typing import Any, Iterable, Mapping, Sequence

import numpy as np
from scipy.spatial.transform import Rotation

from ..emg.activation import ActivationModel
from ..model.dynamics import FRAMES
from ..emg import ChannelActivation, EmgMap, EmgRecording, MuscleActivation, map_to_muscles, process_emg
from ..exceptions import InvalidInputError
from ..model.kinematics import (angles_from_rotation, head_thorax_angles, rotation_from_angles,
                                skull_rotation_from_joint_angles, validate_joint_angles)
from ..signals import validate_rate
from ..model.neck import validate_helmet
from ..model.range_of_motion import ROTATIONS
from ..model.scaling import validate_percentile, validate_sex

#: The columns of ``Trial.angles_deg``.
ANGLE_NAMES: tuple[str, ...] = ROTATIONS
#: Marker roles of §4.2.1 used by the coordinate systems (the thesis had 9 markers; these 7 define them).
THORAX_MARKERS: tuple[str, ...] = ("xiphoid", "acromion_right", "acromion_left", "c7")
HEAD_MARKERS: tuple[str, ...] = ("ear_right", "ear_left", "helmet_top")
MARKERS: tuple[str, ...] = THORAX_MARKERS + HEAD_MARKERS
#: How far the EMG may run beyond the kinematics at either end: recordings start and stop a little
#: apart, but not by more than a second or a tenth of the trial.
EMG_OVERHANG_S = 1.0
EMG_OVERHANG_FRACTION = 0.1
#: Largest spread of the frame intervals, as a fraction of the interval, still called uniform.
TIME_JITTER = 0.01
#: Largest relative difference between a declared rate and the one a time column implies.
RATE_TOLERANCE = 0.005


@dataclasses.dataclass(frozen=True)
class Subject:
    """The subject: stature percentile (1-99, ``model.scaling.PERCENTILE_RANGE``) and sex, as the model's eq 3.1 scaling takes them."""

    percentile: float = 50.0
    sex: str = "male"

    def __post_init__(self) -> None:
        object.__setattr__(self, "percentile", validate_percentile(self.percentile))
        validate_sex(self.sex)


def time_base(n_frames: int, rate_hz: float | None = None, time_s: np.ndarray | None = None, start_s: float = 0.0,
              field: str = "rate_hz") -> tuple[np.ndarray, float]:
    """(time_s, rate_hz) of ``n_frames`` uniform frames from a rate, a time column, or both.

    A time column must be increasing and uniform (interval spread within 1 %); given with a rate,
    the two must agree within 0.5 % or the rate named by ``field`` is an error.
    """
    if time_s is None:
        if rate_hz is None:
            raise InvalidInputError(field, "give a sampling rate or a time column")
        rate = validate_rate(rate_hz, field)
        if not np.isfinite(start_s):
            raise InvalidInputError("start_s", f"must be finite, got {start_s!r}")
        return float(start_s) + np.arange(n_frames) / rate, rate
    t = np.asarray(time_s, dtype=float)
    if t.shape != (n_frames,):
        raise InvalidInputError("time_s", f"need {n_frames} times, got shape {t.shape}")
    if not np.all(np.isfinite(t)):
        raise InvalidInputError("time_s", f"non-finite time at frame {int(np.argmax(~np.isfinite(t)))}")
    if n_frames < 2:
        raise InvalidInputError("time_s", "a time column needs at least 2 frames to give a rate")
    dt = np.diff(t)
    if np.any(dt <= 0):
        raise InvalidInputError("time_s", f"times must increase; frame {int(np.argmax(dt <= 0)) + 1} does not")
    mean_dt = (t[-1] - t[0]) / (n_frames - 1)
    spread = np.abs(dt - mean_dt).max() / mean_dt
    if spread > TIME_JITTER:
        raise InvalidInputError("time_s", f"frames are not uniformly spaced (interval spread {100 * spread:.1f} %)")
    rate_t = 1.0 / mean_dt
    if rate_hz is not None:
        rate = validate_rate(rate_hz, field)
        if abs(rate - rate_t) > RATE_TOLERANCE * rate_t:
            raise InvalidInputError(field, f"{rate:g} Hz disagrees with the {rate_t:.4g} Hz of the time column")
    return t.copy(), rate_t


# --- marker coordinate systems (§4.2.1, ISB-consistent) ----------------------------------------------
def _unit(v: np.ndarray, field: str) -> np.ndarray:
    n = np.linalg.norm(v, axis=-1, keepdims=True)
    bad = n[..., 0] < 1e-9
    if np.any(bad):
        raise InvalidInputError(field, f"degenerate marker geometry in frame {int(np.argmax(bad))}")
    return v / n


def _frame(lateral_left: np.ndarray, upward: np.ndarray, field: str) -> np.ndarray:
    """Columns (x anterior, y left, z superior): y along ``lateral_left``, z the part of ``upward``
    normal to y, x = y × z."""
    y = _unit(lateral_left, field)
    z = _unit(upward - np.sum(upward * y, axis=-1, keepdims=True) * y, field)
    return np.stack([np.cross(y, z), y, z], axis=-1)


def _points(p: np.ndarray, role: str, unmeasured: np.ndarray | None = None) -> np.ndarray:
    a = np.asarray(p, dtype=float)
    if a.ndim == 1:
        a = a[None]
    if a.ndim != 2 or a.shape[1] != 3:
        raise InvalidInputError(role, f"marker trajectory must have shape (N, 3), got {np.shape(p)}")
    bad = ~np.all(np.isfinite(a), axis=1)
    if unmeasured is not None and len(unmeasured) == len(a):
        bad &= ~unmeasured
    if bad.any():
        raise InvalidInputError(role, f"marker {role} is missing (non-finite) in frame {int(np.argmax(bad))}; "
                                      "fill the gaps before building the trial")
    return a


def thorax_rotation_from_markers(xiphoid: np.ndarray, acromion_right: np.ndarray, acromion_left: np.ndarray,
                                 c7: np.ndarray) -> np.ndarray:
    """Trunk orientation (N, 3, 3) in the lab from the §4.2.1 markers, ISB-consistent.

    Built as the ISB thorax (Wu et al. 2005) is, a longitudinal axis from a lower to an upper
    midline point and a lateral axis normal to the sagittal plane, with the markers the thesis
    had: the centroid of the acromia and C7 stands for ISB's midpoint of the suprasternal notch
    and C7, the xiphoid for the midpoint of the xiphoid and T8.

        y = unit(acromion_left − acromion_right)                         (left; ISB's Z reversed)
        z = unit(u − (u·y) y),  u = (acromion_left + acromion_right + c7)/3 − xiphoid   (superior)
        x = y × z                                                        (anterior)
    """
    px, ar, al, c = (_points(m, r) for m, r in zip((xiphoid, acromion_right, acromion_left, c7), THORAX_MARKERS))
    return _frame(al - ar, (al + ar + c) / 3.0 - px, "thorax markers")


def head_rotation_from_markers(ear_right: np.ndarray, ear_left: np.ndarray, helmet_top: np.ndarray) -> np.ndarray:
    """Head orientation (N, 3, 3) in the lab from the helmet markers of §4.2.1.

        y = unit(ear_left − ear_right)                                    (left, through the ear covers)
        z = unit(u − (u·y) y),  u = helmet_top − (ear_left + ear_right)/2 (superior)
        x = y × z                                                         (anterior)
    """
    er, el, top = (_points(m, r) for m, r in zip((ear_right, ear_left, helmet_top), HEAD_MARKERS))
    return _frame(el - er, top - (el + er) / 2.0, "head markers")


def upright(rotation: np.ndarray, field: str = "neutral") -> np.ndarray:
    """The orientation sharing ``rotation``'s heading but standing upright: z the lab's vertical,
    x the segment's x projected on the horizontal, y = z × x.  (..., 3, 3)."""
    r = np.asarray(rotation, dtype=float)
    x = r[..., :, 0].copy()
    x[..., 2] = 0.0
    x = _unit(x, f"{field} (the segment's x axis is vertical: no heading)")
    z = np.broadcast_to(np.array([0.0, 0.0, 1.0]), x.shape)
    return np.stack([x, np.cross(z, x), z], axis=-1)


def neutral_offsets(neutral_markers: Mapping[str, np.ndarray]) -> tuple[np.ndarray, np.ndarray]:
    """(thorax, head) offsets (3, 3) from a static neutral trial: ``R_anatomical = R_markers · offset``.

    The marker frames sit at a constant angle to the anatomy (the xiphoid lies well anterior of
    the acromia and C7, which tilts the trunk frame back by some 30° in upright standing; a helmet
    sits as it sits).  Assuming the subject stands upright with the head level in the neutral
    trial, each offset turns the segment's mean marker frame over that trial into
    :func:`upright`: offset = R̄₀ᵀ · upright(R̄₀).
    """
    missing = [r for r in MARKERS if r not in neutral_markers]
    if missing:
        raise InvalidInputError("neutral_markers", f"missing {', '.join(missing)}")
    pts = {r: _points(neutral_markers[r], r) for r in MARKERS}
    return rotation_offsets(thorax_rotation_from_markers(*(pts[r] for r in THORAX_MARKERS)),
                            head_rotation_from_markers(*(pts[r] for r in HEAD_MARKERS)), "neutral_markers")


def rotation_offsets(thorax_rotation: np.ndarray, head_rotation: np.ndarray,
                     field: str = "neutral") -> tuple[np.ndarray, np.ndarray]:
    """(thorax, head) offsets (3, 3) from the marker frames (N, 3, 3) of a static neutral trial, any
    marker set: offset = R̄₀ᵀ · upright(R̄₀), R̄₀ the segment's mean frame over the trial's frames
    (frames with NaN, a marker missing, are left out); see :func:`neutral_offsets`."""
    out = []
    for rot in (np.asarray(thorax_rotation, dtype=float), np.asarray(head_rotation, dtype=float)):
        rot = rot.reshape(-1, 3, 3)
        rot = rot[np.all(np.isfinite(rot), axis=(1, 2))]
        if not len(rot):
            raise InvalidInputError(field, "no frame of the neutral trial has every marker")
        mean = Rotation.from_matrix(rot).mean().as_matrix()
        out.append(mean.T @ upright(mean, field))
    return out[0], out[1]


#: Nominal marker positions (m) of an upright adult, trunk markers from C7, head markers from the
#: midpoint of the ear covers (x anterior, y left, z up), used to synthesise markers; the layout is
#: turned so that the markers' own frames have the requested orientations.
NOMINAL_MARKERS_M: dict[str, tuple[float, float, float]] = {
    "xiphoid": (0.16, 0.0, -0.22), "acromion_right": (0.06, -0.18, -0.03), "acromion_left": (0.06, 0.18, -0.03),
    "c7": (0.0, 0.0, 0.0), "ear_right": (0.0, -0.10, 0.0), "ear_left": (0.0, 0.10, 0.0),
    "helmet_top": (0.02, 0.0, 0.17),
}


def markers_from_rotations(head_rotation: np.ndarray, thorax_rotation: np.ndarray,
                           c7_m: Sequence[float] = (0.0, 0.0, 1.45)) -> dict[str, np.ndarray]:
    """Synthetic §4.2.1 markers (N, 3) in m whose frames have the given orientations in the lab.

    The ear midpoint sits 0.10 m above C7 along the trunk and 0.06 m further along the head, a
    crude neck; positions do not enter the orientations.
    """
    rh, rt = np.asarray(head_rotation, dtype=float), np.asarray(thorax_rotation, dtype=float)
    rh, rt = (r[None] if r.ndim == 2 else r for r in (rh, rt))
    if len(rt) == 1 and len(rh) > 1:
        rt = np.repeat(rt, len(rh), axis=0)
    local = {k: np.array(v)[None] for k, v in NOMINAL_MARKERS_M.items()}
    # Orientation of each nominal layout's own frame; markers are placed through its transpose.
    lt = thorax_rotation_from_markers(*(local[k] for k in THORAX_MARKERS))[0]
    lh = head_rotation_from_markers(*(local[k] for k in HEAD_MARKERS))[0]
    origin_t = np.asarray(c7_m, dtype=float)[None]
    origin_h = origin_t + rt @ np.array([0.02, 0.0, 0.10]) + rh @ np.array([0.0, 0.0, 0.06])
    out = {}
    for k in THORAX_MARKERS:
        out[k] = origin_t + (rt @ lt.T @ np.array(NOMINAL_MARKERS_M[k]))
    for k in HEAD_MARKERS:
        out[k] = origin_h + (rh @ lh.T @ np.array(NOMINAL_MARKERS_M[k]))
    return out


# --- the trial ------------------------------------------------------------------------------------
def _frames_array(x: Any, n: int, field: str) -> np.ndarray | None:
    if x is None:
        return None
    a = np.asarray(x, dtype=float)
    if a.shape == (3,):
        a = np.repeat(a[None], n, axis=0)
    if a.shape != (n, 3):
        raise InvalidInputError(field, f"must have shape (3,) or ({n}, 3), got {a.shape}")
    if not np.all(np.isfinite(a)):
        raise InvalidInputError(field, f"non-finite value in frame {int(np.argmax(~np.all(np.isfinite(a), axis=1)))}")
    return a


def _readonly(a: np.ndarray) -> np.ndarray:
    a = np.array(a, dtype=float)
    a.flags.writeable = False
    return a


@dataclasses.dataclass(frozen=True, repr=False)
class Trial:
    """One trial: kinematic frames, EMG, helmet, optional load on the head, subject.

    Build it with :meth:`from_angles`, :meth:`from_rotations` or :meth:`from_markers`.

    Attributes:
        time_s: (N,) frame times, uniform at ``rate_hz``.
        rate_hz: kinematic sampling rate (50 Hz in §4.2.1).
        angles_deg: (N, 3) head-thorax angles, columns :data:`ANGLE_NAMES`, degrees.
        head_rotation, thorax_rotation: (N, 3, 3) orientations in the lab, when known.
        markers_m: the marker trajectories (N, 3) in m by role (§4.2.1's or another marker set's,
            :mod:`cspine_pin.io.marker_sets`), when known; NaN only in ``unmeasured`` frames.
        kinematics_from: ``"angles"``, ``"rotations"``, ``"markers"`` or ``"joint_angles"``.
        joint_angles_deg: (N, 8, 3) the levels' own angles in degrees (levels top to bottom,
            columns :data:`ANGLE_NAMES`), when the trial gives them (an OpenSim motion of the exported
            model's coordinates, :mod:`cspine_pin.io.opensim_files`): the posture itself, which
            ``run_trial`` takes instead of splitting ``angles_deg`` by Table 3.2; ``angles_deg`` is
            then the decomposition of the skull orientation they compose.
        unmeasured: (N,) bool, True in the frames without kinematics (a marker gap longer than
            the largest filled, :mod:`cspine_pin.io.gaps`), or None.  Their angles and
            orientations are bridged across the gap (angles linearly, the thorax held) so that
            the frames around them can be filtered and differentiated; ``run_trial`` reports them
            unsolved, status ``marker_gap``.
        marker_gaps: every marker gap of the trial, filled or not (:class:`cspine_pin.io.gaps.MarkerGap`).
        marker_set: how the head and thorax frames were built (which sets, which labels), for messages.
        emg: the trial's EMG, or None.
        mve: the MVE trials that normalise raw EMG.
        helmet: helmet condition (models/anatomy/helmets.yaml: none, hOnly, hNVG, hCW_NVG).
        subject: percentile and sex.
        external_force_N, external_moment_Nm: (N, 3) load on the head in ``external_frame``
            (``"skull"``, ``"thorax"`` or ``"world"``), moment about the application point
            ``external_point_in_skull_m`` ((N, 3), skull frame); as
            :meth:`cspine_pin.model.dynamics.InverseDynamics.compute` takes them.
        name: a label (a file name).
    """

    time_s: np.ndarray
    rate_hz: float
    angles_deg: np.ndarray
    head_rotation: np.ndarray | None = None
    thorax_rotation: np.ndarray | None = None
    markers_m: Mapping[str, np.ndarray] | None = None
    kinematics_from: str = "angles"
    emg: EmgRecording | None = None
    mve: tuple[EmgRecording, ...] = ()
    helmet: str = "none"
    subject: Subject = Subject()
    external_force_N: np.ndarray | None = None
    external_moment_Nm: np.ndarray | None = None
    external_point_in_skull_m: np.ndarray | None = None
    external_frame: str = "skull"
    name: str = ""
    unmeasured: np.ndarray | None = None
    marker_gaps: tuple[Any, ...] = ()
    marker_set: str = ""
    joint_angles_deg: np.ndarray | None = None

    def __post_init__(self) -> None:
        a = np.asarray(self.angles_deg, dtype=float)
        if a.ndim != 2 or a.shape[1] != 3 or len(a) < 2:
            raise InvalidInputError("angles", f"need (N >= 2, 3) angles ({', '.join(ANGLE_NAMES)}), got {a.shape}")
        bad = ~np.all(np.isfinite(a), axis=1)
        if bad.any():
            raise InvalidInputError("angles", f"non-finite angle in frame {int(np.argmax(bad))}")
        n = len(a)
        unmeasured = None
        if self.unmeasured is not None:
            unmeasured = np.asarray(self.unmeasured)
            if unmeasured.shape != (n,) or unmeasured.dtype != bool:
                raise InvalidInputError("unmeasured", f"must be ({n},) bool, got {unmeasured.dtype} {unmeasured.shape}")
            unmeasured = np.array(unmeasured) if unmeasured.any() else None
            if unmeasured is not None:
                unmeasured.flags.writeable = False
        t, rate = time_base(n, self.rate_hz, self.time_s, field="angles_rate")
        set_ = _setter(self)
        set_("unmeasured", unmeasured)
        set_("marker_gaps", tuple(self.marker_gaps))
        set_("angles_deg", _readonly(a))
        set_("time_s", _readonly(t))
        set_("rate_hz", rate)
        for field in ("head_rotation", "thorax_rotation"):
            r = getattr(self, field)
            if r is not None:
                r = np.asarray(r, dtype=float)
                if r.shape != (n, 3, 3):
                    raise InvalidInputError(field, f"must have shape ({n}, 3, 3), got {r.shape}")
                set_(field, _readonly(r))
        if self.markers_m is not None:
            markers = {}
            for role, p in self.markers_m.items():
                p = _points(p, role, unmeasured)
                if len(p) != n:
                    raise InvalidInputError(role, f"{len(p)} marker frames for {n} kinematic frames")
                markers[role] = _readonly(p)
            set_("markers_m", markers)
        if self.kinematics_from not in ("angles", "rotations", "markers", "joint_angles"):
            raise InvalidInputError("kinematics_from", "must be angles, rotations, markers or joint_angles, "
                                                       f"got {self.kinematics_from!r}")
        if self.joint_angles_deg is not None:
            joint = validate_joint_angles(self.joint_angles_deg, "joint_angles")
            if len(joint) != n:
                raise InvalidInputError("joint_angles", f"{len(joint)} frames for {n} kinematic frames")
            set_("joint_angles_deg", _readonly(joint))
        validate_helmet(self.helmet)
        if not isinstance(self.subject, Subject):
            raise InvalidInputError("subject", f"must be a Subject, got {self.subject!r}")
        set_("external_force_N", _frames_array(self.external_force_N, n, "external_force_N"))
        set_("external_moment_Nm", _frames_array(self.external_moment_Nm, n, "external_moment_Nm"))
        set_("external_point_in_skull_m", _frames_array(self.external_point_in_skull_m, n, "external_point_in_skull_m"))
        if self.external_frame not in FRAMES:
            raise InvalidInputError("external_frame", f"must be one of {', '.join(FRAMES)}, got {self.external_frame!r}")
        mve = (self.mve,) if isinstance(self.mve, EmgRecording) else tuple(self.mve)
        set_("mve", mve)
        if self.emg is not None:
            self._check_emg(self.emg, mve)

    def _check_emg(self, emg: EmgRecording, mve: tuple[EmgRecording, ...]) -> None:
        if not isinstance(emg, EmgRecording):
            raise InvalidInputError("emg", f"must be an EmgRecording, got {type(emg).__name__}")
        half = 0.5 / emg.rate_hz
        if emg.start_s > self.time_s[0] + half or emg.end_s < self.time_s[-1] - half:
            raise InvalidInputError(emg.name or "emg", f"the EMG covers {emg.start_s:.4f}-{emg.end_s:.4f} s but the "
                                                       f"kinematics span {self.time_s[0]:.4f}-{self.time_s[-1]:.4f} s: "
                                                       "the EMG is shorter than the kinematics")
        # EMG far beyond the kinematics is another trial's file, or a rate slip: refused, not trimmed
        span = self.time_s[-1] - self.time_s[0]
        extra = max(self.time_s[0] - emg.start_s, emg.end_s - self.time_s[-1])
        if extra > max(EMG_OVERHANG_S, EMG_OVERHANG_FRACTION * span):
            raise InvalidInputError(emg.name or "emg", f"the EMG covers {emg.start_s:.4f}-{emg.end_s:.4f} s but the "
                                                       f"kinematics only {self.time_s[0]:.4f}-{self.time_s[-1]:.4f} s: "
                                                       f"{extra:.2f} s more than the kinematics at one end (at most "
                                                       f"max({EMG_OVERHANG_S:g} s, {EMG_OVERHANG_FRACTION:.0%} of the "
                                                       "trial)); check the files and their rates")
        if mve:
            if emg.is_normalised:
                raise InvalidInputError("mve", f"the EMG is already normalised ({emg.units}); MVE trials do not apply")
            recorded = set().union(*(m.channels for m in mve))
            for ch in emg.channels:
                if ch not in recorded:
                    raise InvalidInputError(f"mve[{ch}]", f"no MVE trial records channel {ch}")
            for m in mve:
                if m.units != emg.units:
                    raise InvalidInputError(m.name or "mve", f"MVE trial in {m.units}, the trial's EMG in {emg.units}")

    # --- constructors -------------------------------------------------------------------------------
    @classmethod
    def from_angles(cls, angles_deg: np.ndarray, rate_hz: float | None = None, *, time_s: np.ndarray | None = None,
                    start_s: float = 0.0, **kwargs: Any) -> "Trial":
        """From head-thorax angles (N, 3) in degrees, columns :data:`ANGLE_NAMES`.

        ``rate_hz`` or ``time_s`` (or both, which must agree) give the time base; ``kwargs`` are
        the other fields (emg, mve, helmet, subject, external_*, name).
        """
        a = np.asarray(angles_deg, dtype=float)
        t, rate = time_base(len(a) if a.ndim else 0, rate_hz, time_s, start_s, "angles_rate")
        return cls(t, rate, a, kinematics_from="angles", **kwargs)

    @classmethod
    def from_rotations(cls, head_rotation: np.ndarray, thorax_rotation: np.ndarray, rate_hz: float | None = None, *,
                       time_s: np.ndarray | None = None, start_s: float = 0.0, **kwargs: Any) -> "Trial":
        """From head and thorax orientations in the lab, (N, 3, 3) each (the thorax may be (3, 3))."""
        angles = np.degrees(head_thorax_angles(head_rotation, thorax_rotation))
        rh = np.asarray(head_rotation, dtype=float).reshape(-1, 3, 3)
        rt = np.asarray(thorax_rotation, dtype=float).reshape(-1, 3, 3)
        if len(rt) == 1:
            rt = np.repeat(rt, len(rh), axis=0)
        t, rate = time_base(len(angles), rate_hz, time_s, start_s, "angles_rate")
        return cls(t, rate, angles, rh, rt, kinematics_from="rotations", **kwargs)

    @classmethod
    def from_markers(cls, markers_m: Mapping[str, np.ndarray], rate_hz: float | None = None, *,
                     time_s: np.ndarray | None = None, start_s: float = 0.0,
                     neutral_markers: Mapping[str, np.ndarray] | None = None, **kwargs: Any) -> "Trial":
        """From the §4.2.1 markers, ``{role: (N, 3) in m}`` with every role of :data:`MARKERS`.

        By default the angles are the relative rotation of the two marker frames, as in the
        thesis.  ``neutral_markers`` (the same roles, one or more frames of a static trial standing
        upright, head level) first removes each frame's constant offset to the anatomy
        (:func:`neutral_offsets`), so that the neutral posture reads zero.
        """
        missing = [r for r in MARKERS if r not in markers_m]
        if missing:
            raise InvalidInputError("markers", f"missing {', '.join(missing)}; the trunk needs {', '.join(THORAX_MARKERS)} "
                                               f"and the head {', '.join(HEAD_MARKERS)}")
        pts = {r: _points(markers_m[r], r) for r in MARKERS}
        n = len(pts[MARKERS[0]])
        for r, p in pts.items():
            if len(p) != n:
                raise InvalidInputError(r, f"{len(p)} frames, but {MARKERS[0]} has {n}")
        rt = thorax_rotation_from_markers(*(pts[r] for r in THORAX_MARKERS))
        rh = head_rotation_from_markers(*(pts[r] for r in HEAD_MARKERS))
        if neutral_markers is not None:
            offset_t, offset_h = neutral_offsets(neutral_markers)
            rt, rh = rt @ offset_t, rh @ offset_h
        angles = np.degrees(head_thorax_angles(rh, rt))
        t, rate = time_base(n, rate_hz, time_s, start_s, "angles_rate")
        return cls(t, rate, angles, rh, rt, pts, kinematics_from="markers", **kwargs)

    @classmethod
    def from_joint_angles(cls, joint_angles_deg: np.ndarray, rate_hz: float | None = None, *,
                          time_s: np.ndarray | None = None, start_s: float = 0.0, **kwargs: Any) -> "Trial":
        """From the levels' own angles (N, 8, 3) in degrees, levels top to bottom (C0-C1 first),
        columns :data:`ANGLE_NAMES`: the posture of every level, as an OpenSim motion of the exported
        model's coordinates gives it.  ``angles_deg`` becomes the head-thorax angles of the skull
        orientation they compose (:func:`cspine_pin.model.kinematics.skull_rotation_from_joint_angles`)."""
        joint = validate_joint_angles(joint_angles_deg, "joint_angles")
        angles = np.degrees(angles_from_rotation(skull_rotation_from_joint_angles(np.radians(joint))))
        t, rate = time_base(len(joint), rate_hz, time_s, start_s, "angles_rate")
        return cls(t, rate, angles, kinematics_from="joint_angles", joint_angles_deg=joint, **kwargs)

    def replace(self, **changes: Any) -> "Trial":
        """A copy with some fields changed (validated again), e.g. ``trial.replace(emg=rec, mve=mves)``."""
        return dataclasses.replace(self, **changes)

    # --- views ---------------------------------------------------------------------------------------
    @property
    def n_frames(self) -> int:
        return len(self.time_s)

    @property
    def duration_s(self) -> float:
        return float(self.n_frames / self.rate_hz)

    @property
    def rotation_head_in_thorax(self) -> np.ndarray:
        """(N, 3, 3) head orientation relative to the thorax, R = R_y(F) R_x(−L) R_z(A) (eq 3.3)."""
        return rotation_from_angles(np.radians(self.angles_deg))

    def channel_activation(self, model: str | ActivationModel = "winter", *,
                           cutoff_hz: float | Mapping[str, float] | None = None, emg_map: EmgMap | None = None,
                           exclude_channels: Iterable[str] = ()) -> ChannelActivation:
        """The §3.2.3 pipeline on this trial's EMG and MVE trials (see :func:`cspine_pin.emg.process_emg`)."""
        if self.emg is None:
            raise InvalidInputError("emg", f"trial {self.name or ''} has no EMG")
        mve = None if self.emg.is_normalised else (self.mve or None)
        return process_emg(self.emg, self.time_s, mve, model=model, cutoff_hz=cutoff_hz, emg_map=emg_map,
                           exclude_channels=exclude_channels)

    def muscle_activation(self, muscles: Sequence[str], model: str | ActivationModel = "winter", *,
                          emg_map: EmgMap | None = None, undriven: str | None = None,
                          undriven_value: float | None = None, groups: Mapping[str, str] | None = None,
                          cutoff_hz: float | Mapping[str, float] | None = None,
                          exclude_channels: Iterable[str] = ()) -> MuscleActivation:
        """Per (muscle, side) activation on the frames (:func:`cspine_pin.emg.map_to_muscles`)."""
        ca = self.channel_activation(model, cutoff_hz=cutoff_hz, emg_map=emg_map, exclude_channels=exclude_channels)
        return map_to_muscles(ca, muscles, emg_map=emg_map, undriven=undriven, undriven_value=undriven_value,
                              groups=groups)

    def __repr__(self) -> str:
        parts = [f"{self.n_frames} frames at {self.rate_hz:g} Hz ({self.duration_s:.2f} s) from {self.kinematics_from}"]
        if self.unmeasured is not None:
            parts[0] += f" ({int(self.unmeasured.sum())} without kinematics: marker gaps)"
        if self.emg is not None:
            e = self.emg
            excl = f", excluded {', '.join(e.excluded)}" if e.excluded else ""
            parts.append(f"EMG {len(e.channels)} channels at {e.rate_hz:g} Hz ({e.units}{excl})")
        else:
            parts.append("no EMG")
        if self.mve:
            parts.append(f"{len(self.mve)} MVE trial{'s' if len(self.mve) > 1 else ''}")
        parts.append(f"helmet {self.helmet!r}")
        parts.append(f"{self.subject.percentile:g}th-percentile {self.subject.sex}")
        if self.external_force_N is not None or self.external_moment_Nm is not None:
            parts.append(f"external load on the head ({self.external_frame} frame)")
        label = f"{self.name!r}: " if self.name else ""
        return f"Trial({label}{'; '.join(parts)})"


def _setter(obj: Any) -> Any:
    """Setter for the normalised fields of a frozen dataclass during its own validation."""
    def set_(name: str, value: Any) -> None:
        object.__setattr__(obj, name, value)
    return set_
