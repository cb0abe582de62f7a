"""The muscle gains by muscle and posture against the thesis's performance margin (Figures 4.1-4.7).

§4.3.1: a fascicle's (element's) gain is its median over the trial's hold; a muscle's gain is the
mean over its elements; the figures show, per posture without a helmet, each muscle's mean ±
standard error over the trials (here the repetitions and the two sides), against the margin 0.5-1.5
outside which a gain is flagged (orange bars).
"""

from __future__ import annotations

from pathlib import Path
from typing import Iterable, Sequence

import numpy as np
import pandas as pd
import xarray as xr
from matplotlib.figure import Figure

from ..anatomy.anatomy import Anatomy
from ..files import write_atomically

#: the thesis's performance margin of a muscle gain (§4.3.1)
GAIN_MARGIN = (0.5, 1.5)
#: top of the gain axis (the thesis's figures show gains "even exceeding 3.0")
GAIN_AXIS_TOP = 4.0


def muscle_gains(trials: Iterable[tuple[str, xr.Dataset, tuple[float, float] | None]], anatomy: Anatomy) -> pd.DataFrame:
    """Per trial, muscle and side: the mean over the muscle's elements of each element's median gain
    over the hold's solved frames.  ``trials``: (posture, result dataset, hold window in s or None).
    Columns posture, trial, muscle, side, gain (NaN where no frame of the hold was solved)."""
    table = anatomy.muscles
    rows = []
    for posture, ds, window in trials:
        held = ds if window is None else ds.sel(time=slice(*window))
        gain = np.where(held["status"].values[:, None] == "solved", held["gain"].values, np.nan)
        solved = np.isfinite(gain).any(axis=0)
        median = np.full(gain.shape[1], np.nan)
        median[solved] = np.nanmedian(gain[:, solved], axis=0)
        for mi, (name, side) in enumerate(zip(table.names, table.sides)):
            values = median[table.element_muscle == mi]
            values = values[np.isfinite(values)]
            rows.append({"posture": posture, "trial": ds.attrs.get("trial", ""), "muscle": name, "side": side,
                         "gain": float(values.mean()) if values.size else np.nan})
    return pd.DataFrame(rows)


def gain_figure(gains: pd.DataFrame, path: str | Path, postures: Sequence[str]) -> Path:
    """One panel per posture: each muscle's mean gain ± standard error (over trials and sides), the
    margin 0.5-1.5 dotted red, written atomically as a PNG."""
    postures = [p for p in postures if p in set(gains["posture"])]
    muscles = list(dict.fromkeys(gains["muscle"]))
    fig = Figure(figsize=(max(8.0, 0.28 * len(muscles)), 2.6 * max(len(postures), 1)))
    axes = np.atleast_1d(fig.subplots(max(len(postures), 1), 1, sharex=True))
    x = np.arange(len(muscles))
    for ax, posture in zip(axes, postures):
        by = gains[gains["posture"] == posture].groupby("muscle", sort=False)["gain"]
        mean = by.mean().reindex(muscles)
        count = by.count().reindex(muscles)
        se = (by.std(ddof=1) / np.sqrt(count)).reindex(muscles)
        outside = (mean < GAIN_MARGIN[0]) | (mean > GAIN_MARGIN[1])
        ax.bar(x, mean.values, color=np.where(outside, "tab:orange", "tab:blue"), width=0.7)
        ax.errorbar(x, mean.values, yerr=se.fillna(0.0).values, fmt="none", ecolor="k", elinewidth=0.8, capsize=2)
        for bound in GAIN_MARGIN:
            ax.axhline(bound, color="red", linestyle=":", linewidth=1.2)
        # the axis stops at GAIN_AXIS_TOP so that the margin stays readable; taller bars say their value
        ax.set_ylim(0.0, GAIN_AXIS_TOP)
        for xi, value in zip(x, mean.values):
            if np.isfinite(value) and value > GAIN_AXIS_TOP:
                ax.text(xi, GAIN_AXIS_TOP * 0.97, f"{value:.1f}", ha="center", va="top", fontsize=6, rotation=90)
        ax.set_ylabel("gain")
        ax.set_title(f"{posture}, no helmet: median gain per muscle (mean ± SE over trials and sides); "
                     f"margin {GAIN_MARGIN[0]:g}-{GAIN_MARGIN[1]:g} dotted", fontsize=9, loc="left")
        ax.grid(axis="y", alpha=0.3)
    axes[-1].set_xticks(x, [m.replace("_", " ") for m in muscles], rotation=90, fontsize=7)
    fig.tight_layout()
    path = Path(path)
    write_atomically(path, lambda tmp: fig.savefig(tmp, dpi=110, format="png"))
    return path
