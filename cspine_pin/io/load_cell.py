"""Load-cell files: the force on the head of an MVC trial (thesis §4.2.1, §4.2.4), written and read.

A load cell's three force components (N) are kept either in the trial's C3D file, as analog
channels :data:`LOAD_CELL_LABELS` in N beside the EMG, or in a CSV file of columns
:data:`LOAD_CELL_COLUMNS` (``time_s`` and the components).  :func:`read_load_cell` reads either and
returns the force at the trial's frames, linearly interpolated; the frame the components are in is
the reader's caller's to say (a manifest's ``force_frame``, ``docs/manifest.md``).
"""

from __future__ import annotations

import dataclasses
from pathlib import Path

import numpy as np

from ..exceptions import InvalidInputError
from .csv_writers import TIME_FORMAT, write_csv_table
from .c3d import C3dData, read_c3d

#: Analog labels of the load cell's components in a C3D file, and their unit.
LOAD_CELL_LABELS: tuple[str, ...] = ("LC_Fx", "LC_Fy", "LC_Fz")
LOAD_CELL_UNIT = "N"
#: Columns of a load-cell CSV file.
LOAD_CELL_COLUMNS: tuple[str, ...] = ("time_s", "fx_N", "fy_N", "fz_N")


def write_load_cell_csv(path: str | Path, force_N: np.ndarray, rate_hz: float) -> None:
    """Load-cell force (M, 3) in N sampled at ``rate_hz`` from t = 0, as CSV (:data:`LOAD_CELL_COLUMNS`)."""
    f = _force(force_N, "force_N")
    data = np.column_stack([np.arange(len(f)) / rate_hz, f])
    write_csv_table(path, LOAD_CELL_COLUMNS, data, (TIME_FORMAT,) + ("%.9g",) * 3)


def with_load_cell(data: C3dData, force_N: np.ndarray) -> C3dData:
    """``data`` with the load cell's (M, 3) force in N as analog channels :data:`LOAD_CELL_LABELS`,
    sampled with the other analog channels (M of their samples)."""
    f = _force(force_N, "force_N")
    if len(f) != len(data.analogs):
        raise InvalidInputError("force_N", f"{len(f)} load-cell samples for {len(data.analogs)} analog samples")
    return dataclasses.replace(data, analogs=np.hstack([data.analogs, f]),
                               analog_labels=data.analog_labels + LOAD_CELL_LABELS,
                               analog_units=data.analog_units + (LOAD_CELL_UNIT,) * len(LOAD_CELL_LABELS))


def read_load_cell(path: str | Path, frame_time_s: np.ndarray) -> np.ndarray:
    """(N, 3) load-cell force (N) at the frames ``frame_time_s`` (s), linearly interpolated.

    ``path``: a C3D file (by its suffix) with the analog channels :data:`LOAD_CELL_LABELS` in N,
    or a CSV file of columns :data:`LOAD_CELL_COLUMNS`.  The samples must cover the frames (to
    half a sample interval).  Every problem is an InvalidInputError naming the file, and the
    channel or column at fault.
    """
    path = Path(path)
    time_s, force_N = _read_c3d(path) if path.suffix.lower() == ".c3d" else _read_csv(path)
    t_frames = np.asarray(frame_time_s, dtype=float)
    if len(time_s) < 2 or np.any(np.diff(time_s) <= 0):
        raise InvalidInputError(f"{path} column time_s", "needs two samples or more at increasing times")
    half_s = 0.5 * (time_s[-1] - time_s[0]) / (len(time_s) - 1)
    if t_frames[0] < time_s[0] - half_s or t_frames[-1] > time_s[-1] + half_s:
        raise InvalidInputError(str(path), f"the load cell covers {time_s[0]:.4f}-{time_s[-1]:.4f} s but the "
                                           f"frames span {t_frames[0]:.4f}-{t_frames[-1]:.4f} s")
    return np.column_stack([np.interp(t_frames, time_s, force_N[:, k]) for k in range(3)])


def _force(force_N: np.ndarray, field: str) -> np.ndarray:
    f = np.asarray(force_N, dtype=float)
    if f.ndim != 2 or f.shape[1] != 3:
        raise InvalidInputError(field, f"must have shape (samples, 3), got {f.shape}")
    return f


def _finite(path: Path, names: tuple[str, ...], values: np.ndarray, what: str) -> None:
    bad = ~np.isfinite(values)
    if bad.any():
        row, k = (int(i) for i in np.argwhere(bad)[0])
        raise InvalidInputError(f"{path} {what} {names[k]}", f"non-finite value in sample {row}")


def _read_c3d(path: Path) -> tuple[np.ndarray, np.ndarray]:
    """(time (M,) s, force (M, 3) N) of the load-cell channels of a C3D file."""
    data = read_c3d(path)
    missing = [lab for lab in LOAD_CELL_LABELS if lab not in data.analog_labels]
    if missing:
        raise InvalidInputError(str(path), f"no load-cell channel {', '.join(missing)} (analog channels: "
                                           f"{', '.join(data.analog_labels) or 'none'})")
    cols = [data.analog_labels.index(lab) for lab in LOAD_CELL_LABELS]
    for lab, k in zip(LOAD_CELL_LABELS, cols):
        if data.analog_units[k] != LOAD_CELL_UNIT:
            raise InvalidInputError(f"{path} channel {lab}", f"in {data.analog_units[k] or 'no unit'!r}; the load "
                                                             f"cell's channels must be in {LOAD_CELL_UNIT}")
    force = np.asarray(data.analogs[:, cols], dtype=float)
    _finite(path, LOAD_CELL_LABELS, force, "channel")
    return data.start_s + np.arange(len(force)) / data.analog_rate_hz, force


def _read_csv(path: Path) -> tuple[np.ndarray, np.ndarray]:
    """(time (M,) s, force (M, 3) N) of a load-cell CSV file."""
    try:
        with path.open() as fh:
            header = tuple(h.strip() for h in fh.readline().split(","))
        table = np.loadtxt(path, delimiter=",", skiprows=1, ndmin=2)
    except OSError as exc:
        raise InvalidInputError(str(path), f"cannot read the load-cell file: {exc.strerror or exc}") from exc
    except ValueError as exc:
        raise InvalidInputError(str(path), f"not a table of numbers below its header: {exc}") from exc
    if header != LOAD_CELL_COLUMNS:
        raise InvalidInputError(str(path), f"the load cell's columns must be {', '.join(LOAD_CELL_COLUMNS)}, "
                                           f"got {', '.join(header)}")
    if table.shape[1] != len(LOAD_CELL_COLUMNS):
        raise InvalidInputError(str(path), f"{table.shape[1]} values a row for {len(LOAD_CELL_COLUMNS)} columns")
    _finite(path, LOAD_CELL_COLUMNS, table, "column")
    return table[:, 0], table[:, 1:]


__all__ = ["LOAD_CELL_COLUMNS", "LOAD_CELL_LABELS", "LOAD_CELL_UNIT", "read_load_cell", "with_load_cell",
           "write_load_cell_csv"]
