"""The thesis's MVC validation repeated (§4.2.4, §4.3.2, Figures 4.9-4.10; issue 16 item 5).

The synthetic subject's MVC trials (flexion, extension, lateral bending against a load cell in
the neutral posture) are analysed as a user's would be: σ_max calibrated on them
(`calibrate_strength`, the flexors apart: README, Capacity), then every trial through
`run_trial` (EMG-assisted, the load cell's force on the head) on the calibrated model, and the
median C4-C5 compression and AP shear over each force plateau set beside the thesis's model and
Choi and Vanderby 1999.  The thesis prints those two as differences only (§4.3.2): extension
+20 % (+348 N) compression, flexion +30 % (+690 N), lateral bending +60 % (+1400 N); AP shear
Choi and Vanderby's about nine times the thesis's in extension (162 N apart), three times in
flexion (128 N apart) and 150 % greater in lateral bending (29 N apart).  The absolute values
below are solved from those pairs, not read from the figures.

    python scripts/mvc_validation.py [--json] [--seed S]
"""

from __future__ import annotations

import argparse
import json

from cspine_pin.model.neck import NeckModel
from cspine_pin.pipeline import run_trial
from cspine_pin.study.strength import calibrate_strength
from cspine_pin.study.synthetic import SyntheticSubject

EXERTIONS = ("flexion", "extension", "lateral_right")
LEVEL = "C4-C5"


def _pair(ratio: float, difference: float) -> tuple[float, float]:
    """(smaller, larger) of two values whose ratio and difference are given: larger = ratio × smaller."""
    smaller = difference / (ratio - 1.0)
    return smaller, smaller + difference


# §4.3.2: compression, the thesis's model larger (thesis, Choi and Vanderby); AP shear, Choi and Vanderby's larger
_C_FLEX, _T_FLEX = _pair(1.30, 690.0)
_C_EXT, _T_EXT = _pair(1.20, 348.0)
_C_LAT, _T_LAT = _pair(1.60, 1400.0)
THESIS_COMPRESSION_N = {"flexion": _T_FLEX, "extension": _T_EXT, "lateral_right": _T_LAT}
CHOI_COMPRESSION_N = {"flexion": _C_FLEX, "extension": _C_EXT, "lateral_right": _C_LAT}
THESIS_AP_SHEAR_N, CHOI_AP_SHEAR_N = {}, {}
for _e, (_ratio, _diff) in {"flexion": (3.0, 128.0), "extension": (9.0, 162.0), "lateral_right": (2.5, 29.0)}.items():
    THESIS_AP_SHEAR_N[_e], CHOI_AP_SHEAR_N[_e] = _pair(_ratio, _diff)


def validate(seed: int = 0, exertions: tuple[str, ...] = EXERTIONS) -> dict:
    """Calibrate on the MVC trials of ``exertions`` (the flexors apart when flexion is among them) and
    analyse each; the rows of the table the module docstring describes."""
    subject = SyntheticSubject(seed=seed)
    made = list(subject.mvc_trials(exertions))
    groups = "flexors" if "flexion" in exertions and len(exertions) > 1 else "one"
    calibration = calibrate_strength(NeckModel.build(), [m.trial for m in made], groups=groups)
    model = NeckModel.build(**calibration.build_options())
    rows = []
    for m, exertion in zip(made, exertions):
        result = run_trial(model, m.trial)
        summary = result.summary(window=m.hold_window_s).set_index("level").loc[LEVEL]
        rows.append({"exertion": exertion, "mvc_N": float(calibration.forces[exertions.index(exertion)].peak_N),
                     "compression_N": float(summary["compression_N"]), "ap_shear_N": float(summary["ap_shear_N"]),
                     "solved_fraction": float(summary["solved_fraction"]),
                     "thesis_compression_N": THESIS_COMPRESSION_N[exertion],
                     "choi_compression_N": CHOI_COMPRESSION_N[exertion],
                     "thesis_ap_shear_N": THESIS_AP_SHEAR_N[exertion], "choi_ap_shear_N": CHOI_AP_SHEAR_N[exertion]})
    return {"seed": seed, "specific_tension_N_cm2": calibration.specific_tension_N_cm2,
            "flexor_specific_tension_N_cm2": calibration.flexor_specific_tension_N_cm2, "level": LEVEL, "rows": rows}


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--seed", type=int, default=0, help="the synthetic subject's seed")
    parser.add_argument("--json", action="store_true", help="print JSON")
    args = parser.parse_args()
    out = validate(args.seed)
    if args.json:
        print(json.dumps(out, indent=2))
        return
    print(f"calibrated σ_max {out['specific_tension_N_cm2']:.1f} N/cm², flexors "
          f"{out['flexor_specific_tension_N_cm2'] or out['specific_tension_N_cm2']:.1f}")
    print(f"{'MVC':14s} {'force N':>8s} | {LEVEL} compression N: {'ours':>6s} {'thesis':>7s} {'Choi':>6s} | "
          f"AP shear N: {'ours':>6s} {'thesis':>7s} {'Choi':>6s}")
    for r in out["rows"]:
        print(f"{r['exertion']:14s} {r['mvc_N']:8.1f} | {'':16s}{r['compression_N']:6.0f} {r['thesis_compression_N']:7.0f} "
              f"{r['choi_compression_N']:6.0f} | {'':11s}{r['ap_shear_N']:6.1f} {r['thesis_ap_shear_N']:7.1f} "
              f"{r['choi_ap_shear_N']:6.1f}")


if __name__ == "__main__":
    main()
