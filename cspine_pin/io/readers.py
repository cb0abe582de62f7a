"""Reading and writing trials: CSV files and C3D (through ezc3d).

CSV.  A file either carries a header naming its columns or is headerless, its column order and
rate then given explicitly (``angles_columns``, ``emg_channels``, ``angles_rate``, ``emg_rate``:
the future CLI options ``--angles-columns`` etc.).  The defaults are the thesis's own headerless
files (§4.2.1): angle files ordered lateral bending, axial rotation, flexion, in degrees, left
bending, left rotation and flexion positive, at 50 Hz; EMG files with the ten channels R_LS, L_LS,
R_CES, L_CES, R_SPL, L_SPL, R_SCM, L_SCM, R_UT, L_UT at 1500 Hz.  A time column (``time_s`` or
``time``, in s) is used when present; given with a rate, the two must agree.

C3D.  :func:`read_c3d` returns points, analog channels, labels, rates and units as stored;
:func:`trial_from_c3d` turns the §4.2.1 markers and the EMG channels into a :class:`Trial`;
:func:`write_c3d` writes (atomically: a failed write leaves no file) so that synthetic trials
round-trip.  C3D stores 4-byte floats, so values round-trip exactly when they are float32.
"""

from __future__ import annotations

import dataclasses
import struct
from pathlib import Path
from typing import Any, Iterable, Mapping, Sequence

import numpy as np

from ..files import write_atomically
from ..emg import EMG_UNITS, EmgMap, EmgRecording
from ..exceptions import InvalidInputError
from ..model.kinematics import validate_rate
from .trial import (ANGLE_NAMES, HEAD_MARKERS, MARKERS, THORAX_MARKERS, Subject, Trial, markers_from_rotations,
                    time_base)

#: The thesis's headerless angle files (§4.2.1).
THESIS_ANGLES_COLUMNS: tuple[str, ...] = ("lateral_bending", "axial_rotation", "flexion")
THESIS_ANGLES_RATE_HZ = 50.0
THESIS_EMG_RATE_HZ = 1500.0
TIME_COLUMN = "time_s"
SKIP_COLUMN = "skip"
POINT_UNITS_TO_M = {"mm": 1e-3, "cm": 1e-2, "m": 1.0}
#: The C3D parameter group holding this project's trial description.
C3D_GROUP = "CSPINE"
C3D_SUBJECT_KEYS = ("helmet", "percentile", "sex")


def thesis_emg_channels() -> tuple[str, ...]:
    """Column order of the thesis's headerless EMG files: the channels of the default map."""
    return EmgMap.default().channels


# --- CSV ------------------------------------------------------------------------------------------
def _read_table(path: str | Path) -> tuple[list[str] | None, np.ndarray]:
    """(header names or None, (rows, columns) floats) of a delimited text file."""
    path = Path(path)
    try:
        text = path.read_text()
    except OSError as exc:
        raise InvalidInputError(str(path), f"cannot read: {exc.strerror or exc}") from exc
    lines = [ln for ln in text.splitlines() if ln.strip() and not ln.lstrip().startswith("#")]
    if not lines:
        raise InvalidInputError(str(path), "the file holds no data")
    first = lines[0]
    delimiter = "," if "," in first else "\t" if "\t" in first else ";" if ";" in first else None
    tokens = [t.strip() for t in (first.split(delimiter) if delimiter else first.split())]
    header = None
    try:
        [float(t) for t in tokens]
    except ValueError:
        header, lines = tokens, lines[1:]
    if not lines:
        raise InvalidInputError(str(path), "the file has a header but no data rows")
    try:
        data = np.loadtxt(lines, delimiter=delimiter, ndmin=2)
    except ValueError as exc:
        raise InvalidInputError(str(path), f"cannot parse the data rows: {exc}") from exc
    if header is not None and data.shape[1] != len(header):
        raise InvalidInputError(str(path), f"the header names {len(header)} columns, the rows have {data.shape[1]}")
    return header, data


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
    header, data = _read_table(path)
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
        raise InvalidInputError(str(path), f"non-finite angle in row {int(np.argmax(bad))}")
    rate = angles_rate if (angles_rate is not None or t is not None) else THESIS_ANGLES_RATE_HZ
    time_s, rate_hz = time_base(len(angles), rate, t, field="angles_rate")
    trial_fields.setdefault("name", str(path))
    return Trial.from_angles(angles, rate_hz, time_s=time_s, **trial_fields)


def read_emg_csv(path: str | Path, *, emg_channels: Sequence[str] | None = None, emg_rate: float | None = None,
                 emg_units: str = "mV", exclude_channels: Iterable[str] = ()) -> EmgRecording:
    """An :class:`EmgRecording` from a CSV file, one column per channel.

    Args:
        path: the file.  With a header, its names are the channel names (and ``time_s``/``time``).
        emg_channels: the name of every column in order (``time_s`` and ``skip`` allowed);
            overrides the header.  Headerless default: the thesis's ten channels.
        emg_rate: sampling rate in Hz.  Headerless default without a time column: 1500 Hz.
        emg_units: ``"mV"`` etc., or ``"fraction_mve"``/``"percent_mve"`` for normalised EMG.
        exclude_channels: unusable channels to drop (their muscles then follow the undriven rule).
    """
    path = Path(path)
    header, data = _read_table(path)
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
                                   units=emg_units, exclude_channels=exclude_channels, name=str(path))


def read_trial_csv(angles_path: str | Path, emg_path: str | Path | None = None,
                   mve_paths: Sequence[str | Path] = (), *, angles_columns: Sequence[str] | None = None,
                   angles_rate: float | None = None, emg_channels: Sequence[str] | None = None,
                   emg_rate: float | None = None, emg_units: str = "mV", exclude_channels: Iterable[str] = (),
                   **trial_fields: Any) -> Trial:
    """A :class:`Trial` from an angle file, an EMG file and the subject's MVE files (same layout).

    The reader arguments are those of :func:`read_angles_csv` and :func:`read_emg_csv`; the MVE
    files are read with the EMG file's ``emg_channels``, ``emg_rate``, units and exclusions.
    """
    exclude = list(exclude_channels)
    emg = mve = None
    if emg_path is not None:
        emg = read_emg_csv(emg_path, emg_channels=emg_channels, emg_rate=emg_rate, emg_units=emg_units,
                           exclude_channels=exclude)
        mve = tuple(read_emg_csv(p, emg_channels=emg_channels, emg_rate=emg_rate, emg_units=emg_units,
                                 exclude_channels=exclude) for p in mve_paths)
    elif mve_paths:
        raise InvalidInputError("mve_paths", "MVE files without an EMG file")
    return read_angles_csv(angles_path, angles_columns=angles_columns, angles_rate=angles_rate, emg=emg,
                           mve=mve or (), **trial_fields)


# --- C3D ------------------------------------------------------------------------------------------
@dataclasses.dataclass(frozen=True, repr=False)
class C3dData:
    """The content of a C3D file that trials use.

    Attributes:
        points: (N, P, 3) point trajectories in ``point_units``; NaN where a point is invalid.
        point_labels: P labels.
        point_rate_hz: frame rate of the points.
        point_units: ``"mm"`` (the C3D default), ``"cm"`` or ``"m"``.
        analogs: (M, A) analog samples, M = N × analog_rate_hz / point_rate_hz.
        analog_labels, analog_units: A labels and units.
        analog_rate_hz: analog sampling rate.
        first_frame: index of the first frame (0-based), so the data start at first_frame / rate.
        subject: the trial's helmet, percentile and sex, kept in the file's CSPINE parameter group
            (``{"helmet": str, "percentile": float, "sex": str}``, any of them), so that a trial
            written by this project reads back whole.
        name: the file it was read from, for messages.
    """

    points: np.ndarray
    point_labels: tuple[str, ...]
    point_rate_hz: float
    analogs: np.ndarray
    analog_labels: tuple[str, ...]
    analog_rate_hz: float
    point_units: str = "mm"
    analog_units: tuple[str, ...] = ()
    first_frame: int = 0
    subject: Mapping[str, Any] = dataclasses.field(default_factory=dict)
    name: str = ""

    @property
    def n_frames(self) -> int:
        return self.points.shape[0]

    @property
    def start_s(self) -> float:
        return self.first_frame / self.point_rate_hz

    def __repr__(self) -> str:
        return (f"C3dData({len(self.point_labels)} points x {self.n_frames} frames at {self.point_rate_hz:g} Hz "
                f"({self.point_units}), {len(self.analog_labels)} analog channels x {self.analogs.shape[0]} samples "
                f"at {self.analog_rate_hz:g} Hz)")


def _raw_c3d_header(path: Path) -> dict[str, int]:
    """Frames, sizes and data start from the file's own header (ezc3d rewrites its copy on read)."""
    size = path.stat().st_size
    with path.open("rb") as fh:
        head = fh.read(512)
        if len(head) < 512 or head[1] != 0x50:
            raise InvalidInputError(str(path), f"not a C3D file, or truncated in its header ({size} bytes)")
        fh.seek((head[0] - 1) * 512)
        param = fh.read(4)
    if len(param) < 4 or param[3] not in (84, 85, 86):
        raise InvalidInputError(str(path), "not a C3D file, or truncated before its parameter section")
    endian = ">" if param[3] == 86 else "<"        # 84 Intel, 85 DEC (both little-endian), 86 MIPS
    n_points, n_analog, first, last = struct.unpack(endian + "4H", head[2:10])
    (data_start,) = struct.unpack(endian + "H", head[16:18])
    return {"size": size, "n_points": n_points, "analog_per_frame": n_analog, "first": first, "last": last,
            "data_start": data_start}


def read_c3d(path: str | Path) -> C3dData:
    """Points, analog channels, labels, rates and units of a C3D file, as stored.

    A truncated or malformed file is an InvalidInputError naming the file: ezc3d silently reads
    a file cut inside its data as a shorter one, so the file size is checked against its header.
    """
    import ezc3d

    path = Path(path)
    if not path.is_file():
        raise InvalidInputError(str(path), "no such file")
    raw = _raw_c3d_header(path)
    try:
        c = ezc3d.c3d(str(path))
    except Exception as exc:          # ezc3d raises RuntimeError, OSError, ValueError on bad files
        raise InvalidInputError(str(path), f"not a readable C3D file: {exc}") from exc
    p = c["parameters"]
    scale = float(p["POINT"]["SCALE"]["value"][0]) if "SCALE" in p["POINT"] else -1.0
    bytes_per_value = 4 if scale < 0 else 2
    n_frames = max(raw["last"] - raw["first"] + 1, 0)
    frame_bytes = (4 * raw["n_points"] + raw["analog_per_frame"]) * bytes_per_value
    needed = (raw["data_start"] - 1) * 512 + n_frames * frame_bytes
    points = np.asarray(c["data"]["points"], dtype=float)
    if raw["size"] < needed or points.shape[2] < n_frames:
        raise InvalidInputError(str(path), f"truncated: {raw['size']} bytes, but the header announces {n_frames} "
                                           f"frames, {needed} bytes")
    point_rate = float(p["POINT"]["RATE"]["value"][0])
    analogs = np.asarray(c["data"]["analogs"], dtype=float)
    analog_labels = tuple(s.strip() for s in p["ANALOG"]["LABELS"]["value"]) if "ANALOG" in p else ()
    analog_rate = float(p["ANALOG"]["RATE"]["value"][0]) if analog_labels else point_rate
    analog_units = tuple(s.strip() for s in p["ANALOG"].get("UNITS", {}).get("value", [])) if analog_labels else ()
    samples = analogs[0].T if analogs.size else np.zeros((0, 0))
    if analog_labels and len(samples) != points.shape[2] * round(analog_rate / point_rate):
        raise InvalidInputError(str(path), f"{len(samples)} analog samples for {points.shape[2]} frames: the analog "
                                           f"rate {analog_rate:g} Hz disagrees with the point rate {point_rate:g} Hz")
    units = p["POINT"].get("UNITS", {}).get("value", ["mm"])
    info: dict[str, Any] = {}
    group = p.get(C3D_GROUP, {})
    for key in ("helmet", "sex"):
        if key.upper() in group and len(group[key.upper()]["value"]):
            info[key] = str(group[key.upper()]["value"][0]).strip()
    if "PERCENTILE" in group and len(group["PERCENTILE"]["value"]):
        info["percentile"] = float(group["PERCENTILE"]["value"][0])
    return C3dData(np.transpose(points[:3], (2, 1, 0)), tuple(s.strip() for s in p["POINT"]["LABELS"]["value"]),
                   point_rate, samples, analog_labels, analog_rate, (units[0].strip() if units else "mm") or "mm",
                   analog_units + ("",) * (len(analog_labels) - len(analog_units)),
                   int(c["header"]["points"]["first_frame"]), info, str(path))


def _check_c3d(data: C3dData) -> tuple[np.ndarray, np.ndarray, int]:
    pts = np.asarray(data.points, dtype=float)
    an = np.asarray(data.analogs, dtype=float)
    if pts.ndim != 3 or pts.shape[2] != 3:
        raise InvalidInputError("points", f"must have shape (frames, points, 3), got {pts.shape}")
    if pts.shape[1] != len(data.point_labels):
        raise InvalidInputError("point_labels", f"{len(data.point_labels)} labels for {pts.shape[1]} points")
    n = pts.shape[0]
    if n < 1:
        raise InvalidInputError("points", "a C3D needs at least one frame")
    for labels, kind in ((data.point_labels, "point_labels"), (data.analog_labels, "analog_labels")):
        dup = sorted({x for x in labels if list(labels).count(x) > 1})
        if dup or not all(isinstance(x, str) and x.strip() for x in labels):
            raise InvalidInputError(kind, f"labels must be unique, non-empty strings (duplicates: {dup})")
    rate = validate_rate(data.point_rate_hz, "point_rate_hz")
    for j, label in enumerate(data.point_labels):
        bad = ~np.all(np.isfinite(pts[:, j]), axis=1)
        if bad.any():
            raise InvalidInputError(label, f"point {label} is non-finite in frame {int(np.argmax(bad))}")
    if data.point_units not in POINT_UNITS_TO_M:
        raise InvalidInputError("point_units", f"must be one of {', '.join(POINT_UNITS_TO_M)}, got {data.point_units!r}")
    ratio = 1
    if data.analog_labels:
        arate = validate_rate(data.analog_rate_hz, "analog_rate_hz")
        ratio = int(round(arate / rate))
        if ratio < 1 or abs(ratio * rate - arate) > 1e-9 * arate:
            raise InvalidInputError("analog_rate_hz", f"{arate:g} Hz must be a whole multiple of the point rate {rate:g} Hz")
        if an.ndim != 2 or an.shape != (n * ratio, len(data.analog_labels)):
            raise InvalidInputError("analogs", f"need shape ({n * ratio}, {len(data.analog_labels)}) for {n} frames at "
                                               f"{ratio} samples a frame, got {an.shape}")
        for j, label in enumerate(data.analog_labels):
            bad = ~np.isfinite(an[:, j])
            if bad.any():
                raise InvalidInputError(label, f"analog channel {label} is non-finite at sample {int(np.argmax(bad))}")
        if data.analog_units and len(data.analog_units) != len(data.analog_labels):
            raise InvalidInputError("analog_units", f"{len(data.analog_units)} units for {len(data.analog_labels)} channels")
    unknown = set(data.subject) - set(C3D_SUBJECT_KEYS)
    if unknown:
        raise InvalidInputError("subject", f"unknown keys {', '.join(sorted(unknown))}; keys: {', '.join(C3D_SUBJECT_KEYS)}")
    if int(data.first_frame) != data.first_frame or data.first_frame < 0:
        raise InvalidInputError("first_frame", f"must be a whole number >= 0, got {data.first_frame!r}")
    limit = float(np.finfo(np.float32).max)
    if (pts.size and np.abs(pts).max() > limit) or (an.size and np.abs(an).max() > limit):
        raise InvalidInputError("points", "values beyond the 4-byte float range of C3D")
    return pts, an, ratio


def write_c3d(path: str | Path, data: C3dData) -> None:
    """Write ``data`` as a C3D file (4-byte floats, Intel), atomically.

    Everything is checked before anything is written, and the file is written to a temporary
    name and renamed, so an error never leaves a partial or stale file behind.
    """
    import ezc3d

    pts, an, ratio = _check_c3d(data)
    path = Path(path)
    c = ezc3d.c3d()
    c["parameters"]["POINT"]["RATE"]["value"] = [float(data.point_rate_hz)]
    c["parameters"]["POINT"]["LABELS"]["value"] = list(data.point_labels)
    block = np.ones((4, pts.shape[1], pts.shape[0]))
    block[:3] = np.transpose(pts, (2, 1, 0))
    c["data"]["points"] = block
    c.add_parameter("POINT", "UNITS", data.point_units)
    if data.analog_labels:
        c["parameters"]["ANALOG"]["RATE"]["value"] = [float(data.analog_rate_hz)]
        c["parameters"]["ANALOG"]["LABELS"]["value"] = list(data.analog_labels)
        c["parameters"]["ANALOG"]["UNITS"]["value"] = list(data.analog_units or ("",) * len(data.analog_labels))
        c["data"]["analogs"] = an.T[None]
    c["header"]["points"]["first_frame"] = int(data.first_frame)
    for key, value in data.subject.items():
        c.add_parameter(C3D_GROUP, key.upper(), [float(value)] if key == "percentile" else str(value))
    # ezc3d appends ".c3d" to a name that lacks it: give the temporary name that ending.
    write_atomically(path, c.write, suffix=".tmp.c3d")


def markers_from_c3d(source: str | Path | C3dData, marker_labels: Mapping[str, str] | None = None) -> dict[str, np.ndarray]:
    """The §4.2.1 markers of a C3D file, ``{role: (N, 3) in m}``.

    ``marker_labels`` maps roles (:data:`cspine_pin.io.trial.MARKERS`) to the file's point labels;
    by default the labels are the role names, as :func:`write_trial_c3d` writes them.
    """
    data = source if isinstance(source, C3dData) else read_c3d(source)
    where = data.name or "c3d"
    labels = {**{r: r for r in MARKERS}, **dict(marker_labels or {})}
    unknown = set(labels) - set(MARKERS)
    if unknown:
        raise InvalidInputError("marker_labels", f"unknown roles {', '.join(sorted(unknown))}; roles: {', '.join(MARKERS)}")
    scale = POINT_UNITS_TO_M.get(data.point_units)
    if scale is None:
        raise InvalidInputError(f"{where}: POINT:UNITS", f"unknown point units {data.point_units!r}")
    markers = {}
    for role in THORAX_MARKERS + HEAD_MARKERS:
        label = labels[role]
        if label not in data.point_labels:
            raise InvalidInputError(f"{where}[{label}]", f"no point {label!r} for the {role} marker; points: "
                                                         f"{', '.join(data.point_labels) or 'none'}")
        p = data.points[:, data.point_labels.index(label)] * scale
        gaps = ~np.all(np.isfinite(p), axis=1)
        if gaps.any():
            raise InvalidInputError(f"{where}[{label}]", f"the {role} marker is missing in {int(gaps.sum())} frames, "
                                                         f"from frame {int(np.argmax(gaps))}; fill the gaps first")
        markers[role] = p
    return markers


def trial_from_c3d(source: str | Path | C3dData, *, marker_labels: Mapping[str, str] | None = None,
                   emg_channels: Sequence[str] | None = None, emg_units: str | None = None,
                   exclude_channels: Iterable[str] = (), mve: Sequence[EmgRecording] = (),
                   **trial_fields: Any) -> Trial:
    """A :class:`Trial` from the §4.2.1 markers and EMG channels of a C3D file.

    Args:
        source: a C3D path or :class:`C3dData`.
        marker_labels: role → point label (see :func:`markers_from_c3d`).
        emg_channels: analog labels to read as EMG channels, in order (default: the channels of
            the default map; ``()`` for no EMG).  Other analog channels are ignored.
        emg_units: the EMG's units; default: ANALOG:UNITS of the file, which must then be one of
            :data:`cspine_pin.emg.EMG_UNITS`.
        exclude_channels: EMG channels to drop (they need not be in the file).
        mve: the subject's MVE recordings (see :func:`emg_from_c3d`).
        trial_fields: other :class:`Trial` fields (helmet, subject, external_*, name) and
            ``neutral_markers`` (e.g. ``markers_from_c3d("static.c3d")``) for
            :meth:`Trial.from_markers`.  Helmet and subject default to the file's CSPINE group.
    """
    data = source if isinstance(source, C3dData) else read_c3d(source)
    where = data.name or "c3d"
    markers = markers_from_c3d(data, marker_labels)
    channels = list(thesis_emg_channels() if emg_channels is None else emg_channels)
    emg = emg_from_c3d(data, channels, emg_units, exclude_channels, where) if channels else None
    trial_fields.setdefault("name", where)
    if "helmet" in data.subject:
        trial_fields.setdefault("helmet", data.subject["helmet"])
    if "percentile" in data.subject or "sex" in data.subject:
        trial_fields.setdefault("subject", Subject(data.subject.get("percentile", 50.0), data.subject.get("sex", "male")))
    return Trial.from_markers(markers, data.point_rate_hz, start_s=data.start_s, emg=emg, mve=tuple(mve),
                              **trial_fields)


def emg_from_c3d(source: str | Path | C3dData, emg_channels: Sequence[str] | None = None,
                 emg_units: str | None = None, exclude_channels: Iterable[str] = (), name: str | None = None) -> EmgRecording:
    """The EMG channels of a C3D file (a trial or an MVE trial) as an :class:`EmgRecording`."""
    data = source if isinstance(source, C3dData) else read_c3d(source)
    where = name or data.name or "c3d"
    exclude = list(exclude_channels)
    wanted = [c for c in (thesis_emg_channels() if emg_channels is None else emg_channels) if c not in exclude]
    for ch in wanted:
        if ch not in data.analog_labels:
            raise InvalidInputError(f"{where}[{ch}]", f"no analog channel {ch!r}; channels: "
                                                      f"{', '.join(data.analog_labels) or 'none'}")
    cols = [data.analog_labels.index(c) for c in wanted]
    if emg_units is None:
        found = {data.analog_units[i] for i in cols} if data.analog_units else {""}
        if len(found) != 1 or next(iter(found)) not in EMG_UNITS:
            raise InvalidInputError("emg_units", f"{where} gives EMG units {sorted(found)}; pass emg_units "
                                                 f"(one of {', '.join(EMG_UNITS)})")
        emg_units = next(iter(found))
    return EmgRecording(data.analogs[:, cols], tuple(wanted), data.analog_rate_hz, data.start_s, emg_units,
                        tuple(exclude), where)


def trial_to_c3d(trial: Trial, marker_labels: Mapping[str, str] | None = None) -> C3dData:
    """The C3D content of a trial: its markers (synthesised from its orientations if it has none:
    :func:`cspine_pin.io.trial.markers_from_rotations`, the thorax upright when only angles are known)
    in mm, and its EMG as analog channels, which must start with the frames and hold a whole
    number of samples per frame."""
    labels = {**{r: r for r in MARKERS}, **dict(marker_labels or {})}
    if trial.markers_m is not None:
        markers = trial.markers_m
    else:
        rh = trial.head_rotation if trial.head_rotation is not None else trial.rotation_head_in_thorax
        rt = trial.thorax_rotation if trial.thorax_rotation is not None else np.eye(3)
        markers = markers_from_rotations(rh, rt)
    pts = np.stack([markers[r] for r in MARKERS], axis=1) * 1000.0
    analogs, analog_labels, units, arate = np.zeros((0, 0)), (), (), trial.rate_hz
    if trial.emg is not None:
        e = trial.emg
        ratio = int(round(e.rate_hz / trial.rate_hz))
        if abs(e.start_s - trial.time_s[0]) > 0.5 / e.rate_hz:
            raise InvalidInputError("emg", f"starts at {e.start_s:g} s, the frames at {trial.time_s[0]:g} s: "
                                           "a C3D holds them on one clock")
        if e.n_samples != ratio * trial.n_frames:
            raise InvalidInputError("emg", f"{e.n_samples} samples; a C3D needs {ratio} per frame, "
                                           f"{ratio * trial.n_frames} for {trial.n_frames} frames")
        analogs, analog_labels, units, arate = e.samples, e.channels, (e.units,) * len(e.channels), e.rate_hz
    first = int(round(trial.time_s[0] * trial.rate_hz))
    if first < 0 or abs(first / trial.rate_hz - trial.time_s[0]) > 1e-6 / trial.rate_hz:
        raise InvalidInputError("time_s", f"a C3D starts on a whole frame >= 0; the trial starts at {trial.time_s[0]:g} s")
    subject = {"helmet": trial.helmet, "percentile": trial.subject.percentile, "sex": trial.subject.sex}
    return C3dData(pts, tuple(labels[r] for r in MARKERS), trial.rate_hz, analogs, tuple(analog_labels), arate,
                   "mm", tuple(units), first, subject)


def write_trial_c3d(path: str | Path, trial: Trial, marker_labels: Mapping[str, str] | None = None) -> None:
    """Write a trial (markers and EMG) as a C3D file that :func:`trial_from_c3d` reads back."""
    write_c3d(path, trial_to_c3d(trial, marker_labels))


__all__ = ["C3dData", "THESIS_ANGLES_COLUMNS", "THESIS_ANGLES_RATE_HZ", "THESIS_EMG_RATE_HZ",
           "emg_from_c3d", "markers_from_c3d", "read_angles_csv", "read_c3d", "read_emg_csv", "read_trial_csv", "thesis_emg_channels",
           "trial_from_c3d", "trial_to_c3d", "write_c3d", "write_trial_c3d"]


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


def read_trial_files(*, c3d: str | Path | None = None, neutral: str | Path | None = None,
                     angles: str | Path | None = None, emg: str | Path | None = None, mve: Sequence[str | Path] = (),
                     angles_rate: float | None = None, angles_columns: str | Sequence[str] | None = None,
                     emg_rate: float | None = None, emg_channels: str | Sequence[str] | None = None,
                     emg_units: str | None = None, exclude_channels: Iterable[str] = (), helmet: str | None = None,
                     percentile: float | None = None, sex: str | None = None, emg_required: bool = True) -> Trial:
    """A trial from its files, as ``cspine run`` and a batch manifest name them.

    Either a C3D file (markers, EMG and rates inside; ``neutral``: a static C3D trial whose
    markers define the neutral posture) or an angle file with an EMG file; ``mve``: the MVE
    files (C3D by suffix, else CSV in the EMG file's layout).  ``emg_units`` is ``percent``,
    ``fraction`` or ``raw`` (:data:`EMG_UNIT_OPTIONS`); list options take a sequence or a
    comma-separated text.  ``helmet``, ``percentile`` and ``sex`` override a C3D file's own.
    ``emg_required``: the solver needs EMG.  Errors name the keyword at fault.
    """
    from ..model.neck import validate_helmet

    channels = _names(emg_channels, "emg_channels")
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

    if c3d is not None:
        for field, value in (("angles", angles), ("emg", emg), ("angles_rate", angles_rate),
                             ("angles_columns", angles_columns), ("emg_rate", emg_rate)):
            if value is not None:
                raise InvalidInputError(field, "give either a C3D file or an angles file with an EMG file, not both")
        data = read_c3d(c3d)
        fields = subject_fields(dict(data.subject))
        if neutral is not None:
            fields["neutral_markers"] = markers_from_c3d(neutral)
        trial = trial_from_c3d(data, emg_channels=channels, emg_units=units, exclude_channels=exclude, **fields)
        if mve:
            if trial.emg is None:
                raise InvalidInputError("mve", f"{c3d} has no EMG to normalise")
            # the MVE files carry the units the trial's EMG was read in (the file's, or emg_units)
            trial = trial.replace(mve=_mve_files(mve, channels, None, trial.emg.units, exclude))
        return trial
    if neutral is not None:
        raise InvalidInputError("neutral", "applies to a C3D file (angle files hold head-thorax angles already)")
    if angles is None:
        raise InvalidInputError("angles", "required (or a C3D file)")
    if emg is None and emg_required:
        raise InvalidInputError("emg", "required by the EMG-assisted solvers (without EMG use static_optimization)")
    if emg is None and (mve or exclude or channels or units or emg_rate is not None):
        raise InvalidInputError("emg", "EMG options without an EMG file")
    trial = read_trial_csv(angles, emg, angles_columns=_names(angles_columns, "angles_columns"), angles_rate=angles_rate,
                           emg_channels=channels, emg_rate=emg_rate, emg_units=units or "mV", exclude_channels=exclude,
                           **subject_fields({"helmet": "none"}))
    if mve:
        trial = trial.replace(mve=_mve_files(mve, channels, emg_rate, trial.emg.units, exclude))
    return trial
