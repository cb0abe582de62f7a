"""CSV writers of trial data, in the layouts :mod:`cspine_pin.io` reads back.

A header row of column names (``time_s`` first), then one row per frame or sample; every file is
written atomically (:func:`cspine_pin.files.write_atomically`).
"""

from __future__ import annotations

from pathlib import Path
from typing import Sequence

import numpy as np

from ..emg import EmgRecording
from ..files import write_atomically
from ..model.range_of_motion import ROTATIONS
from .trial import Trial

#: Format of the time column: 0.1 µs, finer than one sample at any rate the readers take.
TIME_FORMAT = "%.7f"


def write_csv_table(path: str | Path, columns: Sequence[str], data: np.ndarray, fmt: str | Sequence[str]) -> None:
    """``data`` (rows, len(columns)) under a header of ``columns``, in ``fmt`` (numpy.savetxt's), atomically."""
    def write(tmp: str) -> None:
        np.savetxt(tmp, data, delimiter=",", header=",".join(columns), comments="", fmt=fmt)
    write_atomically(Path(path), write)


def write_angles_csv(path: str | Path, trial: Trial) -> None:
    """The trial's head-thorax angles as CSV: ``time_s`` and ``<angle>_deg`` columns (read_angles_csv's header)."""
    data = np.column_stack([trial.time_s, trial.angles_deg])
    write_csv_table(path, ("time_s",) + tuple(f"{a}_deg" for a in ROTATIONS), data, (TIME_FORMAT,) + ("%.9f",) * 3)


def write_emg_csv(path: str | Path, recording: EmgRecording) -> None:
    """Raw EMG as CSV: ``time_s`` and one column per channel (read_emg_csv's header), 9 significant digits."""
    data = np.column_stack([recording.time_s, recording.samples])
    write_csv_table(path, ("time_s",) + recording.channels, data, (TIME_FORMAT,) + ("%.9g",) * len(recording.channels))


__all__ = ["write_angles_csv", "write_csv_table", "write_emg_csv"]
