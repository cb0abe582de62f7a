"""A trial from its files, named by keyword (what ``cspine run`` and a manifest's row give).

:func:`read_trial_files` takes either a C3D file or an angle CSV with an EMG CSV, the MVE trials
(C3D or CSV) and the layout options of the CSV readers, and returns one :class:`Trial`.
"""

from __future__ import annotations

from pathlib import Path
from typing import Any, Iterable, Sequence

from ..emg import EmgRecording
from ..exceptions import InvalidInputError
from ..model.neck import validate_helmet
from .c3d import emg_from_c3d, read_c3d, trial_from_c3d
from .gaps import validate_max_gap
from .marker_sets import parse_markers
from .opensim_files import read_motion
from .tables import read_emg_csv, read_trial_csv
from .trial import Subject, Trial


#: ``emg_units`` of :func:`read_trial_files` (``cspine run --emg-units``, a manifest's column) →
#: :data:`cspine_pin.emg.EMG_UNITS` (raw EMG is normalised by the MVE files).
EMG_UNIT_OPTIONS = {"percent": "percent_mve", "fraction": "fraction_mve", "raw": "mV"}


def _names(value: str | Sequence[str] | None, field: str) -> list[str] | None:
    """A list of names, from a comma-separated text (``a,b,c``) or a sequence; None stays None."""
    if value is None:
        return None
    names = [t.strip() for t in (value.split(",") if isinstance(value, str) else value)]
    if not all(names):
        raise InvalidInputError(field, f"empty name in {value!r}")
    return names


def _mve_files(paths: Sequence[str | Path], channels: list[str] | None, rate: float | None, units: str,
               exclude: list[str]) -> tuple[EmgRecording, ...]:
    """MVE recordings: C3D files by their suffix, CSV files in the EMG file's layout."""
    return tuple(emg_from_c3d(p, channels, units, exclude) if str(p).lower().endswith(".c3d")
                 else read_emg_csv(p, emg_channels=channels, emg_rate=rate, emg_units=units, exclude_channels=exclude)
                 for p in paths)


def _check_emg_file(emg: str | Path | None, emg_required: bool, emg_options: bool) -> None:
    """An EMG file where the solver needs one or EMG options are given, or InvalidInputError naming ``emg``."""
    if emg is None and emg_required:
        raise InvalidInputError("emg", "required by the EMG-assisted solvers (without EMG use static_optimization)")
    if emg is None and emg_options:
        raise InvalidInputError("emg", "EMG options without an EMG file")


def read_trial_files(*, c3d: str | Path | None = None, neutral: str | Path | None = None,
                     angles: str | Path | None = None, emg: str | Path | None = None, mve: Sequence[str | Path] = (),
                     angles_rate: float | None = None, angles_columns: str | Sequence[str] | None = None,
                     emg_rate: float | None = None, emg_channels: str | Sequence[str] | None = None,
                     emg_units: str | None = None, exclude_channels: Iterable[str] = (), helmet: str | None = None,
                     percentile: float | None = None, sex: str | None = None, emg_required: bool = True,
                     markers: str | Sequence[str] | None = None, max_gap_s: float | None = None,
                     emg_gaps: str = "refuse", motion: str | Path | None = None,
                     motion_columns: str | Sequence[str] | None = None) -> Trial:
    """A trial from its files, as ``cspine run`` and a batch manifest name them.

    Either a C3D file (markers, EMG if any, and rates inside; ``neutral``: a static C3D trial whose
    markers define the neutral posture; ``markers``: marker sets and ``role=label`` pairs,
    :func:`cspine_pin.io.marker_sets.parse_markers`, by default detected from the labels;
    ``max_gap_s``: the longest marker gap filled, default 0.1 s) or an angle file with an EMG
    file; ``mve``: the MVE files (C3D by suffix, else CSV in the EMG file's layout).
    ``emg_units`` is ``percent``, ``fraction`` or ``raw`` (:data:`EMG_UNIT_OPTIONS`); list options
    take a sequence or a comma-separated text.  ``helmet``, ``percentile`` and ``sex`` override a
    C3D file's own.  ``emg_required``: the solver needs EMG (an angle file then needs an EMG file;
    a C3D file without EMG is read, and the solver refuses it); ``emg_gaps``: ``refuse`` or ``mask``
    the trial's EMG dropouts (NaN samples; MVE files must be complete).  ``motion``: an OpenSim
    ``.mot``/``.sto`` file in place of the angle file (with the EMG file), its columns chosen by
    ``motion_columns`` (:func:`cspine_pin.io.opensim_files.read_motion`).  Errors name the keyword at fault.
    """
    channels = _names(emg_channels, "emg_channels")
    gap = validate_max_gap(max_gap_s)
    spec = parse_markers(markers, "markers")
    if emg_units is not None and emg_units not in EMG_UNIT_OPTIONS:
        raise InvalidInputError("emg_units", f"unknown units {emg_units!r}; known: {', '.join(EMG_UNIT_OPTIONS)}")
    units = None if emg_units is None else EMG_UNIT_OPTIONS[emg_units]
    exclude = list(exclude_channels)
    mve = list(mve)

    def subject_fields(defaults: dict[str, Any]) -> dict[str, Any]:
        fields: dict[str, Any] = {}
        chosen = helmet if helmet is not None else defaults.get("helmet")
        if chosen is not None:
            fields["helmet"] = validate_helmet(chosen)
        if percentile is not None or sex is not None or "percentile" in defaults or "sex" in defaults:
            fields["subject"] = Subject(percentile if percentile is not None else defaults.get("percentile", 50.0),
                                        sex if sex is not None else defaults.get("sex", "male"))
        return fields

    if motion is None and motion_columns is not None:
        raise InvalidInputError("motion_columns", "applies to an OpenSim motion file (motion)")
    if c3d is not None:
        for field, value in (("motion", motion), ("angles", angles), ("emg", emg), ("angles_rate", angles_rate),
                             ("angles_columns", angles_columns), ("emg_rate", emg_rate)):
            if value is not None:
                raise InvalidInputError(field, "give either a C3D file or an angles file with an EMG file, not both")
        data = read_c3d(c3d)
        fields = subject_fields(dict(data.subject))
        trial = trial_from_c3d(data, markers=spec, max_gap_s=gap, neutral=neutral, emg_channels=channels,
                               emg_units=units, exclude_channels=exclude, emg_gaps=emg_gaps, **fields)
        if mve:
            if trial.emg is None:
                raise InvalidInputError("mve", f"{c3d} has no EMG to normalise")
            # the MVE files carry the units the trial's EMG was read in (the file's, or emg_units)
            trial = trial.replace(mve=_mve_files(mve, channels, None, trial.emg.units, exclude))
        return trial
    for field, value in (("neutral", neutral), ("markers", markers), ("max_gap_s", max_gap_s)):
        if value is not None:
            raise InvalidInputError(field, "applies to a C3D file (angle files hold head-thorax angles already)")
    if motion is not None:
        return _motion_trial(motion, motion_columns, angles=angles, angles_rate=angles_rate,
                             angles_columns=angles_columns, emg=emg, emg_required=emg_required, mve=mve,
                             channels=channels, emg_rate=emg_rate, units=units, exclude=exclude, emg_gaps=emg_gaps,
                             fields=subject_fields({"helmet": "none"}))
    if angles is None:
        raise InvalidInputError("angles", "required (or a C3D file, or an OpenSim motion file)")
    _check_emg_file(emg, emg_required, bool(mve or exclude or channels or units or emg_rate is not None))
    trial = read_trial_csv(angles, emg, angles_columns=_names(angles_columns, "angles_columns"), angles_rate=angles_rate,
                           emg_channels=channels, emg_rate=emg_rate, emg_units=units or "mV", exclude_channels=exclude,
                           emg_gaps=emg_gaps, **subject_fields({"helmet": "none"}))
    if mve:
        trial = trial.replace(mve=_mve_files(mve, channels, emg_rate, trial.emg.units, exclude))
    return trial


# --- an OpenSim motion file with an EMG file (issue 19) ---------------------------------------------------
def _motion_trial(motion: str | Path, motion_columns: str | Sequence[str] | None, *, angles: Any, angles_rate: Any,
                  angles_columns: Any, emg: str | Path | None, emg_required: bool, mve: list, channels: list[str] | None,
                  emg_rate: float | None, units: str | None, exclude: list[str], emg_gaps: str,
                  fields: dict[str, Any]) -> Trial:
    """The trial of an OpenSim motion (its time column the frames) and an EMG CSV file with its MVE files."""
    for field, value in (("angles", angles), ("angles_rate", angles_rate), ("angles_columns", angles_columns)):
        if value is not None:
            raise InvalidInputError(field, "give either an OpenSim motion file or an angles file, not both")
    _check_emg_file(emg, emg_required, bool(mve or exclude or channels or units or emg_rate is not None))
    recording = None
    if emg is not None:
        recording = read_emg_csv(emg, emg_channels=channels, emg_rate=emg_rate, emg_units=units or "mV",
                                 exclude_channels=exclude, emg_gaps=emg_gaps)
    trial = read_motion(motion, motion_columns, emg=recording, **fields)
    if mve:
        trial = trial.replace(mve=_mve_files(mve, channels, emg_rate, recording.units, exclude))
    return trial
