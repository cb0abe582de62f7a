"""Our model's answers to the four findings of the thesis's sensitivity analysis (§4.2.5, Figures 4.12-4.13).

The local analysis (every parameter) on the synthetic subject's three thesis trials, and per finding:

1. geometry dominates: the largest |S_p| of a geometric parameter (a point coordinate or centre of
   rotation) against the largest of any other; the thesis: an order of magnitude above;
2. among tissue parameters, muscle and ligament slack lengths and the passive exponential's shape
   (k_PE, l_max) lead: the tissue kinds ranked by their largest |S_p|;
3. a 1 % change of any parameter changes compression by at most 0.5 %: the largest |S_p| of the
   median compression (|S_p| = 0.5 is 0.5 % per 1 %);
4. of any tissue parameter by under 0.05 %: the largest |S_p| of a tissue parameter.

For compression (every level and trial); the shears are listed beside it where their median is at
least 10 N in magnitude (S_p = ∂C/∂p · p / C grows without bound as C → 0).  The passive tissues
may be recalibrated (issue 16): regenerate with this script and say the commit.

    python scripts/sensitivity_findings.py [--out DIR] [--json]
"""

from __future__ import annotations

import argparse
import json
import subprocess
import time
from pathlib import Path

import numpy as np

from cspine_pin.sensitivity.cases import model_key, thesis_sources
from cspine_pin.sensitivity.parameters import GEOMETRIC_KINDS, TISSUE_KINDS
from cspine_pin.sensitivity.study import run_local, write

MIN_SHEAR_N = 10.0


def largest(ds, mask, output, min_abs=0.0):
    s = ds["coefficient"].sel(output=output).values[mask]               # parameter, level, trial
    med = np.abs(ds["median_N"].sel(output=output).values)
    s = np.where(med[None] >= min_abs, np.abs(s), np.nan)
    flat = np.nanmax(s.reshape(len(s), -1), axis=1)
    names = ds["parameter"].values[mask]
    kinds = ds["kind"].values[mask]
    i = int(np.nanargmax(flat))
    return float(flat[i]), str(names[i]), str(kinds[i]), flat


def findings(ds) -> dict:
    kind = ds["kind"].values
    geometric = np.isin(kind, GEOMETRIC_KINDS)
    tissue = np.isin(kind, TISSUE_KINDS)
    out = {}
    for output, min_abs in (("compression", 0.0), ("ap_shear", MIN_SHEAR_N), ("ml_shear", MIN_SHEAR_N)):
        g = largest(ds, geometric, output, min_abs)
        n = largest(ds, ~geometric, output, min_abs)
        t = largest(ds, tissue, output, min_abs)
        everything = largest(ds, np.ones(len(kind), bool), output, min_abs)
        ranking = {}
        for k in TISSUE_KINDS:
            m = kind[tissue] == k
            ranking[k] = float(np.nanmax(t[3][m])) if m.any() else float("nan")
        top30 = np.argsort(-np.nan_to_num(everything[3], nan=-1))[:30]
        flagged = (ds["active_set_change"] | ds["median_switch"]).sel(output=output).any(("level", "trial")).values
        out[output] = {
            "largest_geometric": {"S": g[0], "parameter": g[1]},
            "largest_non_geometric": {"S": n[0], "parameter": n[1], "kind": n[2]},
            "geometric_over_non_geometric": g[0] / n[0],
            "geometric_in_top30": int(geometric[top30].sum()),
            "largest": {"S": everything[0], "parameter": everything[1]},
            "largest_tissue": {"S": t[0], "parameter": t[1], "kind": t[2]},
            "tissue_kinds_ranked": dict(sorted(ranking.items(), key=lambda kv: -np.nan_to_num(kv[1], nan=-1))),
            "top30_flagged": int(flagged[top30].sum()),
        }
    return out


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    parser.add_argument("--out", help="also write sensitivity.nc, the table and the figures there")
    parser.add_argument("--quick", action="store_true", help="1-s holds (a smoke run)")
    parser.add_argument("--json", action="store_true")
    args = parser.parse_args()
    sources = thesis_sources(quick=args.quick)
    ds = run_local(model_key(sources), sources)
    if args.out:
        write(ds, Path(args.out))
    commit = subprocess.run(["git", "rev-parse", "--short", "HEAD"], capture_output=True, text=True,
                            cwd=Path(__file__).parent).stdout.strip()
    result = {"date": time.strftime("%Y-%m-%d %H:%M UTC", time.gmtime()), "commit": commit, "quick": args.quick,
              "seconds": ds.attrs["seconds"], **findings(ds)}
    if args.json:
        print(json.dumps(result, indent=1))
        return
    print(f"{result['date']}, commit {commit}, local analysis {ds.attrs['seconds']:.0f} s")
    for output in ("compression", "ap_shear", "ml_shear"):
        r = result[output]
        print(f"{output}{'' if output == 'compression' else f' (medians >= {MIN_SHEAR_N:g} N)'}:")
        print(f"  1. largest geometric {r['largest_geometric']['S']:.3g} ({r['largest_geometric']['parameter']}), "
              f"largest non-geometric {r['largest_non_geometric']['S']:.3g} ({r['largest_non_geometric']['parameter']}): "
              f"ratio {r['geometric_over_non_geometric']:.2f}; {r['geometric_in_top30']} geometric in the top 30")
        ranked = list(r["tissue_kinds_ranked"].items())[:5]
        print("  2. tissue kinds by largest |S|: " + ", ".join(f"{k} {v:.3g}" for k, v in ranked))
        print(f"  3. largest |S| {r['largest']['S']:.3g} ({r['largest']['parameter']})")
        print(f"  4. largest tissue |S| {r['largest_tissue']['S']:.3g} ({r['largest_tissue']['parameter']})")
        print(f"  ({r['top30_flagged']} of the top 30 flagged: active-set change or median switch within the step)")


if __name__ == "__main__":
    main()
