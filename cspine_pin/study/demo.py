"""`cspine demo`: a synthetic subject through the thesis's protocol, end to end (§4.2.1, chapter 5).

One command shows the tool working before a user brings their own data:

1. a :class:`~cspine_pin.study.synthetic.SyntheticSubject` (50th-percentile male, a seed) performs the
   protocol of §4.2.1 — 7 postures × 4 helmet conditions × 3 repetitions, 84 trials; ``quick``:
   neutral and 45° flexion under every helmet, once — written as C3D files with their MVE trials
   and a manifest (``DIR/data``), as a laboratory would hand them over;
2. the manifest goes through :func:`cspine_pin.study.batch.run_batch` (Dask), the path a user's cohort
   takes: every file read back by the readers, EMG-assisted optimisation (eq 3.31) frame by
   frame, per-trial NetCDF under ``DIR/batch/trials``;
3. ``DIR/summary.csv``: the median compression and shears of every trial's hold, by level
   (columns trial, posture, helmet, level, compression_N, ap_shear_N, ml_shear_N);
   ``DIR/figures/``: compression and AP shear by level, and C5-C6 compression and shears by
   helmet and posture (the demo's counterparts of the thesis's Figures 5.1-5.6), and the median muscle
   gain per muscle and posture against the 0.5-1.5 margin (Figures 4.1-4.7); ``DIR/viewer/``: the
   offline viewer (:mod:`cspine_pin.viz`) of a few representative trials, ``<posture>_<helmet>.html``;
4. the thesis's qualitative findings checked on these numbers (chapter 4-5): compression rises
   from C0-C1 to C4-C5 and then levels off; 45° flexion about doubles it; at C5-C6 the helmet and
   the NVG raise it over no helmet and the counterweight does not bring it back down.

Postures this model's muscles cannot hold (the synthetic subject's known solution saturates on
part of the hold: with the calibrated passive neck, 45° of rotation combined with 45° of flexion or
30° of extension, where the rotators fall short at C2-C3 and C0-C1; README, The passive neck)
are analysed and reported like the others, but named, with where the
muscles fall short (:meth:`~cspine_pin.study.synthetic.SyntheticSubject.hold_shortfall_Nm`), and left out
of the helmet finding: their loads say nothing about the helmets.

Muscles no electrode drives follow the default undriven rule, a constant 2 % of MVE
(:data:`cspine_pin.emg.DEFAULT_UNDRIVEN_VALUE`): with the thesis's rule (passive force only) this
model cannot balance the C0-C1 and C1-C2 moments (see :mod:`cspine_pin.study.synthetic`, whose
truth uses the same floor).
"""

from __future__ import annotations

import contextlib
import dataclasses
import functools
import os
import time
from pathlib import Path
from typing import Any, Callable, Sequence

import numpy as np
import pandas as pd
import xarray as xr
from distributed import as_completed
from matplotlib.figure import Figure
from threadpoolctl import threadpool_limits
from tqdm import tqdm

from ..exceptions import InvalidInputError
from ..files import write_atomically
from ..io.manifest import write_manifest
from ..names import HELMETS, LEVELS
from .batch import TRIALS_DIR, check_workers, local_client, run_batch
from .batch_outputs import locked, remove_temporary
from .synthetic import SyntheticSubject, write
from ..anatomy.anatomy import Anatomy
from ..model.neck import NeckModel

#: The thesis's protocol (§4.2.1) and the subset of ``--quick``.
FULL_POSTURES: tuple[str, ...] = ("neutral", "lat20", "ext30", "flex45", "rot45", "rot45ext30", "rot45flex45")
QUICK_POSTURES: tuple[str, ...] = ("neutral", "flex45")
FULL_REPETITIONS = 3
QUICK_REPETITIONS = 1
#: Columns of the demo's summary.csv.
DEMO_COLUMNS: tuple[str, ...] = ("trial", "posture", "helmet", "level", "compression_N", "ap_shear_N",
                                    "ml_shear_N")
#: A posture the synthetic subject "holds" when its known solution balances this fraction of the hold.
HELD_FRACTION = 0.95
#: The level where the helmet findings are read (chapter 5).
HELMET_LEVEL = "C5-C6"


@dataclasses.dataclass(frozen=True)
class Finding:
    """One qualitative finding of the thesis, checked on the demo's numbers."""

    claim: str
    holds: bool
    detail: str


@dataclasses.dataclass
class DemoResult:
    """What :func:`run_demo` made: the summary table, the findings and where everything is."""

    out_dir: Path
    summary: Any                          # pandas DataFrame, DEMO_COLUMNS
    findings: list[Finding]
    figures: list[Path]
    failed: list[str]
    unsolved: list[str]
    seconds: float
    beyond_capacity: list[str] = dataclasses.field(default_factory=list)
    #: for each posture beyond the model's muscles, where they fall short holding it still (no helmet)
    shortfall: dict[str, str] = dataclasses.field(default_factory=dict)
    #: the synthetic subject's own compression by level (N) in the neutral posture without a helmet:
    #: its known solution held still (``SyntheticSubject.hold_loads_N``), what the analysis should recover
    truth_neutral_N: dict[str, float] = dataclasses.field(default_factory=dict)
    #: the offline viewer files of a few trials (DIR/viewer/<posture>_<helmet>.html)
    viewers: list[Path] = dataclasses.field(default_factory=list)

    @property
    def ok(self) -> bool:
        return not self.failed and all(f.holds for f in self.findings)

    def table(self, level: str = HELMET_LEVEL):
        """Median compression (N) at ``level`` over the repetitions: postures × helmets."""
        s = self.summary
        sel = s[s["level"] == level]
        out = sel.pivot_table(index="posture", columns="helmet", values="compression_N", aggfunc="median")
        helmets = [h for h in HELMETS if h in out.columns]
        postures = [p for p in FULL_POSTURES if p in out.index]
        return out.loc[postures, helmets]


def _median_by(summary, posture: str, helmet: str | None = None, column: str = "compression_N"):
    """Median of ``column`` per level (Series indexed by level, model order) over trials."""
    sel = summary[summary["posture"] == posture]
    if helmet is not None:
        sel = sel[sel["helmet"] == helmet]
    return sel.groupby("level", sort=False)[column].median()


def ap_shear_profile(summary, levels: Sequence[str], postures: Sequence[str] = ("neutral", "flex45")):
    """Median AP shear (N, + anterior) by level, no helmet: postures × levels (thesis §5.3.1, Figure 5.2)."""

    medians = {p: _median_by(summary, p, "none", "ap_shear_N") for p in postures}
    return pd.DataFrame({p: m.reindex(list(levels)) for p, m in medians.items() if not m.empty}).T


#: "Compression rises from C0-C1 to C4-C5 and then levels off" (§5.3.1: "generally increases as one
#: moves down the vertebral column but does not change significantly after the C4-C5 joint"):
#: C4-C5 at least this many times C0-C1 ...
LEVEL_RISE_MIN = 1.25
#: ... and no level below C4-C5 more than this many times C4-C5.
LEVEL_SPREAD_MAX = 1.25


def level_profile_ratios(compression_N: np.ndarray, levels: Sequence[str]) -> tuple[float, float]:
    """(C4-C5 / C0-C1, largest level below C4-C5 / C4-C5) of a compression profile by level."""
    c = np.asarray(compression_N, dtype=float)
    levels = list(levels)
    mid = levels.index("C4-C5")
    return float(c[mid] / c[levels.index("C0-C1")]), float(c[mid + 1:].max() / c[mid])


def findings(summary, levels: Sequence[str], exclude: Sequence[str] = ()) -> list[Finding]:
    """The thesis's qualitative findings (chapter 4, chapter 5) checked on a demo summary.

    * compression rises from C0-C1 to C4-C5 and then levels off (the neutral posture without a
      helmet): C4-C5 above C0-C1 by at least 25 %, and no level below C4-C5 more than 25 % above it
      (:data:`LEVEL_RISE_MIN`, :data:`LEVEL_SPREAD_MAX`, :func:`level_profile_ratios`);
    * 45° flexion about doubles compression: at C4-C5 and C5-C6 the ratio flex45/neutral lies
      within 1.5-3;
    * at C5-C6, in every posture run, hOnly and hNVG raise compression over no helmet, and the
      counterweight takes back less than a third of what the NVG helmet added (the thesis: "compression
      at this level did not change when the counterweight was added (p = 0.66)", §5.3.2).

    ``exclude``: postures left out of the helmet finding (the demo's: those the synthetic subject
    cannot hold with this model's muscles, whose loads say nothing about the helmets).
    """
    out: list[Finding] = []
    levels = list(levels)
    neutral = _median_by(summary, "neutral", "none")
    if neutral.empty or not set(levels) <= set(neutral.index):
        out.append(Finding("compression rises from C0-C1 to C4-C5 and then levels off", False,
                           "no neutral trial without a helmet"))
    else:
        n = neutral.reindex(levels)
        rise, spread = level_profile_ratios(n.to_numpy(float), levels)
        out.append(Finding("compression rises from C0-C1 to C4-C5 and then levels off",
                           rise >= LEVEL_RISE_MIN and spread <= LEVEL_SPREAD_MAX,
                           "neutral, no helmet: " + ", ".join(f"{k} {v:.0f} N" for k, v in n.items())
                           + f" (C4-C5/C0-C1 {rise:.2f}, largest below C4-C5 / C4-C5 {spread:.2f})"))
    flex = _median_by(summary, "flex45", "none")
    if neutral.empty or flex.empty:
        out.append(Finding("45° flexion about doubles compression", False, "needs neutral and flex45 without a helmet"))
    else:
        ratios = {lvl: float(flex[lvl] / neutral[lvl]) for lvl in ("C4-C5", "C5-C6")}
        out.append(Finding("45° flexion about doubles compression", all(1.5 <= r <= 3.0 for r in ratios.values()),
                           ", ".join(f"{k} ×{r:.2f}" for k, r in ratios.items())))
    claim = f"helmets raise {HELMET_LEVEL} compression; the counterweight does not bring it back down"
    helmets = HELMETS
    sel = summary[(summary["level"] == HELMET_LEVEL) & ~summary["posture"].isin(list(exclude))]
    table = sel.pivot_table(index="posture", columns="helmet", values="compression_N", aggfunc="median")
    if table.empty or not set(helmets) <= set(table.columns) or table[list(helmets)].isna().any().any():
        out.append(Finding(claim, False, "needs every posture under all four helmet conditions"))
    else:
        t = table[list(helmets)]
        raised = (t["hOnly"] > t["none"]) & (t["hNVG"] > t["none"])
        # back down: the counterweight takes back a third or more of what the NVG helmet added
        taken_back = (t["hNVG"] - t["hCW_NVG"]) / (t["hNVG"] - t["none"])
        holds = bool(raised.all() and (taken_back < 1.0 / 3.0).all())
        detail = "; ".join(f"{p}: " + ", ".join(f"{h} {t.loc[p, h]:.0f} N" for h in helmets)
                           + f" (counterweight takes back {100 * taken_back[p]:.0f} % of the NVG helmet's rise)"
                           for p in t.index)
        if exclude:
            detail += f" (left out: {', '.join(exclude)})"
        out.append(Finding(claim, holds, detail))
    return out


def _figures(summary, levels: Sequence[str], out_dir: Path, beyond: Sequence[str] = ()) -> list[Path]:
    """Compression and AP shear by level (each posture, no helmet); C5-C6 compression, AP and ML
    shear by posture and helmet."""
    out_dir.mkdir(parents=True, exist_ok=True)
    paths = []

    def save(fig, name: str) -> None:
        fig.tight_layout()
        paths.append(out_dir / name)
        write_atomically(paths[-1], lambda tmp: fig.savefig(tmp, dpi=120, format="png"))

    # by level, no helmet (Figures 5.1 and 5.2): every posture run; AP shear + anterior
    for column, name, label, title in (
            ("compression_N", "compression_by_level.png", "compression (N)", "Compression by level, no helmet"),
            ("ap_shear_N", "ap_shear_by_level.png", "anteroposterior shear (N, + anterior)",
             "Anteroposterior shear by level, no helmet")):
        fig = Figure(figsize=(6, 4.5))
        ax = fig.subplots()
        for posture in FULL_POSTURES:
            med = _median_by(summary, posture, "none", column)
            if med.empty:
                continue
            med = med.reindex(levels)
            held = posture not in beyond
            ax.plot(med.values, range(len(levels)), marker="o", linestyle="-" if held else "--",
                    label=posture if held else f"{posture}* (beyond the model's muscles)")
        if column != "compression_N":
            ax.axvline(0.0, color="0.5", linewidth=0.8)
        ax.set_yticks(range(len(levels)), levels)
        ax.invert_yaxis()
        ax.set_xlabel(f"{label}, median over the hold")
        ax.set_title(title)
        ax.legend(fontsize=7, loc="best", framealpha=0.6)
        ax.grid(alpha=0.3)
        save(fig, name)

    # at C5-C6 by posture and helmet (Figures 5.3-5.6)
    sel = summary[summary["level"] == HELMET_LEVEL]
    for column, name, label in (("compression_N", "c5_c6_by_helmet.png", "compression"),
                                ("ap_shear_N", "c5_c6_ap_shear_by_helmet.png", "anteroposterior shear (+ anterior)"),
                                ("ml_shear_N", "c5_c6_ml_shear_by_helmet.png", "mediolateral shear (+ right)")):
        table = sel.pivot_table(index="posture", columns="helmet", values=column, aggfunc="median")
        helmets = [h for h in HELMETS if h in table.columns]
        postures = [p for p in FULL_POSTURES if p in table.index]
        fig = Figure(figsize=(7, 4.5))
        ax = fig.subplots()
        width = 0.8 / max(len(helmets), 1)
        for k, h in enumerate(helmets):
            ax.bar(np.arange(len(postures)) + (k - (len(helmets) - 1) / 2) * width, table.loc[postures, h].values,
                   width, label=h)
        ax.set_xticks(range(len(postures)), [p + ("*" if p in beyond else "") for p in postures], rotation=20)
        ax.set_ylabel(f"{HELMET_LEVEL} {label} (N)")
        ax.set_title(f"{HELMET_LEVEL} {label.split(' (')[0]} by posture and helmet")
        if column != "compression_N":
            ax.axhline(0.0, color="0.5", linewidth=0.8)
        if any(p in beyond for p in postures):
            fig.text(0.01, 0.01, "* beyond this model's muscles: the synthetic subject cannot hold it", fontsize=7)
        ax.legend(fontsize=8)
        ax.grid(axis="y", alpha=0.3)
        save(fig, name)
    return paths


@dataclasses.dataclass
class _TrialMaker:
    """A worker's synthetic subject and the MVE files it has written to one data directory."""

    subject: SyntheticSubject
    written: dict[tuple[str, str], Path] = dataclasses.field(default_factory=dict)


@functools.lru_cache(maxsize=4)
def _maker(seed: int, data_dir: str) -> _TrialMaker:
    # one per worker process and seed: building the subject's models takes seconds, a trial less
    return _TrialMaker(SyntheticSubject(seed=seed))


def _make_trial(seed: int, posture: str, helmet: str, repetition: int, hold_s: float, data_dir: str):
    """One synthetic trial written to ``data_dir``: (its manifest rows, posture, fraction of the hold
    whose known solution balances the moments).  Runs on a worker or here."""
    maker = _maker(seed, data_dir)
    with threadpool_limits(limits=1):
        st = maker.subject.trial(posture, helmet, repetition, hold_s=hold_s)
        specs = write(data_dir, [st], format="c3d", manifests=False, written=maker.written)
    return specs, st.posture, float(np.mean(st.solution_status[st.hold_frames] == "solved"))


def _remove_leftovers(batch_dir: Path) -> None:
    """The temporaries under ``batch_dir`` whose writers are gone, under the batch lock (another batch
    writing there keeps its own)."""
    if batch_dir.is_dir():
        with contextlib.suppress(InvalidInputError), locked(batch_dir):
            remove_temporary(batch_dir / TRIALS_DIR)


def _map(client, fn: Callable, specs: list[tuple], progress: bool, what: str) -> list:
    """``fn(*spec)`` for every spec, on the client's workers (or here without one), in order."""
    bar = None
    if progress:
        bar = tqdm(total=len(specs), desc=what, unit="trial", leave=False)
    try:
        if client is None:
            out = []
            for spec in specs:
                out.append(fn(*spec))
                if bar is not None:
                    bar.update()
            return out
        futures = client.map(fn, *zip(*specs), pure=False)
        for _ in as_completed(futures):
            if bar is not None:
                bar.update()
        return client.gather(futures)
    finally:
        if bar is not None:
            bar.close()


def run_demo(out_dir: str | Path, *, quick: bool = False, workers: int | None = None, seed: int = 0,
             hold_s: float = 15.0, progress: bool = False, log: Callable[[str], None] = lambda s: None) -> DemoResult:
    """Make a synthetic subject, run its protocol, write the outputs, check the findings.

    Args:
        out_dir: where everything goes (``data/``, ``batch/``, ``summary.csv``, ``figures/``).
        quick: neutral and flex45 under every helmet, once (8 trials) instead of the 84 trials.
        workers: Dask worker processes for the analysis (default: one per CPU).
        seed: the synthetic subject's seed (the same seed, the same data, bitwise).
        hold_s: the hold at each target (15 s in §4.2.1; shorter for tests).
        progress: progress bars; log: called with one line per step.
    """

    check_workers(workers)
    started = time.perf_counter()
    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    postures = QUICK_POSTURES if quick else FULL_POSTURES
    repetitions = QUICK_REPETITIONS if quick else FULL_REPETITIONS
    subject = SyntheticSubject(seed=seed)
    helmets = HELMETS
    n_trials = len(postures) * len(helmets) * repetitions
    log(f"synthetic subject {subject.name} (seed {seed}): {n_trials} trials "
        f"({len(postures)} postures × {len(helmets)} helmets × {repetitions}) → {out / 'data'}")
    specs = [(seed, posture, helmet, repetition, hold_s, str(out / "data"))
             for helmet in helmets for posture in postures for repetition in range(1, repetitions + 1)]
    manifest = out / "data" / "manifest.csv"
    with contextlib.ExitStack() as stack:
        # run last, once the cluster is closed: a Ctrl-C's leftovers of its workers are removed (run_batch
        # leaves a scheduler's alone, whose workers may still be writing)
        stack.callback(_remove_leftovers, out / "batch")
        client = None if workers == 0 else stack.enter_context(local_client(workers or os.cpu_count() or 1))
        # the trials are made where they are analysed: on the cluster's workers, one task each
        made = _map(client, _make_trial, specs, progress, "synthetic trials")
        write_manifest(manifest, [spec for specs, _, _ in made for spec in specs])
        truth_held: dict[str, list[float]] = {}
        for _, posture, held in made:
            truth_held.setdefault(posture, []).append(held)
        beyond = [p for p in postures if min(truth_held.get(p, [1.0])) < HELD_FRACTION]
        if beyond:
            log(f"beyond this model's muscles (the synthetic subject cannot hold them, see cspine_pin.study.synthetic): "
                f"{', '.join(beyond)}")
        log(f"analysis: {manifest} → {out / 'batch'}")
        options = {"workers": 0} if client is None else {"scheduler": client}
        batch = run_batch(manifest, out / "batch", progress=progress, **options)
    combined = pd.read_csv(out / "batch" / "summary.csv")
    summary = combined[list(DEMO_COLUMNS)].copy()
    write_atomically(out / "summary.csv", lambda tmp: summary.to_csv(tmp, index=False, float_format="%.2f"))
    levels = LEVELS
    figs = _figures(summary, levels, out / "figures", beyond)
    figs.append(_gain_figure(out, manifest, postures))
    viewers = _viewer_files(out, manifest, log)
    result = DemoResult(out, summary, findings(summary, levels, exclude=beyond), figs, list(batch.failed),
                        list(batch.unsolved), time.perf_counter() - started, beyond,
                        {p: describe_shortfall(subject.hold_shortfall_Nm(p), levels) for p in beyond},
                        dict(zip(levels, subject.hold_loads_N("neutral")[0][:, 0].tolist())), viewers)
    return result


# --- the viewer files and the muscle-gain figure (issue 17) -----------------------------------------
#: trials the demo writes a viewer file for, when it ran them: (posture, helmet), repetition 1
VIEWER_TRIALS: tuple[tuple[str, str], ...] = (("neutral", "none"), ("flex45", "hNVG"), ("rot45", "hNVG"))
VIEWER_DIR = "viewer"
GAIN_FIGURE = "muscle_gain_by_posture.png"


def _finished_trials(out: Path, manifest: Path):
    """The manifest's rows whose result.nc the batch wrote, with that path."""
    rows = pd.read_csv(manifest)
    rows["result"] = [out / "batch" / TRIALS_DIR / t / "result.nc" for t in rows["trial"]]
    return rows[[p.is_file() for p in rows["result"]]]


def _viewer_files(out: Path, manifest: Path, log: Callable[[str], None]) -> list[Path]:
    """``DIR/viewer/<posture>_<helmet>.html`` for the trials of :data:`VIEWER_TRIALS` that ran."""
    from .. import viz                   # see _gain_figure
    rows = _finished_trials(out, manifest)
    written = []
    for posture, helmet in VIEWER_TRIALS:
        pick = rows[(rows["posture"] == posture) & (rows["helmet"] == helmet) & (rows["repetition"] == 1)]
        if pick.empty:
            continue
        path = out / VIEWER_DIR / f"{posture}_{helmet}.html"
        viz.export_result_html(pick["result"].iloc[0], path)
        written.append(path)
    if written:
        log(f"viewer files: {', '.join(str(p) for p in written)}")
    return written


def _gain_figure(out: Path, manifest: Path, postures: Sequence[str]) -> Path:
    """Figures 4.1-4.7's counterpart: median muscle gains by posture, no helmet, with the 0.5-1.5 margin."""
    # imported here, not with the module: the viewer imports meshcat, whose import makes ZeroMQ contexts
    # (and their threads) in every process importing cspine_pin, the batch's workers too
    from .. import viz
    rows = _finished_trials(out, manifest)
    rows = rows[rows["helmet"] == "none"]
    trials = []
    for row in rows.itertuples():
        with xr.open_dataset(row.result) as ds:
            trials.append((row.posture, ds[["gain", "status"]].load(), (row.hold_start_s, row.hold_end_s)))
    anatomy = Anatomy(NeckModel.build())
    return viz.gain_figure(viz.muscle_gains(trials, anatomy), out / "figures" / GAIN_FIGURE, postures)


def describe_shortfall(shortfall_Nm: np.ndarray, levels: Sequence[str]) -> str:
    """The largest moment the muscles cannot supply (``SyntheticSubject.hold_shortfall_Nm``), in words."""
    i, k = np.unravel_index(int(np.argmax(np.abs(shortfall_Nm))), shortfall_Nm.shape)
    if shortfall_Nm[i, k] == 0.0:
        return "held still, short only while moving or with the antagonists' co-contraction"
    dof = ("flexion", "lateral bending", "axial rotation")[k]
    return f"{levels[i]} {dof} short by {abs(shortfall_Nm[i, k]):.2g} N·m"


def report(result: DemoResult) -> str:
    """The demo's printout: C5-C6 compression by helmet and posture, the findings, the files."""
    lines = [f"{HELMET_LEVEL} compression (N), median over the hold and the repetitions:", ""]
    table = result.table()
    lines.append(table.to_string(float_format=lambda v: f"{v:7.0f}"))
    lines.append("")
    lines.append("The thesis's findings on these numbers:")
    for f in result.findings:
        lines.append(f"  [{'ok' if f.holds else 'NOT MET'}] {f.claim}: {f.detail}")
    if result.truth_neutral_N:
        c = np.array(list(result.truth_neutral_N.values()))
        rise, spread = level_profile_ratios(c, list(result.truth_neutral_N))
        lines.append("  The synthetic subject's own neutral compression (its known solution held still, no helmet): "
                     + ", ".join(f"{k} {v:.0f} N" for k, v in result.truth_neutral_N.items())
                     + f" (C4-C5/C0-C1 {rise:.2f}, largest below C4-C5 / C4-C5 {spread:.2f}; "
                       "what it depends on: scripts/level_profile.py)")
    if result.beyond_capacity:
        lines.append(f"  Postures this model's muscles cannot hold (the synthetic subject's known solution saturates "
                     f"on part of the hold, so their loads are not comparable with the thesis's): "
                     f"{', '.join(result.beyond_capacity)}.")
        for posture in result.beyond_capacity:
            if posture in result.shortfall:
                lines.append(f"    {posture}: {result.shortfall[posture]} when held still (no helmet)")
    profile = ap_shear_profile(result.summary, list(result.summary["level"].unique()))
    if not profile.empty:
        lines.append("")
        lines.append("Anteroposterior shear (N, + anterior), no helmet, by level (thesis §5.3.1, Figure 5.2):")
        lines.append(profile.to_string(float_format=lambda v: f"{v:6.0f}"))
    if result.failed:
        lines.append(f"failed trials: {', '.join(result.failed)} (see {result.out_dir / 'batch' / 'batch.csv'})")
    if result.unsolved:
        lines.append(f"trials with unsolved frames (their loads NaN there): {', '.join(result.unsolved)}")
    lines.append("")
    lines.append(f"summary: {result.out_dir / 'summary.csv'}; per-trial NetCDF: {result.out_dir / 'batch' / 'trials'}")
    lines.append("figures: " + ", ".join(str(p) for p in result.figures))
    if result.viewers:
        lines.append("viewer (offline HTML, open in a browser): " + ", ".join(str(p) for p in result.viewers))
    lines.append(f"{len(result.summary['trial'].unique())} trials in {result.seconds:.0f} s")
    return "\n".join(lines)


__all__ = ["DemoResult", "Finding", "LEVEL_RISE_MIN", "LEVEL_SPREAD_MAX", "ap_shear_profile", "describe_shortfall",
           "findings", "level_profile_ratios", "report", "run_demo"]
