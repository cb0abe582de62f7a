"""Study: what the neutral compression profile by level depends on (issue 6; thesis §5.3.1).

    python scripts/level_profile.py [--percentile 50] [--sex male] [--quick] [--json]

The thesis found compression "generally increases as one moves down the vertebral column but does
not change significantly after the C4-C5 joint" (§5.3.1), from the EMG of its participants.  The
demo checks that finding on the synthetic subject (``cspine_pin.study.demo.findings``: C4-C5 at least
``LEVEL_RISE_MIN`` × C0-C1, no lower level above ``LEVEL_SPREAD_MAX`` × C4-C5).  Since the analysis
recovers the subject, the profile is the subject's: its known solution, static optimisation with
co-contraction floors (``cspine_pin.study.synthetic.CoContraction``).  This study computes the subject's
own loads (``SyntheticSubject.hold_loads_N``: the known solution held still) in neutral and 45°
flexion without a helmet over a grid of floors (undriven × driven × antagonist) and prints, for each,
the compression by level, the finding's two ratios and flex45 / neutral at C4-C5; and, first, the
extension moment the muscles must supply in neutral at each level (b of eq 3.30, which only the
model's geometry and masses set), the shape a minimal-effort solution follows.

``--quick``: the default floors only (the smoke test).
"""

from __future__ import annotations

import argparse
import itertools
import json
import os
import sys

os.environ.setdefault("OMP_NUM_THREADS", "1")
os.environ.setdefault("OPENBLAS_NUM_THREADS", "1")

import numpy as np  # noqa: E402

from cspine_pin.study.demo import LEVEL_RISE_MIN, LEVEL_SPREAD_MAX, level_profile_ratios  # noqa: E402
from cspine_pin.model.kinematics import posture_from_angles  # noqa: E402
from cspine_pin.study.synthetic import POSTURES, CoContraction, SyntheticSubject  # noqa: E402

#: The floors tried: the default (0.02, 0.005, 0.2), up to neutral channels of ~4 % MVE with
#: antagonists nearly as active as the agonists, and 8 % (well beyond the 0.5-3 % MVE that
#: recordings of this population show, to see whether tone alone could ever give the finding).
UNDRIVEN = (0.02, 0.04)
DRIVEN = (0.005, 0.02, 0.04, 0.08)
ANTAGONIST = (0.2, 0.5, 0.9)


def neutral_demand_Nm(subject: SyntheticSubject) -> np.ndarray:
    """(8,) the flexion moment (N·m, + flexion) the muscles must supply at each level, C0-C1 first,
    holding the neutral posture without a helmet (b = τ_rot − τ_lig − τ_disc, eq 3.30)."""
    q = posture_from_angles(subject.model("none"), np.array([POSTURES["neutral"]], dtype=float))
    zero = np.zeros_like(q)
    problem = subject.models.problems("none", q, zero, zero, np.eye(3)[None])
    return problem.b_Nm[0].reshape(len(subject.model("none").levels), 3)[:, 0]


def profile(subject: SyntheticSubject) -> dict:
    """The subject's own compression by level in neutral and flex45, the finding's ratios."""
    levels = list(subject.model("none").levels)
    out: dict = {}
    for posture in ("neutral", "flex45"):
        loads, status = subject.hold_loads_N(posture)
        out[posture] = {"compression_N": loads[:, 0].round(2).tolist(), "status": status}
    rise, spread = level_profile_ratios(np.array(out["neutral"]["compression_N"]), levels)
    mid = levels.index("C4-C5")
    out.update(rise=round(rise, 3), spread=round(spread, 3),
               finding=bool(rise >= LEVEL_RISE_MIN and spread <= LEVEL_SPREAD_MAX),
               flex_over_neutral_C4C5=round(out["flex45"]["compression_N"][mid]
                                            / out["neutral"]["compression_N"][mid], 3))
    return out


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--percentile", type=float, default=50.0)
    parser.add_argument("--sex", default="male", choices=("male", "female"))
    parser.add_argument("--quick", action="store_true", help="the default floors only")
    parser.add_argument("--json", action="store_true")
    args = parser.parse_args()
    grid = [(CoContraction().undriven, CoContraction().driven, CoContraction().antagonist)] if args.quick else \
        list(itertools.product(UNDRIVEN, DRIVEN, ANTAGONIST))
    base = SyntheticSubject(args.percentile, args.sex)
    levels = list(base.model("none").levels)
    runs = []
    for undriven, driven, antagonist in grid:
        subject = SyntheticSubject(args.percentile, args.sex,
                                   co_contraction=CoContraction(undriven, driven, antagonist))
        runs.append({"undriven": undriven, "driven": driven, "antagonist": antagonist, **profile(subject)})
    result = {"percentile": args.percentile, "sex": args.sex, "levels": levels,
              "neutral_demand_Nm": neutral_demand_Nm(base).round(4).tolist(),
              "rise_min": LEVEL_RISE_MIN, "spread_max": LEVEL_SPREAD_MAX, "runs": runs}
    if args.json:
        json.dump(result, sys.stdout, indent=1)
        print()
        return
    print(f"{args.percentile:g}th-percentile {args.sex}, no helmet")
    print("moment the muscles must supply in neutral (N·m, - extension): "
          + ", ".join(f"{lv} {m:+.2f}" for lv, m in zip(levels, result["neutral_demand_Nm"])))
    print(f"finding: C4-C5/C0-C1 >= {LEVEL_RISE_MIN} and largest below C4-C5 / C4-C5 <= {LEVEL_SPREAD_MAX}")
    print("floors of CoContraction, then the neutral compression (N) by level")
    print(f"{'undriven':>8} {'driven':>6} {'antag':>5}  {' '.join(f'{lv:>5}' for lv in levels)}"
          f"  rise  spread  flex/neutral C4-C5  finding")
    for r in runs:
        c = " ".join(f"{v:5.0f}" for v in r["neutral"]["compression_N"])
        print(f"{r['undriven']:8.3f} {r['driven']:6.3f} {r['antagonist']:5.2f}  {c}  {r['rise']:4.2f}  "
              f"{r['spread']:6.2f}  {r['flex_over_neutral_C4C5']:18.2f}  {'met' if r['finding'] else 'not met'}"
              + ("" if r["neutral"]["status"] == "solved" == r["flex45"]["status"] else
                 f"  (neutral {r['neutral']['status']}, flex45 {r['flex45']['status']})"))


if __name__ == "__main__":
    main()
