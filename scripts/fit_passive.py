"""A first look at issue 16's passive calibration: how far level-by-level tissue parameters can bring
the model's in-vitro ranges of motion to Tables 2.14-2.16.  Explorative: it fits and reports, it
writes no anatomy data (the calibration proper, which changes every load, is issue 16's item 2).

Each level's targets (cspine_pin.anatomy.passive.IN_VITRO_ROM) depend almost only on the ligaments
that cross it and its disc, so the fit splits by level (C0-C1 and C1-C2 together: the TM, alar and
apical ligaments cross both).  Its parameters, within stated bounds:

* per ligament entry crossing the level: its slack length × (1 + δ), δ in [-0.05, 0.30];
* per disc level and direction (flexion, extension, lateral bending, axial rotation): B × e^β,
  β in [-3, 3] (eq 3.13's scale; A kept: the curve's shape).

The residual of a target with an SD is (model ROM - mean) / SD, least squares (scipy's TRF).  The
model's range under a moment is read from each direction's moment-angle curve sampled every 0.25°
(linear interpolation), not root-found: the fit needs hundreds of evaluations.

    python scripts/fit_passive.py [--levels C1-C2,C4-C5] [--max-evaluations N] [--json]
"""

from __future__ import annotations

import argparse
import dataclasses
import json

import numpy as np
from scipy.optimize import least_squares

from cspine_pin.anatomy import Anatomy
from cspine_pin.anatomy.passive import IN_VITRO_ROM, MOTIONS, passive_moment_Nm
from cspine_pin.model.neck import NeckModel

GRID_DEG = np.arange(0.0, 90.0001, 0.25)
SLACK_BOUNDS = (-0.05, 0.30)
DISC_LOG_BOUNDS = (-3.0, 3.0)
DISC_FIELDS = ("flexion", "extension", "lateral", "axial")
GROUPS = (("C0-C1", "C1-C2"), ("C2-C3",), ("C3-C4",), ("C4-C5",), ("C5-C6",), ("C6-C7",), ("C7-T1",))


def _crossing(anat: Anatomy, levels: tuple[str, ...]) -> list[int]:
    """Ligament entries whose level is one of ``levels`` or spans them (C0-C2)."""
    out = []
    for i, lvl in enumerate(anat.ligaments.levels):
        spans = {"C0-C2": ("C0-C1", "C1-C2")}.get(lvl, (lvl,))
        if set(spans) & set(levels):
            out.append(i)
    return out


class LevelFit:
    """The parameters of one group of levels on a private copy of the anatomy's laws."""

    def __init__(self, anat: Anatomy, levels: tuple[str, ...]) -> None:
        self.anat, self.levels = anat, levels
        self.entries = _crossing(anat, levels)
        self.discs = [anat.disc_levels.index(lvl) for lvl in levels if lvl in anat.disc_levels]
        self.targets = [t for t in IN_VITRO_ROM if t.level in levels and t.sd_deg is not None]
        self.law0, self.disc0 = anat.ligaments.law, anat.discs
        self.element_entry = anat.ligaments.element_ligament

    @property
    def n(self) -> int:
        return len(self.entries) + 4 * len(self.discs)

    def bounds(self) -> tuple[np.ndarray, np.ndarray]:
        lo = [SLACK_BOUNDS[0]] * len(self.entries) + [DISC_LOG_BOUNDS[0]] * 4 * len(self.discs)
        hi = [SLACK_BOUNDS[1]] * len(self.entries) + [DISC_LOG_BOUNDS[1]] * 4 * len(self.discs)
        return np.array(lo), np.array(hi)

    def apply(self, x: np.ndarray) -> None:
        factor = np.ones(len(self.element_entry))
        for delta, entry in zip(x[:len(self.entries)], self.entries):
            factor[self.element_entry == entry] = 1.0 + delta
        self.anat.ligaments = dataclasses.replace(self.anat.ligaments, law=dataclasses.replace(
            self.law0, slack_length_m=self.law0.slack_length_m * factor))
        changes = {}
        for k, field in enumerate(DISC_FIELDS):
            b = np.array(getattr(self.disc0, f"b_{field}"), dtype=float)
            for j, d in enumerate(self.discs):
                b[d] *= np.exp(x[len(self.entries) + 4 * j + k])
            changes[f"b_{field}"] = b
        self.anat.discs = dataclasses.replace(self.disc0, **changes)

    def roms(self) -> list[float]:
        curves: dict[tuple[str, str], np.ndarray] = {}
        out = []
        for t in self.targets:
            rom = 0.0
            for direction in MOTIONS[t.motion]:
                key = (t.level, direction)
                if key not in curves:
                    curves[key] = np.maximum.accumulate(passive_moment_Nm(self.anat, t.level, direction, GRID_DEG))
                m = curves[key]
                rom += float(np.interp(t.moment_Nm, m, GRID_DEG)) if m[-1] >= t.moment_Nm else GRID_DEG[-1]
            out.append(rom)
        return out

    def residuals(self, x: np.ndarray) -> np.ndarray:
        self.apply(x)
        return np.array([(r - t.rom_deg) / t.sd_deg for r, t in zip(self.roms(), self.targets)])

    def within(self, x: np.ndarray) -> int:
        return int(np.sum(np.abs(self.residuals(x)) <= 2.0))

    def restore(self) -> None:
        self.anat.ligaments = dataclasses.replace(self.anat.ligaments, law=self.law0)
        self.anat.discs = self.disc0


def fit(levels: tuple[str, ...], anat: Anatomy, max_evaluations: int = 200) -> dict:
    f = LevelFit(anat, levels)
    x0 = np.zeros(f.n)
    before = f.within(x0)
    lo, hi = f.bounds()
    res = least_squares(f.residuals, x0, bounds=(lo, hi), method="trf", diff_step=1e-3,
                        max_nfev=max_evaluations)
    after = f.within(res.x)
    names = [anat.ligaments.names[e] + "@" + anat.ligaments.levels[e] for e in f.entries]
    names += [f"disc {anat.disc_levels[d]} B_{k}" for d in f.discs for k in DISC_FIELDS]
    f.restore()
    return {"levels": list(levels), "targets": len(f.targets), "within_before": before, "within_after": after,
            "parameters": dict(zip(names, [round(float(v), 4) for v in res.x])), "evaluations": int(res.nfev)}


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--levels", help="comma-separated levels to fit (default all, by group)")
    parser.add_argument("--max-evaluations", type=int, default=200, help="per group of levels (default 200)")
    parser.add_argument("--json", action="store_true")
    args = parser.parse_args()
    anat = Anatomy(NeckModel.build())
    wanted = None if not args.levels else set(args.levels.split(","))
    out = [fit(g, anat, args.max_evaluations) for g in GROUPS if wanted is None or wanted & set(g)]
    if args.json:
        print(json.dumps(out, indent=2))
        return
    for r in out:
        print(f"{'+'.join(r['levels']):12s} {r['targets']:3d} targets: within ± 2 SD {r['within_before']:3d} -> "
              f"{r['within_after']:3d} ({r['evaluations']} evaluations)")
        moved = {k: v for k, v in r["parameters"].items() if abs(v) > 1e-3}
        print("   " + ", ".join(f"{k} {v:+.3f}" for k, v in moved.items()))
    total = sum(r["targets"] for r in out)
    print(f"total: {sum(r['within_before'] for r in out)} -> {sum(r['within_after'] for r in out)} of {total}")


if __name__ == "__main__":
    main()
