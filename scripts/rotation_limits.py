"""Why the synthetic subject cannot hold its rotated postures (issue 16): the hold shortfall under changes
of one ingredient at a time.

``SyntheticSubject.hold_shortfall_Nm`` is the moment the muscles cannot supply holding a posture still
(activations at most 1, the known solution's floors).  Three postures are not held: 45° of rotation with
30° of extension, with 45° of flexion, and 60° of rotation.  Each row here recomputes the shortfall of
the same frame problem with one ingredient changed, to find what limits it (a diagnosis, not a model:
nothing here is used by the tool):

* ``baseline``: the model as it is (equal to ``hold_shortfall_Nm``);
* ``f_L = 1``: the muscles lose no force to shortening or stretch (the active force-length curve of
  Table 3.6 set to its peak);
* ``no muscle passive``: the muscles' passive force (eq 3.14) removed;
* ``neutral moment arms``: the muscles' moment arms of the neutral posture, the rest of the posture kept
  (gravity, the tissues' moments, the muscles' force-length state);
* ``sigma_max 50``: σ_max = 50 N/cm² instead of 35 (inside Table 3.6's 25-100), which scales the passive
  force with F_max too;
* ``coupled bending``: head rotation coupled with contralateral lateral bending at C0-C1 (4.1°) and
  C1-C2 (3.8°), per 50° of head rotation, as Ishii et al. 2004 (Spine 29:E139) measured in vivo, with
  ipsilateral bending of the same sum below C2, shared by Table 3.2's lateral-bending coefficients (so
  that the head's lateral bending stays as measured);
* ``coupled bending + extension``: the same, and the coupled extension Ishii et al. 2004 measured with the
  rotation at C0-C1 (13.3°) and C1-C2 (6.9°), balanced by flexion of the same sum below C2 shared by
  Table 3.2's flexion coefficients (so that the head's flexion stays as measured).

    python scripts/rotation_limits.py [--helmet none] [--seed 0] [--json]
"""

from __future__ import annotations

import argparse
import dataclasses
import json

import numpy as np

from cspine_pin.model.kinematics import partition
from cspine_pin.model.range_of_motion import LEVELS
from cspine_pin.study.synthetic import SyntheticSubject

#: (flexion, lateral bending, axial rotation) in degrees
POSTURES = {"rot45": (0.0, 0.0, 45.0), "rot45ext30": (-30.0, 0.0, 45.0), "rot45flex45": (45.0, 0.0, 45.0),
            "rot60": (0.0, 0.0, 60.0)}
#: Ishii et al. 2004: coupled contralateral lateral bending at C0-C1 and C1-C2 (degrees) in their rotation
ISHII_2004_BENDING_DEG = (4.1, 3.8)
#: Ishii et al. 2004: coupled extension at C0-C1 and C1-C2 (degrees) in their rotation
ISHII_2004_EXTENSION_DEG = (13.3, 6.9)
#: the head rotation those were measured over (degrees), taken as 50° here (a stated assumption)
ISHII_2004_ROTATION_DEG = 50.0
DIRECTIONS = ("flexion", "lateral bending", "axial rotation")


def coupled(model, column: int, upper_deg: tuple[float, float]) -> np.ndarray:
    """(8,) rotation about Table 3.2's ``column`` per unit of head axial rotation (rad/rad): −upper_deg at
    C0-C1 and C1-C2 (Ishii et al. 2004, per :data:`ISHII_2004_ROTATION_DEG`), the opposite sum below in
    proportion to Table 3.2's coefficients of that column, so the levels sum to 0."""
    coefficient = model.partition_coefficients[:, column].copy()
    coefficient[:2] = 0.0
    upper = np.array(upper_deg) / ISHII_2004_ROTATION_DEG
    out = coefficient / coefficient.sum() * upper.sum()
    out[:2] = -upper
    return out


def coupled_bending(model) -> np.ndarray:
    """(8,) lateral bending per unit of head axial rotation (rad/rad): contralateral at C0-C1 and C1-C2
    (Ishii et al. 2004), ipsilateral below in proportion to Table 3.2's lateral-bending column, summing to 0."""
    return coupled(model, 1, ISHII_2004_BENDING_DEG)


def coupled_extension(model) -> np.ndarray:
    """(8,) flexion per unit of |head axial rotation| (rad/rad): extension at C0-C1 and C1-C2 (Ishii et
    al. 2004), flexion below in proportion to Table 3.2's flexion column, summing to 0."""
    return coupled(model, 0, ISHII_2004_EXTENSION_DEG)


def variants(subject, helmet: str, angles: tuple[float, float, float]) -> dict[str, np.ndarray]:
    truth = subject.truth
    thorax = subject.markers.thorax(1)
    _, problem = truth.held(angles, helmet, thorax)
    _, neutral = truth.held((0.0, 0.0, 0.0), helmet, thorax)
    scale = 50.0 / 35.0
    model = truth.models.model(helmet)
    q = partition(model, np.radians([angles]))
    q[0, model.rotational_index[:, 1]] += coupled_bending(model) * np.radians(angles[2])
    zero = np.zeros_like(q)
    bending = truth.models.problems(helmet, q, zero, zero, thorax)
    q[0, model.rotational_index[:, 0]] += coupled_extension(model) * np.radians(abs(angles[2]))
    both = truth.models.problems(helmet, q, zero, zero, thorax)
    return {
        "baseline": truth.shortfall_Nm(problem),
        "f_L = 1": truth.shortfall_Nm(dataclasses.replace(problem, force_active_N=problem.f_max_N[None].copy())),
        "no muscle passive": truth.shortfall_Nm(dataclasses.replace(problem, force_passive_N=0.0 * problem.force_passive_N)),
        "neutral moment arms": truth.shortfall_Nm(dataclasses.replace(problem, A_muscle=neutral.A_muscle)),
        "sigma_max 50": truth.shortfall_Nm(dataclasses.replace(problem, force_active_N=problem.force_active_N * scale,
                                                             force_passive_N=problem.force_passive_N * scale,
                                                             f_max_N=problem.f_max_N * scale)),
        "coupled bending": truth.shortfall_Nm(bending),
        "coupled bending + extension": truth.shortfall_Nm(both),
    }


def largest(r: np.ndarray) -> dict:
    i, k = np.unravel_index(int(np.argmax(np.abs(r))), r.shape)
    return {"Nm": round(float(abs(r[i, k])), 3), "level": LEVELS[i] if r[i, k] else "", "direction":
            DIRECTIONS[k] if r[i, k] else ""}


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    parser.add_argument("--helmet", default="none")
    parser.add_argument("--seed", type=int, default=0)
    parser.add_argument("--json", action="store_true")
    args = parser.parse_args()
    subject = SyntheticSubject(seed=args.seed)
    table = {name: {v: largest(r) for v, r in variants(subject, args.helmet, angles).items()}
             for name, angles in POSTURES.items()}
    if args.json:
        print(json.dumps({"helmet": args.helmet, "seed": args.seed, "postures": table}, indent=1))
        return
    names = list(next(iter(table.values())))
    print(f"largest hold shortfall (N·m, level, direction), helmet {args.helmet}, seed {args.seed}")
    print("| change | " + " | ".join(POSTURES) + " |")
    print("| --- |" + " --- |" * len(POSTURES))
    for v in names:
        cells = [f"{t[v]['Nm']:.2f}" + (f" {t[v]['level']} {t[v]['direction']}" if t[v]["Nm"] else "")
                 for t in table.values()]
        print(f"| {v} | " + " | ".join(cells) + " |")


if __name__ == "__main__":
    main()
