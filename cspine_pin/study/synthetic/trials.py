"""What a synthetic subject produces: its MVE trials and its posture and MVC trials, each with the truth
it was made from."""

from __future__ import annotations

import dataclasses
from typing import Mapping

import numpy as np

from ...emg import ChannelActivation, EmgRecording
from ...io.trial import Trial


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


__all__ = ["SyntheticMve", "SyntheticTrial"]
