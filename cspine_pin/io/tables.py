"""Trials in CSV files: head-thorax angles and EMG, with or without a header.

A file either carries a header naming its columns or is headerless, its column order and rate
then given explicitly (``angles_columns``, ``emg_channels``, ``angles_rate``, ``emg_rate``: the
CLI's ``--angles-columns`` etc.).  The defaults are the thesis's own headerless files (§4.2.1):
angle files ordered lateral bending, axial rotation, flexion, in degrees, left bending, left
rotation and flexion positive, at 50 Hz; EMG files with the ten channels R_LS, L_LS, R_CES, L_CES,
R_SPL, L_SPL, R_SCM, L_SCM, R_UT, L_UT at 1500 Hz.  A time column (``time_s`` or ``time``, in s)
is used when present; given with a rate, the two must agree.
"""

from __future__ import annotations

from pathlib import Path
from typing import Any, Iterable, Sequence

import numpy as np

from ..emg import EmgMap, EmgRecording
from ..exceptions import InvalidInputError
from .trial import ANGLE_NAMES, Trial, time_base

#: The thesis's headerless angle files (§4.2.1).
THESIS_ANGLES_COLUMNS: tuple[str, ...] = ("lateral_bending", "axial_rotation", "flexion")
THESIS_ANGLES_RATE_HZ = 50.0
THESIS_EMG_RATE_HZ = 1500.0
TIME_COLUMN = "time_s"
SKIP_COLUMN = "skip"


def thesis_emg_channels() -> tuple[str, ...]:
    """Column order of the thesis's headerless EMG files: the channels of the default map."""
    return EmgMap.default().channels
def _read_table(path: str | Path) -> tuple[list[str] | None, np.ndarray, np.ndarray]:
    """(header names or None, (rows, columns) floats, (rows,) the file line of each row) of a
    delimited text file.  Errors name the file's own line, 1-based and counting the header,
    blank and comment lines, as a text editor shows it, and the column by its header name."""
    path = Path(path)
    try:
        text = path.read_text(encoding="utf-8-sig")        # an Excel export starts with a BOM
    except OSError as exc:
        raise InvalidInputError(str(path), f"cannot read: {exc.strerror or exc}") from exc
    numbered = [(i, ln) for i, ln in enumerate(text.splitlines(), 1) if ln.strip() and not ln.lstrip().startswith("#")]
    if not numbered:
        raise InvalidInputError(str(path), "the file holds no data")
    first = numbered[0][1]
    delimiter = "," if "," in first else "\t" if "\t" in first else ";" if ";" in first else None
    tokens = [t.strip() for t in (first.split(delimiter) if delimiter else first.split())]
    header = None
    try:
        [float(t) for t in tokens]
    except ValueError:
        header, numbered = tokens, numbered[1:]
    if not numbered:
        raise InvalidInputError(str(path), "the file has a header but no data rows")
    line_of_row = np.array([i for i, _ in numbered])
    try:
        data = np.loadtxt([ln for _, ln in numbered], delimiter=delimiter, ndmin=2)
    except ValueError:
        raise _located_error(path, header, numbered, delimiter, len(tokens)) from None
    if header is not None and data.shape[1] != len(header):
        raise InvalidInputError(str(path), f"the header names {len(header)} columns, the rows have {data.shape[1]}")
    return header, data, line_of_row


def _located_error(path: Path, header: list[str] | None, numbered: list[tuple[int, str]], delimiter: str | None,
                   n_columns: int) -> InvalidInputError:
    """The first bad cell or ragged row of a table numpy could not parse, by file line and column
    (a second pass over the lines, only once parsing has failed)."""
    for line, text in numbered:
        cells = [c.strip() for c in (text.split(delimiter) if delimiter else text.split())]
        if len(cells) != n_columns:
            return InvalidInputError(f"{path} line {line}", f"{len(cells)} cells where the "
                                     f"{'header' if header else 'first row'} has {n_columns}")
        for k, cell in enumerate(cells):
            try:
                float(cell)
            except ValueError:
                column = header[k] if header else f"{k + 1}"
                return InvalidInputError(f"{path} line {line}, column {column}", f"{cell!r} is not a number")
    return InvalidInputError(str(path), "cannot parse the data rows")


def _angle_role(name: str) -> str:
    n = name.strip().lower().replace(" ", "_")
    for suffix in ("_deg", "(deg)", "[deg]", "_s", "(s)", "[s]"):
        if n.endswith(suffix) and n[: -len(suffix)].rstrip("_") in ANGLE_NAMES + ("time",):
            n = n[: -len(suffix)].rstrip("_")
    return TIME_COLUMN if n in ("time", TIME_COLUMN) else n


def _time_column(roles: Sequence[str], data: np.ndarray, path: Path) -> np.ndarray | None:
    idx = [i for i, r in enumerate(roles) if r == TIME_COLUMN]
    if len(idx) > 1:
        raise InvalidInputError(str(path), "more than one time column")
    return data[:, idx[0]] if idx else None


def read_angles_csv(path: str | Path, *, angles_columns: Sequence[str] | None = None,
                    angles_rate: float | None = None, **trial_fields: Any) -> Trial:
    """A kinematics-only :class:`Trial` from a CSV file of head-thorax angles in degrees.

    Args:
        path: the file.  With a header, its names say which column is which (``flexion``,
            ``lateral_bending``, ``axial_rotation``, optionally with ``_deg``; ``time_s`` or ``time``).
        angles_columns: the role of every column in order (the three angle names, ``time_s``,
            ``skip``); overrides the header.  Headerless default: the thesis's
            lateral_bending, axial_rotation, flexion.
        angles_rate: frame rate in Hz.  Headerless default without a time column: 50 Hz.
        trial_fields: other :class:`Trial` fields (emg, mve, helmet, subject, external_*, name).
    """
    path = Path(path)
    header, data, line_of_row = _read_table(path)
    if angles_columns is not None:
        roles = [_angle_role(c) for c in angles_columns]
        if len(roles) != data.shape[1]:
            raise InvalidInputError("angles_columns", f"{path} has {data.shape[1]} columns but angles_columns names "
                                                      f"{len(roles)} ({', '.join(angles_columns)})")
    elif header is not None:
        roles = [_angle_role(c) for c in header]
    else:
        roles = list(THESIS_ANGLES_COLUMNS)
        if len(roles) != data.shape[1]:
            raise InvalidInputError("angles_columns", f"{path} has {data.shape[1]} columns; the thesis's headerless "
                                                      f"angle files have 3 ({', '.join(roles)}): give angles_columns")
    allowed = set(ANGLE_NAMES) | {TIME_COLUMN, SKIP_COLUMN}
    for given, role in zip(angles_columns or header or roles, roles):
        if role not in allowed:
            raise InvalidInputError(f"{path}[{given}]", f"unknown column {given!r}; columns are "
                                                        f"{', '.join(ANGLE_NAMES)}, {TIME_COLUMN} or {SKIP_COLUMN}")
    for angle in ANGLE_NAMES:
        if roles.count(angle) != 1:
            raise InvalidInputError("angles_columns", f"{path}: need exactly one {angle} column, found {roles.count(angle)}")
    t = _time_column(roles, data, path)
    angles = np.column_stack([data[:, roles.index(a)] for a in ANGLE_NAMES])
    bad = ~np.all(np.isfinite(angles), axis=1)
    if bad.any():
        row = int(np.argmax(bad))
        raise InvalidInputError(f"{path} line {line_of_row[row]}", f"non-finite angle (frame {row}, 0-based)")
    if len(angles) < 2:                 # named here: deeper down it reads as a time column's fault
        raise InvalidInputError(str(path), f"{len(angles)} frame of angles; a trial needs at least 2")
    rate = angles_rate if (angles_rate is not None or t is not None) else THESIS_ANGLES_RATE_HZ
    time_s, rate_hz = time_base(len(angles), rate, t, field="angles_rate")
    trial_fields.setdefault("name", str(path))
    return Trial.from_angles(angles, rate_hz, time_s=time_s, **trial_fields)


def read_emg_csv(path: str | Path, *, emg_channels: Sequence[str] | None = None, emg_rate: float | None = None,
                 emg_units: str = "mV", exclude_channels: Iterable[str] = (), emg_gaps: str = "refuse") -> EmgRecording:
    """An :class:`EmgRecording` from a CSV file, one column per channel.

    Args:
        path: the file.  With a header, its names are the channel names (and ``time_s``/``time``).
        emg_channels: the name of every column in order (``time_s`` and ``skip`` allowed);
            overrides the header.  Headerless default: the thesis's ten channels.
        emg_rate: sampling rate in Hz.  Headerless default without a time column: 1500 Hz.
        emg_units: ``"mV"`` etc., or ``"fraction_mve"``/``"percent_mve"`` for normalised EMG.
        exclude_channels: unusable channels to drop (their muscles then follow the undriven rule).
        emg_gaps: ``"refuse"`` empty or NaN cells, or ``"mask"`` them (``EmgRecording.gaps``).
    """
    path = Path(path)
    header, data, line_of_row = _read_table(path)
    if emg_channels is not None:
        names = list(emg_channels)
        if len(names) != data.shape[1]:
            raise InvalidInputError("emg_channels", f"{path} has {data.shape[1]} columns but emg_channels names "
                                                    f"{len(names)} ({', '.join(names)})")
    elif header is not None:
        names = list(header)
    else:
        names = list(thesis_emg_channels())
        if len(names) != data.shape[1]:
            raise InvalidInputError("emg_channels", f"{path} has {data.shape[1]} columns; the thesis's headerless EMG "
                                                    f"files have {len(names)} ({', '.join(names)}): give emg_channels")
    roles = [TIME_COLUMN if n.strip().lower() in ("time", TIME_COLUMN) else n.strip() for n in names]
    t = _time_column(roles, data, path)
    keep = [i for i, r in enumerate(roles) if r not in (TIME_COLUMN, SKIP_COLUMN)]
    if not keep:
        raise InvalidInputError(str(path), "no EMG channel columns")
    rate = emg_rate if (emg_rate is not None or t is not None) else THESIS_EMG_RATE_HZ
    time_s, rate_hz = time_base(len(data), rate, t, field="emg_rate")
    return EmgRecording.from_array(data[:, keep], [roles[i] for i in keep], rate_hz, start_s=float(time_s[0]),
                                   units=emg_units, exclude_channels=exclude_channels, name=str(path), gaps=emg_gaps)


def read_trial_csv(angles_path: str | Path, emg_path: str | Path | None = None,
                   mve_paths: Sequence[str | Path] = (), *, angles_columns: Sequence[str] | None = None,
                   angles_rate: float | None = None, emg_channels: Sequence[str] | None = None,
                   emg_rate: float | None = None, emg_units: str = "mV", exclude_channels: Iterable[str] = (),
                   emg_gaps: str = "refuse", **trial_fields: Any) -> Trial:
    """A :class:`Trial` from an angle file, an EMG file and the subject's MVE files (same layout).

    The reader arguments are those of :func:`read_angles_csv` and :func:`read_emg_csv`; the MVE
    files are read with the EMG file's ``emg_channels``, ``emg_rate``, units and exclusions
    (``emg_gaps`` applies to the trial's EMG: an MVE file must be complete).
    """
    exclude = list(exclude_channels)
    emg = mve = None
    if emg_path is not None:
        emg = read_emg_csv(emg_path, emg_channels=emg_channels, emg_rate=emg_rate, emg_units=emg_units,
                           exclude_channels=exclude, emg_gaps=emg_gaps)
        mve = tuple(read_emg_csv(p, emg_channels=emg_channels, emg_rate=emg_rate, emg_units=emg_units,
                                 exclude_channels=exclude) for p in mve_paths)
    elif mve_paths:
        raise InvalidInputError("mve_paths", "MVE files without an EMG file")
    return read_angles_csv(angles_path, angles_columns=angles_columns, angles_rate=angles_rate, emg=emg,
                           mve=mve or (), **trial_fields)
