"""From surface EMG to the activation of every muscle on the kinematic frames (§3.2.3, §4.2.2).

The pipeline of §3.2.3, per channel and vectorised over channels and samples:

1. detrend (least-squares line) and full-wave rectify: r = |x − (c₀ + c₁ t)|;
2. smooth: Winter's single-pass critically damped low-pass with the channel's own cut-off
   f_c = 1/(2π EMD) (eq 2.8, Table 3.5; 40 ms → 4.0 Hz where no delay was measured), or the
   smoothing of another activation model of §2.3.1 (:mod:`cspine_pin.emg.activation`);
3. normalise by the channel's peak over all the MVE trials, processed the same way (§4.2.1);
4. the model's activation dynamics, if it has any (Winter's has none: the envelope is A);
5. resample onto the kinematic frames (linear interpolation: the envelope is band-limited to a
   few hertz, far below the 25 Hz Nyquist rate of 50 Hz motion capture).

EMG that is already normalised (``units="fraction_mve"`` or ``"percent_mve"``) is taken as the
envelope and goes straight to steps 4-5.  The channel-to-muscle map (:class:`EmgMap`, data in
``models/anatomy/emg_map.yaml``) then turns channel activations into one activation time series
per (muscle, side), with an explicit rule for the muscles that no channel drives.  Two standard
co-contraction indices complete the module (the thesis's PyBiomech offered such metrics, §3.5.1).
"""

from __future__ import annotations

import dataclasses
from pathlib import Path
from typing import Any, Iterable, Mapping, Sequence

import numpy as np
import yaml

from .activation import ActivationModel, activation_model, cutoff_from_delay_hz
from ..exceptions import InvalidInputError
from ..names import SIDES
from ..model.kinematics import validate_rate
from ..resources import anatomy

RAW_UNITS: tuple[str, ...] = ("V", "mV", "uV", "counts")
NORMALISED_UNITS: tuple[str, ...] = ("fraction_mve", "percent_mve")
EMG_UNITS: tuple[str, ...] = RAW_UNITS + NORMALISED_UNITS
UNDRIVEN_RULES: tuple[str, ...] = ("passive", "constant", "group_mean")


# --- recordings ---------------------------------------------------------------------------------
def _channel_field(recording_name: str, channel: str) -> str:
    return f"{recording_name}[{channel}]" if recording_name else channel


def validate_emg_samples(samples: np.ndarray, channels: Sequence[str], rate_hz: float, name: str = "") -> np.ndarray:
    """(M, C) float samples, one named channel per column, or InvalidInputError naming the channel.

    A channel with a NaN or Inf sample, an all-NaN channel or a flat one (every sample equal: a
    disconnected electrode) is an error; an unusable channel can be dropped explicitly with
    ``exclude_channels``.
    """
    x = np.asarray(samples, dtype=float)
    where = f" in {name}" if name else ""
    if x.ndim != 2:
        raise InvalidInputError(name or "emg", f"samples must have shape (samples, channels), got {x.shape}")
    if x.shape[1] != len(channels):
        raise InvalidInputError(name or "emg_channels", f"{x.shape[1]} columns of samples but {len(channels)} "
                                                        f"channel names ({', '.join(channels)})")
    if len(x) < 2:
        raise InvalidInputError(name or "emg", f"needs at least 2 samples, got {len(x)}")
    for ch in channels:
        if not isinstance(ch, str) or not ch:
            raise InvalidInputError(name or "emg_channels", f"channel names must be non-empty strings, got {ch!r}")
    dup = sorted({c for c in channels if list(channels).count(c) > 1})
    if dup:
        raise InvalidInputError(name or "emg_channels", f"duplicate channel names {', '.join(dup)}")
    finite = np.isfinite(x)
    if not finite.all():
        col = int(np.flatnonzero(~finite.all(axis=0))[0])
        ch = channels[col]
        if np.isnan(x[:, col]).all():
            raise InvalidInputError(_channel_field(name, ch), f"channel {ch}{where} is unusable: every sample is NaN; "
                                                              f"drop it explicitly with exclude_channels=[{ch!r}]")
        k = int(np.flatnonzero(~finite[:, col])[0])
        raise InvalidInputError(_channel_field(name, ch), f"channel {ch}{where}: non-finite sample {x[k, col]} at "
                                                          f"sample {k} (t = {k / rate_hz:.4f} s)")
    flat = np.ptp(x, axis=0) == 0
    if flat.any():
        ch = channels[int(np.argmax(flat))]
        raise InvalidInputError(_channel_field(name, ch), f"channel {ch}{where} is unusable: flat at "
                                                          f"{x[0, int(np.argmax(flat))]:g} (a disconnected electrode?); "
                                                          f"drop it explicitly with exclude_channels=[{ch!r}]")
    return x


@dataclasses.dataclass(frozen=True, repr=False)
class EmgRecording:
    """EMG channels sampled at their own rate.

    Attributes:
        samples: (M, C) samples, one column per channel, in ``units``.
        channels: channel names, e.g. ``("R_LS", "L_LS", ...)``.
        rate_hz: sampling rate (1500 Hz in §4.2.1).
        start_s: time of the first sample on the trial's clock.
        units: raw (``"V"``, ``"mV"``, ``"uV"``, ``"counts"``) or already normalised to the MVE
            (``"fraction_mve"``, ``"percent_mve"``).
        excluded: channels dropped on purpose (``exclude_channels``); the map treats their muscles
            as undriven.
        name: where it came from (a file), for messages.
    """

    samples: np.ndarray
    channels: tuple[str, ...]
    rate_hz: float
    start_s: float = 0.0
    units: str = "mV"
    excluded: tuple[str, ...] = ()
    name: str = ""

    def __post_init__(self) -> None:
        rate = validate_rate(self.rate_hz, "emg_rate")
        channels = tuple(self.channels)
        if self.units not in EMG_UNITS:
            raise InvalidInputError("emg_units", f"unknown EMG units {self.units!r}; known: {', '.join(EMG_UNITS)}")
        if not np.isfinite(self.start_s):
            raise InvalidInputError("start_s", f"must be finite, got {self.start_s!r}")
        x = validate_emg_samples(self.samples, channels, rate, self.name)
        overlap = set(channels) & set(self.excluded)
        if overlap:
            raise InvalidInputError("exclude_channels", f"{', '.join(sorted(overlap))} both recorded and excluded")
        x = x.copy()
        x.flags.writeable = False
        object.__setattr__(self, "samples", x)
        object.__setattr__(self, "channels", channels)
        object.__setattr__(self, "rate_hz", rate)
        object.__setattr__(self, "start_s", float(self.start_s))
        object.__setattr__(self, "excluded", tuple(self.excluded))

    @classmethod
    def from_array(cls, samples: np.ndarray, channels: Sequence[str], rate_hz: float, *, start_s: float = 0.0,
                   units: str = "mV", exclude_channels: Iterable[str] = (), name: str = "") -> "EmgRecording":
        """Build a recording, first dropping ``exclude_channels`` (which must be among ``channels``)."""
        x = np.asarray(samples, dtype=float)
        channels = list(channels)
        drop = list(exclude_channels)
        if x.ndim == 2 and x.shape[1] != len(channels):
            raise InvalidInputError(name or "emg_channels", f"{x.shape[1]} columns of samples but {len(channels)} "
                                                            f"channel names ({', '.join(channels)})")
        unknown = [c for c in drop if c not in channels]
        if unknown:
            raise InvalidInputError("exclude_channels", f"{', '.join(unknown)} not among the channels "
                                                        f"{', '.join(channels)}")
        keep = [i for i, c in enumerate(channels) if c not in drop]
        if x.ndim == 2:
            x = x[:, keep]
        return cls(x, tuple(channels[i] for i in keep), rate_hz, start_s, units, tuple(drop), name)

    def without(self, channels: Iterable[str]) -> "EmgRecording":
        """The same recording with ``channels`` dropped (added to ``excluded``)."""
        drop = list(channels)
        if not drop:
            return self
        r = EmgRecording.from_array(self.samples, self.channels, self.rate_hz, start_s=self.start_s,
                                    units=self.units, exclude_channels=drop, name=self.name)
        return dataclasses.replace(r, excluded=self.excluded + r.excluded)

    @property
    def n_samples(self) -> int:
        return self.samples.shape[0]

    @property
    def time_s(self) -> np.ndarray:
        return self.start_s + np.arange(self.n_samples) / self.rate_hz

    @property
    def end_s(self) -> float:
        """Time of the last sample."""
        return self.start_s + (self.n_samples - 1) / self.rate_hz

    @property
    def is_normalised(self) -> bool:
        return self.units in NORMALISED_UNITS

    def __getitem__(self, channel: str) -> np.ndarray:
        if channel not in self.channels:
            raise InvalidInputError("channel", f"no channel {channel!r}; channels: {', '.join(self.channels)}")
        return self.samples[:, self.channels.index(channel)]

    def __repr__(self) -> str:
        excl = f", excluded {', '.join(self.excluded)}" if self.excluded else ""
        src = f"{self.name!r}: " if self.name else ""
        return (f"EmgRecording({src}{len(self.channels)} channels ({', '.join(self.channels)}) at {self.rate_hz:g} Hz, "
                f"{self.n_samples} samples ({self.n_samples / self.rate_hz:.2f} s from {self.start_s:g} s), "
                f"{self.units}{excl})")


# --- the channel-to-muscle map ------------------------------------------------------------------------
@dataclasses.dataclass(frozen=True)
class Electrode:
    """One electrode site: the muscle it records, its electromechanical delay, the muscles it drives."""

    code: str
    recorded: str
    electromechanical_delay_s: float
    drives: tuple[str, ...]
    delay_measured: bool = True

    @property
    def cutoff_hz(self) -> float:
        """f_c = 1/(2π EMD) (eq 2.8)."""
        return float(cutoff_from_delay_hz(self.electromechanical_delay_s))


@dataclasses.dataclass(frozen=True, repr=False)
class EmgMap:
    """Which channel drives which muscles (§4.2.2), sides kept apart.

    Attributes:
        channels: the expected channels, in the column order of headerless EMG files.
        sides: channel-name prefix → side (``{"R": "right", "L": "left"}``).
        electrodes: electrode code → :class:`Electrode`; a channel is ``<prefix>_<code>``.
        undriven_rule, undriven_value: the default rule for muscles no channel drives.
    """

    channels: tuple[str, ...]
    sides: Mapping[str, str]
    electrodes: Mapping[str, Electrode]
    undriven_rule: str = "passive"
    undriven_value: float = 0.0
    source: str = ""

    @classmethod
    def default(cls) -> "EmgMap":
        """The thesis's map, ``models/anatomy/emg_map.yaml``."""
        return cls.from_dict(anatomy("emg_map.yaml"), "emg_map.yaml")

    @classmethod
    def from_file(cls, path: str | Path) -> "EmgMap":
        path = Path(path)
        try:
            data = yaml.safe_load(path.read_text())
        except (OSError, yaml.YAMLError) as exc:
            raise InvalidInputError(str(path), f"cannot read the EMG map: {exc}") from exc
        return cls.from_dict(data, str(path))

    @classmethod
    def from_dict(cls, data: Mapping[str, Any], origin: str = "emg_map") -> "EmgMap":
        """Parse and check the map's structure (muscle names are checked by :meth:`check_muscles`)."""
        if not isinstance(data, Mapping):
            raise InvalidInputError(origin, "must be a mapping with sides, channels and electrodes")
        for key in ("sides", "channels", "electrodes"):
            if key not in data:
                raise InvalidInputError(f"{origin}: {key}", "missing")
        sides = dict(data["sides"])
        bad = {k: v for k, v in sides.items() if v not in SIDES}
        if bad:
            raise InvalidInputError(f"{origin}: sides", f"sides must be left or right, got {bad}")
        default_ms = float(data.get("default_electromechanical_delay_ms", 40.0))
        electrodes: dict[str, Electrode] = {}
        for code, e in dict(data["electrodes"]).items():
            field = f"{origin}: electrodes.{code}"
            if "_" in code:
                raise InvalidInputError(field, "electrode codes must not contain '_' (channels are <side>_<code>)")
            drives = e.get("drives")
            if not drives or not all(isinstance(m, str) and m for m in drives):
                raise InvalidInputError(f"{field}.drives", f"must be a non-empty list of muscle names, got {drives!r}")
            ms = e.get("electromechanical_delay_ms")
            delay_ms = default_ms if ms is None else float(ms)
            if not (np.isfinite(delay_ms) and delay_ms > 0):
                raise InvalidInputError(f"{field}.electromechanical_delay_ms", f"must be positive, got {ms!r}")
            electrodes[code] = Electrode(code, str(e.get("recorded", code)), delay_ms / 1000.0, tuple(drives), ms is not None)
        for code, e in electrodes.items():
            for other, f in electrodes.items():
                shared = set(e.drives) & set(f.drives)
                if other != code and shared:
                    raise InvalidInputError(f"{origin}: electrodes.{code}.drives",
                                            f"{', '.join(sorted(shared))} also driven by {other}")
        channels = tuple(data["channels"])
        out = cls(channels, sides, electrodes, "passive", 0.0, str(data.get("source", "")))
        for ch in channels:
            out.electrode_of(ch, field=f"{origin}: channels")
        dup = sorted({c for c in channels if channels.count(c) > 1})
        if dup:
            raise InvalidInputError(f"{origin}: channels", f"duplicate channels {', '.join(dup)}")
        und = dict(data.get("undriven") or {})
        rule, value = und.get("rule", "passive"), float(und.get("value", 0.0))
        validate_undriven(rule, value, f"{origin}: undriven")
        return dataclasses.replace(out, undriven_rule=rule, undriven_value=value)

    def electrode_of(self, channel: str, field: str | None = None) -> tuple[Electrode, str]:
        """(electrode, side) of a channel named ``<prefix>_<code>``."""
        prefix, _, code = channel.partition("_")
        if prefix not in self.sides or code not in self.electrodes:
            raise InvalidInputError(field or channel, f"channel {channel!r} is not <side>_<electrode> with side in "
                                                      f"{', '.join(self.sides)} and electrode in {', '.join(self.electrodes)}")
        return self.electrodes[code], self.sides[prefix]

    def cutoff_hz(self, channels: Sequence[str]) -> np.ndarray:
        """Per-channel low-pass cut-off from the electrodes' electromechanical delays."""
        return np.array([self.electrode_of(ch)[0].cutoff_hz for ch in channels])

    def check_muscles(self, muscles: Iterable[str]) -> None:
        """InvalidInputError naming the map entry that drives a muscle not in ``muscles`` (the model's)."""
        known = set(muscles)
        for code, e in self.electrodes.items():
            unknown = [m for m in e.drives if m not in known]
            if unknown:
                raise InvalidInputError(f"emg_map: electrodes.{code}.drives",
                                        f"{', '.join(unknown)} not among the model's muscles "
                                        f"({', '.join(sorted(known)) or 'none'})")

    def __repr__(self) -> str:
        return (f"EmgMap({len(self.channels)} channels, {len(self.electrodes)} electrodes driving "
                f"{sum(len(e.drives) for e in self.electrodes.values())} muscles a side, undriven: {self.undriven_rule})")


def validate_undriven(rule: str, value: float, field: str = "undriven") -> None:
    if rule not in UNDRIVEN_RULES:
        raise InvalidInputError(field, f"unknown rule {rule!r}; known: {', '.join(UNDRIVEN_RULES)}")
    if not (np.isfinite(value) and 0.0 <= value <= 1.0):
        raise InvalidInputError(f"{field} value", f"must be an activation in [0, 1], got {value!r}")


# --- the §3.2.3 pipeline -------------------------------------------------------------------------------
def rectify(samples: np.ndarray) -> np.ndarray:
    """Detrend (remove the least-squares line, per channel) and full-wave rectify, along axis 0.

        r_n = |x_n − x̄ − β (n − n̄)|,   β = Σ (n − n̄)(x_n − x̄) / Σ (n − n̄)²

    the line that ``scipy.signal.detrend(type="linear")`` removes, in closed form (its general
    least-squares solve is ten times slower on a 15-s, 10-channel trial).
    """
    x = np.asarray(samples, dtype=float)
    n = len(x)
    centred_n = np.arange(n) - (n - 1) / 2.0
    mean = x.mean(axis=0)
    slope = (centred_n @ x) / (centred_n @ centred_n)
    r = x - mean
    r -= np.multiply.outer(centred_n, slope)
    return np.abs(r, out=r)


def resample_to_frames(values: np.ndarray, start_s: float, rate_hz: float, frame_time_s: np.ndarray,
                       field: str = "emg") -> np.ndarray:
    """Linear interpolation of (M, C) samples at ``frame_time_s``; the samples must cover the frames.

    Tolerance: half a sample at each end, so that frames on the EMG's first or last instant count.
    """
    v = np.asarray(values, dtype=float)
    t = np.asarray(frame_time_s, dtype=float)
    end_s = start_s + (len(v) - 1) / rate_hz
    half = 0.5 / rate_hz
    if t[0] < start_s - half or t[-1] > end_s + half:
        raise InvalidInputError(field, f"the EMG covers {start_s:.4f}-{end_s:.4f} s but the kinematics span "
                                       f"{t[0]:.4f}-{t[-1]:.4f} s: the EMG is shorter than the kinematics")
    pos = np.clip((t - start_s) * rate_hz, 0.0, len(v) - 1.0)
    i0 = np.minimum(np.floor(pos).astype(int), len(v) - 2) if len(v) > 1 else np.zeros(len(t), dtype=int)
    w = (pos - i0)[:, None]
    return (1.0 - w) * v[i0] + w * v[np.minimum(i0 + 1, len(v) - 1)]


def _model(model: str | ActivationModel) -> ActivationModel:
    return activation_model(model) if isinstance(model, str) else model


def _cutoffs(channels: Sequence[str], cutoff_hz: float | Mapping[str, float] | None,
             emg_map: EmgMap | None) -> np.ndarray:
    if cutoff_hz is None:
        return (emg_map or EmgMap.default()).cutoff_hz(channels)
    if isinstance(cutoff_hz, Mapping):
        missing = [c for c in channels if c not in cutoff_hz]
        if missing:
            raise InvalidInputError("cutoff_hz", f"no cut-off for channel {', '.join(missing)}")
        return np.array([float(cutoff_hz[c]) for c in channels])
    return np.full(len(channels), float(cutoff_hz))


def _smooth(samples: np.ndarray, rate_hz: float, channels: Sequence[str], model: ActivationModel,
            cutoff_hz: float | Mapping[str, float] | None, emg_map: EmgMap | None) -> np.ndarray:
    return model.smooth(rectify(samples), rate_hz, _cutoffs(channels, cutoff_hz, emg_map))


def envelope(recording: EmgRecording, model: str | ActivationModel = "winter",
             cutoff_hz: float | Mapping[str, float] | None = None, emg_map: EmgMap | None = None) -> np.ndarray:
    """Steps 1-2: detrended, rectified and smoothed samples (M, C), in the recording's units."""
    if recording.is_normalised:
        raise InvalidInputError("emg_units", f"{recording.units}: the EMG is already normalised, not raw")
    return _smooth(recording.samples, recording.rate_hz, recording.channels, _model(model), cutoff_hz, emg_map)


def mve_peaks(mve: EmgRecording | Sequence[EmgRecording], channels: Sequence[str],
              model: str | ActivationModel = "winter", cutoff_hz: float | Mapping[str, float] | None = None,
              emg_map: EmgMap | None = None) -> np.ndarray:
    """Per-channel peak of the smoothed EMG over all the MVE trials (§4.2.1), in their units.

    Each MVE trial is processed by steps 1-2 exactly as the trial it normalises; channels the MVE
    trials lack, or whose peak is not positive, are an error naming the channel.
    """
    trials = [mve] if isinstance(mve, EmgRecording) else list(mve)
    if not trials:
        raise InvalidInputError("mve", "no MVE trial given: raw EMG needs the MVE trials (or their peaks)")
    m = _model(model)
    peak = np.full(len(channels), -np.inf)
    scale = np.zeros(len(channels))
    seen = np.zeros(len(channels), dtype=bool)
    for rec in trials:
        if rec.is_normalised:
            raise InvalidInputError(rec.name or "mve", f"an MVE trial must be raw EMG, got {rec.units}")
        cols = [i for i, c in enumerate(channels) if c in rec.channels]
        if not cols:
            continue
        names = [channels[i] for i in cols]
        samples = rec.samples[:, [rec.channels.index(c) for c in names]]
        env = _smooth(samples, rec.rate_hz, names, m, cutoff_hz, emg_map)
        peak[cols] = np.maximum(peak[cols], env.max(axis=0))
        scale[cols] = np.maximum(scale[cols], np.abs(samples).max(axis=0))
        seen[cols] = True
    for i, ch in enumerate(channels):
        if not seen[i]:
            raise InvalidInputError(f"mve[{ch}]", f"no MVE trial records channel {ch}")
        # Rounding leaves ~1e-16 of a pure trend after detrending: that is a zero peak too.
        if not peak[i] > 1e-9 * scale[i]:
            raise InvalidInputError(f"mve[{ch}]", f"the MVE peak of channel {ch} is {peak[i]:g}: cannot normalise by it")
    return peak


@dataclasses.dataclass(frozen=True, repr=False)
class ChannelActivation:
    """Activation per EMG channel on the kinematic frames, as a fraction of MVE.

    Attributes:
        time_s: (N,) kinematic frame times.
        channels: channel names, one per column.
        activation: (N, C) activation, fraction of MVE (may exceed 1 when a trial beats its MVE).
        model: the activation model that produced it.
        excluded: channels dropped on purpose.
    """

    time_s: np.ndarray
    channels: tuple[str, ...]
    activation: np.ndarray
    model: str = "winter"
    excluded: tuple[str, ...] = ()

    def __post_init__(self) -> None:
        t, a = np.asarray(self.time_s, dtype=float), np.asarray(self.activation, dtype=float)
        channels = tuple(self.channels)
        if t.ndim != 1 or a.shape != (len(t), len(channels)):
            raise InvalidInputError("activation", f"need shape (frames {len(t)}, channels {len(channels)}), got {a.shape}")
        if not np.all(np.isfinite(a)):
            col = int(np.flatnonzero(~np.all(np.isfinite(a), axis=0))[0])
            raise InvalidInputError(channels[col], f"non-finite activation for channel {channels[col]}")
        object.__setattr__(self, "time_s", t)
        object.__setattr__(self, "activation", a)
        object.__setattr__(self, "channels", channels)

    def __getitem__(self, channel: str) -> np.ndarray:
        if channel not in self.channels:
            raise InvalidInputError("channel", f"no channel {channel!r}; channels: {', '.join(self.channels)}")
        return self.activation[:, self.channels.index(channel)]

    def __repr__(self) -> str:
        excl = f", excluded {', '.join(self.excluded)}" if self.excluded else ""
        return (f"ChannelActivation({len(self.channels)} channels on {len(self.time_s)} frames, model {self.model!r}, "
                f"peak {self.activation.max():.3f} of MVE{excl})")


def process_emg(recording: EmgRecording, frame_time_s: np.ndarray,
                mve: EmgRecording | Sequence[EmgRecording] | Mapping[str, float] | None = None, *,
                model: str | ActivationModel = "winter", cutoff_hz: float | Mapping[str, float] | None = None,
                emg_map: EmgMap | None = None, exclude_channels: Iterable[str] = ()) -> ChannelActivation:
    """The §3.2.3 pipeline: raw EMG → activation per channel on the kinematic frames.

    Args:
        recording: the trial's EMG (raw, or already normalised to the MVE).
        frame_time_s: (N,) kinematic frame times, on the recording's clock.
        mve: the MVE trials (one recording or several; the peak is taken over all of them), or
            precomputed peaks ``{channel: peak}`` from :func:`mve_peaks`.  Required for raw EMG.
        model: an activation model name (:data:`cspine_pin.emg.activation.ACTIVATION_MODELS`) or an
            :class:`~cspine_pin.emg.activation.ActivationModel` with its own parameters.
        cutoff_hz: the smoothing cut-off, one for all channels or ``{channel: Hz}``; by default
            f_c = 1/(2π EMD) of each channel's electrode in ``emg_map`` (Table 3.5).
        emg_map: the channel map for the cut-offs (default: the thesis's).
        exclude_channels: channels to drop before processing.
    """
    m = _model(model)
    rec = recording.without(exclude_channels)
    t = np.asarray(frame_time_s, dtype=float)
    if t.ndim != 1 or len(t) == 0 or not np.all(np.isfinite(t)) or np.any(np.diff(t) <= 0):
        raise InvalidInputError("frame_time_s", "must be a non-empty, finite, increasing 1-D array of times")
    if rec.is_normalised:
        if mve is not None:
            raise InvalidInputError("mve", f"the EMG is already normalised ({rec.units}); MVE trials would normalise it twice")
        u = rec.samples / (100.0 if rec.units == "percent_mve" else 1.0)
    else:
        if mve is None:
            raise InvalidInputError("mve", "raw EMG needs the MVE trials (or their peaks) to be normalised")
        if isinstance(mve, Mapping):
            missing = [c for c in rec.channels if c not in mve]
            if missing:
                raise InvalidInputError(f"mve[{missing[0]}]", f"no MVE peak for channel {missing[0]}")
            peak = np.array([float(mve[c]) for c in rec.channels])
            bad = ~(np.isfinite(peak) & (peak > 0))
            if bad.any():
                ch = rec.channels[int(np.argmax(bad))]
                raise InvalidInputError(f"mve[{ch}]", f"the MVE peak of channel {ch} is {peak[np.argmax(bad)]:g}: "
                                                      "cannot normalise by it")
        else:
            trials = [mve] if isinstance(mve, EmgRecording) else list(mve)
            for r in trials:
                if r.units != rec.units:
                    raise InvalidInputError("mve", f"MVE trial {r.name or ''} is in {r.units}, the trial in {rec.units}")
            peak = mve_peaks(trials, rec.channels, m, cutoff_hz, emg_map)
        u = envelope(rec, m, cutoff_hz, emg_map) / peak
    a = m.dynamics(u, rec.rate_hz)
    on_frames = resample_to_frames(a, rec.start_s, rec.rate_hz, t, rec.name or "emg")
    return ChannelActivation(t.copy(), rec.channels, on_frames, m.name, rec.excluded)


# --- channels → muscles ----------------------------------------------------------------------------------
@dataclasses.dataclass(frozen=True, repr=False)
class MuscleActivation:
    """Activation of every (muscle, side) on the kinematic frames.

    Attributes:
        time_s: (N,) frame times.
        muscles, sides: the muscle and side of each column (each muscle left, then right).
        activation: (N, 2·n_muscles) activation, fraction of MVE.
        driven_by: the channel driving each column, or None for an undriven muscle.
        undriven_rule: the rule the undriven columns follow (``passive``: 0, passive force only).
    """

    time_s: np.ndarray
    muscles: tuple[str, ...]
    sides: tuple[str, ...]
    activation: np.ndarray
    driven_by: tuple[str | None, ...]
    undriven_rule: str

    def index(self, muscle: str, side: str) -> int:
        for i, (m, s) in enumerate(zip(self.muscles, self.sides)):
            if m == muscle and s == side:
                return i
        raise InvalidInputError("muscle", f"no ({muscle!r}, {side!r}); muscles: {', '.join(dict.fromkeys(self.muscles))}")

    def __getitem__(self, key: tuple[str, str]) -> np.ndarray:
        return self.activation[:, self.index(*key)]

    @property
    def driven(self) -> np.ndarray:
        """(2·n_muscles,) True where a channel drives the column."""
        return np.array([d is not None for d in self.driven_by])

    def as_dict(self) -> dict[tuple[str, str], np.ndarray]:
        return {(m, s): self.activation[:, i] for i, (m, s) in enumerate(zip(self.muscles, self.sides))}

    def __repr__(self) -> str:
        n_driven = int(self.driven.sum())
        channels = len({d for d in self.driven_by if d is not None})
        return (f"MuscleActivation({len(self.muscles) // 2} muscles x 2 sides on {len(self.time_s)} frames: "
                f"{n_driven} driven by {channels} channels, {len(self.muscles) - n_driven} undriven ({self.undriven_rule}))")


def map_to_muscles(channel_activation: ChannelActivation, muscles: Sequence[str], *, emg_map: EmgMap | None = None,
                   undriven: str | None = None, undriven_value: float | None = None,
                   groups: Mapping[str, str] | None = None) -> MuscleActivation:
    """Per (muscle, side) activation from the channel activations by the map of §4.2.2.

    Args:
        channel_activation: from :func:`process_emg`; its channels must be exactly the map's,
            less those excluded on purpose.
        muscles: the model's muscle names (one side), e.g. the ``name`` fields of muscles.yaml;
            a map entry naming a muscle not in this list is an error naming the entry.
        emg_map: the map (default: models/anatomy/emg_map.yaml).
        undriven: rule for the muscles no channel drives (default: the map's, the thesis's
            ``"passive"``: activation 0, passive force only); ``"constant"``: ``undriven_value``;
            ``"group_mean"``: the mean of the driven muscles of the same group and side.
        undriven_value: activation of undriven muscles under ``"constant"``.
        groups: muscle → group (muscles.yaml ``group``), needed by ``"group_mean"``.
    """
    emg_map = emg_map or EmgMap.default()
    names = list(muscles)
    if not names or not all(isinstance(m, str) and m for m in names):
        raise InvalidInputError("muscles", "must be a non-empty list of muscle names")
    dup = sorted({m for m in names if names.count(m) > 1})
    if dup:
        raise InvalidInputError("muscles", f"duplicate muscle names {', '.join(dup)}")
    emg_map.check_muscles(names)
    rule = emg_map.undriven_rule if undriven is None else undriven
    value = emg_map.undriven_value if undriven_value is None else float(undriven_value)
    validate_undriven(rule, value)
    ca = channel_activation
    for ch in ca.channels:
        if ch not in emg_map.channels:
            raise InvalidInputError(ch, f"channel {ch} is not in the EMG map (channels: {', '.join(emg_map.channels)})")
    missing = [c for c in emg_map.channels if c not in ca.channels and c not in ca.excluded]
    if missing:
        raise InvalidInputError("emg_channels", f"{len(ca.channels)} channels for the map's {len(emg_map.channels)}: "
                                                f"{', '.join(missing)} missing; drop a channel explicitly with "
                                                f"exclude_channels={missing!r}")
    driver: dict[tuple[str, str], str] = {}
    for ch in ca.channels:
        electrode, side = emg_map.electrode_of(ch)
        for m in electrode.drives:
            driver[(m, side)] = ch
    cols = [(m, s) for m in names for s in SIDES]
    source = [ca.channels.index(driver[c]) if c in driver else -1 for c in cols]
    src = np.array(source)
    out = np.zeros((len(ca.time_s), len(cols)))
    driven = src >= 0
    out[:, driven] = ca.activation[:, src[driven]]
    if rule == "constant":
        out[:, ~driven] = value
    elif rule == "group_mean":
        if groups is None:
            raise InvalidInputError("groups", "the group_mean rule needs each muscle's group (muscles.yaml 'group')")
        for j in np.flatnonzero(~driven):
            m, s = cols[j]
            if m not in groups:
                raise InvalidInputError("groups", f"no group for muscle {m}")
            peers = [i for i, (pm, ps) in enumerate(cols) if driven[i] and ps == s and groups.get(pm) == groups[m]]
            if not peers:
                raise InvalidInputError(m, f"group_mean: no driven muscle in group {groups[m]!r} on the {s} "
                                           f"for undriven {m}")
            out[:, j] = out[:, peers].mean(axis=1)
    return MuscleActivation(ca.time_s.copy(), tuple(m for m, _ in cols), tuple(s for _, s in cols), out,
                            tuple(driver.get(c) for c in cols), rule)


# --- co-contraction -------------------------------------------------------------------------------------
def _pair(a: np.ndarray, b: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    x, y = np.asarray(a, dtype=float), np.asarray(b, dtype=float)
    if x.shape != y.shape or x.ndim == 0 or len(x) == 0:
        raise InvalidInputError("emg", f"the two muscles need the same non-empty shape, got {x.shape} and {y.shape}")
    for name, v in (("emg_a", x), ("emg_b", y)):
        if not np.all(np.isfinite(v)) or np.any(v < 0):
            raise InvalidInputError(name, "must be finite, non-negative envelopes (normalised EMG)")
    return x, y


def cci_falconer_winter(emg_a: np.ndarray, emg_b: np.ndarray) -> float | np.ndarray:
    """Co-contraction index of Falconer and Winter (1985), in %, over the window (axis 0).

        CCI = 2 · I_ant / (I_ago + I_ant) · 100 %,   I_ant = ∫ min(a, b) dt,   I_ago + I_ant = ∫ (a + b) dt

    computed, as Winter's "common area", with the antagonist at each instant the less active of
    the two muscles: 100 % for identical activity, 0 % when one is silent.  The sampling is
    uniform, so sums stand for the integrals.  Inputs: normalised envelopes, (N,) or (N, ...).
    """
    a, b = _pair(emg_a, emg_b)
    total = (a + b).sum(axis=0)
    if np.any(total <= 0):
        raise InvalidInputError("emg", "no activity in the window: the Falconer-Winter index is undefined")
    out = 200.0 * np.minimum(a, b).sum(axis=0) / total
    return float(out) if np.ndim(out) == 0 else out


def cci_rudolph(emg_a: np.ndarray, emg_b: np.ndarray, per_sample: bool = False) -> float | np.ndarray:
    """Co-contraction index of Rudolph, Axe and Snyder-Mackler (2000), mean over the window.

        CCI_n = (lower_n / higher_n) · (lower_n + higher_n)

    at every sample n, lower and higher being the less and the more active muscle; the index is
    its mean over axis 0 (``per_sample=True`` returns CCI_n).  The ratio weighs how balanced the
    two are, the sum how strongly both are on; a sample with both silent contributes 0.
    Inputs: normalised envelopes (fraction of MVE).
    """
    a, b = _pair(emg_a, emg_b)
    lo, hi = np.minimum(a, b), np.maximum(a, b)
    ratio = np.divide(lo, hi, out=np.zeros_like(lo), where=hi > 0)
    cci = ratio * (lo + hi)
    if per_sample:
        return cci
    out = cci.mean(axis=0)
    return float(out) if np.ndim(out) == 0 else out
