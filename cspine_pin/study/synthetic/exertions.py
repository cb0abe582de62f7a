"""The exertions of a synthetic subject: its MVE trials (§4.2.1) and the load of its MVC trials (§4.2.4).

**MVE trials, and the scale of activation.**  Activation 1 of a channel is the peak of its
envelope over the MVE trials, processed as §3.2.3 processes them
(:func:`cspine_pin.emg.processing.mve_peaks`): the MVE trials are generated first, their envelope
peaks measured, and the posture and MVC trials' EMG amplitude per unit activation set from them.
Normalising a trial by its MVE trials (:func:`cspine_pin.emg.processing.process_emg`) therefore
returns the true activation (to the envelope's noise), and the MVE plateaus themselves sit a
little below 1 (their envelopes' random peaks are 1).

**MVC trials.**  Isometric exertions in the neutral posture against a load cell on the head
(:data:`~.protocol.MVC_EXERTIONS`): the force rises by a minimum-jerk ramp to a fraction of the
largest force the model's muscles balance in that direction, holds and falls.
"""

from __future__ import annotations

import math

import numpy as np

from ...emg import EmgMap, mve_peaks
from ...exceptions import ConvergenceError, InvalidInputError
from ...solve.kernel import Workspace
from .emg import EmgSynthesis
from .markers import MarkerSynthesis
from .models import SubjectModels
from .protocol import (EMG_PER_FRAME, EMG_RATE_HZ, MVC_EXERTIONS, MVE_EXERTIONS, as_float32, frame_times_s,
                       plateau_profile, stream)
from .trials import SyntheticMve
from .truth import KnownSolution

#: Activation of every channel at rest between MVE efforts.
MVE_REST_ACTIVATION = 0.01
#: An MVE trial: 1 s rest, 0.5 s minimum-jerk rise, 3 s plateau, 0.5 s fall, 1 s rest (6 s).
MVE_TIMING_S: dict[str, float] = {"rest_s": 1.0, "move_s": 0.5, "hold_s": 3.0}
#: The MVC bisection: its first bracket (N), its resolution (N) and the force beyond which it stops (N).
MVC_FIRST_BRACKET_N = 50.0
MVC_RESOLUTION_N = 0.5
MVC_LIMIT_N = 5000.0


def mve_levels(emg_map: EmgMap) -> dict[str, np.ndarray]:
    """The plateau activation of every channel of ``emg_map`` in each MVE exertion (:data:`MVE_EXERTIONS`)."""
    electrodes = [emg_map.electrode_of(ch) for ch in emg_map.channels]
    unknown = sorted({e.code for e, _ in electrodes} - set(MVE_EXERTIONS["flexion"][0]))
    if unknown:
        raise InvalidInputError("emg_map", f"electrodes {', '.join(unknown)} have no MVE exertion "
                                           f"(MVE_EXERTIONS knows {', '.join(MVE_EXERTIONS['flexion'][0])})")
    return {exertion: np.array([(right if side == "right" else left)[e.code] for e, side in electrodes])
            for exertion, (right, left) in MVE_EXERTIONS.items()}


def mve_trials(seed: int, subject_name: str, emg: EmgSynthesis, markers: MarkerSynthesis,
               amplitude_mV: np.ndarray) -> tuple[tuple[SyntheticMve, ...], np.ndarray]:
    """(the MVE trials, one per :data:`MVE_EXERTIONS` entry; the trials' EMG gain (C,) mV per unit activation).

    ``amplitude_mV``: each channel's RMS EMG amplitude at an MVE plateau.  Each trial is
    :data:`MVE_TIMING_S` with the still subject's markers at 50 Hz.
    """
    timing = MVE_TIMING_S
    t = frame_times_s(**timing)
    p = plateau_profile(t, **timing)[0]
    made = []
    for exertion, levels in mve_levels(emg.emg_map).items():
        rng = stream(seed, "mve", exertion)
        activation = MVE_REST_ACTIVATION + (levels - MVE_REST_ACTIVATION) * p[:, None]
        still, _ = markers.still(rng, len(t))
        name = f"{subject_name}_mve_{exertion}"
        made.append((name, exertion, emg.recording(emg.raw(rng, activation, t, amplitude_mV), name), still, levels))
    peak = mve_peaks([m[2] for m in made], emg.channels, emg_map=emg.emg_map)
    # E|x| = σ √(2/π) for Gaussian x: the amplitude whose envelope is the MVE peak.
    gain_mV = peak * math.sqrt(math.pi / 2.0)
    unit = amplitude_mV / gain_mV
    plateau_s = (timing["rest_s"] + timing["move_s"], timing["rest_s"] + timing["move_s"] + timing["hold_s"])
    trials = tuple(SyntheticMve(name, exertion, rec, still,
                                {ch: float(lv * u) for ch, lv, u in zip(emg.channels, levels, unit)}, plateau_s)
                   for name, exertion, rec, still, levels in made)
    return trials, gain_mV


class MvcLoads:
    """The load-cell force of MVC trials: its direction, point and peak for each exertion and helmet.

    Args:
        models, truth: the subject's models and known solution.
        thorax: (2, 3, 3) the still subject's thorax in the lab.
        fraction: the peak force as a fraction of the largest the model's muscles balance.
        noise_N: SD of the white noise on each load-cell component.
    """

    def __init__(self, models: SubjectModels, truth: KnownSolution, thorax: np.ndarray, fraction: float,
                 noise_N: float) -> None:
        self.models, self.truth, self.thorax = models, truth, thorax
        self.fraction, self.noise_N = fraction, noise_N
        self._peak_N: dict[tuple[str, str], float] = {}

    def geometry(self, exertion: str, helmet: str) -> tuple[np.ndarray, np.ndarray]:
        """(unit direction of the force ON the head, its point (m)), skull frame, scaled to the subject."""
        direction, point = MVC_EXERTIONS[exertion]
        scale = np.asarray(self.models.model(helmet).scale_factors["skull"], dtype=float)
        return np.array(direction, dtype=float), np.array(point) * scale

    def peak_force_N(self, exertion: str, helmet: str) -> float:
        """``fraction`` × the largest force in the exertion's direction that the model's muscles
        balance with the co-contraction floors (bisection to :data:`MVC_RESOLUTION_N`; the balanced
        forces form an interval, the set being convex).  Computed once per exertion and helmet."""
        key = (exertion, helmet)
        if key in self._peak_N:
            return self._peak_N[key]
        direction, point = self.geometry(exertion, helmet)
        zero = np.zeros((2, 48))
        # The posture is fixed, so the problem is one and b is affine in the force: b(F) = b₀ + F (b₁ − b₀).
        pr = self.models.problems(helmet, zero, zero, zero, self.thorax, np.stack([0.0 * direction, direction]), point)
        workspace = Workspace()

        def balanced(force: float) -> bool:
            b = pr.b_Nm[0] + force * (pr.b_Nm[1] - pr.b_Nm[0])
            return self.truth.frame(pr, 0, b, workspace, soft=False)[1] == "solved"

        if not balanced(0.0):
            raise InvalidInputError("exertion", f"the model cannot balance the still neutral posture with "
                                                f"helmet {helmet!r}: no MVC force")
        lo, hi = 0.0, MVC_FIRST_BRACKET_N
        while balanced(hi):
            lo, hi = hi, 2.0 * hi
            if hi > MVC_LIMIT_N:
                raise ConvergenceError(f"MVC {exertion}: the model balances more than {MVC_LIMIT_N / 1000:g} kN")
        while hi - lo > MVC_RESOLUTION_N:
            mid = 0.5 * (lo + hi)
            lo, hi = (mid, hi) if balanced(mid) else (lo, mid)
        self._peak_N[key] = self.fraction * lo
        return self._peak_N[key]

    def load(self, rng: np.random.Generator, exertion: str, helmet: str, rest_s: float, ramp_s: float,
             hold_s: float) -> tuple[np.ndarray, np.ndarray]:
        """(noise-free force (N, 3) on the frames, load-cell samples (30 N, 3) with noise at the EMG
        rate, float32), N, skull frame: rest, ramp up to the peak, hold, ramp down, rest."""
        peak = self.peak_force_N(exertion, helmet)
        direction, _ = self.geometry(exertion, helmet)
        t = frame_times_s(rest_s, ramp_s, hold_s)
        force = peak * plateau_profile(t, rest_s, ramp_s, hold_s)[0][:, None] * direction
        t_lc = np.arange(EMG_PER_FRAME * len(t)) / EMG_RATE_HZ
        fine = peak * plateau_profile(t_lc, rest_s, ramp_s, hold_s)[0][:, None] * direction
        return force, as_float32(fine + self.noise_N * rng.standard_normal(fine.shape))

    def __repr__(self) -> str:
        return (f"MvcLoads({100 * self.fraction:g} % of the balanced maximum, noise {self.noise_N:g} N; "
                f"{len(self._peak_N)} peaks found)")


__all__ = ["MVE_REST_ACTIVATION", "MvcLoads", "mve_levels", "mve_trials"]
