"""Author models/anatomy/segments.yaml: segment frames, joint placements, inertia and landmarks.

The geometry is built in the thorax frame of the neutral posture (x anterior, y left, z superior,
mm, origin at the C7-T1 centre of rotation) from:

* the reference centres of rotation and endplate tilts of DESIGN.md (``reference.yaml``);
* the 50th-percentile male dimensions of Tables 2.1-2.3 (``dimensions.yaml``), so that the
  percentile scaling of eq 3.1 returns factors of 1 for the 50th-percentile male;
* the rule that each centre of rotation lies in the upper part of the inferior vertebral body,
  8 mm anterior of its posterior wall (Dvorak et al. 1991; Amevo et al. 1991), at a depth below
  the superior endplate chosen so that the discs come out close to the 4.3 mm mean height of
  Table 2.6 (Gilad and Nissan 1986; Przybylski et al. 1998);
* a few typical values the thesis does not tabulate (spinal canal of C3-C7 and the T1 body from
  Panjabi et al. 1991a,b; skull landmarks from adult craniometry), marked ``approximate``.

Every landmark is then expressed in the frame of its segment (origin at the segment's inferior
centre of rotation, axes tilted with its inferior endplate).  Run:

    python scripts/author_segments.py            # rewrites models/anatomy/segments.yaml
"""

from __future__ import annotations

from pathlib import Path

import numpy as np
import yaml
from scipy.optimize import least_squares

from cspine_pin.model.kinematics import rot_y

ANATOMY = Path(__file__).resolve().parents[1] / "models" / "anatomy"
VERTEBRAE = ["C7", "C6", "C5", "C4", "C3", "C2", "C1"]
LEVEL_BELOW = {"C7": "C7-T1", "C6": "C6-C7", "C5": "C5-C6", "C4": "C4-C5", "C3": "C3-C4",
               "C2": "C2-C3", "C1": "C1-C2", "skull": "C0-C1"}
PARENT = {"C7": "T1", "C6": "C7", "C5": "C6", "C4": "C5", "C3": "C4", "C2": "C3", "C1": "C2",
          "skull": "C1"}
COR_ANTERIOR_OF_POSTERIOR_WALL_MM = 8.0
TARGET_DISC_MM = 4.3
# Spinal canal depth and width of C3-C7 (approximate, Panjabi et al. 1991a); C2 has Table 2.3.
CANAL_MM = {"C3": (14.5, 23.5), "C4": (14.5, 24.0), "C5": (14.5, 24.5), "C6": (14.5, 24.5),
            "C7": (14.5, 23.5)}
SPA_DEG = {"C2": 10.7, "C3": 14.4, "C4": 12.1, "C5": 6.1, "C6": 3.8, "C7": 7.3}   # Table 2.1




def load() -> tuple[dict, dict]:
    ref = yaml.safe_load((ANATOMY / "reference.yaml").read_text())
    dims = yaml.safe_load((ANATOMY / "dimensions.yaml").read_text())
    table = {seg: {d["name"]: d["mean"] for d in rows} for seg, rows in dims["segments"].items()}
    return ref, table


def body_profile(dim: dict) -> tuple[float, float]:
    """Anterior-superior corner (a, h_a) of a body with a vertical posterior wall at x = 0.

    Solves |sup_post - sup_ant| = SBD and |inf_ant - sup_ant| = ABH for the superior-anterior
    corner (a, h_a), with the inferior endplate from (0, 0) to (IBD, 0) and sup_post = (0, PBH).
    """
    sbd, ibd, abh, pbh = dim["SBD"], dim["IBD"], dim["ABH"], dim["PBH"]

    def res(v):
        a, h = v
        return [np.hypot(a, h - pbh) - sbd, np.hypot(a - ibd, h) - abh]

    sol = least_squares(res, x0=[ibd, abh], xtol=1e-15, ftol=1e-15, gtol=1e-15)
    assert np.max(np.abs(sol.fun)) < 1e-9, sol
    return float(sol.x[0]), float(sol.x[1])


class Builder:
    """Builds the geometry in the neutral thorax frame, then converts it to segment frames."""

    def __init__(self, ref: dict, table: dict) -> None:
        self.ref, self.table = ref, table
        cors = ref["centres_of_rotation_mm"]
        self.cor = {lvl: np.array([v[0], 0.0, v[1]]) for lvl, v in cors.items()}
        self.tilt = ref["endplate_tilt_deg"]
        self.origin = {"T1": self.cor["C7-T1"]}
        self.origin.update({seg: self.cor[LEVEL_BELOW[seg]] for seg in LEVEL_BELOW})
        self.rot = {seg: rot_y(np.radians(t)) for seg, t in self.tilt.items()}
        self.points: dict[str, dict[str, np.ndarray]] = {}

    def to_global(self, seg: str, p_local: np.ndarray) -> np.ndarray:
        return self.origin[seg] + self.rot[seg] @ p_local

    def to_local(self, seg: str, p_global: np.ndarray) -> np.ndarray:
        return self.rot[seg].T @ (p_global - self.origin[seg])

    def superior_cor_local(self, seg: str) -> np.ndarray:
        above = {"T1": "C7-T1", "C7": "C6-C7", "C6": "C5-C6", "C5": "C4-C5", "C4": "C3-C4",
                 "C3": "C2-C3", "C2": "C1-C2", "C1": "C0-C1"}[seg]
        return self.to_local(seg, self.cor[above])

    def typical_body(self, seg: str, dim: dict, depth_mm: float, canal: tuple[float, float],
                     spa_deg: float, body_tilt_deg: float = 0.0, thoracic: bool = False) -> dict[str, np.ndarray]:
        """Landmarks of a typical vertebra (C3-C7, T1) in its own frame.

        ``body_tilt_deg`` builds the body in a frame pitched by that angle (T1: its superior
        endplate slopes like the C7 endplate above it, the T1 slope, while the T1 link frame stays
        aligned with the thorax).  The posterior wall lines up with the vertebra below (no step-off)
        as far as the centre of rotation stays 6-10 mm anterior of it.
        """
        tilt = rot_y(np.radians(body_tilt_deg))
        a, h_a = body_profile(dim)
        s = tilt.T @ self.superior_cor_local(seg)
        pbh = dim["PBH"]
        x_p = s[0] - COR_ANTERIOR_OF_POSTERIOR_WALL_MM
        below = PARENT.get(seg)
        if below in self.points:
            wall = tilt.T @ self.to_local(seg, self.to_global(below, self.points[below]["body_sup_post"]))
            x_p = float(np.clip(wall[0], s[0] - 10.0, s[0] - 6.0))
        slope = (h_a - pbh) / a
        z_inf = s[2] + depth_mm - pbh - slope * COR_ANTERIOR_OF_POSTERIOR_WALL_MM
        z_mid = z_inf + 0.5 * pbh
        ibd, ibw, sbw = dim["IBD"], dim["IBW"], dim["SBW"]
        canal_ap, canal_ml = canal
        p = {
            "body_inf_post": [x_p, 0, z_inf],
            "body_inf_ant": [x_p + ibd, 0, z_inf],
            "body_sup_post": [x_p, 0, z_inf + pbh],
            "body_sup_ant": [x_p + a, 0, z_inf + h_a],
            "body_inf_left": [x_p + ibd / 2, ibw / 2, z_inf],
            "body_inf_right": [x_p + ibd / 2, -ibw / 2, z_inf],
            "body_sup_left": [x_p + a / 2, sbw / 2, z_inf + pbh + slope * a / 2],
            "body_sup_right": [x_p + a / 2, -sbw / 2, z_inf + pbh + slope * a / 2],
            "body_mid_ant": [x_p + (a + ibd) / 2, 0, z_inf + h_a / 2],
            "canal_ant": [x_p, 0, z_mid],
            "canal_post": [x_p - canal_ap, 0, z_mid],
            "canal_left": [x_p - canal_ap / 2, canal_ml / 2, z_mid],
            "canal_right": [x_p - canal_ap / 2, -canal_ml / 2, z_mid],
        }
        # Cervical transverse processes project laterally beside the body; thoracic ones arise
        # behind the front of the canal and angle backwards.
        tp_x = x_p - 0.6 * canal_ap - 5.0 if thoracic else x_p + 2.0
        p["tp_left"] = [tp_x, dim["TPW"] / 2, z_mid]
        p["tp_right"] = [tp_x, -dim["TPW"] / 2, z_mid]
        spa = np.radians(spa_deg)
        p["sp_tip"] = np.array(p["canal_ant"]) + dim["SPL"] * np.array([-np.cos(spa), 0, -np.sin(spa)])
        # Articular pillars: lateral to the canal, behind the transverse processes; the superior
        # facet sits near the level of the superior endplate, the inferior one below the body.
        pillar_x, pillar_y = x_p - 0.45 * canal_ap, canal_ml / 2 + 8.0
        for side, sgn in (("left", 1.0), ("right", -1.0)):
            p[f"facet_sup_{side}"] = [pillar_x, sgn * pillar_y, z_inf + pbh + 1.0]
            p[f"facet_inf_{side}"] = [pillar_x - 3.0, sgn * pillar_y, z_inf - 2.0]
            p[f"lamina_{side}"] = [x_p - canal_ap, sgn * 4.0, z_mid]
        return {k: tilt @ np.asarray(v, dtype=float) for k, v in p.items()}

    def disc_heights(self) -> dict[str, float]:
        """Distance from each inferior endplate centre to the superior endplate below, along its normal."""
        out = {}
        for seg in ["C7", "C6", "C5", "C4", "C3", "C2"]:
            below = PARENT[seg]
            up = self.points[seg]
            lo = self.points[below]
            inf_c = self.to_global(seg, 0.5 * (up["body_inf_post"] + up["body_inf_ant"]))
            sup_c = self.to_global(below, 0.5 * (lo["body_sup_post"] + lo["body_sup_ant"]))
            normal = self.rot[below] @ np.array([0.0, 0.0, 1.0])
            out[f"{seg}-{below}"] = float(normal @ (inf_c - sup_c))
        return out

    def build_lower(self, depths: dict[str, float]) -> None:
        t1 = {"SBD": 16.5, "IBD": 17.5, "ABH": 16.0, "PBH": 16.5, "SBW": 25.0, "IBW": 27.0,
              "SPL": 50.0, "TPW": 75.0}   # approximate T1 (Panjabi et al. 1991b)
        self.points["T1"] = self.typical_body("T1", t1, depths["T1"], (14.5, 22.0), 30.0,
                                              body_tilt_deg=self.tilt["C7"], thoracic=True)
        for seg in ["C7", "C6", "C5", "C4", "C3"]:
            self.points[seg] = self.typical_body(seg, self.table[seg], depths[seg], CANAL_MM[seg],
                                                 SPA_DEG[seg])

    def build_c2(self) -> None:
        """The axis: body on C3, dens leaning back 13° (Table 2.3, dens angle), total height 39.9."""
        d = self.table["C2"]
        c3 = self.points["C3"]
        # The C2 inferior endplate rests on the C3 superior endplate across a 4.3 mm disc.
        c3_sup = self.to_local("C2", self.to_global("C3", 0.5 * (c3["body_sup_post"] + c3["body_sup_ant"])))
        z_inf = c3_sup[2] + TARGET_DISC_MM
        x_p = self.to_local("C2", self.to_global("C3", c3["body_sup_post"]))[0]
        ibd, abh, pbh = d["IBD"], d["ABH"], d["PBH"]
        z_mid = z_inf + 0.5 * pbh
        p = {
            "body_inf_post": [x_p, 0, z_inf],
            "body_inf_ant": [x_p + ibd, 0, z_inf],
            "body_sup_post": [x_p, 0, z_inf + pbh],
            "body_sup_ant": [x_p + ibd, 0, z_inf + abh],
            "body_inf_left": [x_p + ibd / 2, d["IBW"] / 2, z_inf],
            "body_inf_right": [x_p + ibd / 2, -d["IBW"] / 2, z_inf],
            "canal_ant": [x_p, 0, z_mid],
            "canal_post": [x_p - d["foramen_ap"], 0, z_mid],
            "canal_left": [x_p - d["foramen_ap"] / 2, d["foramen_ml"] / 2, z_mid],
            "canal_right": [x_p - d["foramen_ap"] / 2, -d["foramen_ml"] / 2, z_mid],
            "tp_left": [x_p + 1.0, d["TPW"] / 2, z_mid],
            "tp_right": [x_p + 1.0, -d["TPW"] / 2, z_mid],
        }
        p = {k: np.asarray(v, dtype=float) for k, v in p.items()}
        p["body_mid_ant"] = 0.5 * (p["body_inf_ant"] + p["body_sup_ant"])
        # The spinous process leaves the canal at the SPA angle of Table 2.1 and ends where the
        # total length of Table 2.3 (Marlow and Pastor 2011) puts it from the anterior body.  Table
        # 2.1's SPL (33.7 mm) cannot hold at the same time, so it is left out of the C2 scaling.
        spa = np.radians(SPA_DEG["C2"])
        u = np.array([-np.cos(spa), 0.0, -np.sin(spa)])
        rel = p["canal_ant"] - p["body_mid_ant"]
        b_half = rel @ u
        length = -b_half + np.sqrt(b_half**2 - (rel @ rel - d["total_length"] ** 2))
        p["sp_tip"] = p["canal_ant"] + length * u
        # Dens: base at the centre of the body's top, axis leaning back 13° from the body axis.
        base = np.array([x_p + ibd / 2, 0.0, z_inf + 0.5 * (abh + pbh)])
        lean = np.radians(13.0)
        axis = np.array([-np.sin(lean), 0.0, np.cos(lean)])
        # The tip lies on the axis at the total height (Table 2.3) from the anterior-inferior lip.
        rel = base - p["body_inf_ant"]
        b_half = rel @ axis
        t = -b_half + np.sqrt(b_half**2 - (rel @ rel - d["total_height"] ** 2))
        tip = base + t * axis
        upper = base + 0.75 * (tip - base)
        r_ap, r_ml = d["dens_upper_ap"] / 2, d["dens_upper_ml"] / 2
        p.update({"dens_base": base, "dens_tip": tip,
                  "dens_ant": upper + [r_ap, 0, 0], "dens_post": upper - [r_ap, 0, 0],
                  "dens_left": upper + [0, r_ml, 0], "dens_right": upper - [0, r_ml, 0]})
        # Superior facets (for C1) lateral to the dens at its base; inferior facets behind the body.
        for side, sgn in (("left", 1.0), ("right", -1.0)):
            p[f"facet_sup_{side}"] = np.array([base[0] - 2.0, sgn * 20.0, base[2] - 1.0])
            p[f"facet_inf_{side}"] = np.array([x_p - 7.0, sgn * 17.0, z_inf - 1.0])
            p[f"lamina_{side}"] = np.array([x_p - d["foramen_ap"], sgn * 4.0, z_mid])
        self.points["C2"] = p

    def build_c1(self) -> None:
        """The atlas ring around the dens (Table 2.2), at the height of the C1-C2 centre."""
        d = self.table["C1"]
        c2 = self.points["C2"]
        # The ring rests on the superior facets of C2 across a 2.5 mm joint space.
        facet = self.to_local("C1", self.to_global("C2", c2["facet_sup_left"]))
        z0 = facet[2] + 2.5 + 7.0
        base = self.to_local("C1", self.to_global("C2", c2["dens_base"]))
        tip = self.to_local("C1", self.to_global("C2", c2["dens_tip"]))
        dens_axis = base + (tip - base) * (z0 - base[2]) / (tip[2] - base[2])
        dens_front = dens_axis + np.array([self.table["C2"]["dens_upper_ap"] / 2, 0.0, 0.0])
        x_fa = dens_front[0] + 1.0                 # 1 mm median atlanto-axial joint space
        x_fp = x_fa - d["foramen_ap"]
        t_ant = 6.4                                # anterior tubercle length, Table 2.2
        t_post = d["overall_length"] - d["foramen_ap"] - t_ant
        x_c = 0.5 * (x_fa + x_fp)
        p = {
            "foramen_ant": [x_fa, 0, z0], "foramen_post": [x_fp, 0, z0],
            "foramen_left": [x_c, d["foramen_ml"] / 2, z0], "foramen_right": [x_c, -d["foramen_ml"] / 2, z0],
            "ant_tubercle": [x_fa + t_ant, 0, z0], "post_tubercle": [x_fp - t_post, 0, z0],
            "ant_arch_sup": [x_fa + t_ant / 2, 0, z0 + d["anterior_height"] / 2],
            "ant_arch_inf": [x_fa + t_ant / 2, 0, z0 - d["anterior_height"] / 2],
            "post_arch_sup": [x_fp - t_post / 2, 0, z0 + d["posterior_height"] / 2],
            "post_arch_inf": [x_fp - t_post / 2, 0, z0 - d["posterior_height"] / 2],
            "tp_left": [dens_axis[0] - 2.0, d["overall_width"] / 2, z0],
            "tp_right": [dens_axis[0] - 2.0, -d["overall_width"] / 2, z0],
        }
        for side, sgn in (("left", 1.0), ("right", -1.0)):
            p[f"lateral_mass_{side}"] = [dens_axis[0] - 2.0, sgn * 22.0, z0]
            p[f"facet_sup_{side}"] = [dens_axis[0] - 2.0, sgn * 22.0, z0 + 7.0]
            p[f"facet_inf_{side}"] = [facet[0], sgn * facet[1], z0 - 7.0]
        self.points["C1"] = {k: np.asarray(v, dtype=float) for k, v in p.items()}

    def build_skull(self) -> None:
        """Skull landmarks (approximate adult male craniometry) and those the reference fixes."""
        sk = self.ref["skull"]
        c1 = self.points["C1"]
        c2 = self.points["C2"]
        dens_tip = self.to_local("skull", self.to_global("C2", c2["dens_tip"]))
        p = {"com": sk["com_from_C0C1_mm"], "ear_canal": sk["ear_canal_from_C0C1_mm"]}
        ear = np.array(sk["ear_canal_from_C0C1_mm"], dtype=float)
        for side, sgn in (("left", 1.0), ("right", -1.0)):
            facet = self.to_local("skull", self.to_global("C1", c1[f"facet_sup_{side}"]))
            p[f"condyle_{side}"] = facet + [0.0, 0.0, 1.5]
            p[f"porion_{side}"] = ear + [0.0, sgn * 63.0, 0.0]
            p[f"mastoid_{side}"] = ear + [-8.0, sgn * 52.0, -22.0]
        p.update({
            "basion": dens_tip + [1.0, 0.0, 5.0],
            "opisthion": dens_tip + [-34.0, 0.0, 7.0],
            "inion": ear + [-92.0, 0.0, 12.0],
            "opisthocranion": ear + [-97.0, 0.0, 32.0],
            "vertex": ear + [0.0, 0.0, 130.0],
            "glabella": ear + [98.0, 0.0, 40.0],
            "nasion": ear + [96.0, 0.0, 30.0],
            "menton": ear + [82.0, 0.0, -95.0],
            "gonion_left": ear + [12.0, 48.0, -60.0],
            "gonion_right": ear + [12.0, -48.0, -60.0],
        })
        self.points["skull"] = {k: np.asarray(v, dtype=float) for k, v in p.items()}


def choose_depths(ref: dict, table: dict) -> tuple[Builder, dict[str, float]]:
    """Depth of each superior centre below its endplate so that discs come close to 4.3 mm."""
    names = ["T1", "C7", "C6", "C5", "C4", "C3"]

    def build(x):
        b = Builder(ref, table)
        b.build_lower(dict(zip(names, x)))
        return b

    def res(x):
        b = build(x)
        b.points["C2"] = b.points["C3"]          # placeholder so disc_heights can run below C2
        h = b.disc_heights()
        return [h[f"{s}-{PARENT[s]}"] - TARGET_DISC_MM for s in ["C7", "C6", "C5", "C4", "C3"]]

    heights = {"T1": 16.5, **{s: table[s]["PBH"] for s in ["C7", "C6", "C5", "C4", "C3"]}}
    lo = [1.5] * len(names)
    hi = [0.55 * heights[n] for n in names]
    sol = least_squares(res, x0=[3.0] * len(names), bounds=(lo, hi))
    return build(sol.x), dict(zip(names, map(float, sol.x)))


def main() -> None:
    ref, table = load()
    b, depths = choose_depths(ref, table)
    b.build_c2()
    b.build_c1()
    b.build_skull()
    discs = b.disc_heights()
    segments = {}
    order = ["T1", "C7", "C6", "C5", "C4", "C3", "C2", "C1", "skull"]
    for seg in order:
        pts = b.points[seg]
        inertia = ref["inertia"][seg]
        if seg == "skull":
            com = pts["com"]
        else:
            # The atlas has no body: its centre of mass is the centroid of its ring landmarks.
            body = [v for k, v in pts.items() if k.startswith("body_")] or list(pts.values())
            com = np.mean(body, axis=0)
        entry = {
            "tilt_deg": float(b.tilt[seg]),
            "mass_kg": inertia["mass_kg"],
            "inertia_kgcm2": {k: inertia[k] for k in ("ixx", "iyy", "izz", "ixz")},
            "com_mm": [round(float(c), 6) for c in com],
            "landmarks_mm": {k: [round(float(c), 6) for c in v] for k, v in sorted(pts.items())},
        }
        if seg == "T1":
            entry["body_tilt_deg"] = float(b.tilt["C7"])    # the T1 slope: body pitched in its frame
        else:
            parent = PARENT[seg]
            lvl = LEVEL_BELOW[seg]
            entry["parent"] = parent
            entry["level"] = lvl
            entry["cor_in_parent_mm"] = [round(float(c), 6) for c in b.to_local(parent, b.cor[lvl])]
            entry["pitch_in_parent_deg"] = float(b.tilt[seg] - b.tilt[parent])
        segments[seg] = entry
    header = (
        "# GENERATED by scripts/author_segments.py from reference.yaml and dimensions.yaml; edit those.\n"
        "# Segment frames: origin at the segment's inferior centre of rotation (T1: the C7-T1 centre),\n"
        "# x anterior along the inferior endplate, y left, z superior; mm, kg, kg·cm².\n"
        "# cor_in_parent_mm / pitch_in_parent_deg place the level's joint frame in the parent frame.\n"
        "# Vertebral centres of mass at the centroid of the body landmarks (Table 3.1 gives masses and\n"
        "# inertias only; de Jager et al. 1996 put the vertebral centres of gravity in the bodies).\n"
        f"# Disc heights at the endplate centres, mm: {', '.join(f'{k} {v:.2f}' for k, v in discs.items())}\n"
        f"# Depth of each superior centre of rotation below the superior endplate, mm: "
        f"{', '.join(f'{k} {v:.2f}' for k, v in depths.items())}\n"
    )
    text = header + yaml.safe_dump({"segments": segments}, sort_keys=False, default_flow_style=None, width=120)
    (ANATOMY / "segments.yaml").write_text(text)
    print(header)


if __name__ == "__main__":
    main()
