"""Raw surface EMG of a synthetic subject, from its channels' true activations.

Band-limited Gaussian noise (20-450 Hz Butterworth) at 1,500 Hz whose amplitude follows each
channel's activation, leading it by the electrode's electromechanical delay (Table 3.5), with a
per-channel gain, a small electrode offset, baseline noise and optional cross-talk from adjacent
sites on the same side (:data:`CROSSTALK_NEIGHBOURS`).  Values are rounded to float32, what a C3D
file holds.
"""

from __future__ import annotations

import functools
import math

import numpy as np
from scipy.signal import butter, sosfilt

from ...emg import EmgMap, EmgRecording
from ...exceptions import InvalidInputError
from .protocol import EMG_PER_FRAME, EMG_RATE_HZ, as_float32

#: Pass band of the synthetic surface EMG (Hz) and the order of its Butterworth filter.
EMG_BAND_HZ: tuple[float, float] = (20.0, 450.0)
EMG_FILTER_ORDER = 4
#: Range of the per-channel EMG amplitude (RMS, mV) at an MVE plateau, drawn per subject.
MVE_AMPLITUDE_MV: tuple[float, float] = (0.2, 1.0)
#: Half-range of the per-channel electrode offset (mV), removed by the detrend of §3.2.3.
ELECTRODE_OFFSET_MV = 0.01
#: Adjacent electrode sites on the same side of the neck, the sources of cross-talk (an assumption
#: of this generator; the thesis suspects cross-talk from the scalenes on the LS site, §4.2.2).
CROSSTALK_NEIGHBOURS: dict[str, tuple[str, ...]] = {
    "LS": ("UT", "SCM"), "CES": ("SPL", "UT"), "SPL": ("CES", "UT", "LS"), "SCM": ("LS",), "UT": ("LS", "SPL", "CES"),
}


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


class EmgSynthesis:
    """The raw EMG of the channels of ``emg_map`` (module docstring).

    Args:
        emg_map: the channels, their electrodes and sides.
        crosstalk: fraction of each adjacent site's signal mixed into a channel (0: none).
        baseline_noise_mV: RMS of the band-limited baseline noise of every channel.
    """

    def __init__(self, emg_map: EmgMap, crosstalk: float, baseline_noise_mV: float) -> None:
        self.emg_map, self.crosstalk, self.baseline_noise_mV = emg_map, crosstalk, baseline_noise_mV
        self.channels: tuple[str, ...] = tuple(emg_map.channels)
        electrodes = [emg_map.electrode_of(ch) for ch in self.channels]
        self._delay_s = np.array([e.electromechanical_delay_s for e, _ in electrodes])
        self._neighbours = np.zeros((len(self.channels), len(self.channels)))
        for i, (e, side) in enumerate(electrodes):
            for j, (f, side_j) in enumerate(electrodes):
                if side_j == side and f.code in CROSSTALK_NEIGHBOURS.get(e.code, ()):
                    self._neighbours[i, j] = 1.0

    def raw(self, rng: np.random.Generator, activation: np.ndarray, frame_time_s: np.ndarray,
            amplitude_mV: np.ndarray) -> np.ndarray:
        """(30 N, C) raw EMG (mV) from (N, C) channel activations on the frames, ``amplitude_mV`` (C,)
        the RMS amplitude at activation 1."""
        t = np.arange(EMG_PER_FRAME * len(frame_time_s)) / EMG_RATE_HZ + frame_time_s[0]
        # The EMG leads the force by the electromechanical delay (Table 3.5).
        envelope = np.column_stack([np.interp(t + d, frame_time_s, activation[:, c])
                                    for c, d in enumerate(self._delay_s)])
        clean = amplitude_mV * envelope * band_limited_noise(rng, len(t), len(self.channels))
        x = clean + self.crosstalk * clean @ self._neighbours.T
        x += self.baseline_noise_mV * band_limited_noise(rng, len(t), len(self.channels))
        x += rng.uniform(-ELECTRODE_OFFSET_MV, ELECTRODE_OFFSET_MV, len(self.channels))
        return as_float32(x)

    def recording(self, samples: np.ndarray, name: str) -> EmgRecording:
        """The raw EMG ``samples`` (mV) as a recording of the channels."""
        return EmgRecording(samples, self.channels, EMG_RATE_HZ, units="mV", name=name)

    def __repr__(self) -> str:
        return (f"EmgSynthesis({len(self.channels)} channels at {EMG_RATE_HZ:g} Hz, band {EMG_BAND_HZ[0]:g}-"
                f"{EMG_BAND_HZ[1]:g} Hz, cross-talk {self.crosstalk:g}, baseline {self.baseline_noise_mV:g} mV)")


__all__ = ["CROSSTALK_NEIGHBOURS", "EMG_BAND_HZ", "EmgSynthesis", "band_limited_noise"]
