"""Trials and their files: the :class:`Trial`, CSV and C3D readers and writers, marker sets and
marker gaps, a trial from its files by keyword."""

from .c3d import (C3dData, emg_from_c3d, markers_from_c3d, read_c3d, trial_from_c3d, trial_to_c3d, write_c3d,
                  write_trial_c3d)
from .gaps import MarkerGap
from .opensim_files import read_motion, read_storage, write_storage
from .marker_sets import MarkerSet, builtin_marker_sets, parse_markers, read_marker_set, resolve_markers
from .tables import (THESIS_ANGLES_COLUMNS, THESIS_ANGLES_RATE_HZ, THESIS_EMG_RATE_HZ, read_angles_csv,
                     read_emg_csv, read_trial_csv, thesis_emg_channels)
from .trial import Subject, Trial
from .trial_files import EMG_UNIT_OPTIONS, read_trial_files

__all__ = [
    "C3dData", "EMG_UNIT_OPTIONS", "MarkerGap", "MarkerSet", "Subject", "THESIS_ANGLES_COLUMNS",
    "THESIS_ANGLES_RATE_HZ", "THESIS_EMG_RATE_HZ", "Trial", "builtin_marker_sets", "emg_from_c3d", "markers_from_c3d",
    "parse_markers", "read_angles_csv", "read_c3d", "read_emg_csv", "read_marker_set", "read_motion", "read_storage",
    "read_trial_csv",
    "read_trial_files", "resolve_markers", "thesis_emg_channels", "trial_from_c3d", "trial_to_c3d", "write_c3d",
    "write_storage", "write_trial_c3d",
]
