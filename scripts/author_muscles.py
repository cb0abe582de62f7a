"""Author models/anatomy/landmarks.yaml and muscles.yaml: the neck muscles of Table 2.8, left side.

What this script does:

1. Builds the attachment landmarks the muscles need (``landmarks.yaml``, FORMAT.md), each in the
   frame of the segment it is fixed to:

   * vertebral landmarks C1-T1 as offsets from the generated landmarks of ``segments.yaml``
     (tubercles of the transverse processes, articular pillars, spinous processes and their bifid
     tips, the atlas tubercles, the front of the bodies);
   * the upper thoracic column T2-T6 in the T1 frame (the thorax is rigid), continuing the T1
     slope with a kyphosis whose inclination falls towards T6, spacing and dimensions after
     Panjabi et al. 1991b (thoracic vertebrae, Spine 16:888);
   * the skull (occipital lines, mastoid, skull base, styloid, mandible) in the skull frame, on the
     surface of the bone mesh that ``cspine_pin/anatomy/authoring/meshes.py`` builds from the skull landmarks;
   * the hyoid bone and thyroid cartilage, placed from the C3 body (cephalometric C3-H distance of
     adult men) and written in the C3 frame (FORMAT.md: the hyoid is fixed in C3);
   * the shoulder girdle and the first ribs in the T1 frame (adult male anatomy, approximate).

2. Builds the 30 muscles of one side (the 29 of Table 2.8 with a PCSA, plus multifidus), each split
   into elements by attachment level, with via points where a straight line would leave the
   muscle's bed: the prevertebral muscles run on the front of the bodies, the extensors in their
   layers behind the laminae and articular pillars, SCM and trapezius under the skin of the neck.
   Via points are written as ``landmark + offset_mm`` of the segment they are fixed to, so that they
   follow the geometry of ``segments.yaml``.

Every landmark and every muscle carries its source.  Positions marked "approximate" are typical
adult-male anatomy (Gray 1918; Moore and Dalley 2005) where no measured value was at hand; all of
them were checked in the thorax frame of the neutral posture with ``scripts/check_muscles.py``.

Run from the repository root (rewrites both files, then prints a short summary):

    python scripts/author_muscles.py
"""

from __future__ import annotations

from pathlib import Path

import numpy as np
import yaml

from cspine_pin.model.kinematics import rot_y

ROOT = Path(__file__).resolve().parents[1]
ANATOMY = ROOT / "models" / "anatomy"
ORDER = ("T1", "C7", "C6", "C5", "C4", "C3", "C2", "C1", "skull")

GRAY = "Gray 1918 (Anatomy of the Human Body, 20th ed.)"
MOORE = "Moore and Dalley 2005 (Clinically Oriented Anatomy)"
T28 = "Table 2.8 (Kamibayashi and Richmond 1998; Van Ee et al. 2000; Pearson et al. 2010)"




def r3(v) -> list[float]:
    return [round(float(x), 2) + 0.0 for x in v]


class Geometry:
    """Segment poses of the neutral posture in the thorax (T1) frame, from segments.yaml."""

    def __init__(self, segments: dict) -> None:
        self.segments = segments
        self.R: dict[str, np.ndarray] = {}
        self.o: dict[str, np.ndarray] = {}
        for seg in ORDER:
            e = segments[seg]
            if "parent" not in e:
                self.R[seg], self.o[seg] = np.eye(3), np.zeros(3)
                continue
            rp, op = self.R[e["parent"]], self.o[e["parent"]]
            self.R[seg] = rp @ rot_y(np.radians(float(e["pitch_in_parent_deg"])))
            self.o[seg] = op + rp @ np.asarray(e["cor_in_parent_mm"], dtype=float)

    def lm(self, seg: str, name: str) -> np.ndarray:
        return np.asarray(self.segments[seg]["landmarks_mm"][name], dtype=float)

    def to_thorax(self, seg: str, p) -> np.ndarray:
        return self.o[seg] + self.R[seg] @ np.asarray(p, dtype=float)

    def to_local(self, seg: str, p_thorax) -> np.ndarray:
        return self.R[seg].T @ (np.asarray(p_thorax, dtype=float) - self.o[seg])

    def lm_thorax(self, seg: str, name: str) -> np.ndarray:
        return self.to_thorax(seg, self.lm(seg, name))


class Landmarks:
    """The hand-authored landmarks, per segment, in that segment's frame (mm)."""

    def __init__(self, geo: Geometry) -> None:
        self.geo = geo
        self.marks: dict[str, dict[str, dict]] = {seg: {} for seg in ORDER}

    def add(self, seg: str, name: str, p_local, source: str) -> None:
        assert name not in self.geo.segments[seg]["landmarks_mm"], (seg, name)
        assert name not in self.marks[seg], (seg, name)
        p = np.asarray(p_local, dtype=float)
        assert name.endswith("_left") == (abs(p[1]) > 1e-9), (seg, name, p)
        assert not name.endswith("_left") or p[1] > 0, (seg, name, p)
        self.marks[seg][name] = {"p_mm": r3(p), "source": source}

    def add_thorax(self, seg: str, name: str, p_thorax, source: str) -> None:
        """A landmark authored in the thorax frame of the neutral posture, stored in ``seg``."""
        p = self.geo.to_local(seg, p_thorax)
        if name.endswith("_left"):
            p[1] = float(p_thorax[1])          # every frame keeps y: no rounding noise in y
        else:
            p[1] = 0.0
        self.add(seg, name, p, source)

    def p(self, seg: str, name: str) -> np.ndarray:
        if name in self.marks[seg]:
            return np.asarray(self.marks[seg][name]["p_mm"], dtype=float)
        return self.geo.lm(seg, name)

    def thorax(self, seg: str, name: str) -> np.ndarray:
        return self.geo.to_thorax(seg, self.p(seg, name))


# --------------------------------------------------------------------------------------------
# Landmarks
# --------------------------------------------------------------------------------------------

TYPICAL = ("C3", "C4", "C5", "C6")          # vertebrae with anterior and posterior tubercles

# Upper thoracic column below T1 (T1 frame).  Centre-to-centre spacing (body height + disc) and
# body depth after Panjabi et al. 1991b (upper thoracic posterior body heights ~16.5-18.5 mm,
# discs ~4 mm, depths rising from ~17 at T2 to ~23 mm at T6); transverse-process width (tip to
# tip) falling from ~70 mm at T2 to ~60 mm at T6 (Panjabi et al. 1991b, approximate).  The column
# continues the T1 slope of segments.yaml (T1 body_tilt_deg) and straightens towards the kyphosis
# apex at T6-T8: the inclination of each step and the tilt of each body are the T1 slope less the
# angles below.  The spinous processes steepen from T2 to T6 (Gray 1918), their tips ~25 mm apart
# (the C7-T12 distance on the skin of adult men is ~0.3 m).
THORACIC = {
    #     spacing, column and body tilt below the T1 slope (deg), depth, TPW, SP length and angle
    #     below the body's posterior axis (deg)
    "T2": (20.5, 1.0, 2.0, 17.5, 70.0, 40.0, 40.0),
    "T3": (21.5, 3.0, 4.0, 18.5, 66.0, 41.0, 44.0),
    "T4": (22.0, 6.0, 7.0, 20.0, 63.0, 42.0, 48.0),
    "T5": (22.5, 9.0, 10.0, 21.5, 61.0, 43.0, 51.0),
    "T6": (23.0, 12.0, 13.0, 23.0, 60.0, 43.0, 53.0),
}
THORACIC_CANAL_MM = 15.0                      # canal depth, upper thoracic (Panjabi et al. 1991b)
PANJABI_91B = "Panjabi et al. 1991b (thoracic vertebrae, Spine 16:888), approximate"


def vertebral_landmarks(L: Landmarks) -> None:
    g = L.geo
    src_tp = f"{GRAY}: tubercles of the transverse process; offset from segments.yaml tp_left"
    for seg in TYPICAL:
        tp = g.lm(seg, "tp_left")
        L.add(seg, "tp_ant_left", tp + [3.5, -1.0, -1.0], f"anterior tubercle; {src_tp}")
        L.add(seg, "tp_post_left", tp + [-3.5, 1.0, -1.0], f"posterior tubercle; {src_tp}")
    L.add("C2", "tp_post_left", g.lm("C2", "tp_left") + [-3.5, 1.0, -1.0], f"tip (posterior tubercle); {src_tp}")
    L.add("C7", "tp_post_left", g.lm("C7", "tp_left") + [-4.0, 1.0, -1.0], f"posterior tubercle; {src_tp}")
    L.add("T1", "tp_post_left", g.lm("T1", "tp_left") + [-6.0, -1.5, 0.5],
          f"{GRAY}: posterior surface of the transverse process near its tip; offset from tp_left")

    tp1 = g.lm("C1", "tp_left")
    src_c1 = f"{GRAY}: transverse process of the atlas; offset from segments.yaml tp_left"
    L.add("C1", "tp_sup_left", tp1 + [-1.5, -2.0, 4.5], f"upper surface (obliquus capitis superior); {src_c1}")
    L.add("C1", "tp_inf_left", tp1 + [-3.0, -3.0, -4.5], f"lower posterior surface (obliquus capitis inferior); {src_c1}")
    L.add("C1", "tp_post_left", tp1 + [-5.5, -1.0, -1.0], f"posterior tubercle (levator scapulae, splenius cervicis); {src_c1}")
    L.add("C1", "ant_tubercle_left", g.lm("C1", "ant_tubercle") + [1.5, 3.5, -4.0],
          f"{GRAY}: anterior tubercle of the atlas, lateral lower part (longus colli); offset from ant_tubercle")
    L.add("C1", "post_tubercle_left", g.lm("C1", "post_tubercle") + [0.5, 4.0, 0.0],
          f"{GRAY}: posterior tubercle of the atlas, lateral side (rectus capitis posterior minor)")

    for seg in ("C2", "C3", "C4", "C5", "C6"):
        half = 5.5 if seg == "C2" else 4.5
        L.add(seg, "sp_bifid_left", g.lm(seg, "sp_tip") + [1.0, half, 0.0],
              f"{GRAY}: left bifid tubercle of the spinous process; offset from sp_tip")
    for seg in ("C7", "T1"):
        L.add(seg, "sp_tip_left", g.lm(seg, "sp_tip") + [0.5, 5.5, 0.0],
              f"{GRAY}: left side of the (single) spinous tubercle; offset from sp_tip")
    for seg in ("C2", "C3", "C4", "C5", "C6", "C7", "T1"):
        base = 0.5 * (g.lm(seg, "canal_post") + g.lm(seg, "sp_tip"))
        L.add(seg, "sp_base_left", base + [0.0, 4.5, 0.0],
              f"{GRAY}: left side of the spinous process halfway from the laminae to the tip")
    for seg in ("C4", "C5", "C6", "C7", "T1"):
        pillar = 0.5 * (g.lm(seg, "facet_sup_left") + g.lm(seg, "facet_inf_left"))
        back = -9.0 if seg == "T1" else -7.5          # T1: its pillar is pitched with the T1 slope
        L.add(seg, "ap_left", pillar + [back, -3.0, -2.0],
              f"{GRAY}: posterior surface of the articular pillar (articular processes), medial part "
              "(multifidus, semispinalis capitis); offset from the mean of facet_sup_left and facet_inf_left")
        if seg != "T1":
            L.add(seg, "ap_lat_left", pillar + [-5.5, 4.0, 0.0],
                  f"{GRAY}: posterior surface of the articular pillar, lateral part (longissimus capitis); "
                  "offset from the mean of facet_sup_left and facet_inf_left")
    for seg in ("T1",):
        L.add(seg, "body_ant_left", g.lm(seg, "body_mid_ant") + [0.5, 5.0, 0.0],
              f"{GRAY}: front of the body, left of the midline (longus colli)")

    thoracic_landmarks(L)


def thoracic_landmarks(L: Landmarks) -> None:
    g = L.geo
    body = [g.lm("T1", k) for k in ("body_inf_ant", "body_inf_post", "body_sup_ant", "body_sup_post")]
    centre = np.mean(body, axis=0)
    slope = float(g.segments["T1"].get("body_tilt_deg", 20.0))
    for name, (spacing, column_less, tilt_less, depth, tpw, sp_len, sp_ang) in THORACIC.items():
        a = np.radians(slope - column_less)
        tilt = slope - tilt_less
        centre = centre + spacing * np.array([-np.sin(a), 0.0, -np.cos(a)])
        R = rot_y(np.radians(tilt))                                   # the vertebra's own axes in the T1 frame
        ax, up = R @ [1.0, 0.0, 0.0], R @ [0.0, 0.0, 1.0]
        post_wall = centre - 0.5 * depth * ax
        canal_post = post_wall - THORACIC_CANAL_MM * ax
        b = np.radians(sp_ang)
        sp_tip = canal_post + sp_len * (-np.cos(b) * ax - np.sin(b) * up)
        tp = post_wall - 14.0 * ax + 3.0 * up + [0.0, 0.5 * tpw, 0.0]
        n = name[1:]
        src = f"{PANJABI_91B}; T{n} placed on the kyphotic column below T1 (spacing {spacing} mm)"
        L.add("T1", f"t{n}_body_ant_left", centre + 0.5 * depth * ax + [0.0, 5.0, 0.0],
              f"front of the T{n} body, left of the midline (longus colli); {src}")
        L.add("T1", f"t{n}_tp_left", tp, f"T{n} transverse process, posterior surface of the tip; {src}")
        L.add("T1", f"t{n}_sp_left", sp_tip + [0.0, 4.0, 0.0], f"T{n} spinous process tip, left side; {src}")
        if n in ("3", "4", "5"):
            lateral = {"3": 17.0, "4": 22.0, "5": 27.0}[n]
            L.add("T1", f"rib{n}_angle_left", tp + (-6.0 * ax) + (-8.0 * up) + [0.0, lateral, 0.0],
                  f"angle of rib {n} (iliocostalis cervicis), {lateral:.0f} mm lateral of the T{n} "
                  f"transverse process and below it ({GRAY}, approximate); {src}")


def skull_landmarks(L: Landmarks) -> None:
    """Skull frame (= thorax axes in neutral, origin at the C0-C1 centre), on the meshed surface."""
    mesh = ("on the surface of the skull mesh of cspine_pin/meshes.py (built from the skull "
            "landmarks of segments.yaml)")
    occ = f"{GRAY}; {mesh}"
    off = f"{GRAY}; centroid of the attachment ~2 mm off the bone along the outward normal of the skull mesh"
    add = L.add
    add("skull", "eop_left", [-78.0, 4.2, 59.5], f"external occipital protuberance (inion), left of the midline; {off}")
    add("skull", "snl_medial_left", [-76.8, 8.2, 57.5], f"superior nuchal line, medial (8 mm from the midline); {off}")
    add("skull", "snl_mid_left", [-72.0, 20.6, 54.3], f"superior nuchal line, medial third (20 mm); {off}")
    add("skull", "snl_lat_left", [-61.9, 32.9, 50.2], f"superior nuchal line, middle third (32 mm); {off}")
    add("skull", "snl_scm_left", [-52.0, 41.2, 47.5], f"superior nuchal line, middle of its lateral half (40 mm); {off}")
    add("skull", "snl_far_left", [-46.5, 45.2, 46.2], f"superior nuchal line, lateral third near the mastoid (44 mm); {off}")
    add("skull", "inl_medial_left", [-65.3, 8.0, 40.0], f"inferior nuchal line, medial (8 mm); {occ}")
    add("skull", "inl_mid_left", [-57.4, 20.0, 38.0], f"inferior nuchal line (20 mm); {occ}")
    add("skull", "inl_lat_left", [-46.2, 32.0, 37.0], f"inferior nuchal line, lateral (32 mm); {occ}")
    add("skull", "ssc_medial_left", [-71.7, 10.2, 48.2],
        f"between the superior and inferior nuchal lines, medial (semispinalis capitis); {off}")
    add("skull", "ssc_lateral_left", [-65.5, 22.5, 45.2],
        f"between the superior and inferior nuchal lines, 22 mm from the midline (semispinalis capitis); {off}")
    add("skull", "rcp_minor_left", [-46.0, 8.0, 28.7],
        f"below the medial inferior nuchal line (rectus capitis posterior minor); {off}")
    add("skull", "rcp_major_left", [-44.8, 24.4, 31.9],
        f"lateral part of the inferior nuchal line and the bone below it (rectus capitis posterior major); {off}")
    add("skull", "ocs_left", [-51.8, 39.1, 44.2],
        f"between the nuchal lines lateral to semispinalis capitis (obliquus capitis superior); {off}")
    add("skull", "mastoid_lateral_left", [5.9, 58.3, 34.5],
        f"lateral surface of the mastoid process, above its tip (sternocleidomastoid); {off}")
    add("skull", "mastoid_post_left", [-5.2, 52.8, 35.2],
        f"posterior margin of the mastoid process (splenius and longissimus capitis); {off}")
    add("skull", "mastoid_notch_left", [2.0, 42.3, 31.5],
        f"mastoid notch, medial to the process (posterior belly of digastric); {occ}")
    add("skull", "basiocciput_left", [22.0, 10.0, 19.0],
        f"inferior surface of the basilar part, lateral to the pharyngeal tubercle ~10 mm in front of "
        f"the basion (longus capitis); {occ}")
    add("skull", "jugular_process_left", [2.0, 30.0, 23.4],
        f"jugular process lateral to the condyle (rectus capitis lateralis, not modelled: no PCSA in "
        f"Table 2.8); {occ}")
    add("skull", "styloid_left", [20.0, 38.0, 24.0],
        f"{GRAY}: styloid process, 6-8 mm below its root (stylohyoid), medial and anterior to the "
        "stylomastoid foramen; interstyloid distance ~76 mm (approximate); the process is not meshed")
    mand = f"{GRAY}; mandible {mesh}"
    add("skull", "digastric_fossa_left", [90.5, 9.5, -50.3],
        f"digastric fossa, inner lower border beside the symphysis (anterior belly of digastric); {mand}")
    add("skull", "genial_tubercle_left", [84.5, 3.0, -37.5],
        f"inferior mental spine (genial tubercle), inner surface of the symphysis (geniohyoid); {mand}")
    add("skull", "mylohyoid_line_post_left", [52.0, 33.0, -9.0],
        f"mylohyoid line below the third molar (posterior mylohyoid fibres); {mand}")
    add("skull", "mylohyoid_line_mid_left", [70.0, 24.0, -24.0],
        f"mylohyoid line, middle (anterior and middle fibres, via the raphe); {mand}")


def hyoid_landmarks(L: Landmarks) -> None:
    """Hyoid and thyroid cartilage from the C3 body, thorax axes, stored in the C3 frame."""
    g = L.geo
    h = g.lm_thorax("C3", "body_inf_ant") + [37.0, 0.0, -3.0]
    src = ("hyoid body 37 mm anterior of the anterior-inferior corner of C3 (cephalometric C3-H of "
           "adult men, ~35-40 mm), 3 mm below it (hyoid at the C3-C4 level, section 2.1.1); "
           f"shape after {GRAY} (approximate)")
    add = L.add_thorax
    add("C3", "hyoid_body_ant_left", h + [0.0, 4.0, 0.0], f"anterior surface of the hyoid body (geniohyoid); {src}")
    add("C3", "hyoid_body_sup_left", h + [-3.0, 6.0, 3.0], f"upper border of the hyoid body (mylohyoid); {src}")
    add("C3", "hyoid_body_inf_left", h + [-3.0, 7.0, -4.0], f"lower border of the body, medial (sternohyoid); {src}")
    add("C3", "hyoid_body_lat_left", h + [-6.0, 12.0, -3.0], f"lower border of the body, lateral (omohyoid); {src}")
    add("C3", "hyoid_horn_base_left", h + [-9.0, 15.0, 0.0],
        f"junction of body and greater horn (digastric sling, stylohyoid); {src}")
    add("C3", "hyoid_horn_tip_left", h + [-31.0, 21.0, 6.0], f"tip of the greater horn (~45 mm apart); {src}")
    add("C3", "thyroid_oblique_line_left", h + [-16.0, 19.0, -25.0],
        f"oblique line of the thyroid lamina (sternothyroid), 25 mm below the hyoid; the larynx hangs "
        f"from the hyoid and is taken as fixed with it; {src}")


def thorax_landmarks(L: Landmarks) -> None:
    """Sternum, clavicle, ribs 1-2 and scapula in the T1 frame (adult male, approximate)."""
    src = f"{GRAY}; adult male proportions, approximate"
    add = L.add
    add("T1", "manubrium_notch", [56.0, 0.0, -40.0],
        f"jugular notch: level of the T2-T3 disc, ~55 mm in front of the T2 body; {src}")
    add("T1", "manubrium_ant_left", [61.0, 10.0, -47.0],
        f"anterior surface of the manubrium below the notch (sternal head of sternocleidomastoid); {src}")
    add("T1", "manubrium_post_left", [50.0, 12.0, -46.0],
        f"posterior surface of the manubrium at the clavicular notch (sternohyoid); {src}")
    add("T1", "manubrium_post_low_left", [49.0, 6.0, -56.0],
        f"posterior surface of the manubrium below the sternohyoid (sternothyroid); {src}")
    add("T1", "clavicle_medial_left", [54.0, 24.0, -39.0], f"sternal end of the clavicle (sternoclavicular joint); {src}")
    add("T1", "clavicle_scm_left", [52.0, 42.0, -31.0],
        f"upper surface of the medial third of the clavicle (clavicular head of sternocleidomastoid); {src}")
    add("T1", "clavicle_lateral_left", [12.0, 135.0, -18.0],
        f"posterior border of the lateral third of the clavicle (upper trapezius); clavicle ~150 mm; {src}")
    add("T1", "clavicle_acromial_left", [4.0, 158.0, -13.0], f"acromial end of the clavicle, posterior border; {src}")
    add("T1", "acromion_medial_left", [-6.0, 170.0, -11.0],
        f"medial border of the acromion (trapezius fibres from C7-T1); biacromial breadth ~400 mm; {src}")
    add("T1", "scapula_sup_angle_left", [-45.0, 76.0, -26.0], f"superior angle of the scapula at the T2 level; {src}")
    add("T1", "scapula_medial_upper_left", [-50.0, 70.0, -40.0],
        f"medial border between the superior angle and the root of the spine (levator scapulae); {src}")
    add("T1", "scapula_spine_root_left", [-55.0, 64.0, -55.0],
        f"medial border at the root of the spine of the scapula, T3 level (rhomboid minor); {src}")
    add("T1", "scapula_sup_border_left", [-22.0, 108.0, -20.0],
        f"superior border of the scapula next to the suprascapular notch (omohyoid); {src}")
    add("T1", "rib1_scalene_tubercle_left", [32.0, 42.0, -26.0],
        f"scalene tubercle of the first rib, between the subclavian grooves (anterior scalene); {src}")
    add("T1", "rib1_mid_scalene_left", [4.0, 52.0, -13.0],
        f"upper surface of the first rib behind the subclavian groove (middle scalene); {src}")
    add("T1", "rib2_post_scalene_left", [-8.0, 64.0, -32.0],
        f"outer surface of the second rib behind the serratus tubercle (posterior scalene); {src}")
    add("T1", "omohyoid_tendon_left", [38.0, 38.0, 8.0],
        f"intermediate tendon of omohyoid, deep to sternocleidomastoid over the internal jugular vein at "
        f"the C6-C7 level, held to the clavicle by a fascial sling (taken as fixed to the thorax); {src}")


def build_landmarks(geo: Geometry) -> Landmarks:
    L = Landmarks(geo)
    vertebral_landmarks(L)
    skull_landmarks(L)
    hyoid_landmarks(L)
    thorax_landmarks(L)
    return L


# --------------------------------------------------------------------------------------------
# Muscles
# --------------------------------------------------------------------------------------------

def via(seg: str, landmark: str, offset) -> dict:
    return {"segment": seg, "landmark": landmark, "offset_mm": r3(offset)}


def at(geo: Geometry, seg: str, p_thorax) -> dict:
    """A via point authored in the thorax frame of the neutral posture, fixed in ``seg``."""
    p = geo.to_local(seg, p_thorax)
    p[1] = float(p_thorax[1])
    return {"segment": seg, "p_mm": r3(p)}


# Muscle layers behind the vertebral arches: depth as an offset from canal_post in each vertebra's
# frame (multifidus on the laminae, ~4.5 mm thick; semispinalis cervicis on multifidus; semispinalis
# capitis on semispinalis cervicis; the splenii superficial to them: Kapandji 2008, thesis section
# 2.1.4; thicknesses from axial MRI of the neck, approximate).  Their distance from the midline
# follows the fascicle: interpolated by height between origin and insertion, which lie at different
# distances from the midline (transverse processes laterally, spinous processes medially), and kept
# beside the spinous processes (ymin).
LAYER_DEPTH = {"multifidus": -9.0, "semispinalis_cervicis": -13.5, "semispinalis_capitis": -19.0, "splenius": -24.0}
LAYER_DEPTH_C2 = {"multifidus": -10.0, "semispinalis_cervicis": -14.0, "semispinalis_capitis": -22.0, "splenius": -24.0}
LAYER_YMIN = {"multifidus": 7.0, "semispinalis_cervicis": 8.0, "semispinalis_capitis": 10.0, "splenius": 10.0}
LAYER_SRC = ("via points in the muscle's layer behind the laminae (depth from canal_post, distance from the "
             "midline interpolated along the fascicle): multifidus, semispinalis cervicis, semispinalis "
             "capitis, splenius from deep to superficial (Kapandji 2008; thesis section 2.1.4)")
# Longissimus and iliocostalis: behind the posterior tubercles, lateral to the articular pillars
# (pillars reach ~25 mm from the midline in segments.yaml); offsets from canal_post.
LONGISSIMUS = {"capitis": [-3.0, 28.0, 0.0], "cervicis": [-1.0, 31.0, 0.0]}


def between(lo: str, hi: str) -> list[str]:
    """Segments strictly between lo and hi (bottom to top)."""
    return list(ORDER[ORDER.index(lo) + 1:ORDER.index(hi)])


def describe(ref) -> str:
    """A short name of a path point for the element sources."""
    if isinstance(ref, str):
        return ref
    if "landmark" in ref:
        return f"{ref['segment']}.{ref['landmark']}+offset"
    return f"{ref['segment']} point"


def element(name: str, path: list) -> dict:
    """An element with its own source line: the attachments it joins and where its via points sit."""
    vias = sorted({r["segment"] if isinstance(r, dict) else r.partition(".")[0] for r in path[1:-1]},
                  key=lambda s: ORDER.index(s))
    note = f"{describe(path[0])} to {describe(path[-1])}"
    if vias:
        note += f"; via points fixed in {', '.join(vias)}"
    return {"name": name, "source": note + " (attachments: the muscle's source and landmarks.yaml)", "path": path}


def muscles(geo: Geometry, L: Landmarks) -> list[dict]:
    def thorax(ref) -> np.ndarray:
        if isinstance(ref, str):
            seg, _, name = ref.partition(".")
            return L.thorax(seg, name)
        if "p_mm" in ref:
            return geo.to_thorax(ref["segment"], ref["p_mm"])
        return geo.to_thorax(ref["segment"], L.p(ref["segment"], ref["landmark"]) + ref["offset_mm"])

    def layered(org, ins, segs, which) -> list[dict]:
        a, b = thorax(org), thorax(ins)
        out_ = []
        for seg in segs:
            z = geo.lm_thorax(seg, "canal_post")[2]
            t = float(np.clip((z - a[2]) / (b[2] - a[2]), 0.0, 1.0))
            y = max(LAYER_YMIN[which], a[1] + t * (b[1] - a[1]))
            dx = (LAYER_DEPTH_C2 if seg == "C2" else LAYER_DEPTH)[which]
            out_.append(via(seg, "canal_post", [dx, y, 0.0]))
        return out_

    out: list[dict] = []

    def muscle(name, group, pcsa, source, actions, elements):
        out.append({"name": name, "group": group, "pcsa_cm2": pcsa, "source": source,
                    "actions": actions, "elements": elements})

    def act(dof, sign, levels="crossed"):
        return {"dof": dof, "sign": sign, "levels": levels}

    # ---- suboccipital ----------------------------------------------------------------------
    muscle("obliquus_capitis_inferior", "suboccipital", 1.95,
           f"{T28}; attachments {GRAY}: spinous process and lamina of the axis to the transverse process of the "
           "atlas, over the lamina of the axis (via point)",
           [act("axial_rotation", +1)],
           [element("c2_c1", ["C2.sp_bifid_left", via("C2", "canal_post", [-4.0, 16.0, 3.0]), "C1.tp_inf_left"])])
    muscle("obliquus_capitis_superior", "suboccipital", 0.88,
           f"{T28}; attachments {GRAY}: upper surface of the atlas transverse process to the occipital bone "
           "between the nuchal lines, lateral to semispinalis capitis; a via point under the occipital bone "
           "keeps the path off it (the muscle lies on the bone near its insertion)",
           [act("lateral_bending", +1)],
           [element("c1_occiput", ["C1.tp_sup_left", {"segment": "skull", "p_mm": [-40.0, 39.0, 35.5]},
                                   "skull.ocs_left"])])
    muscle("rectus_capitis_posterior_major", "suboccipital", 1.68,
           f"{T28}; attachments {GRAY}: spinous process of the axis to the lateral inferior nuchal line",
           [act("flexion", -1), act("axial_rotation", +1)],
           [element("c2_occiput", ["C2.sp_bifid_left", "skull.rcp_major_left"])])
    muscle("rectus_capitis_posterior_minor", "suboccipital", 0.92,
           f"{T28}; attachments {GRAY}: posterior tubercle of the atlas to the medial inferior nuchal line",
           [act("flexion", -1)],
           [element("c1_occiput", ["C1.post_tubercle_left", "skull.rcp_minor_left"])])

    # ---- anterior (prevertebral) -------------------------------------------------------------
    # Via points on the front of the bodies: longus colli vertical part 5 mm from the midline,
    # oblique parts 9 mm, longus capitis lateral to longus colli, in front of the transverse
    # processes (Gray 1918; thesis Figure 2.17).
    def pre(seg, y, dx):
        if seg == "C1":
            return via("C1", "ant_tubercle", [-4.0 + dx, y, -1.0])
        return via(seg, "body_mid_ant", [dx, y, 0.0])

    lcap = []
    for seg in ("C3", "C4", "C5", "C6"):
        vias = [pre(s, 13.0, 4.0) for s in between(seg, "skull")]
        lcap.append(element(seg.lower(), [f"{seg}.tp_ant_left", *vias, "skull.basiocciput_left"]))
    muscle("longus_capitis", "anterior", 1.37,
           f"{T28}; attachments {GRAY}: anterior tubercles of C3-C6 to the basilar part of the occipital "
           "bone; runs on the front of the upper cervical column lateral to longus colli",
           [act("flexion", +1, ["C0-C1", "C1-C2", "C2-C3", "C3-C4", "C4-C5"])], lcap)

    sup_obl = []
    for seg in ("C3", "C4", "C5"):
        vias = [pre(s, 9.0, 2.5) for s in between(seg, "C1")]
        sup_obl.append(element(seg.lower(), [f"{seg}.tp_ant_left", *vias, "C1.ant_tubercle_left"]))
    muscle("longus_colli_superior_oblique", "anterior", 0.69,
           f"{T28} ('oblique, descending'); attachments {GRAY}: anterior tubercles of C3-C5 to the anterior "
           "tubercle of the atlas (Table 2.8 lists C3-C6)",
           [act("flexion", +1, ["C1-C2", "C2-C3", "C3-C4"]), act("lateral_bending", +1)], sup_obl)

    inf_obl = []
    for label, org, ins in (("t1_c6", "T1.body_ant_left", "C6"), ("t2_c6", "T1.t2_body_ant_left", "C6"),
                            ("t3_c5", "T1.t3_body_ant_left", "C5")):
        vias = [pre(s, 9.0, 2.5) for s in between("T1", ins)]
        inf_obl.append(element(label, [org, *vias, f"{ins}.tp_ant_left"]))
    muscle("longus_colli_inferior_oblique", "anterior", 0.69,
           f"{T28} ('oblique, ascending'); attachments {GRAY}: front of the bodies of T1-T3 to the anterior "
           "tubercles of C5-C6 (Table 2.8: C4-C7 TP, T2-T3 VB)",
           [act("flexion", +1), act("lateral_bending", +1)], inf_obl)

    vert = []
    for label, org_seg, org, ins in (("t3_c2", "T1", "T1.t3_body_ant_left", "C2"),
                                     ("t2_c3", "T1", "T1.t2_body_ant_left", "C3"),
                                     ("t1_c4", "T1", "T1.body_ant_left", "C4"),
                                     ("c6_c2", "C6", via("C6", "body_mid_ant", [0.5, 5.0, 0.0]), "C2")):
        vias = [pre(s, 5.0, 3.0) for s in between(org_seg, ins)]
        vert.append(element(label, [org, *vias, via(ins, "body_mid_ant", [0.5, 5.0, 0.0])]))
    muscle("longus_colli_longitudinal", "anterior", 1.37,
           f"{T28} ('longitudinal'); attachments {GRAY}: front of the bodies of T1-T3 and C5-C7 to the front "
           "of the bodies of C2-C4, on the anterior longitudinal ligament 5 mm from the midline",
           [act("flexion", +1)], vert)

    # ---- lateral ----------------------------------------------------------------------------
    muscle("anterior_scalene", "lateral", 1.88,
           f"{T28}; attachments {GRAY}: anterior tubercles of C3-C6 to the scalene tubercle of the first rib",
           [act("lateral_bending", +1)],
           [element(s.lower(), [f"{s}.tp_ant_left", "T1.rib1_scalene_tubercle_left"]) for s in ("C3", "C4", "C5", "C6")])
    muscle("middle_scalene", "lateral", 1.36,
           f"{T28}; attachments {GRAY}: posterior tubercles of C2-C7 to the upper surface of the first rib "
           "behind the subclavian groove",
           [act("lateral_bending", +1)],
           [element(s.lower(), [f"{s}.tp_post_left", "T1.rib1_mid_scalene_left"])
            for s in ("C2", "C3", "C4", "C5", "C6", "C7")])
    muscle("posterior_scalene", "lateral", 1.05,
           f"{T28}; attachments: posterior tubercles of C5-C7 (Table 2.8; {GRAY} gives C4-C6) to the outer "
           "surface of the second rib, passing lateral to the C7 transverse process",
           [act("lateral_bending", +1)],
           [element(s.lower(), [f"{s}.tp_post_left", *([via("C7", "tp_left", [-2.0, 6.0, 0.0])] if s != "C7" else []),
                                "T1.rib2_post_scalene_left"]) for s in ("C5", "C6", "C7")])

    # SCM: four parts after its heads and insertions (sternomastoid, sterno-occipital,
    # cleidomastoid, cleido-occipital; Kamibayashi and Richmond 1998 describe the subvolumes).  A via
    # point at C4 keeps the muscle on the anterolateral neck, over the carotid sheath and ~45 mm
    # from the midline, ~20 mm in front of the vertebral bodies (axial MRI of adult men, approximate).
    scm_via_sternal = at(geo, "C4", [31.0, 42.5, 64.0])
    scm_via_clav = at(geo, "C4", [25.0, 47.0, 62.0])
    # On the skull the muscle lies on the bone: lateral to the mastoid tip, and on the occipital bone
    # below the superior nuchal line (points ~2.5 mm off the skull mesh).
    mastoid_wrap = {"segment": "skull", "p_mm": [9.5, 59.5, 26.0]}
    occipital_wrap = {"segment": "skull", "p_mm": [-47.1, 41.2, 39.8]}
    muscle("sternocleidomastoid", "lateral", 4.92,
           f"{T28}; attachments {GRAY}: sternal head from the front of the manubrium, clavicular head from the "
           "medial third of the clavicle, to the lateral surface of the mastoid process and the lateral half "
           f"of the superior nuchal line; actions {MOORE}",
           [act("flexion", +1, ["C3-C4", "C4-C5", "C5-C6", "C6-C7", "C7-T1"]),
            act("lateral_bending", +1), act("axial_rotation", -1)],
           [element("sternomastoid", ["T1.manubrium_ant_left", scm_via_sternal, mastoid_wrap,
                                      "skull.mastoid_lateral_left"]),
            element("sterno_occipital", ["T1.manubrium_ant_left", scm_via_sternal, occipital_wrap,
                                         "skull.snl_scm_left"]),
            element("cleidomastoid", ["T1.clavicle_scm_left", scm_via_clav, mastoid_wrap, "skull.mastoid_lateral_left"]),
            element("cleido_occipital", ["T1.clavicle_scm_left", scm_via_clav, "skull.snl_far_left"])])

    # Levator scapulae: the muscle twists, the slip from the atlas reaching lowest on the scapula.
    lev_ins = {"C1": "scapula_medial_upper_left", "C2": "scapula_medial_upper_left",
               "C3": "scapula_sup_angle_left", "C4": "scapula_sup_angle_left"}
    muscle("levator_scapulae", "lateral", 3.12,
           f"{T28}; attachments {GRAY}: posterior tubercles of C1-C4 to the medial border of the scapula "
           "between the superior angle and the root of the spine",
           [act("lateral_bending", +1)],
           [element(s.lower(), [f"{s}.tp_post_left", f"T1.{lev_ins[s]}"]) for s in ("C1", "C2", "C3", "C4")])

    # ---- hyoid group -------------------------------------------------------------------------
    hy = ("the hyoid is fixed in C3 (FORMAT.md), so suprahyoid elements span C0-C1 to C2-C3 and "
          "infrahyoid ones C3-C4 to C7-T1; flexion of the column through the hyoid: thesis section 4.4.4")
    muscle("digastric", "suprahyoid", 0.60,
           f"{T28}; attachments {GRAY}: digastric fossa of the mandible and mastoid notch to the intermediate "
           f"tendon slung to the hyoid at the body and greater horn; the posterior belly passes superficial to the "
           f"tip of the atlas transverse process (via point fixed in the skull); {hy}",
           [act("flexion", +1)],
           [element("anterior_belly", ["skull.digastric_fossa_left", "C3.hyoid_horn_base_left"]),
            element("posterior_belly", ["skull.mastoid_notch_left", {"segment": "skull", "p_mm": [17.0, 45.0, 6.0]},
                                        "C3.hyoid_horn_base_left"])])
    muscle("geniohyoid", "suprahyoid", 0.46,
           f"{T28}; attachments {GRAY}: inferior mental spine to the front of the hyoid body; {hy}",
           [act("flexion", +1)],
           [element("mandible_hyoid", ["skull.genial_tubercle_left", "C3.hyoid_body_ant_left"])])
    muscle("mylohyoid", "suprahyoid", 0.63,
           f"{T28}; attachments {GRAY}: mylohyoid line of the mandible to the hyoid body (posterior fibres) "
           f"and through the median raphe (anterior and middle fibres); {hy}",
           [act("flexion", +1)],
           [element("posterior", ["skull.mylohyoid_line_post_left", "C3.hyoid_body_sup_left"]),
            element("anterior", ["skull.mylohyoid_line_mid_left", "C3.hyoid_body_sup_left"])])
    muscle("stylohyoid", "suprahyoid", 0.27,
           f"{T28}; attachments {GRAY}: posterior border of the styloid process to the hyoid at the junction "
           f"of body and greater horn; {hy}",
           [act("flexion", +1)],
           [element("styloid_hyoid", ["skull.styloid_left", "C3.hyoid_horn_base_left"])])
    muscle("omohyoid", "infrahyoid", 0.75,
           f"{T28}; attachments {GRAY}: upper border of the scapula to the lower border of the hyoid body, the "
           f"two bellies joined by an intermediate tendon slung to the clavicle; {hy}",
           [act("flexion", +1)],
           [element("scapula_hyoid", ["T1.scapula_sup_border_left", "T1.omohyoid_tendon_left",
                                      "C3.hyoid_body_lat_left"])])
    muscle("sternohyoid", "infrahyoid", 0.58,
           f"{T28}; attachments {GRAY}: posterior surface of the manubrium and medial clavicle to the lower "
           f"border of the hyoid body; {hy}",
           [act("flexion", +1)],
           [element("sternum_hyoid", ["T1.manubrium_post_left", "C3.hyoid_body_inf_left"])])
    muscle("sternothyroid", "infrahyoid", 0.65,
           f"{T28}; attachments {GRAY}: posterior surface of the manubrium to the oblique line of the thyroid "
           f"lamina (the larynx taken as fixed with the hyoid in C3); {hy}",
           [act("flexion", +1)],
           [element("sternum_thyroid", ["T1.manubrium_post_low_left", "C3.thyroid_oblique_line_left"])])

    # ---- posterior ---------------------------------------------------------------------------
    def longissimus(seg, which):
        if seg == "T1":             # behind the T1 transverse process, for origins below it
            return via("T1", "tp_left", [-8.0, -6.0, 0.0])
        return via(seg, "canal_post", LONGISSIMUS[which])

    ilio = []
    for rib, ins in (("3", "C6"), ("4", "C5"), ("5", "C4")):
        vias = [via("T1", "tp_left", [-8.0, 2.0, 0.0]), via("C7", "tp_left", [-9.0, 4.0, 0.0])]
        vias += [longissimus(s, "cervicis") for s in between("C7", ins)]
        ilio.append(element(f"rib{rib}_{ins.lower()}", [f"T1.rib{rib}_angle_left", *vias, f"{ins}.tp_post_left"]))
    muscle("iliocostalis_cervicis", "posterior", 1.04,
           f"{T28}; attachments {GRAY}: angles of ribs 3-5 (3-6) to the posterior tubercles of C4-C6; "
           "lateral to longissimus cervicis behind the transverse processes",
           [act("flexion", -1), act("lateral_bending", +1)], ilio)

    lcap_el = []
    for label, seg, org in (("c4", "C4", "C4.ap_lat_left"), ("c5", "C5", "C5.ap_lat_left"),
                            ("c6", "C6", "C6.ap_lat_left"), ("c7", "C7", "C7.ap_lat_left"),
                            ("t1", "T1", "T1.tp_post_left"), ("t2", None, "T1.t2_tp_left"), ("t3", None, "T1.t3_tp_left"),
                            ("t4", None, "T1.t4_tp_left")):
        segs = ["T1"] if seg is None else []
        segs += between(seg or "T1", "C1")
        lcap_el.append(element(label, [org, *[longissimus(s, "capitis") for s in segs], "skull.mastoid_post_left"]))
    muscle("longissimus_capitis", "posterior", 0.98,
           f"{T28}; attachments {GRAY}: transverse processes of T1-T4 and articular processes of C4-C7 to the "
           "posterior margin of the mastoid process (Table 2.8: C5-T5); between semispinalis capitis and "
           "longissimus cervicis, behind the posterior tubercles",
           [act("flexion", -1), act("lateral_bending", +1)], lcap_el)

    lcerv = []
    for label, org, ins in (("t1_c6", "T1.tp_post_left", "C6"), ("t2_c5", "T1.t2_tp_left", "C5"),
                            ("t3_c4", "T1.t3_tp_left", "C4"), ("t4_c3", "T1.t4_tp_left", "C3"),
                            ("t5_c2", "T1.t5_tp_left", "C2")):
        segs = ([] if org == "T1.tp_post_left" else ["T1"]) + between("T1", ins)
        lcerv.append(element(label, [org, *[longissimus(s, "cervicis") for s in segs], f"{ins}.tp_post_left"]))
    muscle("longissimus_cervicis", "posterior", 1.49,
           f"{T28}; attachments {GRAY}: transverse processes of T1-T5 to the posterior tubercles of C2-C6 "
           "(Table 2.8 names the articular processes)",
           [act("flexion", -1), act("lateral_bending", +1)], lcerv)

    ssc = []
    origins = [("c4", "C4", "C4.ap_left"), ("c5", "C5", "C5.ap_left"), ("c6", "C6", "C6.ap_left"),
               ("c7", "C7", "C7.ap_left"), ("t1", "T1", "T1.tp_post_left"), ("t2", "T1", "T1.t2_tp_left"),
               ("t3", "T1", "T1.t3_tp_left"), ("t4", "T1", "T1.t4_tp_left"), ("t5", "T1", "T1.t5_tp_left"),
               ("t6", "T1", "T1.t6_tp_left")]
    for k, (label, seg, org) in enumerate(origins):
        ins = "skull.ssc_medial_left" if k % 2 else "skull.ssc_lateral_left"
        segs = [s for s in between(seg, "C1") if s in ("C7", "C5", "C3", "C2")]
        ssc.append(element(label, [org, *layered(org, ins, segs, "semispinalis_capitis"), ins]))
    muscle("semispinalis_capitis", "posterior", 5.52,
           f"{T28}; attachments {GRAY}: transverse processes of T1-T6 and articular processes of C4-C7 to the "
           f"occipital bone between the superior and inferior nuchal lines; {LAYER_SRC}",
           [act("flexion", -1)], ssc)

    sscv = []
    for label, org, ins in (("t1_c5", "T1.tp_post_left", "C5"), ("t2_c4", "T1.t2_tp_left", "C4"),
                            ("t3_c3", "T1.t3_tp_left", "C3"), ("t4_c2", "T1.t4_tp_left", "C2"),
                            ("t5_c2", "T1.t5_tp_left", "C2"), ("t6_c2", "T1.t6_tp_left", "C2")):
        end = f"{ins}.sp_bifid_left"
        segs = [s for s in between("T1", ins) if s in ("C7", "C5", "C3")]
        sscv.append(element(label, [org, *layered(org, end, segs, "semispinalis_cervicis"), end]))
    muscle("semispinalis_cervicis", "posterior", 3.06,
           f"{T28}; attachments {GRAY}: transverse processes of T1-T6 to the spinous processes of C2-C5, the "
           f"axis receiving the largest share; {LAYER_SRC}",
           [act("flexion", -1), act("axial_rotation", -1)], sscv)

    # Nuchal ligament: its free border runs from the external occipital protuberance to the C7
    # spinous process, its lamellar part is a midline septum from that border to the cervical
    # spinous processes (Gray 1918).  A point of it at the height of a spinous tip is fixed in that
    # vertebra; ``depth`` is the fraction of the way from the tip to the free border: trapezius
    # arises from the border, splenius capitis and rhomboid minor deep to it from the septum.
    eop = geo.to_thorax("skull", geo.lm("skull", "inion"))
    c7 = geo.lm_thorax("C7", "sp_tip")

    def nuchal(seg: str, depth: float = 1.0) -> dict:
        tip = geo.lm_thorax(seg, "sp_tip")
        t = (tip[2] - c7[2]) / (eop[2] - c7[2])
        border = c7 + t * (eop - c7)
        p = tip + depth * (border - tip)
        return at(geo, seg, [p[0], 3.0, p[2]])

    spl = []
    for label, org_seg, org in (("nuchal_c5", "C5", nuchal("C5", 0.55)), ("nuchal_c6", "C6", nuchal("C6", 0.55)),
                                ("c7", "C7", "C7.sp_tip_left"), ("t1", "T1", "T1.sp_tip_left"),
                                ("t2", "T1", "T1.t2_sp_left"), ("t3", "T1", "T1.t3_sp_left")):
        ins = "skull.mastoid_post_left" if len(spl) % 2 else "skull.snl_far_left"
        segs = [s for s in between(org_seg, "C1") if s in ("C7", "C4", "C2")]
        spl.append(element(label, [org, *layered(org, ins, segs, "splenius"), ins]))
    muscle("splenius_capitis", "posterior", 3.09,
           f"{T28}; attachments {GRAY}: lower half of the ligamentum nuchae and spinous processes of C7-T3 to "
           f"the mastoid process and the lateral third of the superior nuchal line, deep to "
           f"sternocleidomastoid; actions {MOORE}; {LAYER_SRC}",
           [act("flexion", -1), act("lateral_bending", +1), act("axial_rotation", +1)], spl)

    splc = []
    for label, org, ins in (("t3_c3", "T1.t3_sp_left", "C3"), ("t4_c2", "T1.t4_sp_left", "C2"),
                            ("t5_c1", "T1.t5_sp_left", "C1"), ("t6_c1", "T1.t6_sp_left", "C1")):
        end = f"{ins}.tp_post_left"
        vias = layered(org, end, ["C7", "C5"], "splenius")
        if ins != "C1":             # reach the posterior tubercle from lateral to the articular pillar
            vias.append(via(ins, "canal_post", LONGISSIMUS["cervicis"]))
        splc.append(element(label, [org, *vias, end]))
    muscle("splenius_cervicis", "posterior", 1.43,
           f"{T28}; attachments {GRAY}: spinous processes of T3-T6 to the posterior tubercles of C1-C3; "
           f"actions {MOORE}; {LAYER_SRC}",
           [act("flexion", -1, ["C2-C3", "C3-C4", "C4-C5", "C5-C6", "C6-C7", "C7-T1"]),
            act("lateral_bending", +1), act("axial_rotation", +1)], splc)

    muscle("rhomboid_minor", "posterior", 1.02,
           f"{T28}; attachments {GRAY}: lower ligamentum nuchae and spinous processes of C7-T1 to the medial "
           "border of the scapula at the root of its spine; only the slips above T1 cross a joint (C7-T1); "
           "no neck action stated in the literature",
           [],
           [element("nuchal_c6", [nuchal("C6", 0.5), "T1.scapula_spine_root_left"]),
            element("c7", ["C7.sp_tip_left", "T1.scapula_spine_root_left"])])

    # Upper trapezius: under the skin of the back of the neck (via points on an elliptic neck
    # section ~60 mm deep and ~58 mm wide from the vertebral bodies, adult men, approximate), then
    # over the shoulder to the lateral clavicle and acromion.
    trap = [
        element("occipital_eop", ["skull.eop_left", at(geo, "C3", [-52.0, 18.0, 85.0]),
                                  at(geo, "C6", [-38.0, 44.0, 38.0]), "T1.clavicle_lateral_left"]),
        element("occipital_snl", ["skull.snl_mid_left", at(geo, "C3", [-48.0, 27.0, 87.0]),
                                  at(geo, "C6", [-36.0, 47.0, 38.0]), "T1.clavicle_lateral_left"]),
    ]
    for seg, ins, lat in (("C2", "clavicle_lateral_left", 44.0), ("C3", "clavicle_lateral_left", 46.0),
                          ("C4", "clavicle_acromial_left", 48.0), ("C5", "clavicle_acromial_left", 50.0),
                          ("C6", "acromion_medial_left", None)):
        path = [nuchal(seg)]
        if lat is not None:
            path.append(at(geo, "C6", [-36.0, lat, 36.0]))
        path.append(f"T1.{ins}")
        trap.append(element(f"nuchal_{seg.lower()}", path))
    trap.append(element("c7", ["C7.sp_tip_left", "T1.acromion_medial_left"]))
    muscle("upper_trapezius", "posterior", 13.73,
           f"{T28}; attachments {GRAY}: external occipital protuberance, medial third of the superior nuchal "
           f"line, ligamentum nuchae and the C7 spinous process to the lateral third of the clavicle and the "
           f"acromion; actions {MOORE} and Vasavada et al. 1998",
           [act("flexion", -1, ["C0-C1", "C1-C2", "C2-C3", "C3-C4", "C4-C5", "C5-C6", "C6-C7"]),
            act("lateral_bending", +1), act("axial_rotation", -1)], trap)

    # ---- deep posterior ------------------------------------------------------------------------
    mf = []
    for org_seg, ins in (("C4", "C2"), ("C5", "C3"), ("C5", "C2"), ("C6", "C4"), ("C6", "C3"),
                         ("C7", "C5"), ("C7", "C4"), ("T1", "C6"), ("T1", "C5"), ("C6", "C2")):
        org, end = f"{org_seg}.ap_left", f"{ins}.sp_base_left"
        mf.append(element(f"{org_seg.lower()}_{ins.lower()}",
                          [org, *layered(org, end, between(org_seg, ins), "multifidus"), end]))
    muscle("multifidus", "deep_posterior", 1.5,
           "PCSA: Table 2.8 gives none; 1.5 cm² is an assumption of the order of the cervical multifidus "
           "cross-section in adult men (to be replaced by the cadaveric PCSA of Anderson et al. 2005, Spine "
           f"30:E86, not at hand); attachments {GRAY} and Anderson et al. 2005: articular processes of C4-T1 to "
           f"the spinous processes 2-4 levels above (C2-C6); actions {MOORE}; {LAYER_SRC}",
           [act("flexion", -1), act("axial_rotation", -1)], mf)
    return out


def write(path: Path, header: str, data: dict) -> None:
    text = header + yaml.safe_dump(data, sort_keys=False, default_flow_style=None, width=110, allow_unicode=True)
    path.write_text(text)


def main() -> None:
    segments = yaml.safe_load((ANATOMY / "segments.yaml").read_text())["segments"]
    geo = Geometry(segments)
    L = build_landmarks(geo)
    ms = muscles(geo, L)
    header = ("# GENERATED by scripts/author_muscles.py from segments.yaml and the rules and sources in that\n"
              "# script; edit the script, not this file.  Format: FORMAT.md.  Left side only (y > 0); the\n"
              "# loader mirrors names ending in _left.  mm, in the frame of the segment the point is fixed to.\n")
    write(ANATOMY / "landmarks.yaml", header, {seg: marks for seg, marks in L.marks.items() if marks})
    n = sum(len(m["elements"]) for m in ms)
    write(ANATOMY / "muscles.yaml",
          header + f"# {len(ms)} muscles, {n} elements per side ({2 * n} both sides).  Check: scripts/check_muscles.py\n",
          {"muscles": ms})
    print(f"{len(ms)} muscles, {n} elements per side; "
          f"{sum(len(v) for v in L.marks.values())} landmarks")


if __name__ == "__main__":
    main()
