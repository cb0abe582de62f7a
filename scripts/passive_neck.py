"""The passive neck against the in-vitro data: a figure and a table (issue 16, item 1).

For every (study, level, motion) of the thesis's Tables 2.14-2.16, the model's range of motion
under that study's test moment (cspine_pin.anatomy.passive) beside the study's mean ± 2 SD, one
panel per motion; and every level's moment-angle curves.  Writes FIGURE (PNG) and, with --csv,
the comparison as CSV; prints the count within ± 2 SD per motion and level.

    python scripts/passive_neck.py --out docs/passive_neck.png [--csv passive_neck.csv] [--passive thesis]

The calibrated tissues by default (models/anatomy/passive_calibration.yaml); --passive thesis shows the
thesis's (slack 1.05 × neutral, Table 3.4 at every level).
"""

from __future__ import annotations

import argparse
from pathlib import Path

import numpy as np
import pandas as pd
from matplotlib.figure import Figure

from cspine_pin.anatomy import Anatomy
from cspine_pin.anatomy.anatomy import PASSIVE_TISSUES
from cspine_pin.anatomy.passive import MOTIONS, in_vitro_comparison, passive_moment_Nm
from cspine_pin.files import write_atomically
from cspine_pin.model.neck import NeckModel

CURVE_ANGLES_DEG = np.linspace(0.0, 30.0, 61)


def comparison_frame(anat: Anatomy) -> pd.DataFrame:
    rows = []
    for c in in_vitro_comparison(anat):
        t = c.target
        rows.append({"table": t.table, "study": t.study, "moment_Nm": t.moment_Nm, "level": t.level,
                     "motion": t.motion, "in_vitro_rom_deg": t.rom_deg, "in_vitro_sd_deg": t.sd_deg,
                     "model_rom_deg": c.model_rom_deg, **{f"model_{d}_deg": a for d, a in c.angles_deg.items()},
                     "within_2sd": c.within_2sd})
    return pd.DataFrame(rows)


def figure(anat: Anatomy, frame: pd.DataFrame, path: Path) -> None:
    fig = Figure(figsize=(13, 8), layout="constrained")
    axes = fig.subplots(2, 3)
    levels = list(anat.neck.levels)
    for k, motion in enumerate(MOTIONS):
        ax = axes[0, k]
        rows = frame[frame["motion"] == motion]
        x = np.array([levels.index(lvl) for lvl in rows["level"]], dtype=float)
        jitter = (rows.groupby("level").cumcount().to_numpy() - 2.0) * 0.06
        sd = rows["in_vitro_sd_deg"].fillna(0.0).to_numpy()
        ax.errorbar(x + jitter, rows["in_vitro_rom_deg"], yerr=2.0 * sd, fmt="o", ms=3, color="0.45", lw=0.8,
                    label="in vitro, mean ± 2 SD (Tables 2.14-2.16)")
        ax.scatter(x + jitter, rows["model_rom_deg"], marker="x", s=18, color="C3",
                   label="model under the study's moment")
        ax.set_xticks(range(len(levels)), levels, rotation=45)
        ax.set_title(f"{motion.replace('_', ' ')}: range of motion")
        ax.set_ylabel("°")
        within = rows["within_2sd"].dropna()
        ax.text(0.02, 0.97, f"{int(within.sum())} of {len(within)} within ± 2 SD", transform=ax.transAxes, va="top")
        if k == 0:
            ax.legend(loc="center right", fontsize=7)
        ax = axes[1, k]
        for i, level in enumerate(levels):
            for direction, style in zip(MOTIONS[motion], ("-", "--")):
                m = passive_moment_Nm(anat, level, direction, CURVE_ANGLES_DEG)
                ax.plot(CURVE_ANGLES_DEG, m, style, color=f"C{i}", lw=1, label=level if style == "-" else None)
        ax.set_ylim(0.0, 3.0)
        ax.set_xlabel(f"angle, ° ({' solid, '.join(MOTIONS[motion])} dashed)")
        ax.set_ylabel("passive moment, N·m")
        if k == 0:
            ax.legend(fontsize=7, ncols=2)
    write_atomically(path, lambda tmp: fig.savefig(tmp, dpi=110, format="png"), suffix=".tmp.png")


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--out", type=Path, required=True, help="the figure (PNG)")
    parser.add_argument("--csv", type=Path, help="also write the comparison as CSV")
    parser.add_argument("--passive", choices=PASSIVE_TISSUES, default="calibrated", help="which passive tissues")
    args = parser.parse_args()
    anat = Anatomy(NeckModel.build(), passive=args.passive)
    frame = comparison_frame(anat)
    figure(anat, frame, args.out)
    if args.csv:
        write_atomically(args.csv, lambda tmp: frame.to_csv(tmp, index=False, float_format="%.3f"))
    with_sd = frame.dropna(subset=["within_2sd"])
    print(f"{int(with_sd['within_2sd'].sum())} of {len(with_sd)} targets with an SD within the mean ± 2 SD")
    table = with_sd.groupby(["motion", "level"])["within_2sd"].agg(["sum", "count"])
    ratio = frame.groupby(["motion", "level"]).apply(lambda g: float(np.median(g["model_rom_deg"] / g["in_vitro_rom_deg"])),
                                                     include_groups=False)
    print(table.assign(median_model_over_in_vitro=ratio.round(2)).to_string())
    print(f"wrote {args.out}" + (f" and {args.csv}" if args.csv else ""))


if __name__ == "__main__":
    main()
