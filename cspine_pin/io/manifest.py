"""The manifest: one CSV row per trial naming its files, reader options and conditions (``docs/manifest.md``).

One set of columns (:data:`MANIFEST_COLUMNS`), one reader (:func:`read_manifest`, which checks every
row before anything uses it and returns a :class:`Manifest` of :class:`TrialSpec`), one writer
(:func:`write_manifest`, the same rows back as text) and :func:`load_trial`, the
:class:`~cspine_pin.io.trial.Trial` of a row read through the readers a user's files go through.
``cspine batch`` reads manifests (:mod:`cspine_pin.study.batch`); synthetic subjects write them
(:func:`cspine_pin.study.synthetic.write`), the demo too.

A manifest of MVC trials adds the load cell's columns (:data:`LOAD_CELL_COLUMNS`: its file, the
frame of the force and its point on the head); ``cspine batch`` does not apply a load on the head
yet and refuses them, the other readers ask for them (``read_manifest(..., load_cell=True)``).
"""

from __future__ import annotations

import csv
import dataclasses
import difflib
import functools
import io
import math
import os
import re
from pathlib import Path
from typing import Any, Callable, Collection, Iterator, Mapping, Sequence

import numpy as np

from ..emg import UNDRIVEN_RULES, validate_undriven
from ..exceptions import InvalidInputError
from ..files import write_atomically
from ..model.dynamics import FRAMES
from ..signals import validate_rate
from ..model.neck import validate_helmet, validate_specific_tension
from ..model.scaling import validate_percentile, validate_sex
from .gaps import validate_max_gap
from .load_cell import read_load_cell
from .marker_sets import is_marker_set_file, parse_markers
from .opensim_files import parse_coordinate_map
from .trial_files import EMG_UNIT_OPTIONS, read_trial_files
from .trial import Trial

FILE_COLUMNS: tuple[str, ...] = ("c3d", "neutral", "angles", "emg", "mve",
                                 "motion")              # issue 19: an OpenSim .mot/.sto in place of angles
#: The load on the head of an MVC trial: its load-cell file, the frame of the force, its point (skull frame, m).
LOAD_POINT_COLUMNS: tuple[str, ...] = ("load_point_x_m", "load_point_y_m", "load_point_z_m")
LOAD_CELL_COLUMNS: tuple[str, ...] = ("force", "force_frame", *LOAD_POINT_COLUMNS)
READER_COLUMNS: tuple[str, ...] = ("angles_rate", "angles_columns", "emg_rate", "emg_channels", "emg_units",
                                   "exclude_channels", "markers", "max_gap_s",
                                   "motion_columns")    # issue 19: the motion file's coordinate map
RUN_COLUMNS: tuple[str, ...] = ("solver", "undriven", "undriven_value", "specific_tension",
                                "flexor_specific_tension", "hold_start_s", "hold_end_s")
SUBJECT_COLUMNS: tuple[str, ...] = ("helmet", "percentile", "sex")
#: Columns that describe a trial's condition and are carried into summary.csv, as are unknown ones.
CONDITION_COLUMNS: tuple[str, ...] = ("subject", *SUBJECT_COLUMNS, "posture", "repetition")
#: Every column the manifest knows, in the order :func:`write_manifest` writes them; any other is a condition.
MANIFEST_COLUMNS: tuple[str, ...] = ("trial", *FILE_COLUMNS, *LOAD_CELL_COLUMNS, *READER_COLUMNS, *RUN_COLUMNS,
                                     *CONDITION_COLUMNS)
#: A trial id is its output directory's name: letters, digits, ``.``, ``_``, ``-``, starting with a letter or digit.
TRIAL_ID = re.compile(r"[A-Za-z0-9][A-Za-z0-9._-]{0,99}")


@dataclasses.dataclass(frozen=True)
class TrialSpec:
    """One manifest row, checked: absolute paths, numbers as floats, lists split; None where not given.

    ``line`` is the row's line in the manifest read (the header is line 1), for messages; None
    for a row made in memory, and not compared.  ``conditions`` maps the manifest's condition
    columns to the row's text.  ``force``, ``force_frame`` and ``load_point_in_skull_m`` are an
    MVC trial's load cell (:data:`LOAD_CELL_COLUMNS`).
    """

    trial: str
    line: int | None = dataclasses.field(default=None, compare=False)
    c3d: Path | None = None
    neutral: Path | None = None
    angles: Path | None = None
    emg: Path | None = None
    mve: tuple[Path, ...] = ()
    force: Path | None = None
    force_frame: str | None = None
    load_point_in_skull_m: tuple[float, float, float] | None = None
    angles_rate: float | None = None
    angles_columns: tuple[str, ...] | None = None
    emg_rate: float | None = None
    emg_channels: tuple[str, ...] | None = None
    emg_units: str | None = None
    exclude_channels: tuple[str, ...] = ()
    markers: tuple[str, ...] | None = None
    max_gap_s: float | None = None
    helmet: str | None = None
    percentile: float | None = None
    sex: str | None = None
    solver: str | None = None
    undriven: str | None = None
    undriven_value: float | None = None
    specific_tension: float | None = None
    flexor_specific_tension: float | None = None
    hold_start_s: float | None = None
    hold_end_s: float | None = None
    conditions: Mapping[str, str] = dataclasses.field(default_factory=dict, hash=False)
    # issue 19: an OpenSim motion file and its coordinate map (ROLE=COLUMN items)
    motion: Path | None = None
    motion_columns: tuple[str, ...] | None = None

    @property
    def files(self) -> tuple[Path, ...]:
        """Every input file of the trial."""
        given = tuple(p for p in (self.c3d, self.neutral, self.angles, self.motion, self.emg) if p is not None)
        given += self.mve
        given += tuple(dict.fromkeys(Path(m) for m in self.markers or () if is_marker_set_file(m)))
        return given + ((self.force,) if self.force is not None and self.force not in given else ())

    @property
    def window(self) -> tuple[float | None, float | None] | None:
        """The hold window (s) of the summary, or None for the whole trial."""
        if self.hold_start_s is None and self.hold_end_s is None:
            return None
        return self.hold_start_s, self.hold_end_s

    def __repr__(self) -> str:
        source = (f"c3d={self.c3d.name}" if self.c3d else f"motion={self.motion.name}" if self.motion
                  else f"angles={self.angles.name}")
        load = f", load cell {self.force.name}" if self.force else ""
        line = "" if self.line is None else f", line {self.line}"
        return f"TrialSpec({self.trial!r}{line}, {source}{load})"


@dataclasses.dataclass(frozen=True, eq=False)
class Manifest:
    """The trials of a manifest file, in its order, and its condition columns (summary.csv's)."""

    path: Path
    trials: tuple[TrialSpec, ...]
    condition_columns: tuple[str, ...]

    def __len__(self) -> int:
        return len(self.trials)

    def __iter__(self) -> Iterator[TrialSpec]:
        return iter(self.trials)

    def __repr__(self) -> str:
        return (f"Manifest({str(self.path)!r}: {len(self.trials)} trials; conditions "
                f"{', '.join(self.condition_columns)})")


def location(path: Path, line: int | None, column: str | None = None, trial: str | None = None) -> str:
    """The field of a manifest's error: ``<file> line <n> (trial <id>), column <name>``."""
    text = f"{path.name} line {line}"
    if trial:
        text += f" (trial {trial})"
    return f"{text}, column {column}" if column else text


# --- reading -----------------------------------------------------------------------------------------
def _list(text: str, field: str) -> tuple[str, ...]:
    if "," in text:
        raise InvalidInputError(field, f"separate the names with ';', not ',': {text!r}")
    names = tuple(t.strip() for t in text.split(";"))
    if not all(names):
        raise InvalidInputError(field, f"empty name in {text!r}")
    return names


def _number(text: str, field: str) -> float:
    try:
        value = float(text)
    except ValueError:
        raise InvalidInputError(field, f"not a number: {text!r}") from None
    if not math.isfinite(value):
        raise InvalidInputError(field, f"must be finite, got {text!r}")
    return value


class _Row:
    """The stripped cells of one row ('' = not given) and the errors that name its line and column."""

    def __init__(self, row: Mapping[str, str], line: int, base: Path, manifest: Path) -> None:
        self.row, self.line, self.base, self.manifest = row, line, base, manifest
        self.trial = row.get("trial", "")
        self.given = {k: v for k, v in row.items() if v}

    def field(self, column: str) -> str:
        return location(self.manifest, self.line, column, self.trial if TRIAL_ID.fullmatch(self.trial) else None)

    def fail(self, column: str, problem: str) -> InvalidInputError:
        return InvalidInputError(self.field(column), problem)

    def path(self, column: str, text: str) -> Path:
        p = Path(text).expanduser()
        p = (p if p.is_absolute() else self.base / p).resolve()
        if not p.is_file():
            raise self.fail(column, f"no such file: {p}" if not p.exists() else f"not a file: {p}")
        return p

    def number(self, column: str) -> float:
        return _number(self.given[column], self.field(column))

    def checked(self, column: str, check: Callable[[], Any]) -> Any:
        """``check()``, its InvalidInputError re-raised naming the line and the column."""
        try:
            return check()
        except InvalidInputError as exc:
            raise self.fail(column, exc.problem) from None


def _files(r: _Row) -> dict[str, Any]:
    """The trial's files (FILE_COLUMNS), checked to exist, and which of them go together."""
    given, fields = r.given, {}
    for column in FILE_COLUMNS:
        if column in given:
            paths = [r.path(column, t) for t in (_list(given[column], r.field(column)) if column == "mve"
                                                 else (given[column],))]
            fields[column] = tuple(paths) if column == "mve" else paths[0]
    _motion_files(r)
    if "c3d" in given and "angles" in given:
        raise r.fail("angles", "give either c3d or angles (with emg), not both")
    if "c3d" not in given and "angles" not in given and "motion" not in given:
        raise r.fail("c3d" if "c3d" in r.row else "angles", "empty: give the trial's c3d or its angles file (with emg)")
    if "c3d" in given:
        for column in ("emg", "angles_rate", "angles_columns", "emg_rate"):
            if column in given:
                raise r.fail(column, "applies to angles files; a C3D file holds its EMG and rates")
    else:
        for column in ("neutral", "markers", "max_gap_s"):
            if column in given:
                raise r.fail(column, "applies to c3d (angle files hold head-thorax angles already)")
        if "emg" not in given:
            for column in ("mve", "emg_channels", "emg_units", "emg_rate", "exclude_channels"):
                if column in given:
                    raise r.fail(column, "an EMG option without an emg file")
    return fields


def _motion_files(r: _Row) -> None:
    """Issue 19: an OpenSim motion file stands in for the angles file, never beside c3d or angles."""
    given = r.given
    if "motion_columns" in given and "motion" not in given:
        raise r.fail("motion_columns", "applies to a motion file (the motion column)")
    if "motion" in given:
        for column in ("c3d", "angles", "neutral", "markers", "max_gap_s", "angles_rate", "angles_columns"):
            if column in given:
                raise r.fail(column, "does not apply with a motion file (an OpenSim .mot/.sto holds the kinematics "
                                     "and their times)")


def _load_cell(r: _Row) -> dict[str, Any]:
    """An MVC trial's load cell: its file, the frame of its force (default skull) and its point."""
    given = r.given
    if not any(c in given for c in LOAD_CELL_COLUMNS):
        return {}
    if "force" not in given:
        raise r.fail("force", "empty: a load point or frame without the load-cell file")
    for column in LOAD_POINT_COLUMNS:
        if column not in given:
            raise r.fail(column, "empty: a load cell needs the point of its force on the head (skull frame, m)")
    frame = given.get("force_frame", "skull")
    if frame not in FRAMES:
        raise r.fail("force_frame", f"unknown frame {frame!r}; known: {', '.join(FRAMES)}")
    return {"force": r.path("force", given["force"]), "force_frame": frame,
            "load_point_in_skull_m": tuple(r.number(c) for c in LOAD_POINT_COLUMNS)}


def _options(r: _Row, solvers: Collection[str] | None) -> dict[str, Any]:
    """The reader options, the subject and the run settings of a row."""
    given, fields = r.given, {}
    for column in ("angles_rate", "emg_rate"):
        if column in given:
            fields[column] = validate_rate(r.number(column), r.field(column))
    for column in ("angles_columns", "emg_channels", "exclude_channels"):
        if column in given:
            fields[column] = _list(given[column], r.field(column))
    if "markers" in given:
        items = tuple(str(r.path("markers", m)) if is_marker_set_file(m) else m
                      for m in _list(given["markers"], r.field("markers")))
        r.checked("markers", functools.partial(parse_markers, items))
        fields["markers"] = items
    if "motion_columns" in given:
        items = _list(given["motion_columns"], r.field("motion_columns"))
        r.checked("motion_columns", functools.partial(parse_coordinate_map, items))
        fields["motion_columns"] = items
    if "max_gap_s" in given:
        fields["max_gap_s"] = r.checked("max_gap_s", functools.partial(validate_max_gap, r.number("max_gap_s")))
    if "emg_units" in given:
        if given["emg_units"] not in EMG_UNIT_OPTIONS:
            raise r.fail("emg_units", f"unknown units {given['emg_units']!r}; known: {', '.join(EMG_UNIT_OPTIONS)}")
        fields["emg_units"] = given["emg_units"]
    for column, validate in (("helmet", validate_helmet), ("percentile", validate_percentile), ("sex", validate_sex)):
        if column in given:
            fields[column] = r.checked(column, functools.partial(validate, given[column]))
    if "solver" in given:
        if solvers is not None and given["solver"] not in solvers:
            raise r.fail("solver", f"unknown solver {given['solver']!r}; known: {', '.join(solvers)}")
        fields["solver"] = given["solver"]
    if "undriven" in given:
        if given["undriven"] not in UNDRIVEN_RULES:
            raise r.fail("undriven", f"unknown rule {given['undriven']!r}; known: {', '.join(UNDRIVEN_RULES)}")
        fields["undriven"] = given["undriven"]
    if "undriven_value" in given:
        value = r.number("undriven_value")
        if fields.get("undriven", "constant") != "constant":
            raise r.fail("undriven_value", f"applies to the constant rule, not {fields['undriven']}")
        r.checked("undriven_value", functools.partial(validate_undriven, "constant", value))
        fields["undriven_value"] = value
    for column in ("specific_tension", "flexor_specific_tension"):
        if column in given:
            fields[column] = r.checked(column, functools.partial(validate_specific_tension, r.number(column), column))
    for column in ("hold_start_s", "hold_end_s"):
        if column in given:
            fields[column] = r.number(column)
    if "hold_start_s" in fields and "hold_end_s" in fields and fields["hold_start_s"] >= fields["hold_end_s"]:
        raise r.fail("hold_end_s", f"the hold ends ({fields['hold_end_s']:g} s) before it starts "
                                   f"({fields['hold_start_s']:g} s)")
    return fields


def _spec(r: _Row, solvers: Collection[str] | None) -> TrialSpec:
    """A TrialSpec from a row; InvalidInputError names line and column."""
    if not r.trial:
        raise r.fail("trial", "empty: every row needs a trial id")
    if not TRIAL_ID.fullmatch(r.trial):
        raise r.fail("trial", f"{r.trial!r} is not a safe directory name: use letters, digits, '.', '_' and '-', "
                              "starting with a letter or digit, at most 100 characters")
    return TrialSpec(trial=r.trial, line=r.line, **_files(r), **_load_cell(r), **_options(r, solvers))


def _table(path: Path) -> tuple[list[str], int, list[tuple[int, list[str]]]]:
    """(header, its line, [(line, cells)]) of a manifest file: cells stripped, comments and blank lines out."""
    try:
        text = path.read_text(encoding="utf-8-sig")
    except OSError as exc:
        raise InvalidInputError(str(path), f"cannot read the manifest: {exc.strerror or exc}") from None
    except UnicodeDecodeError as exc:
        raise InvalidInputError(str(path), f"not a text file: {exc}") from None
    # comment lines are blanked, not dropped, so that the reader's line numbers stay the file's
    lines = ["" if ln.lstrip().startswith("#") else ln for ln in text.splitlines()]
    reader = csv.reader(io.StringIO("\n".join(lines) + "\n"))
    header: list[str] | None = None
    header_line = 0
    rows: list[tuple[int, list[str]]] = []
    while True:
        start = reader.line_num + 1                      # the record's first line, where a user looks
        try:
            cells = next(reader)
        except StopIteration:
            break
        except csv.Error as exc:
            raise InvalidInputError(location(path, start), f"not valid CSV: {exc}") from None
        if reader.line_num > start and any("\n" in c for c in cells):
            # no manifest cell holds a line break: a quote opened here and closed lines later, or never
            raise InvalidInputError(location(path, start), f"an unbalanced quote: the cell runs on to line "
                                                           f"{reader.line_num}")
        if not any(c.strip() for c in cells):
            continue
        if header is None:
            header, header_line = [c.strip().lower() for c in cells], start
        else:
            rows.append((start, [c.strip() for c in cells]))
    if header is None:
        raise InvalidInputError(str(path), "the manifest is empty: it needs a header row and a row per trial")
    return header, header_line, rows


def _check_header(path: Path, header: list[str], line: int, load_cell: bool) -> None:
    def fail(column: str, problem: str) -> InvalidInputError:
        return InvalidInputError(location(path, line, column), problem)

    for i, name in enumerate(header):
        if not name:
            raise fail(f"{i + 1}", "a column without a name")
        if header.index(name) != i:
            raise fail(name, "the column appears twice")
    if "trial" not in header:
        raise fail("trial", "missing: the manifest needs a trial column")
    if "c3d" not in header and "angles" not in header and "motion" not in header:
        raise fail("c3d", "missing: the manifest needs a c3d, an angles or a motion column")
    for name in header:
        if name in LOAD_CELL_COLUMNS and not load_cell:
            # run as a condition it would silently drop the force on the head
            raise fail(name, "a load on the head (an MVC trial's load cell) is not read by cspine batch yet: "
                             "run such trials with run_trial(..., external_force_N=...)")
    options = [c for c in MANIFEST_COLUMNS if c not in CONDITION_COLUMNS]
    for name in header:
        if name not in MANIFEST_COLUMNS:
            close = difflib.get_close_matches(name, options, n=1, cutoff=0.85)
            if close:
                raise fail(name, f"unknown column; did you mean {close[0]}? (rename it if it is a condition)")


def read_manifest(path: str | Path, *, solvers: Collection[str] | None = None, load_cell: bool = False) -> Manifest:
    """Read and check a manifest (``docs/manifest.md``); paths are relative to its directory.

    Every problem is an InvalidInputError whose field names the file, the line and the column
    (``cohort.csv line 4 (trial s01_flex_2), column helmet: unknown helmet 'HGU-56'; ...``): a
    missing required column, a duplicate or unsafe trial id, a missing file, an unknown helmet,
    solver or rule, a value that is not a number, a column that looks like a misspelt option.

    Args:
        path: the manifest file.
        solvers: the names the ``solver`` column may take (``cspine batch`` passes its solvers);
            None: any name (the solver is checked where the trial runs).
        load_cell: read an MVC trial's load-cell columns (:data:`LOAD_CELL_COLUMNS`); False
            refuses them, for a reader that would run the trial without its load on the head.
    """
    path = Path(path)
    header, header_line, rows = _table(path)
    _check_header(path, header, header_line, load_cell)
    if not rows:
        raise InvalidInputError(str(path), "the manifest names no trial")
    base = path.resolve().parent
    specs: list[TrialSpec] = []
    seen: dict[str, int] = {}
    conditions = tuple(c for c in header if c in CONDITION_COLUMNS or c not in MANIFEST_COLUMNS)
    for line, cells in rows:
        # a short row is refused like a long one: a missing comma shifts every later cell
        if len(cells) != len(header):
            raise InvalidInputError(location(path, line), f"{len(cells)} cells but the header has {len(header)} "
                                                          "columns (an empty cell is still written: a,,c)")
        row = dict(zip(header, cells))
        spec = _spec(_Row(row, line, base, path), solvers)
        key = spec.trial.lower()        # one directory per trial on case-insensitive file systems too
        if key in seen:
            raise InvalidInputError(location(path, line, "trial"), f"trial id {spec.trial!r} already used on line "
                                                                f"{seen[key]}")
        seen[key] = line
        specs.append(dataclasses.replace(spec, conditions={c: row[c] for c in conditions}))
    if "helmet" not in conditions:
        conditions = ("helmet", *conditions)
    return Manifest(path.resolve(), tuple(specs), conditions)


# --- writing -----------------------------------------------------------------------------------------
def number_text(value: float) -> str:
    """A number as a manifest cell: the shortest text that reads back to the same float (``50``, ``0.02``)."""
    text = repr(float(value))
    return text[:-2] if text.endswith(".0") else text


def _cells(spec: TrialSpec, base: Path) -> dict[str, str]:
    """The row of a spec: its given fields as manifest text (paths relative to ``base``), then its conditions."""
    def text(value: Any) -> str:
        if isinstance(value, Path):
            return Path(os.path.relpath(value, base)).as_posix()
        if isinstance(value, tuple):
            return ";".join(text(v) for v in value)
        return number_text(value) if isinstance(value, (float, np.floating)) else str(value)

    fields = {c: getattr(spec, c) for c in MANIFEST_COLUMNS
              if c not in LOAD_POINT_COLUMNS and c not in ("subject", "posture", "repetition")}
    cells = {c: text(v) for c, v in fields.items() if v is not None and not (isinstance(v, tuple) and not v)}
    if spec.load_point_in_skull_m is not None:
        cells.update(zip(LOAD_POINT_COLUMNS, map(number_text, spec.load_point_in_skull_m)))
    for column, value in spec.conditions.items():
        cells.setdefault(column, value)
    return cells


def write_manifest(path: str | Path, specs: Sequence[TrialSpec]) -> None:
    """Write trials as a manifest that :func:`read_manifest` reads back, atomically.

    The columns are those the trials give, in :data:`MANIFEST_COLUMNS` order, then the other
    conditions in the order they come; paths are written relative to the manifest's directory,
    numbers by :func:`number_text`.  A subject column (helmet, percentile, sex) is written from
    the spec's field where it has one, from its conditions otherwise.
    """
    path = Path(path)
    rows = [_cells(spec, path.parent.resolve()) for spec in specs]
    used = {c for row in rows for c in row}
    extra = list(dict.fromkeys(c for row in rows for c in row if c not in MANIFEST_COLUMNS))
    buffer = io.StringIO()
    writer = csv.DictWriter(buffer, fieldnames=[c for c in MANIFEST_COLUMNS if c in used] + extra, lineterminator="\n")
    writer.writeheader()
    writer.writerows(rows)
    write_atomically(path, lambda tmp: Path(tmp).write_text(buffer.getvalue()))


# --- the trial of a row ------------------------------------------------------------------------------
def load_trial(spec: TrialSpec, *, emg_required: bool = True) -> Trial:
    """The :class:`~cspine_pin.io.trial.Trial` of a manifest row, read as ``cspine run`` reads its options.

    Through :func:`cspine_pin.io.read_trial_files` (C3D, or an angle file with an EMG file,
    and the MVE files); named by the trial id; with its load cell's force at the frames
    (:func:`cspine_pin.io.load_cell.read_load_cell`) for an MVC trial.  ``emg_required``: the
    solver needs EMG.  InvalidInputErrors about options name the keyword, which is the manifest's column.
    """
    trial = read_trial_files(
        c3d=spec.c3d, neutral=spec.neutral, angles=spec.angles, emg=spec.emg, mve=spec.mve,
        angles_rate=spec.angles_rate, angles_columns=spec.angles_columns or None, emg_rate=spec.emg_rate,
        emg_channels=spec.emg_channels or None, emg_units=spec.emg_units, exclude_channels=spec.exclude_channels,
        helmet=spec.helmet, percentile=spec.percentile, sex=spec.sex, emg_required=emg_required,
        markers=spec.markers, max_gap_s=spec.max_gap_s, motion=spec.motion, motion_columns=spec.motion_columns)
    trial = trial.replace(name=spec.trial)
    if spec.force is None:
        return trial
    return trial.replace(external_force_N=read_load_cell(spec.force, trial.time_s),
                         external_point_in_skull_m=np.array(spec.load_point_in_skull_m),
                         external_frame=spec.force_frame or "skull")


__all__ = ["CONDITION_COLUMNS", "FILE_COLUMNS", "LOAD_CELL_COLUMNS", "MANIFEST_COLUMNS", "Manifest", "TRIAL_ID",
           "TrialSpec", "load_trial", "location", "number_text", "read_manifest", "write_manifest"]
