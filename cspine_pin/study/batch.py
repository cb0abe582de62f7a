"""A cohort in one run: every trial of a manifest through :func:`cspine_pin.pipeline.run_trial` on Dask.

The manifest (CSV, one row per trial, ``docs/manifest.md``) names each trial's files and
conditions; :func:`read_manifest` checks all of it before anything runs.  :func:`run_batch`
sends one task per trial to a ``dask.distributed`` cluster (a LocalCluster of processes by
default, or a running scheduler by address) or runs them in this process (``workers=0``).

Each worker builds a subject's model and evaluator once and keeps it for the trials that follow
(:func:`warm_up`).  A worker writes its trial's outputs itself, into a hidden temporary
directory renamed into place when complete, so that a killed worker or client loses no finished
trial and never leaves a partial one.  In ``out_dir``::

    trials/<trial>/result.nc      every variable, frame by frame (TrialResult.to_netcdf)
    trials/<trial>/summary.csv    median loads per level over the hold window, solved frames only
    trials/<trial>/trial.json     status, seconds, frames, solved fraction, settings, fingerprint
    trials/<trial>/error.txt      a failed trial instead of result.nc and summary.csv: the
                                  exception's type, message and traceback
    summary.csv                   every finished trial: trial, conditions, level, loads, solved_fraction
    batch.csv                     trial, status (done, failed, skipped; pending while running), error,
                                  seconds, solved_fraction: rewritten as each trial finishes

A rerun skips a trial whose outputs are complete and whose fingerprint (its manifest row, the
settings it runs with, its files' sizes and modification times) is unchanged; it runs the
missing, the failed and the changed ones.
"""

from __future__ import annotations

import contextlib
import csv
import dataclasses
import difflib
import hashlib
import io
import json
import math
import os
import re
import shutil
import tempfile
import threading
import time
import traceback
import uuid
from pathlib import Path
from typing import Any, Callable, Iterator, Mapping, Sequence

from ..exceptions import InvalidInputError
from ..files import write_atomically
from ..pipeline import COMPONENTS
from ..solve.optimization import SOLVERS

#: Environment that pins BLAS and OpenMP to one thread (read when the libraries load): the workers'.
ONE_THREAD_ENV = {"OMP_NUM_THREADS": "1", "OPENBLAS_NUM_THREADS": "1", "MKL_NUM_THREADS": "1"}
#: Columns of every summary.csv, after the trial and its conditions in the combined one.
SUMMARY_COLUMNS: tuple[str, ...] = ("level", *(f"{c}_N" for c in COMPONENTS), "solved_fraction")
#: Columns of batch.csv.
STATUS_COLUMNS: tuple[str, ...] = ("trial", "status", "error", "seconds", "solved_fraction")
FILE_COLUMNS: tuple[str, ...] = ("c3d", "neutral", "angles", "emg", "mve")
READER_COLUMNS: tuple[str, ...] = ("angles_rate", "angles_columns", "emg_rate", "emg_channels", "emg_units",
                                   "exclude_channels")
RUN_COLUMNS: tuple[str, ...] = ("solver", "undriven", "undriven_value", "hold_start_s", "hold_end_s")
SUBJECT_COLUMNS: tuple[str, ...] = ("helmet", "percentile", "sex")
#: Columns that describe a trial's condition and are carried into summary.csv, as are unknown ones.
CONDITION_COLUMNS: tuple[str, ...] = ("subject", *SUBJECT_COLUMNS, "posture", "repetition")
#: Columns of a manifest of MVC trials (cspine_pin.study.synthetic's mvc_manifest.csv): refused, not run without their force.
LOAD_CELL_COLUMNS: tuple[str, ...] = ("force", "force_frame", "load_point_x_m", "load_point_y_m", "load_point_z_m")
#: Every column the manifest knows; any other is a condition.
MANIFEST_COLUMNS: tuple[str, ...] = ("trial", *FILE_COLUMNS, *READER_COLUMNS, *RUN_COLUMNS, *CONDITION_COLUMNS)
#: A trial id is its output directory's name: letters, digits, ``.``, ``_``, ``-``, starting with a letter or digit.
TRIAL_ID = re.compile(r"[A-Za-z0-9][A-Za-z0-9._-]{0,99}")
#: Subjects (percentile, sex, helmet) whose evaluators a worker keeps (each holds a model and its anatomy).
CACHED_SUBJECTS = 8
#: A hold window may reach this many frame intervals beyond the trial (rounding of hand-typed times).
HOLD_SLACK_FRAMES = 1.0
TRIALS_DIR = "trials"
LOCK_FILE = ".cspine-batch.lock"
_NUMBER = re.compile(r"-?(0|[1-9][0-9]*)(\.[0-9]+)?([eE][-+]?[0-9]+)?")


# --- the manifest ----------------------------------------------------------------------------------
@dataclasses.dataclass(frozen=True, eq=False)
class TrialSpec:
    """One manifest row, checked: absolute paths, numbers as floats, lists split; None where not given.

    ``line`` is the row's line in the manifest (the header is line 1), for messages;
    ``conditions`` maps the manifest's condition columns to the row's text.
    """

    trial: str
    line: int
    c3d: Path | None = None
    neutral: Path | None = None
    angles: Path | None = None
    emg: Path | None = None
    mve: tuple[Path, ...] = ()
    angles_rate: float | None = None
    angles_columns: tuple[str, ...] | None = None
    emg_rate: float | None = None
    emg_channels: tuple[str, ...] | None = None
    emg_units: str | None = None
    exclude_channels: tuple[str, ...] = ()
    helmet: str | None = None
    percentile: float | None = None
    sex: str | None = None
    solver: str | None = None
    undriven: str | None = None
    undriven_value: float | None = None
    hold_start_s: float | None = None
    hold_end_s: float | None = None
    conditions: Mapping[str, str] = dataclasses.field(default_factory=dict)

    @property
    def files(self) -> tuple[Path, ...]:
        """Every input file of the trial."""
        return tuple(p for p in (self.c3d, self.neutral, self.angles, self.emg) if p is not None) + self.mve

    @property
    def window(self) -> tuple[float | None, float | None] | None:
        """The hold window (s) of the summary, or None for the whole trial."""
        if self.hold_start_s is None and self.hold_end_s is None:
            return None
        return self.hold_start_s, self.hold_end_s

    def __repr__(self) -> str:
        source = f"c3d={self.c3d.name}" if self.c3d else f"angles={self.angles.name}"
        return f"TrialSpec({self.trial!r}, line {self.line}, {source})"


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


def _where(path: Path, line: int, column: str | None = None, trial: str | None = None) -> str:
    text = f"{path.name} line {line}"
    if trial:
        text += f" (trial {trial})"
    return f"{text}, column {column}" if column else text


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


def _spec(row: Mapping[str, str], line: int, base: Path, manifest: Path) -> TrialSpec:
    """A TrialSpec from a row of stripped cells ('' = not given); InvalidInputError names line and column."""
    from ..io.readers import EMG_UNIT_OPTIONS
    from ..emg.processing import UNDRIVEN_RULES, validate_undriven
    from ..model.kinematics import validate_rate
    from ..model.neck import validate_helmet
    from ..solve.optimization import SOLVERS
    from ..model.scaling import validate_percentile, validate_sex

    trial = row.get("trial", "")

    def where(column: str) -> str:
        return _where(manifest, line, column, trial if TRIAL_ID.fullmatch(trial) else None)

    def fail(column: str, problem: str) -> InvalidInputError:
        return InvalidInputError(where(column), problem)

    if not trial:
        raise fail("trial", "empty: every row needs a trial id")
    if not TRIAL_ID.fullmatch(trial):
        raise fail("trial", f"{trial!r} is not a safe directory name: use letters, digits, '.', '_' and '-', "
                            "starting with a letter or digit, at most 100 characters")
    given = {k: v for k, v in row.items() if v}
    fields: dict[str, Any] = {"trial": trial, "line": line}
    for column in FILE_COLUMNS:
        if column not in given:
            continue
        texts = _list(given[column], where(column)) if column == "mve" else (given[column],)
        paths = []
        for text in texts:
            p = Path(text).expanduser()
            p = (p if p.is_absolute() else base / p).resolve()
            if not p.is_file():
                raise fail(column, f"no such file: {p}" if not p.exists() else f"not a file: {p}")
            paths.append(p)
        fields[column] = tuple(paths) if column == "mve" else paths[0]
    if "c3d" in given and "angles" in given:
        raise fail("angles", "give either c3d or angles (with emg), not both")
    if "c3d" not in given and "angles" not in given:
        raise fail("c3d" if "c3d" in row else "angles", "empty: give the trial's c3d or its angles file (with emg)")
    if "c3d" in given:
        for column in ("emg", "angles_rate", "angles_columns", "emg_rate"):
            if column in given:
                raise fail(column, "applies to angles files; a C3D file holds its EMG and rates")
    else:
        if "neutral" in given:
            raise fail("neutral", "applies to c3d (angle files hold head-thorax angles already)")
        if "emg" not in given:
            for column in ("mve", "emg_channels", "emg_units", "emg_rate", "exclude_channels"):
                if column in given:
                    raise fail(column, "an EMG option without an emg file")
    for column in ("angles_rate", "emg_rate"):
        if column in given:
            fields[column] = validate_rate(_number(given[column], where(column)), where(column))
    for column in ("angles_columns", "emg_channels", "exclude_channels"):
        if column in given:
            fields[column] = _list(given[column], where(column))
    if "emg_units" in given:
        if given["emg_units"] not in EMG_UNIT_OPTIONS:
            raise fail("emg_units", f"unknown units {given['emg_units']!r}; known: {', '.join(EMG_UNIT_OPTIONS)}")
        fields["emg_units"] = given["emg_units"]
    for column, validate in (("helmet", validate_helmet), ("percentile", validate_percentile), ("sex", validate_sex)):
        if column in given:
            try:
                fields[column] = validate(given[column])
            except InvalidInputError as exc:
                raise fail(column, exc.problem) from None
    if "solver" in given:
        if given["solver"] not in SOLVERS:
            raise fail("solver", f"unknown solver {given['solver']!r}; known: {', '.join(SOLVERS)}")
        fields["solver"] = given["solver"]
    if "undriven" in given:
        if given["undriven"] not in UNDRIVEN_RULES:
            raise fail("undriven", f"unknown rule {given['undriven']!r}; known: {', '.join(UNDRIVEN_RULES)}")
        fields["undriven"] = given["undriven"]
    if "undriven_value" in given:
        value = _number(given["undriven_value"], where("undriven_value"))
        if fields.get("undriven", "constant") != "constant":
            raise fail("undriven_value", f"applies to the constant rule, not {fields['undriven']}")
        try:
            validate_undriven("constant", value)
        except InvalidInputError as exc:
            raise fail("undriven_value", exc.problem) from None
        fields["undriven_value"] = value
    for column in ("hold_start_s", "hold_end_s"):
        if column in given:
            fields[column] = _number(given[column], where(column))
    if "hold_start_s" in fields and "hold_end_s" in fields and fields["hold_start_s"] >= fields["hold_end_s"]:
        raise fail("hold_end_s", f"the hold ends ({fields['hold_end_s']:g} s) before it starts "
                                 f"({fields['hold_start_s']:g} s)")
    return TrialSpec(**fields)


def read_manifest(path: str | Path) -> Manifest:
    """Read and check a manifest (``docs/manifest.md``); paths are relative to its directory.

    Every problem is an InvalidInputError whose field names the file, the line and the column
    (``cohort.csv line 4 (trial s01_flex_2), column helmet: unknown helmet 'HGU-56'; ...``): a
    missing required column, a duplicate or unsafe trial id, a missing file, an unknown helmet,
    solver or rule, a value that is not a number, a column that looks like a misspelt option.
    """
    path = Path(path)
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
    rows: list[tuple[int, list[str]]] = []
    try:
        for cells in reader:
            if not any(c.strip() for c in cells):
                continue
            if header is None:
                header = [c.strip().lower() for c in cells]
                header_line = reader.line_num
            else:
                rows.append((reader.line_num, [c.strip() for c in cells]))
    except csv.Error as exc:
        raise InvalidInputError(_where(path, reader.line_num), f"not valid CSV: {exc}") from None
    if header is None:
        raise InvalidInputError(str(path), "the manifest is empty: it needs a header row and a row per trial")
    for i, name in enumerate(header):
        if not name:
            raise InvalidInputError(_where(path, header_line, f"{i + 1}"), "a column without a name")
        if header.index(name) != i:
            raise InvalidInputError(_where(path, header_line, name), "the column appears twice")
    if "trial" not in header:
        raise InvalidInputError(_where(path, header_line, "trial"), "missing: the manifest needs a trial column")
    if "c3d" not in header and "angles" not in header:
        raise InvalidInputError(_where(path, header_line, "c3d"), "missing: the manifest needs a c3d or an angles "
                                                                  "column")
    for name in header:
        if name in LOAD_CELL_COLUMNS:
            # run as a condition it would silently drop the force on the head
            raise InvalidInputError(_where(path, header_line, name),
                                    "a load on the head (an MVC trial's load cell) is not read by cspine batch yet: "
                                    "run such trials with run_trial(..., external_force_N=...)")
    options = [c for c in MANIFEST_COLUMNS if c not in CONDITION_COLUMNS]
    for name in header:
        if name not in MANIFEST_COLUMNS:
            close = difflib.get_close_matches(name, options, n=1, cutoff=0.85)
            if close:
                raise InvalidInputError(_where(path, header_line, name),
                                        f"unknown column; did you mean {close[0]}? (rename it if it is a condition)")
    if not rows:
        raise InvalidInputError(str(path), "the manifest names no trial")
    base = path.resolve().parent
    specs: list[TrialSpec] = []
    seen: dict[str, int] = {}
    conditions = tuple(c for c in header if c in CONDITION_COLUMNS or c not in MANIFEST_COLUMNS)
    for line, cells in rows:
        if len(cells) > len(header):
            raise InvalidInputError(_where(path, line), f"{len(cells)} cells but the header has {len(header)} columns")
        row = dict(zip(header, cells + [""] * (len(header) - len(cells))))
        spec = _spec(row, line, base, path)
        key = spec.trial.lower()        # one directory per trial on case-insensitive file systems too
        if key in seen:
            raise InvalidInputError(_where(path, line, "trial"), f"trial id {spec.trial!r} already used on line "
                                                                 f"{seen[key]}")
        seen[key] = line
        specs.append(dataclasses.replace(spec, conditions={c: row[c] for c in conditions}))
    if "helmet" not in conditions:
        conditions = ("helmet", *conditions)
    return Manifest(path.resolve(), tuple(specs), conditions)


# --- one trial, on a worker ------------------------------------------------------------------------
@dataclasses.dataclass(frozen=True)
class RunSettings:
    """What applies to every trial unless its row says otherwise (run_trial's arguments)."""

    solver: str = "emg_assisted"
    undriven: str | None = None
    undriven_value: float | None = None
    exact: bool = False
    solver_options: Mapping[str, Any] = dataclasses.field(default_factory=dict)

    def for_trial(self, spec: TrialSpec) -> dict[str, Any]:
        """run_trial's solver, undriven and undriven_value for this trial: the row's pair replaces the batch's."""
        if spec.undriven is not None or spec.undriven_value is not None:
            rule, value = spec.undriven or "constant", spec.undriven_value
        else:
            rule, value = self.undriven, self.undriven_value
        return {"solver": spec.solver or self.solver, "undriven": rule, "undriven_value": value}


_EVALUATORS: dict[tuple[float, str, str], list] = {}
_EVALUATORS_LOCK = threading.Lock()
_BUILD_LOCK = threading.Lock()
#: Reading a trial's files and writing its NetCDF, one thread at a time (HDF5 is not thread-safe:
#: two threads writing NetCDF files at once crash the process).
_IO_LOCK = threading.Lock()


@contextlib.contextmanager
def _evaluator(percentile: float, sex: str, helmet: str):
    """A NeckEvaluator of this subject, from this process's pool (built if none is free).

    A pool rather than one evaluator per subject: with several threads per worker two trials of
    one subject must not share the evaluator's workspaces.
    """
    from ..model.neck import NeckModel
    from ..pipeline import NeckEvaluator

    key = (float(percentile), sex, helmet)
    with _EVALUATORS_LOCK:
        free = _EVALUATORS.pop(key, [])
        _EVALUATORS[key] = free                       # most recently used last
        ev = free.pop() if free else None
        while len(_EVALUATORS) > CACHED_SUBJECTS:
            del _EVALUATORS[next(iter(_EVALUATORS))]
    if ev is None:
        with _BUILD_LOCK:               # xacro keeps its include stack in module globals: one build at a time
            ev = NeckEvaluator(NeckModel.build(percentile=percentile, sex=sex, helmet=helmet))
    try:
        yield ev
    finally:
        with _EVALUATORS_LOCK:
            _EVALUATORS.setdefault(key, []).append(ev)


def warm_up(percentile: float = 50.0, sex: str = "male", helmet: str = "none") -> None:
    """Build a subject's model and evaluator in this process's pool and run a 6-frame trial on it.

    What a worker's first trial would pay besides its own work (the model, the imports of the
    readers, the solver and NetCDF): ``client.run(warm_up)`` before timing a batch.
    """
    import ezc3d  # noqa: F401
    import netCDF4  # noqa: F401

    from .benchmark import BENCH_UNDRIVEN, bench_trial
    from ..pipeline import run_trial

    rule, value = BENCH_UNDRIVEN
    with _evaluator(percentile, sex, helmet) as ev:
        run_trial(ev.neck, bench_trial(6), evaluator=ev, undriven=rule, undriven_value=value)


def read_trial(spec: TrialSpec, solver: str = "emg_assisted"):
    """The :class:`~cspine_pin.io.trial.Trial` of a manifest row, read as ``cspine run`` reads its options.

    Named by the trial id.  InvalidInputErrors about options name the manifest's columns.
    """
    from ..io.readers import read_trial_files

    # errors name the keyword, which is the manifest's column
    trial = read_trial_files(
        c3d=spec.c3d, neutral=spec.neutral, angles=spec.angles, emg=spec.emg, mve=spec.mve,
        angles_rate=spec.angles_rate, angles_columns=spec.angles_columns or None, emg_rate=spec.emg_rate,
        emg_channels=spec.emg_channels or None, emg_units=spec.emg_units, exclude_channels=spec.exclude_channels,
        helmet=spec.helmet, percentile=spec.percentile, sex=spec.sex,
        emg_required=SOLVERS[solver].needs_emg)
    return trial.replace(name=spec.trial)


def _check_window(spec: TrialSpec, trial) -> None:
    """A hold window must hold frames and lie within the trial (within a frame interval)."""
    if spec.window is None:
        return
    t0, t1 = float(trial.time_s[0]), float(trial.time_s[-1])
    start = t0 if spec.hold_start_s is None else spec.hold_start_s
    end = t1 if spec.hold_end_s is None else spec.hold_end_s
    slack = HOLD_SLACK_FRAMES / trial.rate_hz
    if start < t0 - slack or end > t1 + slack:
        raise InvalidInputError("hold_start_s" if start < t0 - slack else "hold_end_s",
                                f"the hold {start:g}-{end:g} s reaches beyond the trial ({t0:g}-{t1:g} s)")
    if not ((trial.time_s >= start) & (trial.time_s <= end)).any():
        raise InvalidInputError("hold_start_s", f"the hold {start:g}-{end:g} s holds no frame of the trial")


def _summary_text(frame) -> str:
    return frame[list(SUMMARY_COLUMNS)].to_csv(index=False, na_rep="NaN", lineterminator="\n")


def _install(tmp: Path, target: Path) -> None:
    """Rename the complete directory ``tmp`` to ``target``, replacing an earlier one (a failed or changed trial)."""
    if target.exists():
        old = target.parent / f".{target.name}.old-{uuid.uuid4().hex[:8]}"
        os.replace(target, old)
        os.replace(tmp, target)
        shutil.rmtree(old, ignore_errors=True)
    else:
        os.replace(tmp, target)


def _one_line(exc: BaseException) -> str:
    return f"{type(exc).__name__}: {' '.join(str(exc).split())}"


def _write_outcome(spec: TrialSpec, trials_dir: Path, record: dict[str, Any], files: Mapping[str, Callable[[str], None]]) -> None:
    """Write a trial's files and trial.json into a temporary directory, then rename it into place."""
    trials_dir.mkdir(parents=True, exist_ok=True)
    tmp = Path(tempfile.mkdtemp(dir=trials_dir, prefix=f".{spec.trial}.tmp-"))
    try:
        for name, write in files.items():
            write(str(tmp / name))
        (tmp / "trial.json").write_text(json.dumps(record, indent=1) + "\n")
        os.chmod(tmp, 0o777 & ~_umask())
        _install(tmp, trials_dir / spec.trial)
    except BaseException:
        shutil.rmtree(tmp, ignore_errors=True)
        raise


def _umask() -> int:
    mask = os.umask(0)
    os.umask(mask)
    return mask


def _failure(spec: TrialSpec, trials_dir: Path, record: dict[str, Any], exc: BaseException, trace: str) -> dict[str, Any]:
    record = {**record, "status": "failed", "error": _one_line(exc)}
    text = f"{record['error']}\n\n{trace}"
    _write_outcome(spec, trials_dir, record, {"error.txt": lambda p: Path(p).write_text(text)})
    return record


def run_one(spec: TrialSpec, out_dir: str | Path, settings: RunSettings, fingerprint: str = "",
            run_id: str = "") -> dict[str, Any]:
    """Run one trial and write its outputs under ``out_dir/trials/<trial>``: the task a worker runs.

    Never raises for the trial's own errors (bad file, solver failure, a bug): the failure is
    written (error.txt and trial.json) and returned; the return value is trial.json's content.
    ``run_id`` names the batch run: a task that finds its trial done by this same run (Dask
    recomputes a finished task whose worker died before the client fetched its result) returns
    that record instead of running the trial again.
    """
    import dask

    from ..pipeline import run_trial

    start = time.perf_counter()
    trials_dir = Path(out_dir) / TRIALS_DIR
    previous = _previous(trials_dir, spec.trial) if run_id else None
    if previous and previous.get("run") == run_id and previous.get("status") == "done" and _complete(
            trials_dir, spec.trial):
        return previous
    run = settings.for_trial(spec)
    record: dict[str, Any] = {"trial": spec.trial, "status": "", "error": "", "seconds": float("nan"),
                              "solved_fraction": float("nan"), "frames": 0, "fingerprint": fingerprint, "run": run_id,
                              **run, "exact": settings.exact, "window_s": spec.window,
                              "conditions": dict(spec.conditions), "host": os.uname().nodename, "pid": os.getpid()}
    try:
        with _IO_LOCK:
            trial = read_trial(spec, run["solver"])
        _check_window(spec, trial)
        record.update(helmet=trial.helmet, percentile=trial.subject.percentile, sex=trial.subject.sex,
                      frames=trial.n_frames)
        with _evaluator(trial.subject.percentile, trial.subject.sex, trial.helmet) as ev:
            result = run_trial(ev.neck, trial, run["solver"], evaluator=ev, exact=settings.exact,
                               undriven=run["undriven"], undriven_value=run["undriven_value"],
                               **settings.solver_options)
        summary = _summary_text(result.summary(window=spec.window))
        record.update(status="done", solved_fraction=result.solved_fraction, seconds=time.perf_counter() - start)
        # on a Dask worker xarray would take a cluster-wide dask Lock (a round trip to the scheduler) for
        # every variable it writes; one file written by one task needs none
        with _IO_LOCK, dask.config.set(scheduler="synchronous"):
            _write_outcome(spec, trials_dir, record, {"result.nc": result.dataset.to_netcdf,
                                                      "summary.csv": lambda p: Path(p).write_text(summary)})
        return record
    except Exception as exc:            # one trial's failure is recorded; the batch goes on
        record["seconds"] = time.perf_counter() - start
        return _failure(spec, trials_dir, record, exc, traceback.format_exc())


# --- the batch -------------------------------------------------------------------------------------
@dataclasses.dataclass
class BatchResult:
    """The outcome of :func:`run_batch`.

    Attributes:
        out_dir: where everything was written.
        done: trials run to completion in this run; failed: trials that failed (``errors`` gives
            "ExceptionType: message" for each); skipped: trials complete from an earlier run.
        summary: the combined summary.csv (trial, conditions, level, compression_N, ap_shear_N,
            ml_shear_N, solved_fraction): every done and skipped trial, in manifest order.
        status: batch.csv (trial, status, error, seconds, solved_fraction).
        seconds: wall time of the run.
    """

    out_dir: Path
    done: list[str]
    failed: list[str]
    skipped: list[str]
    errors: dict[str, str]
    summary: Any
    status: Any
    seconds: float

    @property
    def ok(self) -> bool:
        return not self.failed

    @property
    def unsolved(self) -> list[str]:
        """Done or skipped trials with unsolved frames (their loads NaN in result.nc)."""
        s = self.status
        return list(s["trial"][(s["status"] != "failed") & (s["solved_fraction"] < 1.0)])

    def __repr__(self) -> str:
        n = len(self.done) + len(self.failed) + len(self.skipped)
        return (f"BatchResult({n} trials in {str(self.out_dir)!r}: {len(self.done)} done, {len(self.skipped)} "
                f"skipped, {len(self.failed)} failed, {self.seconds:.1f} s)")


def fingerprint(spec: TrialSpec, settings: RunSettings) -> str:
    """A digest of what a trial's result depends on: its row, its settings, its files' sizes and mtimes."""
    from .. import __version__

    files = []
    for p in spec.files:
        st = p.stat()
        files.append([str(p), st.st_size, st.st_mtime_ns])
    row = {k: (str(v) if isinstance(v, Path) else v) for k, v in dataclasses.asdict(spec).items()
           if k not in ("line", "conditions", "trial")}
    # the settings the trial runs with, not the batch's defaults its row overrides
    run = {**settings.for_trial(spec), "exact": settings.exact, "solver_options": dict(settings.solver_options)}
    content = {"version": __version__, "row": row, "files": files, "settings": run}
    return hashlib.sha256(json.dumps(content, sort_keys=True, default=repr).encode()).hexdigest()


def _previous(trials_dir: Path, trial: str) -> dict[str, Any] | None:
    """trial.json of an earlier run, or None when there is none (or it is unreadable)."""
    try:
        return json.loads((trials_dir / trial / "trial.json").read_text())
    except (OSError, ValueError):
        return None


def _complete(trials_dir: Path, trial: str) -> bool:
    d = trials_dir / trial
    return (d / "result.nc").is_file() and (d / "summary.csv").is_file()


def _clean(trials_dir: Path) -> None:
    """Remove the temporary directories a killed run left (only under the batch lock)."""
    if not trials_dir.is_dir():
        return
    for p in trials_dir.iterdir():
        if p.name.startswith(".") and (".tmp-" in p.name or ".old-" in p.name):
            shutil.rmtree(p, ignore_errors=True)


@contextlib.contextmanager
def _locked(out_dir: Path):
    """Hold an exclusive lock on ``out_dir`` (two batches writing one directory would undo each other)."""
    import fcntl

    fd = os.open(out_dir / LOCK_FILE, os.O_RDWR | os.O_CREAT, 0o666)
    try:
        try:
            fcntl.flock(fd, fcntl.LOCK_EX | fcntl.LOCK_NB)
        except OSError:
            raise InvalidInputError("out_dir", f"another cspine batch is writing to {out_dir}") from None
        yield
    finally:
        os.close(fd)


def _status_frame(manifest: Manifest, records: Mapping[str, dict[str, Any]]):
    import pandas as pd

    rows = []
    for spec in manifest:
        r = records.get(spec.trial, {"status": "pending"})
        rows.append({"trial": spec.trial, "status": r["status"], "error": r.get("error", ""),
                     "seconds": round(r.get("seconds", float("nan")), 3),
                     "solved_fraction": r.get("solved_fraction", float("nan"))})
    return pd.DataFrame(rows, columns=list(STATUS_COLUMNS))


def _write_frame(path: Path, frame) -> None:
    text = frame.to_csv(index=False, na_rep="NaN", lineterminator="\n")
    write_atomically(path, lambda tmp: Path(tmp).write_text(text))


def _typed(values: Sequence[str]) -> list:
    """Condition values as numbers when every one is written as a number (``007`` stays text)."""
    given = [v for v in values if v]
    if given and all(_NUMBER.fullmatch(v) for v in given):
        if len(given) == len(values) and all(re.fullmatch(r"-?(0|[1-9][0-9]*)", v) for v in given):
            return [int(v) for v in values]
        return [float(v) if v else float("nan") for v in values]
    return [v if v else None for v in values]


def _combined_summary(manifest: Manifest, trials_dir: Path, records: Mapping[str, dict[str, Any]]):
    import pandas as pd

    parts = []
    for spec in manifest:
        r = records.get(spec.trial)
        if r is None or r["status"] not in ("done", "skipped"):
            continue
        frame = pd.read_csv(trials_dir / spec.trial / "summary.csv")
        conditions = {**spec.conditions, "helmet": r.get("helmet") or spec.conditions.get("helmet", "")}
        for column in reversed(("trial", *manifest.condition_columns)):
            frame.insert(0, column, spec.trial if column == "trial" else conditions.get(column, ""))
        parts.append(frame)
    columns = ["trial", *manifest.condition_columns, *SUMMARY_COLUMNS]
    if not parts:
        return pd.DataFrame(columns=columns)
    out = pd.concat(parts, ignore_index=True)[columns]
    for column in manifest.condition_columns:
        out[column] = _typed([str(v) for v in out[column]])
    out["trial"] = out["trial"].astype(str)
    return out


def _pending_reason(spec: TrialSpec, trials_dir: Path, digest: str, force: bool) -> str | None:
    """Why a trial must run ("new", "failed", "changed", "forced"), or None when it is done."""
    previous = _previous(trials_dir, spec.trial)
    if previous is None or (previous.get("status") == "done" and not _complete(trials_dir, spec.trial)):
        return "new"
    if previous.get("status") != "done":
        return "failed"
    if force:
        return "forced"
    return "changed" if previous.get("fingerprint") != digest else None


def run_batch(manifest: str | Path | Manifest, out_dir: str | Path, *, workers: int | None = None,
              scheduler: Any = None, threads_per_worker: int = 1, solver: str = "emg_assisted",
              undriven: str | None = None, undriven_value: float | None = None, exact: bool = False,
              force: bool = False, progress: bool = False, on_start: Callable[[dict[str, int]], None] | None = None,
              **solver_options) -> BatchResult:
    """Run every trial of a manifest, writing each result as it finishes (module docstring for the layout).

    Args:
        manifest: a manifest file (``docs/manifest.md``) or a :class:`Manifest`.
        out_dir: output directory (created); a rerun into it skips the trials already done.
        workers: local worker processes (default: as many as CPUs, at most one per trial to run);
            0 runs the trials one after the other in this process, without Dask.
        scheduler: None for a new ``dask.distributed.LocalCluster``; the address of a running
            scheduler (``tcp://host:8786``), or a ``distributed.Client``, to use its workers (they
            must see the manifest's files and ``out_dir`` under the same paths).
        threads_per_worker: threads of each local worker (1: the pipeline holds the GIL).
        solver, undriven, undriven_value, exact, solver_options: run_trial's, for every trial;
            the manifest's solver, undriven and undriven_value columns override them per trial.
        force: rerun the trials already done too.
        progress: show a progress bar (tqdm, on stderr).
        on_start: called with the counts {"trials", "skipped", "new", "failed", "changed", "forced"}
            before the first trial runs (the CLI prints them).

    Returns a :class:`BatchResult`.  Raises InvalidInputError for a bad manifest or argument,
    before anything runs; a trial's own failure is recorded and the others go on.
    """
    from ..emg.processing import validate_undriven
    from ..solve.optimization import SOLVERS

    started = time.perf_counter()
    if solver not in SOLVERS:
        raise InvalidInputError("solver", f"unknown solver {solver!r}; known: {', '.join(SOLVERS)}")
    if undriven_value is not None and undriven is None:
        undriven = "constant"
    if undriven is not None:
        if undriven_value is not None and undriven != "constant":
            raise InvalidInputError("undriven_value", f"applies to the constant rule, not {undriven}")
        validate_undriven(undriven, 0.0 if undriven_value is None else undriven_value)
    if workers is not None and (isinstance(workers, bool) or not isinstance(workers, int) or workers < 0):
        raise InvalidInputError("workers", f"must be a whole number >= 0, got {workers!r}")
    if workers is not None and scheduler is not None:
        raise InvalidInputError("workers", "applies to the local cluster; a scheduler has its own workers")
    if scheduler is not None and not isinstance(scheduler, str) and not hasattr(scheduler, "submit"):
        raise InvalidInputError("scheduler", f"an address or a distributed.Client, got {type(scheduler).__name__}")
    if not isinstance(threads_per_worker, int) or threads_per_worker < 1:
        raise InvalidInputError("threads_per_worker", f"must be a whole number >= 1, got {threads_per_worker!r}")
    manifest = manifest if isinstance(manifest, Manifest) else read_manifest(manifest)
    settings = RunSettings(solver, undriven, undriven_value, exact, dict(solver_options))
    for spec in manifest:
        if spec.emg is None and spec.c3d is None and SOLVERS[settings.for_trial(spec)["solver"]].needs_emg:
            raise InvalidInputError(_where(manifest.path, spec.line, "emg", spec.trial),
                                    f"required by solver {settings.for_trial(spec)['solver']} (without EMG use "
                                    "solver static_optimization)")
    out = Path(out_dir)
    if out.exists() and not out.is_dir():
        raise InvalidInputError("out_dir", f"{out} exists and is not a directory")
    with contextlib.ExitStack() as stack:
        # a scheduler is reached before anything is written: a wrong address leaves no trace
        client = stack.enter_context(_connect(scheduler)) if isinstance(scheduler, str) else scheduler
        out.mkdir(parents=True, exist_ok=True)
        stack.enter_context(_locked(out))
        records, status, summary = _run_locked(manifest, out, settings, workers, client, threads_per_worker, force,
                                               progress, on_start)
    by = {k: [t for t in status["trial"][status["status"] == k]] for k in ("done", "failed", "skipped")}
    errors = {r["trial"]: r["error"] for r in records.values() if r["status"] == "failed"}
    return BatchResult(out, by["done"], by["failed"], by["skipped"], errors, summary, status,
                       time.perf_counter() - started)


def _run_locked(manifest: Manifest, out: Path, settings: RunSettings, workers: int | None, client: Any,
                threads_per_worker: int, force: bool, progress: bool, on_start: Callable | None):
    """run_batch once it holds the lock on ``out``: plan, run, write batch.csv and summary.csv."""
    trials_dir = out / TRIALS_DIR
    _clean(trials_dir)
    run_id = uuid.uuid4().hex
    records: dict[str, dict[str, Any]] = {}
    pending: list[tuple[TrialSpec, str]] = []
    counts = {"trials": len(manifest), "skipped": 0, "new": 0, "failed": 0, "changed": 0, "forced": 0}
    for spec in manifest:
        digest = fingerprint(spec, settings)
        reason = _pending_reason(spec, trials_dir, digest, force)
        if reason is None:
            previous = _previous(trials_dir, spec.trial) or {}
            records[spec.trial] = {**previous, "status": "skipped", "seconds": float("nan")}
            counts["skipped"] += 1
        else:
            pending.append((spec, digest))
            counts[reason] += 1
    if on_start is not None:
        on_start(counts)
    _write_frame(out / "batch.csv", _status_frame(manifest, records))
    bar = None
    if progress and pending:
        from tqdm import tqdm
        bar = tqdm(total=len(pending), desc="cspine batch", unit="trial")

    def finished(record: dict[str, Any]) -> None:
        records[record["trial"]] = record
        _write_frame(out / "batch.csv", _status_frame(manifest, records))
        if bar is not None:
            failed = sum(r["status"] == "failed" for r in records.values())
            bar.set_postfix_str(f"{failed} failed" if failed else "", refresh=False)
            bar.update(1)

    try:
        if pending and workers == 0:
            for spec, digest in pending:
                try:
                    record = run_one(spec, out, settings, digest, run_id)
                except Exception as exc:        # not even its failure could be written (out of disk space?)
                    record = _lost(spec, out, exc)
                finished(record)
        elif pending and client is not None:
            _run_on_dask(client, pending, out, settings, run_id, finished)
        elif pending:
            n = min(workers or os.cpu_count() or 1, len(pending))
            with local_client(n, threads_per_worker) as local:
                _run_on_dask(local, pending, out, settings, run_id, finished)
    finally:
        if bar is not None:
            bar.close()
    status = _status_frame(manifest, records)
    summary = _combined_summary(manifest, trials_dir, records)
    _write_frame(out / "summary.csv", summary)
    _write_frame(out / "batch.csv", status)
    return records, status, summary


#: Seconds to wait for a scheduler given by address.
CONNECT_TIMEOUT_S = 10


@contextlib.contextmanager
def _connect(address: str):
    """A ``distributed.Client`` of the scheduler at ``address``, closed on exit."""
    from distributed import Client

    try:
        client = Client(address, timeout=CONNECT_TIMEOUT_S)
    except (OSError, ValueError, TypeError) as exc:
        raise InvalidInputError("scheduler", f"cannot connect to {address!r}: {exc}") from None
    with client:
        yield client


@contextlib.contextmanager
def local_client(workers: int, threads_per_worker: int = 1):
    """A ``distributed`` LocalCluster of ``workers`` processes set up for the pipeline, and its client.

    BLAS and OpenMP run on one thread per worker.  Dask's default MALLOC_TRIM_THRESHOLD_ for its
    workers is left out: it turns off glibc's adaptive mmap threshold, so that every array over
    128 KiB (a frame's 638 × 48 Jacobian is 245 KiB) is mapped and unmapped afresh, which makes
    run_trial 1.3-1.5x slower.  Both close on exit.
    """
    import dask
    from distributed import Client, LocalCluster

    with dask.config.set({"distributed.nanny.pre-spawn-environ.MALLOC_TRIM_THRESHOLD_": None}):
        with LocalCluster(n_workers=workers, threads_per_worker=threads_per_worker, processes=True,
                          dashboard_address=None, env=dict(ONE_THREAD_ENV)) as cluster, Client(cluster) as client:
            yield client


def _lost(spec: TrialSpec, out: Path, exc: Exception) -> dict[str, Any]:
    """The record of a trial whose task raised instead of returning (its worker died): written if possible."""
    record = {"trial": spec.trial, "status": "failed", "error": _one_line(exc), "seconds": float("nan"),
              "solved_fraction": float("nan"), "fingerprint": ""}
    with contextlib.suppress(OSError):
        record = _failure(spec, out / TRIALS_DIR, record, exc, "".join(traceback.format_exception(exc)))
    return record


def _run_on_dask(client, pending: Sequence[tuple[TrialSpec, str]], out: Path, settings: RunSettings, run_id: str,
                 finished: Callable[[dict[str, Any]], None]) -> None:
    """Submit one task per trial and hand each outcome to ``finished`` as it completes."""
    from distributed import as_completed

    futures = {client.submit(run_one, spec, str(out), settings, digest, run_id,
                             key=f"cspine-trial-{spec.trial}-{run_id[:8]}", pure=False): spec
               for spec, digest in pending}
    try:
        for future in as_completed(futures):
            spec = futures[future]
            try:
                record = future.result()
            except Exception as exc:    # the worker died (KilledWorker) or the task could not run there
                record = _lost(spec, out, exc)
            finished(record)
    finally:
        client.cancel([f for f in futures if not f.done()])     # interrupted: a shared scheduler drops the rest


__all__ = ["BatchResult", "MANIFEST_COLUMNS", "Manifest", "RunSettings", "TrialSpec", "fingerprint", "local_client",
           "read_manifest", "read_trial", "run_batch", "run_one", "warm_up"]
