"""Synthetic trials as the files a laboratory hands over, with their manifests.

C3D (markers in mm, EMG and the load cell as analog channels) or CSV (angles, EMG, load cell;
header ``time_s`` + named columns), written by the writers of :mod:`cspine_pin.io` and read back by
the same readers as a user's files (:func:`cspine_pin.io.manifest.load_trial`), and a
``manifest.csv`` (``mvc_manifest.csv`` for MVC trials) in the one manifest format
(:mod:`cspine_pin.io.manifest`, ``docs/manifest.md``) for batch runs.
"""

from __future__ import annotations

from pathlib import Path
from typing import Iterable

from ...exceptions import InvalidInputError
from ...io.csv_writers import write_angles_csv, write_emg_csv
from ...io.load_cell import with_load_cell, write_load_cell_csv
from ...io.manifest import TrialSpec, number_text, write_manifest
from ...io import trial_to_c3d, write_c3d
from ...io.trial import Subject, Trial
from .protocol import EMG_RATE_HZ, RATE_HZ
from .trials import SyntheticMve, SyntheticTrial

FORMATS: tuple[str, ...] = ("c3d", "csv")
#: The manifests :func:`write` writes: posture trials, and MVC trials (with their load cell).
MANIFEST_FILE = "manifest.csv"
MVC_MANIFEST_FILE = "mvc_manifest.csv"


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
    """The trial's files: {"c3d", "angles", "emg", "force"} (None where the format has none)."""
    stem = st.name[len(st.subject_id) + 1:] if st.name.startswith(st.subject_id + "_") else st.name
    if fmt == "csv":
        out = {"angles": directory / f"{stem}_angles.csv", "emg": directory / f"{stem}_emg.csv", "c3d": None,
               "force": None}
        write_angles_csv(out["angles"], st.trial)
        write_emg_csv(out["emg"], st.trial.emg)
        if st.load_cell_N is not None:
            out["force"] = directory / f"{stem}_force.csv"
            write_load_cell_csv(out["force"], st.load_cell_N, EMG_RATE_HZ)
        return out
    data = trial_to_c3d(st.trial)
    out = {"c3d": directory / f"{stem}.c3d", "angles": None, "emg": None, "force": None}
    if st.load_cell_N is not None:
        data = with_load_cell(data, st.load_cell_N)
        out["force"] = out["c3d"]
    write_c3d(out["c3d"], data)
    return out


def _spec(st: SyntheticTrial, paths: dict[str, Path | None], mve: tuple[Path, ...]) -> TrialSpec:
    """The manifest row of a written trial: its files, the subject, the hold and the conditions."""
    subject = st.trial.subject
    conditions = {"subject": st.subject_id, "helmet": st.helmet, "percentile": number_text(subject.percentile),
                  "sex": subject.sex, "posture": st.posture, "repetition": str(st.repetition)}
    load: dict[str, object] = {}
    if st.kind == "mvc":
        conditions["exertion"] = st.exertion
        load = dict(force=paths["force"], force_frame="skull",
                    load_point_in_skull_m=tuple(float(x) for x in st.load_point_in_skull_m))
    # a C3D file carries its own rates (and the manifest refuses rates beside one)
    rates = {} if paths["c3d"] else dict(angles_rate=float(st.trial.rate_hz), emg_rate=float(st.trial.emg.rate_hz))
    return TrialSpec(trial=st.name, c3d=paths["c3d"], angles=paths["angles"], emg=paths["emg"], mve=mve, **load,
                     **rates, helmet=st.helmet, percentile=subject.percentile, sex=subject.sex,
                     hold_start_s=float(st.hold_window_s[0]), hold_end_s=float(st.hold_window_s[1]),
                     conditions=conditions)


def write(out_dir: str | Path, trials: Iterable[SyntheticTrial], *, format: str = "c3d", manifests: bool = True,
          written: dict[tuple[str, str], Path] | None = None) -> list[TrialSpec]:
    """Write trials (and, once per subject, their MVE trials) and the manifests; return their rows.

    Layout: ``<out_dir>/<subject>/<posture>_<helmet>_<rep>.c3d`` (CSV: ``..._angles.csv`` and
    ``..._emg.csv``), MVE trials in ``<out_dir>/<subject>/mve/``, MVC trials as
    ``mvc_<exertion>_<helmet>_<rep>`` with the load cell in the C3D (analog
    :data:`cspine_pin.io.load_cell.LOAD_CELL_LABELS`, N) or in ``..._force.csv``.
    ``manifest.csv`` lists the posture trials, ``mvc_manifest.csv`` the MVC trials (each written
    only when there are such trials; a second call into the same directory replaces them).  Every
    file is written atomically.

    Args:
        out_dir: the output directory (created).
        trials: synthetic trials, e.g. ``subject.protocol(...)`` (consumed one at a time).
        format: ``"c3d"`` or ``"csv"``.
        manifests: write manifest.csv / mvc_manifest.csv (False: a caller writing trials in
            parallel writes one manifest of all the rows itself,
            :func:`cspine_pin.io.manifest.write_manifest`).
        written: MVE files already written, by (subject, MVE name): shared across calls so that
            a process writing one trial at a time writes each MVE trial once.

    Returns the trials' manifest rows (:class:`~cspine_pin.io.manifest.TrialSpec`, paths absolute),
    what :func:`cspine_pin.io.manifest.read_manifest` reads back from the manifests.
    """
    if format not in FORMATS:
        raise InvalidInputError("format", f"must be one of {', '.join(FORMATS)}, got {format!r}")
    out = Path(out_dir).resolve()
    specs: list[TrialSpec] = []
    written = {} if written is None else written
    for st in trials:
        directory = out / st.subject_id
        mve_paths = []
        for m in st.mve:
            key = (st.subject_id, m.name)
            if key not in written:
                written[key] = _write_mve(directory / "mve", m, format, st.trial.subject)
            mve_paths.append(written[key])
        specs.append(_spec(st, _write_trial(directory, st, format), tuple(mve_paths)))
    if manifests:
        for name, rows in ((MANIFEST_FILE, [s for s in specs if s.force is None]),
                           (MVC_MANIFEST_FILE, [s for s in specs if s.force is not None])):
            if rows:
                write_manifest(out / name, rows)
    return specs


__all__ = ["FORMATS", "write"]
