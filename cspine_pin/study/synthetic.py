"""Synthetic subjects: the protocol of thesis §4.2.1 generated from a known muscle solution.

A :class:`SyntheticSubject` (percentile, sex, seed) produces what the collection of §4.2.1 produced
for one participant, in the files a user would bring:

* **posture trials** (:meth:`SyntheticSubject.trial`, :meth:`SyntheticSubject.protocol`): the 7
  postures of :data:`POSTURES` × the 4 helmet conditions of :data:`HELMETS` × repetitions; each
  trial rests in neutral, moves to the target by a minimum-jerk profile, holds it (15 s in the
  thesis), moves back and rests.  Motion capture at 50 Hz: the §4.2.1 markers
  (:func:`cspine_pin.io.trial.markers_from_rotations`) with Gaussian noise (0.5 mm SD);
* **raw EMG** at 1,500 Hz on the 10 channels of §4.2.1 (:func:`cspine_pin.io.readers.thesis_emg_channels`):
  band-limited Gaussian noise (20-450 Hz Butterworth) whose amplitude follows each channel's true
  activation, leading it by the electrode's electromechanical delay (Table 3.5), with a per-channel
  gain, a small electrode offset, baseline noise and optional cross-talk from adjacent sites;
* **MVE trials** (:meth:`SyntheticSubject.mve`): maximal exertions in flexion, extension and
  lateral bending to either side, every channel maximal in at least one (:data:`MVE_EXERTIONS`);
* **MVC trials** (:meth:`SyntheticSubject.mvc`, §4.2.4): isometric exertions in the neutral
  posture against a load cell on the head (:data:`MVC_EXERTIONS`), the force in the skull frame.

**The known muscle solution.**  On every frame (on a grid of every ``solve_every``-th frame,
identical frames solved once, linear interpolation in between) the model of the subject and
helmet gives the moments the muscles must supply, b = τ_rot − τ_lig − τ_disc (eq 3.30), from the
noise-free motion (and the load-cell force); static optimisation (min Σ (f/F_max)², section 3.4)
finds element forces f with A f = b, and the Hill law is inverted, a = (f − F_passive) /
(F_max f_L f_V) (eq 3.14-3.17).  Co-contraction (:class:`CoContraction`) enters as lower bounds
of that optimisation, not added afterwards, so the truth still balances the moments wherever the
model can: every muscle has a baseline floor, and the antagonists (the elements whose moment arms
oppose b) a further floor proportional to the agonists' mean activation of a first solve; the
agonists then rise to cancel them.  A frame the model cannot balance (its muscles saturate: 45°
axial rotation at C1-C2 in this model) keeps the optimiser's minimal-residual ("soft") answer and
says so in :attr:`SyntheticTrial.solution_status`.  Each channel's true activation is the
F_max-weighted mean of the element activations of the muscles it drives on its side (§4.2.2).

**Scale.**  Activation 1 of a channel is the peak of its envelope over the MVE trials, processed as
§3.2.3 processes them (:func:`cspine_pin.emg.processing.mve_peaks`): the MVE trials are generated first, their
envelope peaks measured, and the posture and MVC trials' EMG amplitude per unit activation set from
them.  Normalising a trial by its MVE trials (:func:`cspine_pin.emg.processing.process_emg`) therefore returns
the true activation (to the envelope's noise), and the MVE plateaus themselves sit a little below 1
(their envelopes' random peaks are 1).  With the default floors the neutral-posture channels of a
50th-percentile male sit at 1-3 % MVE, the range surface recordings of this population show.

**Co-contraction baseline.**  The default floor of the muscles no channel drives, 0.02, is the
activation that the analysis gives them, ``run_trial(..., undriven="constant", undriven_value=0.02)``
(with the thesis's "passive" rule no frame balances: the C0-C1 and C1-C2 moments need undriven
suboccipital muscles).  The analysis's assumption is then the truth's lower bound for them.  The
driven muscles' floor is lower, 0.005: their channels are measured, and at 0.02 the neutral
channels would exceed the 3 % of MVE that recordings show.

Determinism: every random draw comes from a ``numpy`` generator seeded by the subject's seed and
the identity of what is drawn (the subject's gains, one MVE exertion, one trial), so a trial is
bitwise the same whichever other trials are generated, and in whatever order.

Files (:func:`write`): C3D (markers in mm, EMG and the load cell as analog channels) or CSV
(angles, EMG, load cell; header ``time_s`` + named columns), read back by the same readers as a
user's files (:func:`load_trial`: :func:`cspine_pin.io.readers.trial_from_c3d`,
:func:`cspine_pin.io.readers.read_trial_csv`), and a ``manifest.csv`` (``mvc_manifest.csv`` for MVC trials)
for batch runs.
"""

from __future__ import annotations

import csv
import dataclasses
import functools
import io as _stringio
import math
import os
import zlib
from pathlib import Path
from typing import Any, Iterable, Iterator, Mapping, Sequence

import numpy as np
from scipy.optimize import lsq_linear
from scipy.signal import butter, sosfilt

from ..emg.processing import ChannelActivation, EmgMap, EmgRecording, mve_peaks, resample_to_frames
from ..exceptions import ConvergenceError, InvalidInputError
from ..files import write_atomically
from ..io.readers import emg_from_c3d, read_c3d, read_trial_csv, trial_from_c3d, trial_to_c3d, write_c3d
from ..model.kinematics import partition, posture_from_angles, rot_z, rotation_from_angles
from ..model.neck import NeckModel, helmet_names
from ..solve.kernel import Workspace
from ..solve.optimization import solve
from ..pipeline import FrameProblem, NeckEvaluator
from ..model.range_of_motion import ROTATIONS
from .strength import EXERTIONS
from ..io.trial import MARKERS, Subject, Trial, markers_from_rotations

#: The 7 target postures of §4.2.1, head-thorax angles in degrees, columns (flexion,
#: lateral_bending, axial_rotation): flexion, bending to the left, rotation to the left positive.
POSTURES: dict[str, tuple[float, float, float]] = {
    "neutral": (0.0, 0.0, 0.0),
    "lat20": (0.0, 20.0, 0.0),
    "ext30": (-30.0, 0.0, 0.0),
    "flex45": (45.0, 0.0, 0.0),
    "rot45": (0.0, 0.0, 45.0),
    "rot45ext30": (-30.0, 0.0, 45.0),
    "rot45flex45": (45.0, 0.0, 45.0),
}
#: The helmet conditions of §4.2.1 and Table 5.1 (models/anatomy/helmets.yaml).
HELMETS: tuple[str, ...] = helmet_names()
#: Sampling rates of §4.2.1: motion capture, and the EMG and load cell.
RATE_HZ = 50.0
EMG_RATE_HZ = 1500.0
#: Pass band of the synthetic surface EMG (Hz) and the order of its Butterworth filter.
EMG_BAND_HZ: tuple[float, float] = (20.0, 450.0)
EMG_FILTER_ORDER = 4
#: Range of the per-channel EMG amplitude (RMS, mV) at an MVE plateau, drawn per subject.
MVE_AMPLITUDE_MV: tuple[float, float] = (0.2, 1.0)
#: Half-range of the per-channel electrode offset (mV), removed by the detrend of §3.2.3.
ELECTRODE_OFFSET_MV = 0.01
#: Activation of every channel at rest between MVE efforts.
MVE_REST_ACTIVATION = 0.01
#: Adjacent electrode sites on the same side of the neck, the sources of cross-talk (an assumption
#: of this generator; the thesis suspects cross-talk from the scalenes on the LS site, §4.2.2).
CROSSTALK_NEIGHBOURS: dict[str, tuple[str, ...]] = {
    "LS": ("UT", "SCM"), "CES": ("SPL", "UT"), "SPL": ("CES", "UT", "LS"), "SCM": ("LS",), "UT": ("LS", "SPL", "CES"),
}
#: MVE exertions (§4.2.1: flexion, extension, lateral bend; both sides here so that every channel
#: has a maximum): plateau activation by electrode on the (right, left) side.
MVE_EXERTIONS: dict[str, tuple[dict[str, float], dict[str, float]]] = {
    "flexion": ({"SCM": 1.0, "LS": 0.5, "CES": 0.15, "SPL": 0.15, "UT": 0.2},) * 2,
    "extension": ({"CES": 1.0, "SPL": 1.0, "UT": 1.0, "LS": 0.5, "SCM": 0.2},) * 2,
    "lateral_right": ({"LS": 1.0, "SCM": 0.7, "UT": 0.7, "SPL": 0.6, "CES": 0.6},
                      {"LS": 0.2, "SCM": 0.2, "UT": 0.2, "SPL": 0.2, "CES": 0.2}),
    "lateral_left": ({"LS": 0.2, "SCM": 0.2, "UT": 0.2, "SPL": 0.2, "CES": 0.2},
                     {"LS": 1.0, "SCM": 0.7, "UT": 0.7, "SPL": 0.6, "CES": 0.6}),
}
#: MVC exertions of §4.2.4 against the load cell: the pad exertions of
#: :data:`cspine_pin.study.strength.EXERTIONS` (the load's unit direction ON the head and the pad's point,
#: skull frame, m, unscaled, from the C0-C1 centre).
MVC_EXERTIONS: dict[str, tuple[tuple[float, float, float], tuple[float, float, float]]] = {
    name: (direction, point) for name, (direction, point) in EXERTIONS.items() if point is not None}
#: Analog labels and units of the load cell in a C3D file, and the columns of its CSV file.
LOAD_CELL_LABELS: tuple[str, ...] = ("LC_Fx", "LC_Fy", "LC_Fz")
LOAD_CELL_COLUMNS: tuple[str, ...] = ("time_s", "fx_N", "fy_N", "fz_N")
#: Columns of manifest.csv (posture trials) and mvc_manifest.csv (MVC trials); paths are relative
#: to the manifest's directory, several MVE files separated by ";".
MANIFEST_COLUMNS: tuple[str, ...] = ("trial", "subject", "posture", "helmet", "repetition", "c3d", "angles", "emg",
                                     "mve", "percentile", "sex", "angles_rate", "emg_rate", "hold_start_s",
                                     "hold_end_s")
MVC_MANIFEST_COLUMNS: tuple[str, ...] = MANIFEST_COLUMNS + ("exertion", "force", "force_frame", "load_point_x_m",
                                                            "load_point_y_m", "load_point_z_m")
FORMATS: tuple[str, ...] = ("c3d", "csv")


@dataclasses.dataclass(frozen=True)
class _Unsolved:
    """A frame of the truth no solver finished: its least-squares forces."""

    force_N: np.ndarray
    status: str = "infeasible"


@dataclasses.dataclass(frozen=True)
class CoContraction:
    """Co-contraction of the known muscle solution, as lower bounds of its static optimisation.

    Attributes:
        undriven: floor of the muscles no EMG channel drives (default 0.02, the value the analysis
            assumes for them with ``undriven="constant"``; see the module docstring).
        driven: floor of the muscles a channel drives (0.005: neutral channels at 1-3 % MVE).
        antagonist: antagonists' extra floor as a fraction of the agonists' F_max-weighted mean
            activation in a first solve (0.2); an element is an antagonist when its moment arms
            oppose the moment the muscles must supply, Aₑᵀ b < 0.
    """

    undriven: float = 0.02
    driven: float = 0.005
    antagonist: float = 0.2

    def __post_init__(self) -> None:
        for name in ("undriven", "driven", "antagonist"):
            value = getattr(self, name)
            if not (np.isfinite(value) and 0.0 <= value < 1.0):
                raise InvalidInputError(f"co_contraction.{name}", f"must lie in [0, 1), got {value!r}")


@dataclasses.dataclass(frozen=True, repr=False, eq=False)
class SyntheticMve:
    """One synthetic MVE trial (§4.2.1): raw EMG of a maximal exertion, with still markers.

    Attributes:
        name: ``<subject>_mve_<exertion>``.
        exertion: a key of :data:`MVE_EXERTIONS`.
        recording: the raw EMG (mV), what the MVE file holds.
        markers_m: the §4.2.1 markers of the still subject at 50 Hz (for the C3D file).
        plateau_activation: true activation of each channel on the plateau (those maximal sit a
            little below 1: their envelopes' random peaks define 1, see the module docstring).
        plateau_s: (start, end) of the plateau.
    """

    name: str
    exertion: str
    recording: EmgRecording
    markers_m: Mapping[str, np.ndarray]
    plateau_activation: Mapping[str, float]
    plateau_s: tuple[float, float]

    def __repr__(self) -> str:
        top = max(self.plateau_activation.values())
        return (f"SyntheticMve({self.name!r}: {self.exertion}, {len(self.recording.channels)} channels, "
                f"{self.recording.n_samples / self.recording.rate_hz:.1f} s, plateau up to {top:.2f} of MVE)")


@dataclasses.dataclass(frozen=True, repr=False, eq=False)
class SyntheticTrial:
    """One synthetic trial and the truth it was made from.

    Attributes:
        name: ``<subject>_<posture>_<helmet>_<repetition>`` (MVC: ``<subject>_mvc_<exertion>_...``).
        kind: ``"posture"`` or ``"mvc"``.
        subject_id: the subject's label (the files' folder).
        posture, helmet, repetition: the condition (MVC trials are in the neutral posture).
        trial: the :class:`~cspine_pin.io.trial.Trial` a user would read: noisy markers, raw EMG
            (mV, float32 values), the subject's MVE recordings, helmet, subject; for MVC the
            load-cell force (skull frame) at the frames.
        hold_window_s: (start, end) of the hold (MVC: of the force plateau), s; median over it.
        target_deg: (3,) the posture's angles (flexion, lateral_bending, axial_rotation).
        true_angles_deg: (N, 3) the noise-free angles the markers were made from.
        channel_activation: the true activation of each channel on the frames (fraction of MVE).
        element_activation: (N, E_m) the true activation of every muscle element.
        solution_status: (N,) status of the static optimisation behind each frame ("solved", or
            "soft" where the model's muscles cannot balance the frame).
        exertion: the MVC exertion (a key of :data:`MVC_EXERTIONS`), or None.
        load_point_in_skull_m: (3,) application point of the load-cell force, or None.
        true_force_N: (N, 3) noise-free load-cell force on the frames, skull frame, or None.
        load_cell_N: (M, 3) load-cell samples at the EMG rate (what the files hold), or None.
        mve: the subject's MVE trials (their recordings are ``trial.mve``).
    """

    name: str
    kind: str
    subject_id: str
    posture: str
    helmet: str
    repetition: int
    trial: Trial
    hold_window_s: tuple[float, float]
    target_deg: np.ndarray
    true_angles_deg: np.ndarray
    channel_activation: ChannelActivation
    element_activation: np.ndarray
    solution_status: np.ndarray
    exertion: str | None = None
    load_point_in_skull_m: np.ndarray | None = None
    true_force_N: np.ndarray | None = None
    load_cell_N: np.ndarray | None = None
    mve: tuple[SyntheticMve, ...] = ()

    @property
    def hold_frames(self) -> np.ndarray:
        """(N,) True on the frames inside :attr:`hold_window_s`."""
        t = self.trial.time_s
        return (t >= self.hold_window_s[0]) & (t <= self.hold_window_s[1])

    @property
    def solved_fraction(self) -> float:
        """Fraction of frames whose true solution balances the moments exactly."""
        return float(np.mean(self.solution_status == "solved"))

    def __repr__(self) -> str:
        what = f"MVC {self.exertion}" if self.kind == "mvc" else f"posture {self.posture}"
        start, end = self.hold_window_s
        return (f"SyntheticTrial({self.name!r}: {what}, helmet {self.helmet!r}, repetition {self.repetition}, "
                f"{self.trial.n_frames} frames, hold {start:g}-{end:g} s, true solution balanced on "
                f"{100 * self.solved_fraction:.0f} % of frames)")


# --- profiles and noise ---------------------------------------------------------------------------
def minimum_jerk(tau: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """s(τ) = 10τ³ − 15τ⁴ + 6τ⁵ on τ ∈ [0, 1] (Flash and Hogan 1985) and its first two derivatives."""
    t = np.clip(np.asarray(tau, dtype=float), 0.0, 1.0)
    return (t**3 * (10.0 - 15.0 * t + 6.0 * t * t), 30.0 * t * t * (1.0 - t) ** 2,
            60.0 * t * (1.0 - t) * (1.0 - 2.0 * t))


def plateau_profile(time_s: np.ndarray, rest_s: float, move_s: float, hold_s: float
                    ) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """p(t), ṗ, p̈: 0 for ``rest_s``, minimum-jerk rise to 1 in ``move_s``, 1 for ``hold_s``, back, 0."""
    t = np.asarray(time_s, dtype=float)
    up = (t - rest_s) / move_s
    down = (t - rest_s - move_s - hold_s) / move_s
    s_up, d_up, dd_up = minimum_jerk(up)
    s_dn, d_dn, dd_dn = minimum_jerk(down)
    rising, falling = (up > 0) & (up < 1), (down > 0) & (down < 1)
    p = s_up - s_dn
    dp = np.where(rising, d_up, 0.0) - np.where(falling, d_dn, 0.0)
    ddp = np.where(rising, dd_up, 0.0) - np.where(falling, dd_dn, 0.0)
    return p, dp / move_s, ddp / move_s**2


@functools.lru_cache(maxsize=None)
def _band_filter(rate_hz: float, low_hz: float, high_hz: float, order: int) -> tuple[np.ndarray, float, int]:
    """(sos, RMS gain of the filter on unit white noise, warm-up samples) of the EMG band-pass."""
    sos = butter(order, [low_hz, high_hz], btype="bandpass", fs=rate_hz, output="sos")
    warm = int(math.ceil(0.2 * rate_hz))
    impulse = np.zeros(int(4 * rate_hz))
    impulse[0] = 1.0
    return sos, float(np.sqrt(np.sum(sosfilt(sos, impulse) ** 2))), warm


def band_limited_noise(rng: np.random.Generator, n_samples: int, n_channels: int, rate_hz: float = EMG_RATE_HZ,
                       band_hz: tuple[float, float] = EMG_BAND_HZ) -> np.ndarray:
    """(n_samples, n_channels) Gaussian noise of unit variance, band-limited by a Butterworth band-pass.

    White noise through the filter (causal, order :data:`EMG_FILTER_ORDER`), started 0.2 s early so
    that no start-up transient remains, divided by the filter's RMS gain √Σh².
    """
    low, high = band_hz
    if not 0.0 < low < high < rate_hz / 2.0:
        raise InvalidInputError("band_hz", f"need 0 < low < high < {rate_hz / 2:g} Hz (Nyquist), got {band_hz}")
    sos, gain, warm = _band_filter(float(rate_hz), float(low), float(high), EMG_FILTER_ORDER)
    white = rng.standard_normal((n_samples + warm, n_channels))
    return sosfilt(sos, white, axis=0)[warm:] / gain


def _stream(seed: int, *identity: str) -> np.random.Generator:
    """The generator of one thing (the subject's gains, an MVE exertion, a trial) for ``seed``."""
    return np.random.default_rng([seed] + [zlib.crc32(s.encode()) for s in identity])


def _as_float32(x: np.ndarray) -> np.ndarray:
    """Values a C3D (4-byte floats) holds exactly."""
    return np.asarray(x, dtype=np.float32).astype(float)


def _markers_float32(markers_m: Mapping[str, np.ndarray]) -> dict[str, np.ndarray]:
    """Markers rounded as a C3D in mm stores them, read back to m as the reader does."""
    return {k: _as_float32(np.asarray(v) * 1000.0) * 1e-3 for k, v in markers_m.items()}


# --- the subject -----------------------------------------------------------------------------------
class SyntheticSubject:
    """A synthetic participant of §4.2.1: model, EMG gains, MVE trials and trial generator.

    Args:
        percentile, sex: the subject (eq 3.1 scaling).
        seed: the seed of every random draw (see the module docstring).
        name: label of the subject, the prefix of its trial names (default ``s<seed>``).
        marker_noise_m: SD of the Gaussian noise on every marker coordinate (0.5 mm).
        baseline_noise_mV: RMS of the band-limited baseline noise of every channel (1 µV).
        crosstalk: fraction of each adjacent site's signal (:data:`CROSSTALK_NEIGHBOURS`) mixed
            into a channel (0: none).
        load_cell_noise_N: SD of the white noise on each load-cell component (0.3 N).
        co_contraction: the floors of the known muscle solution.
        solve_every: solve the muscle solution on every n-th frame and interpolate (identical
            frames, e.g. a hold, are solved once).
        mvc_fraction: an MVC trial's peak force as a fraction of the largest force the model's
            muscles balance in that direction (with the co-contraction floors).
        emg_map: the channel map (default: the thesis's, models/anatomy/emg_map.yaml).
    """

    def __init__(self, percentile: float = 50.0, sex: str = "male", seed: int = 0, *, name: str | None = None,
                 marker_noise_m: float = 0.5e-3, baseline_noise_mV: float = 0.001, crosstalk: float = 0.0,
                 load_cell_noise_N: float = 0.3, co_contraction: CoContraction = CoContraction(),
                 solve_every: int = 5, mvc_fraction: float = 0.9, emg_map: EmgMap | None = None) -> None:
        self.subject = Subject(percentile, sex)
        if int(seed) != seed or seed < 0:
            raise InvalidInputError("seed", f"must be a whole number >= 0, got {seed!r}")
        self.seed = int(seed)
        self.name = name or f"s{self.seed}"
        if not self.name or any(c in self.name for c in "/\\;,") or self.name.strip() != self.name:
            raise InvalidInputError("name", f"must be a non-empty label without / \\ ; , or edge spaces, got {name!r}")
        for field, value in (("marker_noise_m", marker_noise_m), ("baseline_noise_mV", baseline_noise_mV),
                             ("crosstalk", crosstalk), ("load_cell_noise_N", load_cell_noise_N)):
            if not (np.isfinite(value) and value >= 0):
                raise InvalidInputError(field, f"must be finite and >= 0, got {value!r}")
        if int(solve_every) != solve_every or solve_every < 1:
            raise InvalidInputError("solve_every", f"must be a whole number >= 1, got {solve_every!r}")
        if not 0.0 < mvc_fraction <= 1.0:
            raise InvalidInputError("mvc_fraction", f"must lie in (0, 1], got {mvc_fraction!r}")
        self.marker_noise_m, self.baseline_noise_mV = float(marker_noise_m), float(baseline_noise_mV)
        self.crosstalk, self.load_cell_noise_N = float(crosstalk), float(load_cell_noise_N)
        self.co_contraction, self.solve_every, self.mvc_fraction = co_contraction, int(solve_every), float(mvc_fraction)
        self.emg_map = emg_map or EmgMap.default()
        self.channels: tuple[str, ...] = tuple(self.emg_map.channels)
        electrodes = [self.emg_map.electrode_of(ch) for ch in self.channels]
        unknown = sorted({e.code for e, _ in electrodes} - set(MVE_EXERTIONS["flexion"][0]))
        if unknown:
            raise InvalidInputError("emg_map", f"electrodes {', '.join(unknown)} have no MVE exertion "
                                               f"(MVE_EXERTIONS knows {', '.join(MVE_EXERTIONS['flexion'][0])})")
        self._delay_s = np.array([e.electromechanical_delay_s for e, _ in electrodes])
        self._neighbours = np.zeros((len(self.channels), len(self.channels)))
        for i, (e, side) in enumerate(electrodes):
            for j, (f, side_j) in enumerate(electrodes):
                if side_j == side and f.code in CROSSTALK_NEIGHBOURS.get(e.code, ()):
                    self._neighbours[i, j] = 1.0
        rng = _stream(self.seed, "subject")
        #: RMS EMG amplitude (mV) of each channel at its MVE plateau.
        self.mve_amplitude_mV: dict[str, float] = dict(zip(self.channels, rng.uniform(*MVE_AMPLITUDE_MV,
                                                                                       len(self.channels))))
        #: Heading of the thorax in the lab (rad): the subject does not face along the lab's x.
        self.heading_rad = float(rng.uniform(-np.pi, np.pi))
        self._models: dict[str, NeckModel] = {}
        self._evaluators: dict[str, NeckEvaluator] = {}
        self._mve: tuple[SyntheticMve, ...] | None = None
        self._gain_mV: np.ndarray | None = None
        self._mvc_force: dict[tuple[str, str], float] = {}

    # --- model and evaluator, one per helmet ------------------------------------------------------
    def model(self, helmet: str = "none") -> NeckModel:
        """The subject's NeckModel wearing ``helmet`` (built once)."""
        if helmet not in self._models:
            self._models[helmet] = NeckModel.build(self.subject.percentile, self.subject.sex, helmet)
        return self._models[helmet]

    def evaluator(self, helmet: str = "none") -> NeckEvaluator:
        """The NeckEvaluator of :meth:`model` (built once; pass it to ``run_trial``)."""
        if helmet not in self._evaluators:
            self._evaluators[helmet] = NeckEvaluator(self.model(helmet))
        return self._evaluators[helmet]

    def _muscles(self):
        """The muscle table (the same whatever the helmet: take any evaluator built)."""
        return self.evaluator(next(iter(self._evaluators), "none")).anatomy.muscles

    @functools.cached_property
    def _channel_weights(self) -> np.ndarray:
        """(C, E_m): row c averages the elements of channel c's muscles on its side, weighted by F_max."""
        muscles = self._muscles()
        f_max = muscles.element_f_max_N
        names = np.array([muscles.names[m] for m in muscles.element_muscle])
        sides = np.array([muscles.sides[m] for m in muscles.element_muscle])
        w = np.zeros((len(self.channels), len(f_max)))
        for c, ch in enumerate(self.channels):
            electrode, side = self.emg_map.electrode_of(ch)
            mask = np.isin(names, electrode.drives) & (sides == side)
            w[c, mask] = f_max[mask] / f_max[mask].sum()
        return w

    @functools.cached_property
    def _driven_elements(self) -> np.ndarray:
        muscles = self._muscles()
        driven = {m for e in self.emg_map.electrodes.values() for m in e.drives}
        return np.array([muscles.names[m] in driven for m in muscles.element_muscle])

    # --- the known muscle solution ------------------------------------------------------------------
    def _static(self, A: np.ndarray, b: np.ndarray, f_max: np.ndarray, passive: np.ndarray, lower: np.ndarray,
                upper: np.ndarray, workspace: Workspace, soft: bool):
        args = ("static_optimization", A, b)
        options = dict(max_force_N=f_max, passive_force_N=passive, bounds=(lower, upper), soft=soft)
        try:
            return solve(*args, workspace=workspace, **options)
        except ConvergenceError:
            pass
        try:
            return solve(*args, workspace=None, **options)
        except ConvergenceError:
            pass
        # the truth of a frame no solver finishes (seen at ext30 with a helmet: phase 1's KKT check
        # fails): the bounded least-squares forces, reported as not solved.  scipy's generic
        # solvers were tried here and took minutes for one frame
        x = lsq_linear(A * f_max, b - A @ passive, bounds=(lower, upper), method="bvls", lsq_solver="exact").x
        return _Unsolved(passive + f_max * np.clip(x, lower, upper))

    def _truth(self, A: np.ndarray, b: np.ndarray, passive: np.ndarray, capacity: np.ndarray, f_max: np.ndarray,
               workspace: Workspace, soft: bool = True) -> tuple[np.ndarray, str]:
        """(element activation, status) of one frame: static optimisation with the co-contraction floors.

        ``capacity`` is F_max f_L f_V, the active force at a = 1, so a = (f − F_passive) / capacity
        inverts the Hill law and a ≤ 1 is the bound f ≤ F_passive + capacity.
        """
        cc = self.co_contraction
        floor = np.where(self._driven_elements, cc.driven, cc.undriven)
        upper = capacity / f_max
        first = self._static(A, b, f_max, passive, floor * upper, upper, workspace, soft)
        a1 = (first.force_N - passive) / capacity
        agonist = A.T @ b > 0
        level = float(np.average(a1[agonist], weights=f_max[agonist])) if agonist.any() else 0.0
        floor = np.minimum(floor + np.where(agonist, 0.0, cc.antagonist * level), 1.0)
        second = self._static(A, b, f_max, passive, floor * upper, upper, workspace, soft)
        return np.clip((second.force_N - passive) / capacity, 0.0, 1.0), second.status

    def _problems(self, helmet: str, q: np.ndarray, v: np.ndarray, a: np.ndarray, thorax: np.ndarray,
                  force_N: np.ndarray | None, point_m: np.ndarray | None):
        """The frame problems (pipeline.FrameProblem, batched) of n frames at full activation."""
        ev = self.evaluator(helmet)
        loads = ev.dynamics.compute(q, v, a, trunk_rotation=thorax, external_force_N=force_N,
                                    external_point_in_skull_m=point_m, external_frame="skull")
        return ev.frames(q, v, loads.tau, np.ones((len(q), ev.n_m)))

    def _solve_frames(self, helmet: str, q: np.ndarray, v: np.ndarray, a: np.ndarray, thorax: np.ndarray,
                      force_N: np.ndarray | None, point_m: np.ndarray | None) -> tuple[np.ndarray, np.ndarray]:
        """(element activation (n, E_m), status (n,)) of the truth on n frames (each solved)."""
        n = len(q)
        act = np.empty((n, self.evaluator(helmet).n_m))
        status = np.empty(n, dtype=object)
        workspace = Workspace()
        for start in range(0, n, 100):
            sl = slice(start, min(start + 100, n))
            batch = self._problems(helmet, q[sl], v[sl], a[sl], thorax[sl],
                                   None if force_N is None else force_N[sl], point_m)
            for k in range(sl.stop - start):
                act[start + k], status[start + k] = self._truth(batch.A_m[k], batch.b_Nm[k], batch.force_passive_N[k],
                                                                batch.force_active_N[k], batch.f_max_N, workspace)
        return act, status

    def muscle_solution(self, helmet: str, q: np.ndarray, v: np.ndarray, a: np.ndarray, *,
                        thorax_rotation: np.ndarray | None = None, force_N: np.ndarray | None = None,
                        point_in_skull_m: np.ndarray | None = None) -> tuple[np.ndarray, np.ndarray]:
        """The known muscle solution (module docstring) on N frames: (element activation (N, E_m), status (N,)).

        Solved on every ``solve_every``-th frame and the last, identical frames once, linearly
        interpolated between; a frame's status is the worse of its two grid neighbours'.

        Args:
            helmet: the helmet condition.
            q, v, a: (N, 48) noise-free joint positions, velocities, accelerations.
            thorax_rotation: (N, 3, 3) thorax orientation in the lab (default upright).
            force_N: (N, 3) load-cell force on the head, skull frame; point_in_skull_m: (3,) its point.
        """
        n = len(q)
        thorax = np.broadcast_to(np.eye(3), (n, 3, 3)) if thorax_rotation is None else thorax_rotation
        grid = np.unique(np.r_[np.arange(0, n, self.solve_every), n - 1])
        parts = [q[grid], v[grid], a[grid], thorax[grid].reshape(len(grid), 9)]
        if force_N is not None:
            parts.append(force_N[grid])
        _, first, inverse = np.unique(np.concatenate(parts, axis=1), axis=0, return_index=True, return_inverse=True)
        rep = grid[first]
        act_u, status_u = self._solve_frames(helmet, q[rep], v[rep], a[rep], np.asarray(thorax)[rep],
                                             None if force_N is None else force_N[rep], point_in_skull_m)
        inverse = np.asarray(inverse).reshape(-1)
        act_g, status_g = act_u[inverse], status_u[inverse]
        frames = np.arange(n)
        j = np.clip(np.searchsorted(grid, frames, side="right") - 1, 0, max(len(grid) - 2, 0))
        if len(grid) == 1:
            return np.repeat(act_g, n, axis=0), np.repeat(status_g, n)
        w = ((frames - grid[j]) / (grid[j + 1] - grid[j]))[:, None]
        act = (1.0 - w) * act_g[j] + w * act_g[j + 1]
        left, right = status_g[j], status_g[j + 1]
        status = np.where(left != "solved", left, np.where(w[:, 0] > 0, right, left))
        return act, status.astype(str)

    def channel_truth(self, element_activation: np.ndarray) -> np.ndarray:
        """(N, C) true channel activation: F_max-weighted mean over each channel's muscles (§4.2.2)."""
        return element_activation @ self._channel_weights.T

    # --- EMG ----------------------------------------------------------------------------------------
    def _raw_emg(self, rng: np.random.Generator, activation: np.ndarray, frame_time_s: np.ndarray,
                 amplitude_mV: np.ndarray) -> np.ndarray:
        """(30 N, C) raw EMG (mV) from channel activations on the frames (module docstring)."""
        ratio = int(round(EMG_RATE_HZ / RATE_HZ))
        t = np.arange(ratio * len(frame_time_s)) / EMG_RATE_HZ + frame_time_s[0]
        # The EMG leads the force by the electromechanical delay (Table 3.5).
        envelope = np.column_stack([np.interp(t + d, frame_time_s, activation[:, c])
                                    for c, d in enumerate(self._delay_s)])
        clean = amplitude_mV * envelope * band_limited_noise(rng, len(t), len(self.channels))
        x = clean + self.crosstalk * clean @ self._neighbours.T
        x += self.baseline_noise_mV * band_limited_noise(rng, len(t), len(self.channels))
        x += rng.uniform(-ELECTRODE_OFFSET_MV, ELECTRODE_OFFSET_MV, len(self.channels))
        return _as_float32(x)

    def _still_markers(self, rng: np.random.Generator, n: int) -> tuple[dict[str, np.ndarray], np.ndarray]:
        thorax = np.repeat(rot_z(np.array([self.heading_rad])), n, axis=0)
        return self._noisy_markers(rng, thorax, thorax), thorax

    def _noisy_markers(self, rng: np.random.Generator, head: np.ndarray, thorax: np.ndarray) -> dict[str, np.ndarray]:
        clean = markers_from_rotations(head, thorax)
        return _markers_float32({r: clean[r] + self.marker_noise_m * rng.standard_normal(clean[r].shape)
                                 for r in MARKERS})

    def mve(self) -> tuple[SyntheticMve, ...]:
        """The subject's MVE trials (§4.2.1), one per :data:`MVE_EXERTIONS` entry (generated once).

        Each: 1 s rest, 0.5 s minimum-jerk rise, 3 s plateau, 0.5 s fall, 1 s rest (6 s), the
        still subject's markers at 50 Hz.  Generating them sets the trials' EMG amplitude per unit
        activation (module docstring: activation 1 = the peak envelope over the MVE trials).
        """
        if self._mve is not None:
            return self._mve
        rest_s, move_s, hold_s = 1.0, 0.5, 3.0
        n = int(round((2 * rest_s + 2 * move_s + hold_s) * RATE_HZ))
        t = np.arange(n) / RATE_HZ
        p = plateau_profile(t, rest_s, move_s, hold_s)[0]
        amplitude = np.array([self.mve_amplitude_mV[ch] for ch in self.channels])
        made = []
        for exertion, (right, left) in MVE_EXERTIONS.items():
            rng = _stream(self.seed, "mve", exertion)
            levels = np.array([(right if side == "right" else left)[e.code]
                               for e, side in (self.emg_map.electrode_of(ch) for ch in self.channels)])
            activation = MVE_REST_ACTIVATION + (levels - MVE_REST_ACTIVATION) * p[:, None]
            markers, _ = self._still_markers(rng, n)
            samples = self._raw_emg(rng, activation, t, amplitude)
            name = f"{self.name}_mve_{exertion}"
            made.append((name, exertion, EmgRecording(samples, self.channels, EMG_RATE_HZ, units="mV", name=name),
                         markers, levels))
        peak = mve_peaks([m[2] for m in made], self.channels, emg_map=self.emg_map)
        # E|x| = σ √(2/π) for Gaussian x: the amplitude whose envelope is the MVE peak.
        self._gain_mV = peak * math.sqrt(math.pi / 2.0)
        unit = amplitude / self._gain_mV
        self._mve = tuple(SyntheticMve(name, exertion, rec, markers,
                                       {ch: float(lv * u) for ch, lv, u in zip(self.channels, levels, unit)},
                                       (rest_s + move_s, rest_s + move_s + hold_s))
                          for name, exertion, rec, markers, levels in made)
        return self._mve

    @property
    def emg_gain_mV(self) -> dict[str, float]:
        """RMS EMG amplitude (mV) per unit activation of each channel in the trials."""
        self.mve()
        return dict(zip(self.channels, map(float, self._gain_mV)))

    # --- trials -------------------------------------------------------------------------------------
    def _assemble(self, kind: str, name: str, posture: str, helmet: str, repetition: int, rng: np.random.Generator,
                  t: np.ndarray, angles_deg: np.ndarray, markers: dict[str, np.ndarray],
                  element_activation: np.ndarray, status: np.ndarray, hold: tuple[float, float],
                  **extra: Any) -> SyntheticTrial:
        mves = self.mve()
        truth = self.channel_truth(element_activation)
        samples = self._raw_emg(rng, truth, t, self._gain_mV)
        emg = EmgRecording(samples, self.channels, EMG_RATE_HZ, units="mV", name=name)
        fields: dict[str, Any] = {}
        load_cell = extra.get("load_cell_N")
        if load_cell is not None:
            ratio = int(round(EMG_RATE_HZ / RATE_HZ))
            fields = dict(external_force_N=load_cell[::ratio], external_point_in_skull_m=extra["load_point_in_skull_m"],
                          external_frame="skull")
        trial = Trial.from_markers(markers, RATE_HZ, emg=emg, mve=tuple(m.recording for m in mves), helmet=helmet,
                                   subject=self.subject, name=name, **fields)
        ca = ChannelActivation(t.copy(), self.channels, truth, model="synthetic truth")
        return SyntheticTrial(name, kind, self.name, posture, helmet, repetition, trial, hold,
                              np.array(POSTURES[posture]), angles_deg, ca, element_activation, status, mve=mves,
                              **extra)

    def _held(self, posture: str, helmet: str) -> tuple[np.ndarray, FrameProblem]:
        """(q (1, 48), the frame problem at full activation) of ``posture`` held still."""
        if posture not in POSTURES:
            raise InvalidInputError("posture", f"unknown posture {posture!r}; known: {', '.join(POSTURES)}")
        _check_helmet(helmet)
        q = posture_from_angles(self.model(helmet), np.array([POSTURES[posture]], dtype=float))
        zero = np.zeros_like(q)
        return q, self._problems(helmet, q, zero, zero, rot_z(np.array([self.heading_rad])), None, None)

    def hold_shortfall_Nm(self, posture: str, helmet: str = "none") -> np.ndarray:
        """(8, 3) what the muscles cannot supply when holding ``posture`` still: the moment
        residual A f − b (N·m; rows C0-C1 ... C7-T1, columns flexion, lateral bending, axial
        rotation) of the minimal-residual forces with activations between the known solution's
        co-contraction floors and 1 (its first stage, solved soft).  Zeros where the posture can be held.
        """
        q, pr = self._held(posture, helmet)
        A, b, passive, capacity, f_max = (pr.A_m[0], pr.b_Nm[0], pr.force_passive_N[0], pr.force_active_N[0],
                                          pr.f_max_N)
        cc = self.co_contraction
        floor = np.where(self._driven_elements, cc.driven, cc.undriven)
        upper = capacity / f_max
        # the first stage of the known solution (_truth), minimal-residual where it cannot balance
        solution = self._static(A, b, f_max, passive, floor * upper, upper, Workspace(), soft=True)
        residual = A @ solution.force_N - b
        residual[np.abs(residual) < 1e-6] = 0.0            # the solvers' moment tolerance: balanced
        return residual.reshape(len(self.model(helmet).levels), 3)

    def hold_loads_N(self, posture: str, helmet: str = "none") -> tuple[np.ndarray, str]:
        """The known solution's own joint loads holding ``posture`` still: ((8, 3) compression, AP
        shear, ML shear (N; rows C0-C1 ... C7-T1, signs as DESIGN.md), its status).

        What the analysis of a hold of this subject should recover (the hold's frames are identical
        up to the marker and EMG noise), from the same equilibrium the pipeline solves (eq 3.28):
        the truth's forces f = F_passive + a F_max f_L f_V in the model's joint-load equations.
        """
        q, pr = self._held(posture, helmet)
        zero = np.zeros_like(q)
        act, status = self._truth(pr.A_m[0], pr.b_Nm[0], pr.force_passive_N[0], pr.force_active_N[0], pr.f_max_N,
                                  Workspace())
        ev = self.evaluator(helmet)
        one = ev.frame(q[0], zero[0], pr.tau[0], act)
        return ev.joint_loads_N(one, pr.force_passive_N[0] + act * pr.force_active_N[0]), str(status)

    def trial(self, posture: str, helmet: str = "none", repetition: int = 1, *, hold_s: float = 15.0,
              move_s: float = 2.0, rest_s: float = 1.0) -> SyntheticTrial:
        """One posture trial of §4.2.1: neutral → target → hold → neutral, markers and raw EMG.

        Args:
            posture: a key of :data:`POSTURES`.
            helmet: a key of :data:`HELMETS`.
            repetition: 1, 2, 3, ... (each its own random stream).
            hold_s: duration of the hold at the target (15 s in the thesis; shorter for tests).
            move_s: duration of each minimum-jerk movement; rest_s: neutral before and after.
        """
        if posture not in POSTURES:
            raise InvalidInputError("posture", f"unknown posture {posture!r}; known: {', '.join(POSTURES)}")
        _check_helmet(helmet)
        repetition = _check_repetition(repetition)
        _check_timing(hold_s=hold_s, move_s=move_s, rest_s=rest_s)
        name = f"{self.name}_{posture}_{helmet}_{repetition}"
        rng = _stream(self.seed, "trial", posture, helmet, str(repetition), f"{hold_s:g}/{move_s:g}/{rest_s:g}")
        n = int(round((2 * rest_s + 2 * move_s + hold_s) * RATE_HZ))
        t = np.arange(n) / RATE_HZ
        p, dp, ddp = plateau_profile(t, rest_s, move_s, hold_s)
        target = np.array(POSTURES[posture])
        angles = p[:, None] * target
        model = self.model(helmet)
        q = posture_from_angles(model, angles)
        v = partition(model, np.radians(dp[:, None] * target))    # the partition is linear in the angles
        a = partition(model, np.radians(ddp[:, None] * target))
        thorax = np.repeat(rot_z(np.array([self.heading_rad])), n, axis=0)
        markers = self._noisy_markers(rng, thorax @ rotation_from_angles(np.radians(angles)), thorax)
        act, status = self.muscle_solution(helmet, q, v, a, thorax_rotation=thorax)
        return self._assemble("posture", name, posture, helmet, repetition, rng, t, angles, markers, act, status,
                              (rest_s + move_s, rest_s + move_s + hold_s))

    def protocol(self, postures: Iterable[str] = tuple(POSTURES), helmets: Iterable[str] = HELMETS,
                 repetitions: int = 3, **timing: float) -> Iterator[SyntheticTrial]:
        """The §4.2.1 protocol, trial by trial (84 with the defaults): helmets × postures × repetitions.

        ``timing`` (hold_s, move_s, rest_s) goes to :meth:`trial`.  A generator: feed it to
        :func:`write` to keep one trial in memory at a time.
        """
        postures, helmets = list(postures), list(helmets)
        for posture in postures:
            if posture not in POSTURES:
                raise InvalidInputError("postures", f"unknown posture {posture!r}; known: {', '.join(POSTURES)}")
        for helmet in helmets:
            _check_helmet(helmet)
        n = _check_repetition(repetitions)
        _check_timing(**timing)
        return (self.trial(posture, helmet, repetition, **timing)
                for helmet in helmets for posture in postures for repetition in range(1, n + 1))

    def mvc_peak_force_N(self, exertion: str, helmet: str = "none") -> float:
        """The peak force of an MVC trial: ``mvc_fraction`` × the largest load-cell force in the
        exertion's direction that the model's muscles balance with the co-contraction floors
        (bisection to 0.5 N; the balanced forces form an interval, the set being convex)."""
        _check_exertion(exertion)
        _check_helmet(helmet)
        key = (exertion, helmet)
        if key not in self._mvc_force:
            direction, point = self._mvc_geometry(exertion, helmet)
            zero = np.zeros((2, 48))
            thorax = np.repeat(rot_z(np.array([self.heading_rad])), 2, axis=0)
            # The posture is fixed, so the problem is one and b is affine in the force: b(F) = b₀ + F (b₁ − b₀).
            pr = self._problems(helmet, zero, zero, zero, thorax, np.stack([0.0 * direction, direction]), point)
            workspace = Workspace()

            def balanced(force: float) -> bool:
                b = pr.b_Nm[0] + force * (pr.b_Nm[1] - pr.b_Nm[0])
                status = self._truth(pr.A_m[0], b, pr.force_passive_N[0], pr.force_active_N[0], pr.f_max_N,
                                     workspace, soft=False)[1]
                return status == "solved"

            if not balanced(0.0):
                raise InvalidInputError("exertion", f"the model cannot balance the still neutral posture with "
                                                    f"helmet {helmet!r}: no MVC force")
            lo, hi = 0.0, 50.0
            while balanced(hi):
                lo, hi = hi, 2.0 * hi
                if hi > 5000.0:
                    raise ConvergenceError(f"MVC {exertion}: the model balances more than 5 kN")
            while hi - lo > 0.5:
                mid = 0.5 * (lo + hi)
                lo, hi = (mid, hi) if balanced(mid) else (lo, mid)
            self._mvc_force[key] = self.mvc_fraction * lo
        return self._mvc_force[key]

    def _mvc_geometry(self, exertion: str, helmet: str) -> tuple[np.ndarray, np.ndarray]:
        direction, point = MVC_EXERTIONS[exertion]
        scale = np.asarray(self.model(helmet).scale_factors["skull"], dtype=float)
        return np.array(direction, dtype=float), np.array(point) * scale

    def mvc(self, exertion: str, helmet: str = "none", repetition: int = 1, *, hold_s: float = 3.0,
            ramp_s: float = 1.0, rest_s: float = 1.0) -> SyntheticTrial:
        """One MVC trial (§4.2.1, §4.2.4): an isometric exertion in the neutral posture against the load cell.

        The force the load cell exerts on the head (skull frame, :data:`MVC_EXERTIONS`) rises by
        a minimum-jerk ramp to :meth:`mvc_peak_force_N`, holds for ``hold_s`` and falls; the EMG
        is that of the known muscle solution of the load.  The load cell is sampled at 1,500 Hz
        (with noise); the trial carries its value at the frames.
        """
        _check_exertion(exertion)
        _check_helmet(helmet)
        repetition = _check_repetition(repetition)
        _check_timing(hold_s=hold_s, ramp_s=ramp_s, rest_s=rest_s)
        name = f"{self.name}_mvc_{exertion}_{helmet}_{repetition}"
        rng = _stream(self.seed, "mvc", exertion, helmet, str(repetition), f"{hold_s:g}/{ramp_s:g}/{rest_s:g}")
        peak = self.mvc_peak_force_N(exertion, helmet)
        direction, point = self._mvc_geometry(exertion, helmet)
        n = int(round((2 * rest_s + 2 * ramp_s + hold_s) * RATE_HZ))
        t = np.arange(n) / RATE_HZ
        force = peak * plateau_profile(t, rest_s, ramp_s, hold_s)[0][:, None] * direction
        markers, thorax = self._still_markers(rng, n)
        zero = np.zeros((n, 48))
        act, status = self.muscle_solution(helmet, zero, zero, zero, thorax_rotation=thorax, force_N=force,
                                           point_in_skull_m=point)
        ratio = int(round(EMG_RATE_HZ / RATE_HZ))
        t_lc = np.arange(ratio * n) / EMG_RATE_HZ
        fine = peak * plateau_profile(t_lc, rest_s, ramp_s, hold_s)[0][:, None] * direction
        load_cell = _as_float32(fine + self.load_cell_noise_N * rng.standard_normal(fine.shape))
        return self._assemble("mvc", name, "neutral", helmet, repetition, rng, t, np.zeros((n, 3)), markers,
                              act, status, (rest_s + ramp_s, rest_s + ramp_s + hold_s), exertion=exertion,
                              load_point_in_skull_m=point, true_force_N=force, load_cell_N=load_cell)

    def mvc_trials(self, exertions: Iterable[str] = tuple(MVC_EXERTIONS), helmet: str = "none",
                   repetitions: int = 1, **timing: float) -> Iterator[SyntheticTrial]:
        """The MVC trials, exertion by exertion and repetition; ``timing`` goes to :meth:`mvc`."""
        exertions = list(exertions)
        for exertion in exertions:
            _check_exertion(exertion)
        _check_helmet(helmet)
        n = _check_repetition(repetitions)
        _check_timing(**timing)
        return (self.mvc(exertion, helmet, repetition, **timing) for exertion in exertions
                for repetition in range(1, n + 1))

    def __repr__(self) -> str:
        return (f"SyntheticSubject({self.name!r}: {self.subject.percentile:g}th-percentile {self.subject.sex}, "
                f"seed {self.seed}, marker noise {1000 * self.marker_noise_m:g} mm, cross-talk {self.crosstalk:g}, "
                f"{self.co_contraction})")


def _check_helmet(helmet: str) -> None:
    if helmet not in HELMETS:
        raise InvalidInputError("helmet", f"unknown helmet {helmet!r}; known: {', '.join(HELMETS)}")


def _check_exertion(exertion: str) -> None:
    if exertion not in MVC_EXERTIONS:
        raise InvalidInputError("exertion", f"unknown exertion {exertion!r}; known: {', '.join(MVC_EXERTIONS)}")


def _check_repetition(repetition: int) -> int:
    if int(repetition) != repetition or repetition < 1:
        raise InvalidInputError("repetition", f"must be a whole number >= 1, got {repetition!r}")
    return int(repetition)


def _check_timing(**durations_s: float) -> None:
    for field, value in durations_s.items():
        if not (np.isfinite(value) and value > 0):
            raise InvalidInputError(field, f"must be a positive duration in s, got {value!r}")
        if abs(value * RATE_HZ - round(value * RATE_HZ)) > 1e-9:
            raise InvalidInputError(field, f"must be a whole number of {1 / RATE_HZ:g}-s frames, got {value!r}")


# --- files -----------------------------------------------------------------------------------------
@dataclasses.dataclass(frozen=True)
class ManifestRecord:
    """One written trial: the row of ``manifest.csv`` (or ``mvc_manifest.csv``) that names its files.

    Paths are absolute here; the manifest files hold them relative to their own directory.
    ``c3d`` is set for the C3D format, ``angles`` and ``emg`` for CSV; ``mve`` lists the MVE files.
    MVC trials add the exertion, the load-cell file ``force`` (the C3D itself, or a CSV), its frame
    and the application point in the skull frame.
    """

    trial: str
    subject: str
    posture: str
    helmet: str
    repetition: int
    c3d: Path | None
    angles: Path | None
    emg: Path | None
    mve: tuple[Path, ...]
    percentile: float
    sex: str
    rate_hz: float
    emg_rate_hz: float
    hold_start_s: float
    hold_end_s: float
    exertion: str | None = None
    force: Path | None = None
    force_frame: str | None = None
    load_point_in_skull_m: tuple[float, float, float] | None = None

    @property
    def kind(self) -> str:
        return "posture" if self.exertion is None else "mvc"

    def row(self, base_dir: Path) -> dict[str, str]:
        """The record as manifest strings, paths relative to ``base_dir``."""
        def rel(p: Path | None) -> str:
            return "" if p is None else Path(os.path.relpath(p, base_dir)).as_posix()

        row = {"trial": self.trial, "subject": self.subject, "posture": self.posture, "helmet": self.helmet,
               "repetition": str(self.repetition), "c3d": rel(self.c3d), "angles": rel(self.angles),
               "emg": rel(self.emg), "mve": ";".join(rel(p) for p in self.mve), "percentile": f"{self.percentile:g}",
               "sex": self.sex,
               # a C3D file carries its own rates (and cspine batch refuses rates beside one)
               "angles_rate": "" if self.c3d else f"{self.rate_hz:g}",
               "emg_rate": "" if self.c3d else f"{self.emg_rate_hz:g}",
               "hold_start_s": f"{self.hold_start_s:g}", "hold_end_s": f"{self.hold_end_s:g}"}
        if self.kind == "mvc":
            x, y, z = self.load_point_in_skull_m
            row.update({"exertion": self.exertion, "force": rel(self.force), "force_frame": self.force_frame,
                        "load_point_x_m": repr(float(x)), "load_point_y_m": repr(float(y)),
                        "load_point_z_m": repr(float(z))})
        return row


def _write_csv_table(path: Path, columns: Sequence[str], data: np.ndarray, fmt: str | Sequence[str]) -> None:
    def write(tmp: str) -> None:
        np.savetxt(tmp, data, delimiter=",", header=",".join(columns), comments="", fmt=fmt)
    write_atomically(path, write)


def write_angles_csv(path: str | Path, trial: Trial) -> None:
    """The trial's head-thorax angles as CSV: ``time_s`` and ``<angle>_deg`` columns (read_angles_csv's header)."""
    data = np.column_stack([trial.time_s, trial.angles_deg])
    _write_csv_table(Path(path), ("time_s",) + tuple(f"{a}_deg" for a in ROTATIONS), data, ("%.7f",) + ("%.9f",) * 3)


def write_emg_csv(path: str | Path, recording: EmgRecording) -> None:
    """Raw EMG as CSV: ``time_s`` and one column per channel (read_emg_csv's header), 9 significant digits."""
    data = np.column_stack([recording.time_s, recording.samples])
    fmt = ("%.7f",) + ("%.9g",) * len(recording.channels)
    _write_csv_table(Path(path), ("time_s",) + recording.channels, data, fmt)


def write_load_cell_csv(path: str | Path, load_cell_N: np.ndarray, rate_hz: float = EMG_RATE_HZ) -> None:
    """Load-cell force (M, 3) in N as CSV: columns :data:`LOAD_CELL_COLUMNS`."""
    f = np.asarray(load_cell_N, dtype=float)
    data = np.column_stack([np.arange(len(f)) / rate_hz, f])
    _write_csv_table(Path(path), LOAD_CELL_COLUMNS, data, ("%.7f",) + ("%.9g",) * 3)


def read_load_cell(path: str | Path, frame_time_s: np.ndarray) -> np.ndarray:
    """(N, 3) load-cell force (N) at the frames, from a C3D (analog :data:`LOAD_CELL_LABELS`) or a CSV
    (:data:`LOAD_CELL_COLUMNS`), linearly interpolated.  (io.py has no load-cell reader yet.)"""
    path = Path(path)
    if path.suffix.lower() == ".c3d":
        data = read_c3d(path)
        missing = [lab for lab in LOAD_CELL_LABELS if lab not in data.analog_labels]
        if missing:
            raise InvalidInputError(str(path), f"no load-cell channel {', '.join(missing)}")
        cols = [data.analog_labels.index(lab) for lab in LOAD_CELL_LABELS]
        return resample_to_frames(data.analogs[:, cols], data.start_s, data.analog_rate_hz, frame_time_s, str(path))
    try:
        with path.open() as fh:
            header = [h.strip() for h in fh.readline().split(",")]
        table = np.loadtxt(path, delimiter=",", skiprows=1, ndmin=2)
    except (OSError, ValueError) as exc:
        raise InvalidInputError(str(path), f"cannot read the load-cell file: {exc}") from exc
    if header != list(LOAD_CELL_COLUMNS):
        raise InvalidInputError(str(path), f"columns must be {', '.join(LOAD_CELL_COLUMNS)}, got {', '.join(header)}")
    t, t_frames = table[:, 0], np.asarray(frame_time_s, dtype=float)
    if len(t) < 2 or np.any(np.diff(t) <= 0) or t_frames[0] < t[0] - 1e-9 or t_frames[-1] > t[-1] + 1e-9:
        raise InvalidInputError(str(path), f"the load cell's times must increase and cover the frames "
                                           f"{t_frames[0]:g}-{t_frames[-1]:g} s")
    return np.column_stack([np.interp(t_frames, t, table[:, k]) for k in (1, 2, 3)])


def _write_mve(directory: Path, mve: SyntheticMve, fmt: str, subject: Subject) -> Path:
    if fmt == "csv":
        path = directory / f"{mve.exertion}_emg.csv"
        write_emg_csv(path, mve.recording)
        return path
    path = directory / f"{mve.exertion}.c3d"
    still = Trial.from_markers(mve.markers_m, RATE_HZ, emg=mve.recording, subject=subject, name=mve.name)
    write_c3d(path, trial_to_c3d(still))
    return path


def _write_trial(directory: Path, st: SyntheticTrial, fmt: str) -> dict[str, Path | None]:
    stem = st.name[len(st.subject_id) + 1:] if st.name.startswith(st.subject_id + "_") else st.name
    if fmt == "csv":
        out = {"angles": directory / f"{stem}_angles.csv", "emg": directory / f"{stem}_emg.csv", "c3d": None,
               "force": None}
        write_angles_csv(out["angles"], st.trial)
        write_emg_csv(out["emg"], st.trial.emg)
        if st.load_cell_N is not None:
            out["force"] = directory / f"{stem}_force.csv"
            write_load_cell_csv(out["force"], st.load_cell_N)
        return out
    data = trial_to_c3d(st.trial)
    out = {"c3d": directory / f"{stem}.c3d", "angles": None, "emg": None, "force": None}
    if st.load_cell_N is not None:
        data = dataclasses.replace(data, analogs=np.hstack([data.analogs, st.load_cell_N]),
                                   analog_labels=data.analog_labels + LOAD_CELL_LABELS,
                                   analog_units=data.analog_units + ("N",) * len(LOAD_CELL_LABELS))
        out["force"] = out["c3d"]
    write_c3d(out["c3d"], data)
    return out


def write(out_dir: str | Path, trials: Iterable[SyntheticTrial], *, format: str = "c3d", manifests: bool = True,
          written: dict[tuple[str, str], Path] | None = None) -> list[ManifestRecord]:
    """Write trials (and, once per subject, their MVE trials) and the manifests; return the records.

    Layout: ``<out_dir>/<subject>/<posture>_<helmet>_<rep>.c3d`` (CSV: ``..._angles.csv`` and
    ``..._emg.csv``), MVE trials in ``<out_dir>/<subject>/mve/``, MVC trials as
    ``mvc_<exertion>_<helmet>_<rep>`` with the load cell in the C3D (analog :data:`LOAD_CELL_LABELS`,
    N) or in ``..._force.csv``.  ``manifest.csv`` lists the posture trials, ``mvc_manifest.csv``
    the MVC trials (each written only when there are such trials; a second call into the same
    directory replaces them).  Every file is written atomically.

    Args:
        out_dir: the output directory (created).
        trials: synthetic trials, e.g. ``subject.protocol(...)`` (consumed one at a time).
        format: ``"c3d"`` or ``"csv"``.
        manifests: write manifest.csv / mvc_manifest.csv (False: a caller writing trials in
            parallel writes one manifest of all the records itself, :func:`write_manifest`).
        written: MVE files already written, by (subject, MVE name): shared across calls so that
            a process writing one trial at a time writes each MVE trial once.
    """
    if format not in FORMATS:
        raise InvalidInputError("format", f"must be one of {', '.join(FORMATS)}, got {format!r}")
    out = Path(out_dir).resolve()
    records: list[ManifestRecord] = []
    written = {} if written is None else written
    for st in trials:
        directory = out / st.subject_id
        mve_paths = []
        for m in st.mve:
            key = (st.subject_id, m.name)
            if key not in written:
                written[key] = _write_mve(directory / "mve", m, format, st.trial.subject)
            mve_paths.append(written[key])
        paths = _write_trial(directory, st, format)
        extra: dict[str, Any] = {}
        if st.kind == "mvc":
            extra = dict(exertion=st.exertion, force=paths["force"], force_frame="skull",
                         load_point_in_skull_m=tuple(float(x) for x in st.load_point_in_skull_m))
        records.append(ManifestRecord(st.name, st.subject_id, st.posture, st.helmet, st.repetition, paths["c3d"],
                                      paths["angles"], paths["emg"], tuple(mve_paths), st.trial.subject.percentile,
                                      st.trial.subject.sex, st.trial.rate_hz, st.trial.emg.rate_hz, st.hold_window_s[0],
                                      st.hold_window_s[1], **extra))
    postures = [r for r in records if r.kind == "posture"]
    mvcs = [r for r in records if r.kind == "mvc"]
    if not manifests:
        return records
    if postures:
        write_manifest(out / "manifest.csv", postures)
    if mvcs:
        write_manifest(out / "mvc_manifest.csv", mvcs)
    return records


def write_manifest(path: str | Path, records: Sequence[ManifestRecord]) -> None:
    """Write records as a manifest CSV (:data:`MANIFEST_COLUMNS`, or :data:`MVC_MANIFEST_COLUMNS` for
    MVC records), paths relative to the manifest's directory, atomically."""
    path = Path(path)
    kinds = {r.kind for r in records}
    if len(kinds) > 1:
        raise InvalidInputError("records", "posture and MVC trials go to separate manifests")
    columns = MVC_MANIFEST_COLUMNS if kinds == {"mvc"} else MANIFEST_COLUMNS
    buffer = _stringio.StringIO()
    writer = csv.DictWriter(buffer, fieldnames=columns, lineterminator="\n")
    writer.writeheader()
    for r in records:
        writer.writerow(r.row(path.parent.resolve()))

    def write_text(tmp: str) -> None:
        Path(tmp).write_text(buffer.getvalue())
    write_atomically(path, write_text)


def read_manifest(path: str | Path) -> list[ManifestRecord]:
    """The records of a manifest written by :func:`write_manifest`, paths made absolute."""
    path = Path(path)
    base = path.parent.resolve()
    try:
        rows = list(csv.DictReader(path.read_text().splitlines()))
    except OSError as exc:
        raise InvalidInputError(str(path), f"cannot read the manifest: {exc.strerror or exc}") from exc

    def p(value: str) -> Path | None:
        return (base / value).resolve() if value else None

    records = []
    for i, row in enumerate(rows):
        missing = [c for c in MANIFEST_COLUMNS if c not in row]
        if missing:
            raise InvalidInputError(f"{path}[row {i + 1}]", f"missing columns {', '.join(missing)}")
        extra: dict[str, Any] = {}
        if row.get("exertion"):
            extra = dict(exertion=row["exertion"], force=p(row["force"]), force_frame=row["force_frame"],
                         load_point_in_skull_m=tuple(float(row[f"load_point_{k}_m"]) for k in "xyz"))
        records.append(ManifestRecord(row["trial"], row["subject"], row["posture"], row["helmet"],
                                      int(row["repetition"]), p(row["c3d"]), p(row["angles"]), p(row["emg"]),
                                      tuple(p(m) for m in row["mve"].split(";") if m), float(row["percentile"]),
                                      row["sex"], float(row["angles_rate"] or RATE_HZ), float(row["emg_rate"] or EMG_RATE_HZ),
                                      float(row["hold_start_s"]), float(row["hold_end_s"]), **extra))
    return records


def load_trial(record: ManifestRecord) -> Trial:
    """Read a written trial back through the readers a user's files go through.

    C3D: :func:`cspine_pin.io.readers.trial_from_c3d` with the MVE files by
    :func:`cspine_pin.io.readers.emg_from_c3d`; CSV: :func:`cspine_pin.io.readers.read_trial_csv`.  An MVC trial
    also gets its load-cell force (:func:`read_load_cell`) at the frames.
    """
    subject = Subject(record.percentile, record.sex)
    if record.c3d is not None:
        mve = [emg_from_c3d(p) for p in record.mve]
        trial = trial_from_c3d(record.c3d, mve=mve, name=record.trial, helmet=record.helmet, subject=subject)
    else:
        trial = read_trial_csv(record.angles, record.emg, record.mve, helmet=record.helmet, subject=subject,
                               name=record.trial)
    if record.kind == "mvc":
        trial = trial.replace(external_force_N=read_load_cell(record.force, trial.time_s),
                              external_point_in_skull_m=np.array(record.load_point_in_skull_m),
                              external_frame=record.force_frame or "skull")
    return trial


__all__ = ["CROSSTALK_NEIGHBOURS", "CoContraction", "EMG_BAND_HZ", "HELMETS", "LOAD_CELL_LABELS", "MANIFEST_COLUMNS",
           "MVC_EXERTIONS", "MVC_MANIFEST_COLUMNS", "MVE_EXERTIONS", "ManifestRecord", "POSTURES", "SyntheticMve",
           "SyntheticSubject", "SyntheticTrial", "band_limited_noise", "load_trial", "minimum_jerk",
           "plateau_profile", "read_load_cell", "read_manifest", "write", "write_angles_csv", "write_emg_csv",
           "write_load_cell_csv", "write_manifest"]
