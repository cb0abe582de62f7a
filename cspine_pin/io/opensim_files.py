"""OpenSim motion and storage files (``.mot``, ``.sto``): trial kinematics in, results out.

An OpenSim storage file is a header of ``key=value`` lines (and an optional first line naming the
table) closed by ``endheader``, a row of tab-separated column labels starting with ``time``, then
one row per frame.  ``inDegrees=yes|no`` says the unit of the rotational coordinates; it is
required here, since a file in radians read as degrees would be a posture 57 times too small.

Reading (:func:`read_motion`), a file's columns become one of two kinds of kinematics:

* the exported model's own coordinates (``C5_C6_flexion``, or OpenSim's state labels
  ``/jointset/C5_C6/C5_C6_flexion/value``), read back directly as every level's angles (a
  ``Trial`` of joint angles, the posture itself); the translations, locked in the exported model,
  must be zero if present;
* head-thorax angles from another model's coordinates, by a coordinate map
  ``{flexion: column, lateral_bending: column, axial_rotation: column}``; a column written ``-name``
  enters with its sign turned (a model whose lateral bending is positive to the right).

Without a map, the exported model's coordinates are used when the file has all 24 rotations, else
columns named ``flexion``, ``lateral_bending`` and ``axial_rotation``.  Speeds and other columns are
ignored.  Errors name the file and the header field, column or line.

Writing (:func:`write_storage`): a table as OpenSim's storage format (version 1, ``inDegrees=no``),
which OpenSim reads as a ``TimeSeriesTable`` and plots.
"""

from __future__ import annotations

import dataclasses
from pathlib import Path
from typing import Mapping, Sequence

import numpy as np

from ..exceptions import InvalidInputError
from ..files import write_atomically
from ..model.opensim_model import coordinate_name
from ..names import LEVELS, ROTATIONS, TRANSLATIONS
from .trial import ANGLE_NAMES, Trial

#: The coordinate-map roles of head-thorax angles.
HEAD_THORAX_ROLES: tuple[str, ...] = ANGLE_NAMES
#: The precision values are written with: 17 significant digits read back to the same double.
VALUE_FORMAT = "%.17g"


#: The exported model's rotational and translational coordinates, levels top to bottom.
ROTATION_COORDINATES: tuple[str, ...] = tuple(coordinate_name(lvl, r) for lvl in LEVELS for r in ROTATIONS)
TRANSLATION_COORDINATES: tuple[str, ...] = tuple(coordinate_name(lvl, t) for lvl in LEVELS for t in TRANSLATIONS)
#: Largest translation (m) a motion of the exported model may hold: its translations are locked at zero.
TRANSLATION_TOLERANCE_M = 1e-9


@dataclasses.dataclass(frozen=True)
class Storage:
    """An OpenSim storage file as read: its header, column labels and values.

    Attributes:
        path: the file.
        header: the ``key=value`` lines (keys as written), and ``name`` for a first line without ``=``.
        labels: the column labels after ``time``.
        time_s: (N,) the time column.
        values: (N, len(labels)).
        in_degrees: the ``inDegrees`` field.
        header_lines: lines before the labels (the labels' line is header_lines + 1, 1-based).
    """

    path: Path
    header: Mapping[str, str]
    labels: tuple[str, ...]
    time_s: np.ndarray
    values: np.ndarray
    in_degrees: bool
    header_lines: int

    def column(self, label: str) -> np.ndarray:
        return self.values[:, self.labels.index(label)]


def _coordinate_label(label: str) -> str:
    """``/jointset/C5_C6/C5_C6_flexion/value`` → ``C5_C6_flexion`` (OpenSim's state labels); others as they are."""
    parts = label.strip("/").split("/")
    if label.startswith("/") and len(parts) >= 2 and parts[-1] == "value":
        return parts[-2]
    return label


def read_storage(path: str | Path) -> Storage:
    """Read an OpenSim ``.mot`` / ``.sto`` file (module docstring); InvalidInputError naming the field at fault."""
    path = Path(path)
    where = str(path)
    try:
        lines = path.read_text(encoding="utf-8-sig").splitlines()
    except OSError as exc:
        raise InvalidInputError(where, f"cannot read: {exc.strerror or exc}") from exc
    end = next((i for i, ln in enumerate(lines) if ln.strip().lower() == "endheader"), None)
    if end is None:
        raise InvalidInputError(where, "no 'endheader' line: not an OpenSim motion or storage file")
    header: dict[str, str] = {}
    for i, ln in enumerate(lines[:end]):
        if "=" in ln:
            key, _, value = ln.partition("=")
            header[key.strip()] = value.strip()
        elif ln.strip() and i == 0:
            header["name"] = ln.strip()
    fields = {k.lower(): v for k, v in header.items()}
    if "indegrees" not in fields:
        raise InvalidInputError(f"{where}: inDegrees", "the header does not say whether the angles are in degrees "
                                                       "(add 'inDegrees=yes' or 'inDegrees=no' before 'endheader')")
    unit = fields["indegrees"].lower()
    if unit not in ("yes", "no"):
        raise InvalidInputError(f"{where}: inDegrees", f"must be yes or no, got {fields['indegrees']!r}")
    body = [(i + 1, ln) for i, ln in enumerate(lines) if i > end and ln.strip()]
    if not body:
        raise InvalidInputError(where, "no column labels after 'endheader'")
    label_line, text = body[0]
    labels = [t.strip() for t in (text.split("\t") if "\t" in text else text.split())]
    if labels[0].lower() != "time":
        raise InvalidInputError(f"{where} line {label_line}", f"the first column must be 'time', got {labels[0]!r}")
    rows = []
    for line, ln in body[1:]:
        cells = ln.split()
        if len(cells) != len(labels):
            raise InvalidInputError(f"{where} line {line}", f"{len(cells)} values for {len(labels)} columns")
        try:
            row = [float(c) for c in cells]
        except ValueError:
            bad = next(k for k, c in enumerate(cells) if not _is_number(c))
            raise InvalidInputError(f"{where} line {line}, column {labels[bad]}", f"not a number: {cells[bad]!r}") from None
        if not all(np.isfinite(row)):
            bad = int(np.argmax(~np.isfinite(row)))
            raise InvalidInputError(f"{where} line {line}, column {labels[bad]}", f"non-finite value {cells[bad]!r}")
        rows.append(row)
    if not rows:
        raise InvalidInputError(where, "no data rows")
    data = np.array(rows)
    for key, size in (("nrows", len(rows)), ("ncolumns", len(labels))):
        if key in fields and fields[key].strip().isdigit() and int(fields[key]) != size:
            name = next(k for k in header if k.lower() == key)
            raise InvalidInputError(f"{where}: {name}", f"says {fields[key]} but the file has {size}")
    return Storage(path, header, tuple(labels[1:]), data[:, 0], data[:, 1:], unit == "yes", label_line - 1)


def _is_number(text: str) -> bool:
    try:
        float(text)
    except ValueError:
        return False
    return True


def parse_coordinate_map(columns: str | Sequence[str] | Mapping[str, str] | None,
                         field: str = "motion_columns") -> dict[str, str] | None:
    """A coordinate map ``{role: column}`` from ``ROLE=COLUMN`` items (text, comma- or ``;``-separated,
    or a sequence) or a mapping.  A role is ``flexion``, ``lateral_bending``, ``axial_rotation`` or
    one of the exported model's coordinates; a column may start with ``-`` (sign turned)."""
    if columns is None:
        return None
    if isinstance(columns, Mapping):
        items = list(columns.items())
    else:
        parts = columns.replace(";", ",").split(",") if isinstance(columns, str) else list(columns)
        items = []
        for part in parts:
            role, eq, column = part.partition("=")
            if not eq or not role.strip() or not column.strip():
                raise InvalidInputError(field, f"expected ROLE=COLUMN, got {part.strip()!r}")
            items.append((role, column))
    out: dict[str, str] = {}
    known = HEAD_THORAX_ROLES + ROTATION_COORDINATES
    for role, column in items:
        role, column = role.strip(), column.strip()
        if role not in known:
            raise InvalidInputError(field, f"unknown coordinate {role!r}; known: {', '.join(HEAD_THORAX_ROLES)} "
                                           "(head-thorax angles) or the exported model's rotations "
                                           f"({ROTATION_COORDINATES[0]} ... {ROTATION_COORDINATES[-1]})")
        if role in out:
            raise InvalidInputError(field, f"{role} mapped twice")
        out[role] = column
    head = [r for r in out if r in HEAD_THORAX_ROLES]
    if head and len(head) != len(out):
        raise InvalidInputError(field, "map either head-thorax angles or the exported model's coordinates, not both")
    if head and len(head) != len(HEAD_THORAX_ROLES):
        missing = [r for r in HEAD_THORAX_ROLES if r not in out]
        raise InvalidInputError(field, f"no column for {', '.join(missing)}: map all three head-thorax angles")
    return out


def _columns(storage: Storage, mapping: Mapping[str, str], field: str) -> np.ndarray:
    """(N, roles) the mapped columns in degrees, signs applied; errors name the file and the column."""
    by_label = {_coordinate_label(lbl): k for k, lbl in enumerate(storage.labels)}
    out = np.empty((len(storage.time_s), len(mapping)))
    for j, (role, column) in enumerate(mapping.items()):
        sign = -1.0 if column.startswith("-") else 1.0
        name = column[1:] if sign < 0 else column
        if name not in by_label:
            raise InvalidInputError(f"{storage.path}: column {name}",
                                    f"not in the file ({field} {role}={column}); columns: {', '.join(storage.labels)}")
        out[:, j] = sign * storage.values[:, by_label[name]]
    return out if storage.in_degrees else np.degrees(out)


def motion_kinematics(storage: Storage, columns: Mapping[str, str] | None = None,
                      field: str = "motion_columns") -> tuple[str, np.ndarray]:
    """(kind, angles) of a storage file: ``("joint_angles", (N, 8, 3))`` or ``("angles", (N, 3))``, degrees.

    ``columns``: a coordinate map (:func:`parse_coordinate_map`); None chooses as the module docstring says.
    """
    coordinates = {_coordinate_label(lbl) for lbl in storage.labels}
    if columns is None:
        if all(c in coordinates for c in ROTATION_COORDINATES):
            columns = {c: c for c in ROTATION_COORDINATES}
        elif all(r in coordinates for r in HEAD_THORAX_ROLES):
            columns = {r: r for r in HEAD_THORAX_ROLES}
        else:
            missing = [c for c in ROTATION_COORDINATES if c not in coordinates]
            raise InvalidInputError(f"{storage.path}: {missing[0]}",
                                    f"no column for {len(missing)} of the exported model's 24 rotations "
                                    f"({', '.join(missing[:3])}{', ...' if len(missing) > 3 else ''}) nor "
                                    f"{', '.join(HEAD_THORAX_ROLES)}; map the file's columns with {field} "
                                    "(flexion=COLUMN,lateral_bending=COLUMN,axial_rotation=COLUMN)")
    if set(columns) <= set(HEAD_THORAX_ROLES):
        return "angles", _columns(storage, {r: columns[r] for r in HEAD_THORAX_ROLES}, field)
    mapping = {c: columns.get(c, c) for c in ROTATION_COORDINATES}
    angles = _columns(storage, mapping, field).reshape(-1, len(LEVELS), len(ROTATIONS))
    for k, label in enumerate(storage.labels):
        name = _coordinate_label(label)
        if name in TRANSLATION_COORDINATES:
            worst = float(np.abs(storage.values[:, k]).max())
            if worst > TRANSLATION_TOLERANCE_M:
                raise InvalidInputError(f"{storage.path}: column {label}",
                                        f"{worst:g} m: the exported model's translations are locked at zero "
                                        "(its joints' generalized forces on them are the joint forces)")
    return "joint_angles", angles


def read_motion(path: str | Path, columns: str | Sequence[str] | Mapping[str, str] | None = None, *,
                field: str = "motion_columns", **trial_fields) -> Trial:
    """A trial's kinematics from an OpenSim ``.mot`` / ``.sto`` file (module docstring).

    Args:
        path: the file.
        columns: the coordinate map (:func:`parse_coordinate_map`), or None.
        field: the option's name in error messages (``--motion-columns``, a manifest column).
        trial_fields: the Trial's other fields (emg, mve, helmet, subject, name, ...).
    Returns a :class:`Trial` of joint angles (the exported model's coordinates) or of head-thorax
    angles, on the file's time column.
    """
    mapping = parse_coordinate_map(columns, field)
    storage = read_storage(path)
    kind, angles = motion_kinematics(storage, mapping, field)
    trial_fields.setdefault("name", Path(path).stem)
    build = Trial.from_joint_angles if kind == "joint_angles" else Trial.from_angles
    try:
        return build(angles, time_s=storage.time_s, **trial_fields)
    except InvalidInputError as exc:
        if exc.field != "time_s":
            raise
        raise InvalidInputError(f"{storage.path}: time", exc.problem) from exc


def write_storage(path: str | Path, time_s: np.ndarray, columns: Mapping[str, np.ndarray], *, name: str = "cspine",
                  in_degrees: bool = False) -> None:
    """Write a table (``{label: (N,) values}`` on ``time_s``) as an OpenSim storage file, atomically.

    Version 1 of the format, values with 17 significant digits (NaN as ``NaN``, which OpenSim reads).
    """
    t = np.asarray(time_s, dtype=float)
    labels = list(columns)
    for label in labels:
        if not label or any(c.isspace() for c in label):
            raise InvalidInputError("columns", f"an OpenSim column label has no white space, got {label!r}")
    data = np.column_stack([t] + [np.asarray(columns[k], dtype=float).reshape(len(t)) for k in labels])
    header = "\n".join([name, "version=1", f"nRows={len(t)}", f"nColumns={len(labels) + 1}",
                        f"inDegrees={'yes' if in_degrees else 'no'}", "endheader", "\t".join(["time"] + labels)])

    def write(tmp: str) -> None:
        np.savetxt(tmp, data, delimiter="\t", header=header, comments="", fmt=VALUE_FORMAT)
    write_atomically(Path(path), write)


__all__ = ["HEAD_THORAX_ROLES", "ROTATION_COORDINATES", "Storage", "TRANSLATION_COORDINATES",  
           "motion_kinematics", "parse_coordinate_map", "read_motion", "read_storage", "write_storage"]
