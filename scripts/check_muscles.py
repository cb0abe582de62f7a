"""Self-check of the muscle dataset (models/anatomy/muscles.yaml and landmarks.yaml).

Reads the YAML files with plain PyYAML (no project code), resolves every path point (the right side
mirrored, y -> -y), puts everything in the thorax (T1) frame of the neutral posture through the
``cor_in_parent_mm`` / ``pitch_in_parent_deg`` chain of segments.yaml, and prints:

* the element count of every muscle and the totals, and a few relative landmark positions;
* for every muscle and every level it crosses, the PCSA-weighted mean moment arm (mm) of the
  elements that cross the level, about the level's centre of rotation: for the path segment that
  spans the level, u is the unit vector from its point on the superior side towards its point on
  the inferior side (the pull on the superior segment), r runs from the centre to the superior
  point, and the moment arm vector is r x u.  Components: flexion (+y), lateral bending (-x, left
  positive) and axial rotation (+z), in the thorax frame and in the level's joint frame (the
  superior segment's axes, the model's DOF axes);
* the comparison of those signs with each muscle's ``actions`` (mismatches listed at the end);
* the moment arms of the main flexors and extensors at C4-C5 and C0-C1 next to what Vasavada et
  al. 1998 (Spine 23:412) report;
* bone clearance of every straight path segment against the meshes in models/meshes (neutral);
* if the package imports, the cross-checks through cspine_pin: tendon-excursion moment arms,
  coal clearance in the range-of-motion postures of the tests, and the muscles' capacity.

Run from the repository root:  python scripts/check_muscles.py [--no-package]
"""

from __future__ import annotations

import argparse
import sys
from collections import defaultdict
from pathlib import Path

import numpy as np
import yaml

from cspine_pin.model.kinematics import rot_y

ROOT = Path(__file__).resolve().parents[1]
ANATOMY = ROOT / "models" / "anatomy"
MESHES = ROOT / "models" / "meshes"
ORDER = ("T1", "C7", "C6", "C5", "C4", "C3", "C2", "C1", "skull")
LEVELS = ("C0-C1", "C1-C2", "C2-C3", "C3-C4", "C4-C5", "C5-C6", "C6-C7", "C7-T1")
LEVEL_CHILD = {"C0-C1": "skull", "C1-C2": "C1", "C2-C3": "C2", "C3-C4": "C3", "C4-C5": "C4",
               "C5-C6": "C5", "C6-C7": "C6", "C7-T1": "C7"}
DOFS = ("flexion", "lateral_bending", "axial_rotation")

# Vasavada, Li and Delp 1998 (Spine 23:412-422), neutral posture.  Only what could be checked here
# is used: the abstract's statements (SCM has the largest flexion and lateral-bending moment arms,
# semispinalis capitis and splenius capitis the largest extension arms, trapezius the largest
# axial-rotation arm among their 19 muscles).  Their numeric figures were not at hand.
VASAVADA_SET = ("sternocleidomastoid", "upper_trapezius", "splenius_capitis", "splenius_cervicis",
                "semispinalis_capitis", "semispinalis_cervicis", "longissimus_capitis",
                "longissimus_cervicis", "multifidus", "levator_scapulae", "anterior_scalene",
                "middle_scalene", "posterior_scalene", "longus_capitis", "longus_colli_longitudinal",
                "longus_colli_superior_oblique", "longus_colli_inferior_oblique",
                "rectus_capitis_posterior_major", "rectus_capitis_posterior_minor",
                "obliquus_capitis_inferior", "obliquus_capitis_superior")
# Typical neutral-posture magnitudes (mm) the brief quotes for C4-C5 (flexion-extension).
TYPICAL_C4C5 = {"sternocleidomastoid": (10, 30), "semispinalis_capitis": (30, 50), "splenius_capitis": (20, 40)}




class Dataset:
    def __init__(self) -> None:
        self.segments = yaml.safe_load((ANATOMY / "segments.yaml").read_text())["segments"]
        self.extra = yaml.safe_load((ANATOMY / "landmarks.yaml").read_text()) or {}
        self.muscles = yaml.safe_load((ANATOMY / "muscles.yaml").read_text())["muscles"]
        self.R, self.o = {}, {}
        for seg in ORDER:
            e = self.segments[seg]
            if "parent" not in e:
                self.R[seg], self.o[seg] = np.eye(3), np.zeros(3)
                continue
            rp, op = self.R[e["parent"]], self.o[e["parent"]]
            self.R[seg] = rp @ rot_y(np.radians(float(e["pitch_in_parent_deg"])))
            self.o[seg] = op + rp @ np.asarray(e["cor_in_parent_mm"], dtype=float)
        self.marks = {seg: {k: np.asarray(v, float) for k, v in e["landmarks_mm"].items()}
                      for seg, e in self.segments.items()}
        for seg, d in self.extra.items():
            for name, spec in d.items():
                if name in self.marks[seg]:
                    raise SystemExit(f"landmarks.yaml: {seg}.{name} clashes with segments.yaml")
                if not spec.get("source"):
                    raise SystemExit(f"landmarks.yaml: {seg}.{name} has no source")
                p = np.asarray(spec["p_mm"], float)
                if name.endswith("_left") != (p[1] > 0):
                    raise SystemExit(f"landmarks.yaml: {seg}.{name}: left landmarks need y > 0, midline y = 0")
                self.marks[seg][name] = p
                if name.endswith("_left"):
                    self.marks[seg][name[:-5] + "_right"] = p * [1, -1, 1]
        self.centre = {lvl: self.o[LEVEL_CHILD[lvl]] for lvl in LEVELS}

    def resolve(self, spec, mirror: bool) -> tuple[str, np.ndarray]:
        if isinstance(spec, str):
            seg, _, name = spec.partition(".")
            spec = {"segment": seg, "landmark": name}
        seg = spec["segment"]
        if "p_mm" in spec:
            p = np.asarray(spec["p_mm"], float)
        else:
            p = self.marks[seg][spec["landmark"]] + np.asarray(spec.get("offset_mm", [0, 0, 0]), float)
        if mirror:
            p = p * [1, -1, 1]
        return seg, p

    def path(self, el: dict, mirror: bool = False) -> tuple[list[str], np.ndarray]:
        segs, pts = [], []
        for spec in el["path"]:
            seg, p = self.resolve(spec, mirror)
            segs.append(seg)
            pts.append(self.o[seg] + self.R[seg] @ p)
        return segs, np.array(pts)


def level_index(level: str) -> int:
    """Index in ORDER of the level's superior segment (its inferior one is one below)."""
    return ORDER.index(LEVEL_CHILD[level])


def moment_arms(ds: Dataset, segs: list[str], pts: np.ndarray) -> dict[str, tuple[np.ndarray, np.ndarray]]:
    """{level: (thorax-frame r x u, level-frame r x u)} for the levels the path crosses (mm)."""
    idx = [ORDER.index(s) for s in segs]
    out = {}
    for lvl in LEVELS:
        k = level_index(lvl)
        m = np.zeros(3)
        crossed = False
        for i in range(len(pts) - 1):
            a, b = idx[i], idx[i + 1]
            if min(a, b) < k <= max(a, b):
                sup, inf = (pts[i], pts[i + 1]) if a > b else (pts[i + 1], pts[i])
                u = (inf - sup) / np.linalg.norm(inf - sup)
                m += np.cross(sup - ds.centre[lvl], u)
                crossed = True
        if crossed:
            ml = ds.R[LEVEL_CHILD[lvl]].T @ m
            out[lvl] = (m, ml)
    return out


def components(m: np.ndarray) -> np.ndarray:
    return np.array([m[1], -m[0], m[2]])


def summarise(ds: Dataset) -> tuple[dict, list[str]]:
    table = {}
    problems = []
    print("\n== Elements per muscle (one side) ==")
    total = 0
    for mus in ds.muscles:
        n = len(mus["elements"])
        total += n
        print(f"  {mus['name']:34s} {n:3d}   PCSA {mus['pcsa_cm2']:5.2f} cm²   {mus['group']}")
        names = [e["name"] for e in mus["elements"]]
        if len(set(names)) != len(names):
            problems.append(f"{mus['name']}: duplicate element names")
        if not mus.get("source"):
            problems.append(f"{mus['name']}: no source")
    print(f"  total: {len(ds.muscles)} muscles, {total} elements per side, {2 * total} both sides")

    for mus in ds.muscles:
        w = mus["pcsa_cm2"] / len(mus["elements"])
        per_level = defaultdict(lambda: [np.zeros(3), np.zeros(3), 0.0, 0])
        for el in mus["elements"]:
            segs, pts = ds.path(el)
            segs_r, pts_r = ds.path(el, mirror=True)
            if not np.allclose(pts_r, pts * [1, -1, 1], atol=1e-9):
                problems.append(f"{mus['name']}/{el['name']}: right side is not the mirror image")
            for lvl, (m, ml) in moment_arms(ds, segs, pts).items():
                acc = per_level[lvl]
                acc[0] += w * components(m)
                acc[1] += w * components(ml)
                acc[2] += w
                acc[3] += 1
        table[mus["name"]] = {lvl: (v[0] / v[2], v[1] / v[2], v[3]) for lvl, v in per_level.items()}
    return table, problems


def print_arms(ds: Dataset, table: dict) -> None:
    print("\n== PCSA-weighted mean moment arms of the elements crossing each level, mm ==")
    print("   thorax frame: flexion(+y) / lateral bending(-x, left +) / axial rotation(+z);"
          " [level frame in brackets]")
    for mus in ds.muscles:
        print(f"  {mus['name']}")
        for lvl in LEVELS:
            if lvl not in table[mus["name"]]:
                continue
            t, l, n = table[mus["name"]][lvl]
            print(f"    {lvl:6s} n={n:2d}  {t[0]:7.1f} {t[1]:7.1f} {t[2]:7.1f}   [{l[0]:7.1f} {l[1]:7.1f} {l[2]:7.1f}]")


def check_actions(ds: Dataset, table: dict) -> list[str]:
    bad = []
    checked = 0
    for mus in ds.muscles:
        arms = table[mus["name"]]
        for action in mus.get("actions", []):
            k = DOFS.index(action["dof"])
            levels = list(arms) if action["levels"] == "crossed" else action["levels"]
            for lvl in levels:
                if lvl not in arms:
                    bad.append(f"{mus['name']}: action {action['dof']} at {lvl}, a level it does not cross")
                    continue
                t, l, _ = arms[lvl]
                for frame, v in (("thorax", t), ("level", l)):
                    checked += 1
                    if np.sign(v[k]) != action["sign"]:
                        bad.append(f"{mus['name']:32s} {lvl:6s} {action['dof']:16s} expected {action['sign']:+d}, "
                                   f"{frame} frame {v[k]:+.1f} mm")
    print(f"\n== Action signs: {checked} checks (both frames), {len(bad)} mismatches ==")
    print("   smallest signed moment arm of each action over its levels (level frame, mm; > 0 agrees):")
    for mus in ds.muscles:
        arms = table[mus["name"]]
        for action in mus.get("actions", []):
            k = DOFS.index(action["dof"])
            levels = [l for l in (list(arms) if action["levels"] == "crossed" else action["levels"]) if l in arms]
            if levels:
                margin = min(action["sign"] * arms[l][1][k] for l in levels)
                worst = min(levels, key=lambda l: action["sign"] * arms[l][1][k])
                flag = "  <- thin" if margin < 1.0 else ""
                print(f"     {mus['name']:32s} {action['dof']:16s} {action['sign']:+d}  {margin:6.1f} at {worst}{flag}")
    for b in bad:
        print("  MISMATCH", b)
    return bad


def element_signs(ds: Dataset) -> None:
    """Elements whose own sign contradicts their muscle's action (informative: means may still agree)."""
    notes = []
    for mus in ds.muscles:
        for el in mus["elements"]:
            segs, pts = ds.path(el)
            arms = moment_arms(ds, segs, pts)
            for action in mus.get("actions", []):
                k = DOFS.index(action["dof"])
                levels = list(arms) if action["levels"] == "crossed" else action["levels"]
                for lvl in levels:
                    if lvl in arms:
                        v = components(arms[lvl][1])[k]
                        if np.sign(v) != action["sign"]:
                            notes.append(f"{mus['name']}/{el['name']} {lvl} {action['dof']} {v:+.1f}")
    print(f"\n== Elements against their muscle's action (level frame): {len(notes)} ==")
    for n in notes:
        print("  note", n)


def print_literature(table: dict) -> None:
    print("\n== Main flexors and extensors at C4-C5 and C0-C1 (level frame, mm; + flexion) ==")
    rows = ["sternocleidomastoid", "longus_colli_longitudinal", "longus_capitis", "anterior_scalene",
            "sternohyoid", "geniohyoid", "semispinalis_capitis", "splenius_capitis", "upper_trapezius",
            "semispinalis_cervicis", "longissimus_capitis", "levator_scapulae", "multifidus",
            "rectus_capitis_posterior_major"]
    for name in rows:
        arms = table.get(name, {})
        cells = []
        for lvl in ("C4-C5", "C0-C1"):
            cells.append(f"{arms[lvl][1][0]:7.1f}" if lvl in arms else "      -")
        typ = TYPICAL_C4C5.get(name)
        note = f"   typical |C4-C5| {typ[0]}-{typ[1]}" if typ else ""
        if typ and "C4-C5" in arms:
            ok = typ[0] <= abs(arms["C4-C5"][1][0]) <= typ[1]
            note += " ok" if ok else " OUTSIDE"
        print(f"  {name:32s} C4-C5 {cells[0]}   C0-C1 {cells[1]}{note}")
    print("  Vasavada et al. 1998 (abstract): largest flexion and lateral-bending arms SCM; largest")
    print("  extension arms semispinalis capitis and splenius capitis; largest axial-rotation arm trapezius.")
    for lvl in ("C4-C5", "C0-C1"):
        cand = {n: table[n][lvl][1] for n in VASAVADA_SET if n in table and lvl in table[n]}
        if not cand:
            continue
        flex = max(cand, key=lambda n: cand[n][0])
        ext = min(cand, key=lambda n: cand[n][0])
        lat = max(cand, key=lambda n: abs(cand[n][1]))
        rot = max(cand, key=lambda n: abs(cand[n][2]))
        print(f"  {lvl}: largest flexion {flex}, extension {ext}, lateral bending {lat}, axial rotation {rot}")


def clearance(ds: Dataset) -> list[str]:
    """Straight segments (2 mm trimmed at each end) and points against the bone meshes, neutral."""
    try:
        import trimesh
    except ImportError:
        print("\n(trimesh missing: no clearance check)")
        return []
    meshes = {}
    for seg in ORDER:
        f = MESHES / f"{seg}.stl"
        if f.exists():
            m = trimesh.load(f, force="mesh")
            m.apply_scale(1e3)
            m.apply_transform(np.block([[ds.R[seg], ds.o[seg][:, None]], [np.zeros((1, 3)), np.ones((1, 1))]]))
            meshes[seg] = m
    if not meshes:
        print("\n(no meshes in models/meshes: no clearance check)")
        return []
    bad = []
    for mus in ds.muscles:
        for el in mus["elements"]:
            _, pts = ds.path(el)
            for i in range(len(pts) - 1):
                a, b = pts[i], pts[i + 1]
                length = np.linalg.norm(b - a)
                if length < 4.5:
                    continue
                t = np.linspace(2.0 / length, 1 - 2.0 / length, max(3, int(length)))
                sample = a + t[:, None] * (b - a)
                for bone, mesh in meshes.items():
                    lo, hi = mesh.bounds
                    near = np.all((sample > lo) & (sample < hi), axis=1)
                    if not near.any():
                        continue
                    depth = trimesh.proximity.signed_distance(mesh, sample[near])
                    if depth.max() > 0.0:
                        bad.append(f"{mus['name']}/{el['name']} segment {i} cuts {bone} by {depth.max():.1f} mm")
            for i, p in enumerate(pts):
                for bone, mesh in meshes.items():
                    lo, hi = mesh.bounds
                    if np.all((p > lo - 1) & (p < hi + 1)):
                        d = float(trimesh.proximity.signed_distance(mesh, p[None])[0])
                        if d > 1.0:
                            bad.append(f"{mus['name']}/{el['name']} point {i} is {d:.1f} mm inside {bone}")
    print(f"\n== Bone clearance, neutral posture: {len(bad)} problems ==")
    for b in bad:
        print("  CLEARANCE", b)
    return bad


def trimesh_clearance(anat, q, end_margin_m: float = 2e-3, depth_m: float = 1e-3):
    """Crossings and embedded points of the left-side paths in posture q, with trimesh (as clearance.py)."""
    import pinocchio as pin
    import trimesh
    from cspine_pin.anatomy.anatomy import SEGMENT_JOINT

    data = anat.model.createData()
    pin.forwardKinematics(anat.model, data, q)
    ps = anat.paths
    pts = ps.evaluate(ps.create_data(), q).points_world_m
    meshes = {}
    for seg in ORDER:
        mesh = trimesh.load(MESHES / f"{seg}.stl", force="mesh")
        mesh.apply_scale(anat.neck.scale_factors[seg])
        jid = 0 if SEGMENT_JOINT[seg] == "universe" else anat.model.getJointId(SEGMENT_JOINT[seg])
        meshes[seg] = (mesh, data.oMi[jid])
    names = ps.names
    seg_index = np.arange(len(ps.seg_a)) - ps.seg_start[ps.seg_path]
    crossings, embedded = [], []
    for s_, (a, b) in enumerate(zip(ps.seg_a, ps.seg_b)):
        name = names[ps.seg_path[s_]]
        if name.endswith("_right") or not any(name.startswith(m) for m in anat.muscles.names):
            continue
        pa, pb = pts[a], pts[b]
        length = float(np.linalg.norm(pb - pa))
        ends = [(0, pa), (1, pb)]
        if length > 2 * end_margin_m:
            t = np.linspace(end_margin_m / length, 1 - end_margin_m / length, max(3, int(length / 5e-4)))
            sample = pa + t[:, None] * (pb - pa)
            for bone, (mesh, pose) in meshes.items():
                local = (sample - pose.translation) @ pose.rotation
                lo, hi = mesh.bounds
                near = np.all((local > lo) & (local < hi), axis=1)
                if near.any():
                    d = trimesh.proximity.signed_distance(mesh, local[near])
                    if d.max() > 0.0:
                        crossings.append((name, int(seg_index[s_]), bone, float(d.max()) * 1e3))
        for k, p in ends:
            for bone, (mesh, pose) in meshes.items():
                local = (p - pose.translation) @ pose.rotation
                lo, hi = mesh.bounds
                if np.all((local > lo - depth_m) & (local < hi + depth_m)):
                    d = float(trimesh.proximity.signed_distance(mesh, local[None])[0])
                    if d > depth_m:
                        embedded.append((name, int(seg_index[s_]) + k, bone, d * 1e3))
    return crossings, sorted(set(embedded))


def package_checks(table: dict) -> list[str]:
    """The same quantities through cspine_pin (tendon excursion, coal, capacity), if it imports."""
    try:
        sys.path.insert(0, str(ROOT))
        from cspine_pin import NeckModel
        from cspine_pin.anatomy.anatomy import Anatomy, capacity_Nm, muscle_summary
        from cspine_pin.anatomy.authoring.clearance import BoneClearance
    except Exception as exc:                      # the package is optional for this check
        print(f"\n(cspine_pin not importable: {exc})")
        return []
    problems = []
    anat = Anatomy(NeckModel.build())
    summary = {m["name"]: m["moment_arm_mm"] for m in muscle_summary(anat) if m["side"] == "left"}
    worst = 0.0
    for name, arms in summary.items():
        for lvl, v in arms.items():
            # both are means over the elements that cross the level (muscle_summary's PCSA-weighted,
            # and a muscle's elements share its PCSA equally)
            mean = table[name][lvl][1]
            worst = max(worst, max(abs(v[dof] - mean[k]) for k, dof in enumerate(DOFS)))
    print(f"\n== cspine_pin cross-check: largest difference of tendon-excursion and r x u arms {worst:.2e} mm ==")
    if worst > 1e-3:
        problems.append(f"tendon-excursion moment arms differ from r x u by {worst:.3g} mm")

    rom = yaml.safe_load((ANATOMY / "rom.yaml").read_text())
    neck = anat.neck
    postures = [("neutral", neck.neutral())]
    for k, direction in enumerate(DOFS):
        for sign in (1, -1):
            q = neck.neutral()
            for li, lvl in enumerate(LEVELS):
                q[neck.rotational_index[li, k]] = sign * np.radians(rom[direction]["Ivancic 2013"][lvl][0] / 2)
            postures.append((f"{direction}{'+' if sign > 0 else '-'}", q))
    print("== clearance in the test postures (half the Ivancic 2013 range at every level), left side ==")
    try:
        clear = BoneClearance(anat)
        engine = "coal"
    except Exception as exc:                      # e.g. a coal build whose API differs
        clear, engine = None, f"trimesh (coal unavailable: {type(exc).__name__})"
    print(f"  engine: {engine}")
    for label, q in postures:
        if clear is not None:
            cr = [(c.element, c.segment, c.bone, float("nan")) for c in clear.crossings(q)]
            em = [(e.element, e.point, e.bone, e.depth_mm) for e in clear.embedded_points(q)]
        else:
            cr, em = trimesh_clearance(anat, q)
        cr = [c for c in cr if not c[0].endswith("_right")]
        em = [e for e in em if not e[0].endswith("_right")]
        print(f"  {label:18s} crossings {len(cr):3d}   embedded points {len(em):3d}")
        for c in cr:
            problems.append(f"{label}: {c[0]} segment {c[1]} crosses {c[2]} (depth {c[3]:.1f} mm)")
        for e in em:
            problems.append(f"{label}: {e[0]} point {e[1]} {e[3]:.1f} mm inside {e[2]}")
    cap = capacity_Nm(anat)
    print("== capacity with every muscle fully active (N·m; Fice et al. 2014 men: flexion 30, extension 51,"
          " bending 32, rotation 13) ==")
    for lvl in LEVELS:
        row = cap[lvl]
        print(f"  {lvl:6s} " + "  ".join(f"{k} {v:5.1f}" for k, v in row.items()))
    return problems


def landmark_sanity(ds: Dataset) -> None:
    """Relative positions the authoring rules aim at (thorax frame, neutral, mm)."""
    def g(seg, name):
        return ds.o[seg] + ds.R[seg] @ ds.marks[seg][name]

    ear = g("skull", "porion_left")
    rows = [
        ("mastoid tip - ear canal (x behind, z below ~ -10, -20)", g("skull", "mastoid_left") - ear),
        ("inion - ear canal (x ~ -90)", g("skull", "inion") - g("skull", "ear_canal")),
        ("hyoid body front - C3 anterior-inferior corner (x ~ 35-40)", g("C3", "hyoid_body_ant_left") - g("C3", "body_inf_ant")),
        ("jugular notch - C7-T1 centre (x ~ 50-60, z ~ -40..-50)", g("T1", "manubrium_notch")),
        ("scalene tubercle - C7-T1 centre (~30, 40, -25)", g("T1", "rib1_scalene_tubercle_left")),
        ("T2..T6 spinous tips spacing", np.array([np.linalg.norm(g("T1", f"t{n + 1}_sp_left") - g("T1", f"t{n}_sp_left"))
                                                  for n in range(2, 6)])),
    ]
    print("\n== Landmark sanity (thorax frame, neutral, mm) ==")
    for label, v in rows:
        print(f"  {label:62s} {np.round(v, 1)}")


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    parser.add_argument("--no-package", action="store_true", help="skip the cspine_pin cross-checks")
    parser.add_argument("--quiet", action="store_true", help="do not print the moment-arm table")
    args = parser.parse_args()
    ds = Dataset()
    table, problems = summarise(ds)
    landmark_sanity(ds)
    if not args.quiet:
        print_arms(ds, table)
    bad = check_actions(ds, table)
    element_signs(ds)
    print_literature(table)
    problems += clearance(ds)
    if not args.no_package:
        problems += package_checks(table)
    print(f"\n== {len(bad)} action mismatches, {len(problems)} other problems ==")
    for p in problems:
        print("  PROBLEM", p)
    return 1 if bad or problems else 0


if __name__ == "__main__":
    sys.exit(main())
