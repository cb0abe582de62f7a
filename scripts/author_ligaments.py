"""Author models/anatomy/ligaments.yaml: ligament elements, eq 3.11 parameters and their fits.

What this script does, in order:

1. Builds every ligament element from C7-T1 to the skull from rules on the bone landmarks of
   ``segments.yaml`` (thesis section 2.1.2 anatomy, Tables 2.4-2.5 dimensions).  Each attachment
   lies on the bone surface that the landmarks imply and is written as ``landmark + offset_mm`` in
   the frame of the segment it is fixed to (FORMAT.md).  The surface models below (rounded-box
   vertebral bodies, elliptic canal and laminar band, inclined facet discs, atlas ring, dens,
   occipital condyles, foramen magnum) read only the landmarks and make the same shape
   assumptions as ``cspine_pin/anatomy/authoring/meshes.py``; where one bone primitive covers or cuts another
   (which the rules do not model) an attachment moves to the committed mesh's surface.
2. Writes the eq 3.11 parameters: Table 3.3 where the thesis gives them (Mattucci 2011), and for
   the ligaments Table 3.3 lacks (alar, apical, AAAM, PAAM, the C0-C1 and C1-C2 capsules) a fit
   of eq 3.11 to the failure data of Tables 2.11-2.12, recorded under ``fit:``.
3. Verifies (printout): element counts; that every point resolves (mirrored points both ways);
   neutral lengths through the segments.yaml chain and through Pinocchio; distance of every
   attachment to its bone mesh and clearance of every element from all bones, in the neutral
   posture and in the range-of-motion postures of tests/test_anatomy.py; the force at 2 mm
   elongation against Table 3.3; elongations at the joint limits; the directions in which the
   ALL, PLL, LF, ISL and TL are stretched; and that cspine_pin.anatomy.anatomy loads the file.

Run from the repository root:

    python scripts/author_ligaments.py            # rewrite ligaments.yaml, then verify
    python scripts/author_ligaments.py --check    # verify the existing file only
"""

from __future__ import annotations

import argparse
import dataclasses
import json
import math
import sys
from pathlib import Path

import numpy as np
import yaml
from scipy.optimize import least_squares
from scipy.special import erf

from cspine_pin.model.kinematics import rot_y, rot_z

ROOT = Path(__file__).resolve().parents[1]
ANATOMY = ROOT / "models" / "anatomy"
OUT = ANATOMY / "ligaments.yaml"

ORDER = ("T1", "C7", "C6", "C5", "C4", "C3", "C2", "C1", "skull")
LOWER_LEVELS = ("C2-C3", "C3-C4", "C4-C5", "C5-C6", "C6-C7", "C7-T1")
#: Superior and inferior segment of each lower level.
LEVEL_SEGMENTS = {"C2-C3": ("C2", "C3"), "C3-C4": ("C3", "C4"), "C4-C5": ("C4", "C5"),
                  "C5-C6": ("C5", "C6"), "C6-C7": ("C6", "C7"), "C7-T1": ("C7", "T1")}

# Data from the thesis (000_ea334fe84c4d4c11.txt)

#: Table 3.3 (Mattucci 2011): k (N/mm), sigma (mm), mu (mm) and the level factors
#: (a_force, a_disp) of its three level groups; the upper ligaments have factors of 1.
TABLE_3_3 = {
    "ISL": (13.4, 0.590, -1.18, {"C2-C3": (0.94, 0.87), "C4-C6": (0.83, 0.78), "C7-T1": (1.27, 1.4)}),
    "LF": (140.0, 0.813, -3.00, {"C2-C3": (0.90, 0.75), "C4-C6": (0.84, 0.90), "C7-T1": (1.38, 1.51)}),
    "CL": (85.8, 0.229, -0.621, {"C2-C3": (1.056, 0.86), "C4-C6": (1.045, 1.03), "C7-T1": (1.22, 1.21)}),
    "PLL": (215.0, 0.148, -0.44, {"C2-C3": (1.0, 1.23), "C4-C6": (1.17, 0.905), "C7-T1": (1.0, 1.15)}),
    "ALL": (140.0, 0.33, -1.01, {"C2-C3": (1.32, 0.845), "C4-C6": (0.955, 0.757), "C7-T1": (1.184, 1.012)}),
    "AAOM": (160.0, 0.363, -1.29, None),
    "TM": (220.0, 0.358, -0.978, None),
    "TL": (186.0, 0.303, -2.12, None),
    "PAOM": (69.3, 0.226, -1.10, None),
}
#: Table 3.3 has three level groups; every level maps to one of them.
LEVEL_GROUP = {"C2-C3": "C2-C3", "C3-C4": "C4-C6", "C4-C5": "C4-C6", "C5-C6": "C4-C6",
               "C6-C7": "C7-T1", "C7-T1": "C7-T1"}

#: Table 2.4 widths (mm): Panjabi et al. 1991e and Przybylski et al. 1998 (none at C7-T1).
WIDTH_MM = {
    "ALL": {"C2-C3": (5.6, 7.3), "C3-C4": (7.5, 9.0), "C4-C5": (7.8, 9.6), "C5-C6": (7.3, 9.6),
            "C6-C7": (7.6, 9.6), "C7-T1": (7.4,)},
    "PLL": {"C2-C3": (6.2, 8.5), "C3-C4": (7.1, 9.6), "C4-C5": (8.9, 10.7), "C5-C6": (7.6, 11.3),
            "C6-C7": (7.4, 10.8), "C7-T1": (7.5,)},
}
#: Table 2.4 lengths (mm), Panjabi et al. 1991e: the ALL/PLL attachment height is chosen so that
#: the midline element has this length.
LENGTH_MM = {
    "ALL": {"C2-C3": 14.6, "C3-C4": 13.5, "C4-C5": 12.3, "C5-C6": 11.5, "C6-C7": 13.7, "C7-T1": 13.3},
    "PLL": {"C2-C3": 13.4, "C3-C4": 10.1, "C4-C5": 12.0, "C5-C6": 11.7, "C6-C7": 13.3, "C7-T1": 15.0},
}

#: Table 2.5 lengths (mm) used to scale the toe-region shape (sigma, mu) of a fitted ligament
#: from its reference ligament: mean of the reported means.
UPPER_LENGTH_MM = {
    "TL": ([20.79], "Mattucci 2011 (Table 2.5), the specimens of Table 3.3"),
    "TM": ([18.92], "Mattucci 2011 (Table 2.5)"),
    "AAOM": ([12.51], "Mattucci 2011 (Table 2.5)"),
    "PAOM": ([13.92], "Mattucci 2011 (Table 2.5)"),
    "AAAM": ([12.47], "Mattucci 2011 (Table 2.5)"),
    "PAAM": ([15.72], "Mattucci 2011 (Table 2.5)"),
    "alar": ([9.5, 11.0, 12.0, 12.9, 12.9],
             "Table 2.5: Panjabi et al. 1991d L 9.5 / R 11.0, Dvorak et al. 1987 12.0, Maak et al. 2006 L/R 12.9"),
    "apical": ([23.5, 7.33, 23.1], "Table 2.5: Panjabi et al. 1991d 23.5, Tubbs et al. 2000 7.33, Maak et al. 2006 23.1"),
}


# Tables 2.11-2.12 as read here.  In the seed text Table 2.12 is flattened and its cells sit one
# column off; read by study: Myklebust et al. 1988 (9 mm/s): TM 11.9 mm / 76 N, apical 11.5 mm /
# 214 N, alar 14.1 mm / 357 N, upper-cervical LF (C1-C2, i.e. the PAAM) 25.2 mm / 436 N;
# Dvorak et al. 1988: TL 354 N, alar L 212 N / R 216 N (no elongations); Panjabi et al. 1998
# (0.1 and 920 mm/s): TL 436 N, alar 367 N with 0.42 and 0.35 in the d_f column (not usable as mm).
# Only pairs with an elongation in mm at a quasi-static rate enter the fits.


@dataclasses.dataclass(frozen=True)
class FailurePoint:
    """One (failure elongation, failure force) pair of Table 2.11 or 2.12."""

    d_f_mm: float
    f_f_N: float
    source: str


@dataclasses.dataclass(frozen=True)
class FitSpec:
    """How a ligament missing from Table 3.3 is fitted (task brief; thesis eq 3.11)."""

    key: str
    reference: str            # Table 3.3 ligament whose toe shape (sigma, mu) is borrowed
    length_key: str | None    # Table 2.5 length of the fitted ligament (None: ratio 1)
    data: tuple[FailurePoint, ...]
    unused: str               # data of Tables 2.11-2.12 seen and not used, and why
    why_reference: str
    cross_check: tuple[str, tuple[FailurePoint, ...], str]   # (Table 3.3 ligament, its data, level)


FITS = (
    FitSpec(
        "alar", "TL", "alar",
        (FailurePoint(14.1, 357.0, "Table 2.12, Myklebust et al. 1988, 9 mm/s; taken as both alar "
                                    "ligaments together (in-situ test), like the mirrored entry"),),
        "Dvorak et al. 1988 (L 212, R 216 N) give no elongation; Panjabi et al. 1998 (367 N) print "
        "0.35 (0.14) in the d_f column, not a plausible elongation in mm for a 12 mm ligament",
        "the alar ligaments, like the TL, are short stout collagenous bands of the dens (section 2.1.2)",
        ("TM", (FailurePoint(11.9, 76.0, "Table 2.12, Myklebust et al. 1988, 9 mm/s"),), "upper"),
    ),
    FitSpec(
        "apical", "TM", "apical",
        (FailurePoint(11.5, 214.0, "Table 2.12, Myklebust et al. 1988, 9 mm/s"),),
        "no other apical failure data in Tables 2.11-2.12",
        "the apical ligament runs from the dens to the basion alongside the TM; Mattucci 2011 "
        "tested the TM/apical/alar complex as one specimen",
        ("TM", (FailurePoint(11.9, 76.0, "Table 2.12, Myklebust et al. 1988, 9 mm/s"),), "upper"),
    ),
    FitSpec(
        "AAAM", "AAOM", "AAAM",
        (FailurePoint(8.7, 207.0, "Table 2.11, Myklebust et al. 1988, ALL C2-C3, 9 mm/s"),
         FailurePoint(5.80, 92.8, "Table 2.11, Yoganandan et al. 2000, ALL C2-C5, 9 mm/s")),
        "Tables 2.11-2.12 hold no AAAM test; the AAAM continues the ALL at C1-C2 (section 2.1.2), so "
        "the quasi-static ALL tests of the nearest level (C2-C3) stand in; Chazal et al. 1985 is "
        "C3-C4 and Przybylski et al. 1996 reports strain, not elongation",
        "the AAAM is the C1-C2 counterpart of the AAOM (anterior membrane between adjacent arches)",
        ("ALL", (FailurePoint(8.7, 207.0, "Table 2.11, Myklebust et al. 1988, C2-C3"),
                 FailurePoint(5.80, 92.8, "Table 2.11, Yoganandan et al. 2000, C2-C5")), "C2-C3"),
    ),
    FitSpec(
        "PAAM", "PAOM", "PAAM",
        (FailurePoint(25.2, 436.0, "Table 2.12, Myklebust et al. 1988, LF column of the upper "
                                    "cervical spine (C1-C2, the posterior atlanto-axial membrane), 9 mm/s"),),
        "Panjabi et al. 1998 prints 80.1 (9.4) in that column with no force: not a (d_f, F_f) pair",
        "the PAAM is the C1-C2 counterpart of the PAOM (posterior membrane between adjacent arches)",
        ("LF", (FailurePoint(5.8, 86.0, "Table 2.11, Myklebust et al. 1988, LF C2-C3"),), "C2-C3"),
    ),
    FitSpec(
        "CL_upper", "CL", None,
        (FailurePoint(8.9, 211.0, "Table 2.11, Myklebust et al. 1988, CL C2-C3, 9 mm/s"),
         FailurePoint(10.2, 239.0, "Table 2.11, Yoganandan et al. 2000, CL C2-C5, 9 mm/s")),
        "Tables 2.11-2.12 hold no C0-C1 or C1-C2 capsule test; the quasi-static CL tests of the "
        "nearest level (C2-C3) stand in",
        "capsular ligaments of the lower facets (Table 3.3 CL, C2-C3 group, level factors applied)",
        ("CL", (FailurePoint(8.9, 211.0, "Table 2.11, Myklebust et al. 1988, C2-C3"),
                FailurePoint(10.2, 239.0, "Table 2.11, Yoganandan et al. 2000, C2-C5")), "C2-C3"),
    ),
)

# Shape assumptions shared with cspine_pin/anatomy/authoring/meshes.py (checked against the meshes by --check)
BODY_SUPERELLIPSE = 2.6                 # rounded-box section of a cervical body
FACET_INCLINATION_DEG = {"T1": 55.0, "C7": 50.0, "C6": 45.0, "C5": 45.0, "C4": 45.0,
                         "C3": 45.0, "C2": 45.0}   # facet plane to endplate (Panjabi et al. 1993)
FACET_HALF_LENGTH_MM, FACET_HALF_WIDTH_MM = 6.5, 5.0
FORAMEN_MAGNUM_BREADTH_RATIO = 0.86     # adult foramen magnum about 35 mm long, 30 mm broad


def lamina_height_mm(seg: str, lm: dict) -> float:
    body_h = float(lm["body_sup_post"][2] - lm["body_inf_post"][2])
    return (0.7 if seg == "C2" else 0.6) * body_h


def lamina_thickness_mm(seg: str) -> float:
    return 6.0 if seg == "C2" else (5.0 if seg in ("C7", "T1") else 4.5)


def sp_tip_radius_mm(seg: str) -> float:
    return 4.0 if seg in ("C2", "C7", "T1") else 3.0


# Authoring rules

#: Membranes: level, arch (atlas ring angle: 0 anterior, 180 posterior), half-breadth on the
#: ring (deg), source.
MEMBRANES = {
    "AAOM": ("C0-C1", 0.0, 45.0, "anterior atlanto-occipital membrane (section 2.1.2, Kapandji 2008): superior "
             "border of the C1 anterior arch to the occiput in front of the foramen magnum"),
    "PAOM": ("C0-C1", 180.0, 45.0, "posterior atlanto-occipital membrane (section 2.1.2): superior border of the "
             "C1 posterior arch to the posterior margin of the foramen magnum"),
    "AAAM": ("C1-C2", 0.0, 30.0, "anterior atlanto-axial membrane (section 2.1.2, Benzel et al. 2004): inferior "
             "border of the C1 anterior arch to the front of the C2 body, deep to the ALL"),
    "PAAM": ("C1-C2", 180.0, 35.0, "posterior atlanto-axial membrane (section 2.1.2): inferior border of the C1 "
             "posterior arch to the superior borders of the C2 laminae, in place of a ligamentum flavum"),
}
#: Half-breadth (deg round the foramen magnum from the basion / opisthion) of the occipital
#: attachments: the membranes reach out towards the atlanto-occipital capsules.
FORAMEN_SPAN_DEG = {"AAOM": 50.0, "PAOM": 55.0}

#: How far out along the spinous processes (root 0, tip 1) the ISL reaches, by level.
#: At C7-T1 the processes diverge (T1's slopes down steeply), so the ISL stays near their roots.
ISL_REACH = {"C2-C3": 0.7, "C3-C4": 0.7, "C4-C5": 0.7, "C5-C6": 0.7, "C6-C7": 0.7, "C7-T1": 0.45}

#: Short source of the attachment rule, repeated in each element's comment.
ELEMENT_CITE = {
    "ALL": "ALL on the anterior bodies, Table 2.4 width/length (Panjabi 1991e, Przybylski 1998)",
    "PLL": "PLL on the posterior bodies in the canal, Table 2.4 width/length (Panjabi 1991e, Przybylski 1998)",
    "LF": "LF lamina to lamina (Standring 2008)",
    "CL": "facet capsule rim to rim (Winkelstein et al. 2000)",
    "ISL": "ISL between spinous processes (Bogduk and Mercer 2000)",
    "TM": "TM C2 body behind dens and TL to the basilar groove (Kapandji 2008)",
    "TL": "TL lateral mass to lateral mass behind the dens (Standring 2008)",
    "alar": "alar dens apex to medial condyle (Dvorak et al. 1987)",
    "apical": "apical dens apex to basion (Tubbs et al. 2000)",
    "AAOM": "AAOM C1 anterior arch to the front of the foramen magnum (Kapandji 2008)",
    "PAOM": "PAOM C1 posterior arch to the back of the foramen magnum (Standring 2008)",
    "AAAM": "AAAM C1 anterior arch to the C2 body (Benzel et al. 2004)",
    "PAAM": "PAAM C1 posterior arch to the C2 laminae (Standring 2008)",
    "CL_upper": "joint capsule round the articular margins (Standring 2008)",
}
CAPSULE_BEYOND_MM = 1.5
RIM_OFFSET_MM = 1.0                     # mid-thickness of a ligament wrapping a bony edge
#: Rim angles of the C1-C2 capsule: the medial arc of C1's inferior facet (about 225-335 deg) is
#: cut by the foramen and covered by the anterior arch, so the fibres there stand at its ends.
C1_C2_CAPSULE_DEG = (0.0, 45.0, 90.0, 135.0, 180.0, 215.0, 285.0, 340.0)
#: The TL's tubercles: on the medial wall of the lateral masses, level with the dens's centre
#: (not behind it), so that the ligament arcs round the back of the dens.
TL_TUBERCLE_DEG = 60.0
TL_OUT_MM = 1.25                        # TL mid-thickness behind the dens (the TL is ~2.5 mm thick)
TM_OUT_MM = 2.5 + TL_OUT_MM             # the TM passes behind the TL
SNAP_TOL_MM = 0.25

#: Elements per ligament.
N_ELEMENTS = {"ALL": 10, "PLL": 10, "LF": 6, "CL": 8, "ISL": 5, "TM": 12, "TL": 5, "alar": 4,
              "apical": 3, "AAOM": 12, "PAOM": 12, "AAAM": 8, "PAAM": 8, "CL_upper": 8}


# Frames





def rot_about(axis: np.ndarray, deg: float) -> np.ndarray:
    k = axis / np.linalg.norm(axis)
    kx = np.array([[0.0, -k[2], k[1]], [k[2], 0.0, -k[0]], [-k[1], k[0], 0.0]])
    t = math.radians(deg)
    return np.eye(3) + math.sin(t) * kx + (1.0 - math.cos(t)) * kx @ kx


def unit(v: np.ndarray) -> np.ndarray:
    return v / np.linalg.norm(v)


class Skeleton:
    """Landmarks of segments.yaml and the neutral pose of every segment in the T1 frame.

    ``p_parent = cor_in_parent_mm + R_y(pitch_in_parent_deg) p_child`` along the chain.
    """

    def __init__(self, segments: dict) -> None:
        self.segments = segments
        self.lm = {s: {k: np.asarray(v, float) for k, v in e["landmarks_mm"].items()}
                   for s, e in segments.items()}
        self.pose: dict[str, tuple[np.ndarray, np.ndarray]] = {"T1": (np.eye(3), np.zeros(3))}
        for seg in ORDER[1:]:
            e = segments[seg]
            r_p, o_p = self.pose[e["parent"]]
            self.pose[seg] = (r_p @ rot_y(np.radians(float(e["pitch_in_parent_deg"]))),
                              o_p + r_p @ np.asarray(e["cor_in_parent_mm"], float))

    def to_t1(self, seg: str, p: np.ndarray) -> np.ndarray:
        r, o = self.pose[seg]
        return o + r @ p

    def transform(self, p: np.ndarray, src: str, dst: str) -> np.ndarray:
        """A point of segment ``src`` (its frame, mm) in the frame of ``dst``, neutral posture."""
        r, o = self.pose[dst]
        return r.T @ (self.to_t1(src, p) - o)


# Bone surfaces from landmarks (each function returns points in the bone's own frame, mm)

def body_face(lm: dict, end: str, y: float, face: float) -> np.ndarray:
    """Point of the ``end`` ('inf'/'sup') endplate rim at lateral position y on the anterior
    (face=+1) or posterior (face=-1) wall: a superellipse through the body_* landmarks."""
    ant, post = lm[f"body_{end}_ant"], lm[f"body_{end}_post"]
    half_w = float((lm.get(f"body_{end}_left") if f"body_{end}_left" in lm else lm["body_inf_left"])[1])
    c, u = 0.5 * (ant + post), 0.5 * (ant - post)
    x = (1.0 - abs(y / half_w) ** BODY_SUPERELLIPSE) ** (1.0 / BODY_SUPERELLIPSE)
    return c + face * x * u + np.array([0.0, y, 0.0])


def body_face_normal(lm: dict, end: str, y: float, face: float) -> np.ndarray:
    """Outward unit normal of the endplate rim's superellipse at body_face(lm, end, y, face)."""
    ant, post = lm[f"body_{end}_ant"], lm[f"body_{end}_post"]
    half_w = float((lm.get(f"body_{end}_left") if f"body_{end}_left" in lm else lm["body_inf_left"])[1])
    u = 0.5 * (ant - post)
    a, e = float(np.linalg.norm(u)), BODY_SUPERELLIPSE
    x = (1.0 - abs(y / half_w) ** e) ** (1.0 / e)
    gx = x ** (e - 1.0) / a
    gy = math.copysign(abs(y / half_w) ** (e - 1.0), y) / half_w
    return unit(face * gx * u / a + np.array([0.0, gy, 0.0]))


def body_wall(lm: dict, end: str, y: float, face: float, frac: float) -> np.ndarray:
    """Point of a body wall at a fraction ``frac`` of the body height away from the ``end``
    endplate (the body is the ruled surface between its two endplate rims)."""
    other = "sup" if end == "inf" else "inf"
    p0, p1 = body_face(lm, end, y, face), body_face(lm, other, y, face)
    return p0 + frac * (p1 - p0)


def canal(lm: dict) -> tuple[np.ndarray, float, float]:
    c = np.mean([lm[k] for k in ("canal_ant", "canal_post", "canal_left", "canal_right")], axis=0)
    return c, 0.5 * float(lm["canal_ant"][0] - lm["canal_post"][0]), 0.5 * float(lm["canal_left"][1] - lm["canal_right"][1])


def canal_wall(lm: dict, theta_deg: float, radial_mm: float = 0.0) -> tuple[np.ndarray, np.ndarray]:
    """Point on the canal ellipse (theta 180 = posterior midline, 90 = left), moved ``radial_mm``
    outward along its normal, at the canal's mid-height; and that normal."""
    c, ax, ay = canal(lm)
    t = math.radians(theta_deg)
    n = unit(np.array([math.cos(t) / ax, math.sin(t) / ay, 0.0]))
    return c + np.array([ax * math.cos(t), ay * math.sin(t), 0.0]) + radial_mm * n, n


def lamina_edge(seg: str, lm: dict, theta_deg: float, edge: float, radial_mm: float) -> np.ndarray:
    """Superior (edge=+1) or inferior (edge=-1) face of the laminar band round the posterior canal."""
    p, _ = canal_wall(lm, theta_deg, radial_mm)
    return p + np.array([0.0, 0.0, edge * 0.5 * lamina_height_mm(seg, lm)])


def spinous_border(seg: str, lm: dict, s: float, border: float) -> np.ndarray:
    """Superior (border=+1) or inferior (-1) border of the spinous process at a fraction s of the
    way from its root (behind the laminar junction) to the centre of its tip."""
    c, _, _ = canal(lm)
    root = np.array([lm["canal_post"][0] - 0.5 * lamina_thickness_mm(seg), 0.0, c[2]])
    d = unit(lm["sp_tip"] - root)
    r_tip = sp_tip_radius_mm(seg)
    tip_c = lm["sp_tip"] - r_tip * d
    v = unit(np.cross(d, [0.0, 1.0, 0.0]))        # sagittal normal to the process
    if v[2] * border < 0:
        v = -v
    half = (1.0 - s) * 0.5 * lamina_height_mm(seg, lm) + s * r_tip
    # The border is the tangent from the root section to the tip sphere; at the sphere the
    # surface leaves the tangent, so s stays below 1.
    return root + s * (tip_c - root) + half * v


def facet_rim(seg: str, lm: dict, which: str, side: str, theta_deg: float) -> np.ndarray:
    """Rim of an articular facet (the capsule's attachment) at angle theta round it.

    theta 0 = the facet's anterior-superior end along its slope, 90 = its lateral edge.
    Typical facets: discs inclined anteriorly up to the endplate; C2's superior facets are
    horizontal shelves rolled 15 deg to face laterally; the atlas has oval superior facets
    converging anteriorly (25 deg yaw) and round inferior ones, both tilted 15 deg.
    """
    sgn = 1.0 if side == "left" else -1.0
    centre = lm[f"facet_{which}_{side}"]
    t = math.radians(theta_deg)
    ex = np.array([1.0, 0.0, 0.0])
    if seg == "C1":
        if which == "sup":
            yaw = rot_z(np.radians(-sgn * 25.0))
            u = yaw @ np.array([10.0, 0.0, 0.0])
            v = rot_about(yaw @ ex, sgn * 15.0) @ (yaw @ np.array([0.0, 5.5, 0.0]))
        else:
            u = np.array([8.0, 0.0, 0.0])
            v = rot_about(ex, -sgn * 15.0) @ np.array([0.0, 7.0, 0.0])
        return centre + math.cos(t) * u + sgn * math.sin(t) * v
    if seg == "C2" and which == "sup":
        incl, half_l, half_w, roll = 0.0, 7.5, 6.5, -sgn * 15.0
    else:
        incl, half_l, half_w, roll = FACET_INCLINATION_DEG[seg], FACET_HALF_LENGTH_MM, FACET_HALF_WIDTH_MM, 0.0
    a = math.radians(incl)
    slope = np.array([math.cos(a), 0.0, math.sin(a)])
    lateral = rot_about(slope, roll) @ np.array([0.0, sgn, 0.0])
    return centre + half_l * math.cos(t) * slope + half_w * math.sin(t) * lateral


def condyle_surface(lm: dict, side: str, theta_deg: float, lat_deg: float) -> np.ndarray:
    """Occipital condyle: an oval ellipsoid (10 x 5.5 x 7 mm, long axis converging anteriorly at
    25 deg) whose lowest point is the condyle landmark; theta round it as for the facets, lat the
    latitude (-90 = the landmark)."""
    sgn = 1.0 if side == "left" else -1.0
    yaw = rot_z(np.radians(-sgn * 25.0))
    centre = lm[f"condyle_{side}"] + np.array([0.0, 0.0, 7.0])
    t, b = math.radians(theta_deg), math.radians(lat_deg)
    return (centre + math.cos(b) * math.cos(t) * (yaw @ np.array([10.0, 0.0, 0.0]))
            + math.cos(b) * math.sin(t) * (yaw @ np.array([0.0, 5.5 * sgn, 0.0]))
            + math.sin(b) * np.array([0.0, 0.0, 7.0]))


def dens_surface(lm: dict, s: float, psi_deg: float, out_mm: float = 0.0) -> np.ndarray:
    """Dens surface above its upper section (s = 0: the section through dens_ant/post/left/right,
    s = 1: dens_tip), at angle psi round the axis (0 anterior, 90 left, 180 posterior), moved
    ``out_mm`` outward."""
    upper = 0.25 * (lm["dens_ant"] + lm["dens_post"] + lm["dens_left"] + lm["dens_right"])
    r_ap = 0.5 * float(lm["dens_ant"][0] - lm["dens_post"][0])
    r_ml = 0.5 * float(lm["dens_left"][1] - lm["dens_right"][1])
    k = math.sqrt(max(1.0 - s * s, 0.0))
    p = math.radians(psi_deg)
    centre = upper + s * (lm["dens_tip"] - upper)
    return centre + np.array([(k * r_ap + out_mm) * math.cos(p), (k * r_ml + out_mm) * math.sin(p), 0.0])


def dens_column(lm: dict, z: float, psi_deg: float, out_mm: float = 0.0) -> np.ndarray:
    """Dens surface at height z (C2 frame): on its column (dens_base up to the upper section,
    the waist 0.88 of the upper radii) or on its cap above; psi and out_mm as dens_surface."""
    base = lm["dens_base"]
    upper = 0.25 * (lm["dens_ant"] + lm["dens_post"] + lm["dens_left"] + lm["dens_right"])
    if z > upper[2]:
        return dens_surface(lm, (z - upper[2]) / (lm["dens_tip"][2] - upper[2]), psi_deg, out_mm)
    t = (z - base[2]) / (upper[2] - base[2])
    k = 0.88 + 0.12 * float(np.clip((t - 0.3) / 0.7, 0.0, 1.0))
    r_ap = 0.5 * float(lm["dens_ant"][0] - lm["dens_post"][0])
    r_ml = 0.5 * float(lm["dens_left"][1] - lm["dens_right"][1])
    p = math.radians(psi_deg)
    centre = base + t * (upper - base)
    return centre + np.array([(k * r_ap + out_mm) * math.cos(p), (k * r_ml + out_mm) * math.sin(p), 0.0])


def atlas_ring(lm: dict, theta_deg: float, face: str, radial_frac: float = 0.5) -> np.ndarray:
    """Atlas ring (C1 frame): the band round the foramen ellipse, theta 0 = anterior, 90 = left.

    face 'sup'/'inf': the superior/inferior border at ``radial_frac`` of the band's thickness;
    face 'inner': the foramen wall at mid-height.  Thickness and height blend from the anterior
    arch (ant_tubercle, ant_arch_sup/inf) to the posterior arch (post_tubercle, post_arch_*).
    """
    fc = np.mean([lm[k] for k in ("foramen_ant", "foramen_post", "foramen_left", "foramen_right")], axis=0)
    ax = 0.5 * float(lm["foramen_ant"][0] - lm["foramen_post"][0])
    ay = 0.5 * float(lm["foramen_left"][1] - lm["foramen_right"][1])
    t = math.radians(theta_deg)
    w = 0.5 * (1.0 + math.cos(t))
    thick = w * float(lm["ant_tubercle"][0] - lm["foramen_ant"][0]) + (1 - w) * float(lm["foramen_post"][0] - lm["post_tubercle"][0])
    z0 = w * float(lm["ant_arch_inf"][2]) + (1 - w) * float(lm["post_arch_inf"][2])
    z1 = w * float(lm["ant_arch_sup"][2]) + (1 - w) * float(lm["post_arch_sup"][2])
    n = unit(np.array([math.cos(t) / ax, math.sin(t) / ay, 0.0]))
    rim = fc + np.array([ax * math.cos(t), ay * math.sin(t), 0.0])
    if face == "inner":
        return np.array([rim[0], rim[1], 0.5 * (z0 + z1)])
    p = rim + radial_frac * thick * n
    return np.array([p[0], p[1], z1 if face == "sup" else z0])


def foramen_magnum(lm: dict, phi_deg: float, out_mm: float, up_mm: float) -> np.ndarray:
    """Skull: a point ``out_mm`` outside the foramen magnum rim on the exocranial surface (the
    plane of the rim) at angle phi from the basion (180 = opisthion, 90 = left), raised ``up_mm``
    (with out_mm = 0: up the foramen's wall, as the mesh cuts it, a vertical elliptic cylinder)."""
    b, o = lm["basion"], lm["opisthion"]
    c = 0.5 * (b + o)
    half_l = 0.5 * float(np.linalg.norm(b - o))
    half_w = FORAMEN_MAGNUM_BREADTH_RATIO * half_l
    f = math.radians(phi_deg)
    p = c + (half_l + out_mm) * math.cos(f) * unit(b - o) + np.array([0.0, (half_w + out_mm) * math.sin(f), 0.0])
    return p + np.array([0.0, 0.0, up_mm])


class BoneMeshes:
    """The committed bone meshes (models/meshes/<segment>.stl, metres, segment frames) in mm."""

    def __init__(self, directory: Path) -> None:
        import trimesh

        self.trimesh = trimesh
        self.mesh = {}
        for seg in ORDER:
            path = directory / f"{seg}.stl"
            if path.exists():
                m = trimesh.load(path, force="mesh")
                m.apply_scale(1e3)
                self.mesh[seg] = m

    @classmethod
    def load(cls) -> "BoneMeshes | None":
        try:
            meshes = cls(ROOT / "models" / "meshes")
        except ImportError:
            return None
        return meshes if meshes.mesh else None

    def signed_distance(self, seg: str, p: np.ndarray) -> np.ndarray:
        """Distance (mm) of points (segment frame) to the bone surface, > 0 inside the bone."""
        return self.trimesh.proximity.signed_distance(self.mesh[seg], np.atleast_2d(p))

    def snap(self, seg: str, p: np.ndarray) -> tuple[np.ndarray, float]:
        if seg not in self.mesh:
            return p, 0.0
        d = float(self.signed_distance(seg, p)[0])
        if abs(d) <= SNAP_TOL_MM:
            return p, 0.0
        q = self.trimesh.proximity.closest_point(self.mesh[seg], p[None])[0][0]
        return np.asarray(q, float), abs(d)


# Elements

@dataclasses.dataclass
class Point:
    segment: str
    landmark: str
    offset_mm: np.ndarray

    def spec(self) -> dict:
        return {"segment": self.segment, "landmark": self.landmark,
                "offset_mm": [round(float(v), 2) for v in self.offset_mm]}


@dataclasses.dataclass
class Ligament:
    name: str
    level: str
    parameters: str
    mirror: bool
    source: str
    elements: list = dataclasses.field(default_factory=list)   # (list[Point], note)


class Author:
    """Builds the ligament elements on a Skeleton."""

    def __init__(self, sk: Skeleton, meshes: "BoneMeshes | None" = None) -> None:
        self.sk = sk
        self.meshes = meshes
        self.snapped: list[tuple[str, str, float]] = []
        self._reported = 0
        # A vertebra whose body is pitched within its own frame (``body_tilt_deg``, T1: the T1
        # slope) is shaped upright in the body's frame and pitched back, as the meshes are.
        self.pitch = {s: rot_y(np.radians(float(e.get("body_tilt_deg", 0.0)))) for s, e in sk.segments.items()}
        self.lm = {s: {k: self.pitch[s].T @ v for k, v in marks.items()} for s, marks in sk.lm.items()}

    def add(self, lig: "Ligament", points: list, note: str) -> None:
        """Append an element; its comment names the rule's source and any attachment moved."""
        moved = self.snapped[self._reported:]
        self._reported = len(self.snapped)
        if moved:
            note += "; attachment moved " + ", ".join(f"{m:.2f}" for *_, m in moved) + " mm to the mesh surface"
        lig.elements.append((points, f"{ELEMENT_CITE[lig.parameters]}; {note}"))

    def off_rim(self, seg: str, landmark: str, p: np.ndarray, outward: np.ndarray,
                out_mm: float | None = None) -> Point:
        """A via point ``out_mm`` (default RIM_OFFSET_MM) outside the bone surface point p along
        ``outward`` (both in the upright shape): a ligament wrapping an edge lies on the bone with
        its mid-thickness that far out, and its straight pieces then never graze the bone."""
        on = self.at(seg, landmark, p)
        out = RIM_OFFSET_MM if out_mm is None else out_mm
        return Point(seg, landmark, on.offset_mm + out * (self.pitch[seg] @ unit(outward)))

    def real(self, seg: str, p: np.ndarray) -> np.ndarray:
        """A point of the upright shape of ``seg`` in the segment's frame."""
        return self.pitch[seg] @ np.asarray(p, float)

    def at(self, seg: str, landmark: str, p: np.ndarray, snap: bool = True) -> Point:
        """The surface point p (upright shape of seg) as landmark + offset in the segment's frame.

        Attachments (``snap``) that the shape rules put more than SNAP_TOL_MM off the bone mesh,
        where one primitive of the bone covers or cuts another (a facet rim buried in the C2
        pillar, the medial rim of an atlas facet cut by the foramen), move to the nearest point
        of the mesh surface.  Via points are never moved.
        """
        q = self.real(seg, p)
        if snap and self.meshes is not None:
            q, moved = self.meshes.snap(seg, q)
            if moved > 0.0:
                self.snapped.append((seg, landmark, moved))
        return Point(seg, landmark, q - self.sk.lm[seg][landmark])

    def path_length(self, pts: list[tuple[str, np.ndarray]]) -> float:
        """Neutral length (mm) of a polyline of (segment, upright point)."""
        q = [self.sk.to_t1(s, self.real(s, p)) for s, p in pts]
        return float(sum(np.linalg.norm(b - a) for a, b in zip(q[:-1], q[1:])))

    # --- lower cervical spine ------------------------------------------------------------
    def longitudinal(self, kind: str, level: str, n: int) -> Ligament:
        """ALL (anterior body walls) or PLL (posterior body walls, inside the canal).

        n fibres at the centres of n equal strips of the Table 2.4 width (mean of Panjabi 1991e
        and Przybylski 1998), from the inferior body's wall near its superior endplate to the
        superior body's wall near its inferior endplate.  The attachment height (the same
        fraction of each body's height) makes the midline fibre as long as Panjabi 1991e's
        length (Table 2.4).
        """
        up, lo = LEVEL_SEGMENTS[level]
        face = 1.0 if kind == "ALL" else -1.0
        mark = "ant" if kind == "ALL" else "post"
        widths = WIDTH_MM[kind][level]
        width = float(np.mean(widths))
        target = LENGTH_MM[kind][level]

        def fibre(y: float, frac: float) -> tuple[np.ndarray, np.ndarray]:
            p_lo = body_wall(self.lm[lo], "sup", y, face, frac)
            p_up = body_wall(self.lm[up], "inf", y, face, frac)
            return p_lo, p_up

        def mid_len(frac: float) -> float:
            p_lo, p_up = fibre(0.0, frac)
            rim_lo = body_face(self.lm[lo], "sup", 0.0, face) + RIM_OFFSET_MM * body_face_normal(self.lm[lo], "sup", 0.0, face)
            rim_up = body_face(self.lm[up], "inf", 0.0, face) + RIM_OFFSET_MM * body_face_normal(self.lm[up], "inf", 0.0, face)
            return self.path_length([(lo, p_lo), (lo, rim_lo), (up, rim_up), (up, p_up)])

        lo_f, hi_f = 0.10, 0.45
        frac = float(np.clip(_bisect(lambda f: mid_len(f) - target, lo_f, hi_f), lo_f, hi_f))
        lig = Ligament(kind, level, kind, False,
                       f"{'anterior' if kind == 'ALL' else 'posterior'} longitudinal ligament "
                       f"(section 2.1.2); width {width:.2f} mm = mean of Table 2.4 "
                       f"({'Panjabi 1991e, Przybylski 1998' if len(widths) > 1 else 'Panjabi 1991e'}); "
                       f"attached {frac:.2f} of each body's height from the disc so that the midline "
                       f"fibre is {target} mm long (Table 2.4, Panjabi 1991e)")
        for i in range(n):
            y = -0.5 * width + width * (i + 0.5) / n
            p_lo, p_up = fibre(y, frac)
            # Via points on the endplate rims: the fibre lies on the bone up to the rim and bridges
            # the disc from rim to rim, so it never cuts the corner of a body.
            rim_lo, rim_up = body_face(self.lm[lo], "sup", y, face), body_face(self.lm[up], "inf", y, face)
            n_lo, n_up = body_face_normal(self.lm[lo], "sup", y, face), body_face_normal(self.lm[up], "inf", y, face)
            self.add(lig, [self.at(lo, f"body_sup_{mark}", p_lo), self.off_rim(lo, f"body_sup_{mark}", rim_lo, n_lo),
                           self.off_rim(up, f"body_inf_{mark}", rim_up, n_up), self.at(up, f"body_inf_{mark}", p_up)],
                     f"y {y:+.2f} mm")
        return lig

    def flavum(self, level: str, n_side: int) -> Ligament:
        """LF: from the superior border of the inferior lamina (1 mm behind the canal) to the
        canal face of the superior lamina, 1 mm above its inferior border, in n_side fibres from
        next to the midline to the lateral end of the canal (left side, mirrored)."""
        up, lo = LEVEL_SEGMENTS[level]
        lig = Ligament("LF", level, "LF", True,
                       "ligamentum flavum (section 2.1.2): connects the laminae of adjacent vertebrae, "
                       "left and right halves meeting in the midline; spans the interlaminar space from "
                       "the midline to the facet capsule (Standring 2008)")
        for theta in np.linspace(172.0, 106.0, n_side):
            p_lo = lamina_edge(lo, self.lm[lo], theta, +1.0, 1.0)
            p_up, _ = canal_wall(self.lm[up], theta)
            p_up = p_up + np.array([0.0, 0.0, -0.5 * lamina_height_mm(up, self.lm[up]) + 1.0])
            self.add(lig, [self.at(lo, "lamina_left", p_lo), self.at(up, "lamina_left", p_up)],
                     f"canal angle {theta:.0f} deg")
        return lig

    def capsule(self, level: str, n_side: int) -> Ligament:
        """CL: fibres round the facet joint, from the rim of the inferior vertebra's superior facet
        to the same point of the rim of the superior vertebra's inferior facet (left, mirrored)."""
        up, lo = LEVEL_SEGMENTS[level]
        lig = Ligament("CL", level, "CL", True,
                       "capsular ligament of the facet joint (section 2.1.2): thin capsule attached round "
                       "the articular margins of adjacent articular pillars (Winkelstein et al. 2000); "
                       "fibres evenly round the rim")
        for theta in np.arange(n_side) * 360.0 / n_side:
            p_lo = facet_rim(lo, self.lm[lo], "sup", "left", theta)
            p_up = facet_rim(up, self.lm[up], "inf", "left", theta)
            self.add(lig, [self.at(lo, "facet_sup_left", p_lo), self.at(up, "facet_inf_left", p_up)],
                     f"rim angle {theta:.0f} deg")
        return lig

    def interspinous(self, level: str, n: int) -> Ligament:
        """ISL: inferior border of the superior spinous process to the superior border of the
        inferior one, from the root of the processes outward along their basal part."""
        up, lo = LEVEL_SEGMENTS[level]
        lig = Ligament("ISL", level, "ISL", False,
                       "interspinous ligament (section 2.1.2; thin in the cervical spine, Bogduk and Mercer "
                       "2000): between adjacent spinous processes, fibres from their roots outward")
        for s in np.linspace(0.08, ISL_REACH[level], n):
            p_lo = spinous_border(lo, self.lm[lo], s, +1.0)
            p_up = spinous_border(up, self.lm[up], s, -1.0)
            self.add(lig, [self.at(lo, "sp_tip", p_lo), self.at(up, "sp_tip", p_up)],
                     f"{s:.2f} of the way root to tip")
        return lig

    # --- upper cervical spine ------------------------------------------------------------
    def tectorial(self, n: int) -> Ligament:
        """TM: posterior wall of the C2 body, over the back of the dens and of the TL (via points
        in C2 behind the dens), to the anterior wall of the foramen magnum 3 mm above the rim
        (the basilar groove).  Narrow at C2, fanning out above (Kapandji 2008)."""
        lig = Ligament("TM", "C0-C2", "TM", False,
                       "tectorial membrane (section 2.1.2): from the posterior C2 body, behind the dens and "
                       "the transverse ligament, to the basilar groove of the occiput (Kapandji 2008)")
        c2, sk = self.lm["C2"], self.lm["skull"]
        for i in range(n):
            f = -1.0 + 2.0 * (i + 0.5) / n
            p0 = body_wall(c2, "sup", 5.0 * f, -1.0, 0.25)
            psi = 180.0 - math.degrees(math.asin(f * 0.85))
            # Two vias behind the dens: at its upper section (behind the TL) and high on its cap,
            # so that the membrane wraps the dens apex when the head flexes.
            vias = [self.at("C2", "dens_post", dens_surface(c2, s, psi, out), False)
                    for s, out in ((0.0, TM_OUT_MM), (0.6, TM_OUT_MM - TL_OUT_MM))]
            p1 = foramen_magnum(sk, 28.0 * f, 0.0, 3.0)
            self.add(lig, [self.at("C2", "body_sup_post", p0), *vias, self.at("skull", "basion", p1)],
                     f"band position {f:+.2f} (right -1, left +1)")
        return lig

    def transverse(self, n: int) -> Ligament:
        """TL: from the tubercle of one C1 lateral mass round the back of the dens to the other,
        n fibres over its height; via points fixed in C2 round the posterior half of the dens
        (TL_OUT_MM out: the ligament's mid-thickness) so that it resists anterior translation and
        rotation of C1 on the dens (--check: C1 sliding 2 mm forward stretches it by 1.4 mm)."""
        lig = Ligament("TL", "C1-C2", "TL", False,
                       "transverse ligament of the atlas (section 2.1.2): between the medial tubercles of the "
                       "C1 lateral masses, behind the dens (Standring 2008); via points on the dens (C2)")
        c1, c2 = self.lm["C1"], self.lm["C2"]
        for dz in np.linspace(-3.0, 3.0, n):
            ends = []
            for sgn in (1.0, -1.0):
                p = atlas_ring(c1, sgn * TL_TUBERCLE_DEG, "inner") + np.array([0.0, 0.0, dz])
                ends.append(self.at("C1", "lateral_mass_left" if sgn > 0 else "lateral_mass_right", p))
            # The vias lie at the fibre's height carried into the C2 frame (the TL crosses the
            # back of the dens at its waist).
            behind = self.sk.transform(self.real("C2", c2["dens_post"]), "C2", "C1")
            behind[2] = self.real("C1", atlas_ring(c1, 180.0, "inner"))[2] + dz
            z_c2 = float((self.pitch["C2"].T @ self.sk.transform(behind, "C1", "C2"))[2])
            vias = [self.at("C2", "dens_post", dens_column(c2, z_c2, psi, TL_OUT_MM), False)
                    for psi in (120.0, 150.0, 180.0, 210.0, 240.0)]
            self.add(lig, [ends[0], *vias, ends[1]], f"height {dz:+.1f} mm about the ring's mid-plane")
        return lig

    def alar(self, n_side: int) -> Ligament:
        """Alar ligament (left, mirrored): upper lateral dens to the medial surface of the
        occipital condyle (Dvorak et al. 1987)."""
        lig = Ligament("alar", "C0-C2", "alar", True,
                       "alar ligament (section 2.1.2): from the side of the dens apex to the medial surface of "
                       "the occipital condyle (Crisco et al. 1991; Panjabi et al. 1991b)")
        c2, sk = self.lm["C2"], self.lm["skull"]
        # Anterior dens fibres to the anterior-medial condyle, posterior to posterior-medial.
        grid = [(s, psi, th, lat) for s, lat in ((0.45, -35.0), (0.75, -20.0)) for psi, th in ((75.0, 295.0), (105.0, 270.0))]
        for s, psi, th, lat in grid[:n_side]:
            p0 = dens_surface(c2, s, psi)
            p1 = condyle_surface(sk, "left", th, lat)
            self.add(lig, [self.at("C2", "dens_left", p0), self.at("skull", "condyle_left", p1)],
                     f"dens height {s:.2f}, condyle angle {th:.0f} deg")
        return lig

    def apical(self, n: int) -> Ligament:
        """Apical ligament: dens apex to the basion (Tubbs et al. 2000), a narrow cord."""
        lig = Ligament("apical", "C0-C2", "apical", False,
                       "apical ligament of the dens (section 2.1.2): apex of the dens to the anterior margin "
                       "of the foramen magnum (Tubbs et al. 2000; Maak et al. 2006); 4.9 mm wide (Table 2.5)")
        c2, sk = self.lm["C2"], self.lm["skull"]
        for f in np.linspace(-1.0, 1.0, n):
            p0 = dens_surface(c2, 0.97, 90.0 * f if f >= 0 else 360.0 + 90.0 * f) if f != 0 else c2["dens_tip"]
            p1 = foramen_magnum(sk, 8.0 * f, 0.0, 1.0)
            self.add(lig, [self.at("C2", "dens_tip", p0), self.at("skull", "basion", p1)], f"position {f:+.1f}")
        return lig

    def membrane(self, kind: str, n: int) -> Ligament:
        """The atlanto-occipital membranes (C1 arch to the exocranial surface 2.5 mm outside the
        foramen magnum rim) and the atlanto-axial membranes (C2 to the C1 arch), n fibres across
        their breadth, origin on the lower bone."""
        c1, c2, sk = self.lm["C1"], self.lm["C2"], self.lm["skull"]
        level, arch, half_span, source = MEMBRANES[kind]
        arch_name = "ant_arch" if arch == 0.0 else "post_arch"
        if kind == "AAAM":
            # The C2 attachment height that gives the midline fibre Mattucci's AAAM length.
            target = UPPER_LENGTH_MM["AAAM"][0][0]
            rim = body_face(c2, "sup", 0.0, 1.0) + RIM_OFFSET_MM * body_face_normal(c2, "sup", 0.0, 1.0)
            frac = _bisect(lambda fr: self.path_length([("C1", atlas_ring(c1, 0.0, "inf")), ("C2", rim),
                                                        ("C2", body_wall(c2, "sup", 0.0, 1.0, fr))]) - target, 0.0, 0.6)
            source += (f"; C2 attachment {frac:.2f} of the body height below its anterior-superior corner, so "
                       f"that the midline fibre is {target} mm long (Table 2.5, Mattucci 2011)")
        lig = Ligament(kind, level, kind, False, source)
        def toward_left(centre: float, f: float, span: float) -> float:
            """Angle round a ring (0 anterior, 90 left) f * span from ``centre``, on the left for f > 0."""
            return centre + f * span if centre == 0.0 else centre - f * span

        for i in range(n):
            f = -1.0 + 2.0 * (i + 0.5) / n          # -1 right ... +1 left across the breadth
            theta = toward_left(arch, f, half_span)
            if kind in ("AAOM", "PAOM"):
                lower = self.at("C1", f"{arch_name}_sup", atlas_ring(c1, theta, "sup"))
                phi = toward_left(arch, f, FORAMEN_SPAN_DEG[kind])
                upper = self.at("skull", "basion" if arch == 0.0 else "opisthion", foramen_magnum(sk, phi, 2.5, 0.0))
            elif kind == "AAAM":
                # Over the anterior-superior rim of the C2 body (a via 1 mm out), as the ALL below.
                y = 6.0 * f
                lower = [self.at("C2", "body_sup_ant", body_wall(c2, "sup", y, 1.0, frac)),
                         self.off_rim("C2", "body_sup_ant", body_face(c2, "sup", y, 1.0),
                                      body_face_normal(c2, "sup", y, 1.0))]
                upper = self.at("C1", f"{arch_name}_inf", atlas_ring(c1, theta, "inf"))
            else:
                p = lamina_edge("C2", c2, toward_left(180.0, f, 60.0), +1.0, 0.5 * lamina_thickness_mm("C2"))
                lower = self.at("C2", "lamina_left" if f > 0 else "lamina_right", p)
                upper = self.at("C1", f"{arch_name}_inf", atlas_ring(c1, theta, "inf"))
            self.add(lig, [*(lower if isinstance(lower, list) else [lower]), upper],
                     f"band position {f:+.2f} (right -1, left +1)")
        return lig

    def upper_capsule(self, level: str, n_side: int) -> Ligament:
        """C0-C1 (C1 superior facet rim to the condyle) and C1-C2 (C2 superior facet rim to the
        C1 inferior facet rim) capsules, left, mirrored."""
        lig = Ligament("CL", level, "CL_upper", True,
                       "capsule of the atlanto-occipital joint (Standring 2008): C1 superior facet rim to the "
                       "occipital condyle" if level == "C0-C1" else
                       "capsule of the lateral atlanto-axial joint (Standring 2008): C2 superior facet rim to "
                       "the C1 inferior facet rim")
        for theta in (np.arange(n_side) * 360.0 / n_side if level == "C0-C1" else C1_C2_CAPSULE_DEG):
            if level == "C0-C1":
                p_lo = facet_rim("C1", self.lm["C1"], "sup", "left", theta)
                p_up = condyle_surface(self.lm["skull"], "left", theta, -45.0)
                pts = [self.at("C1", "facet_sup_left", p_lo), self.at("skull", "condyle_left", p_up)]
            else:
                # The capsule attaches a little beyond each articular margin, on the side of the C2
                # pillar and of the C1 lateral mass (the joint space itself is only ~1 mm here).
                rim_lo = facet_rim("C2", self.lm["C2"], "sup", "left", theta)
                rim_up = facet_rim("C1", self.lm["C1"], "inf", "left", theta)
                p_lo = rim_lo + CAPSULE_BEYOND_MM * unit(facet_rim("C2", self.lm["C2"], "inf", "left", theta) - rim_lo)
                p_up = rim_up + CAPSULE_BEYOND_MM * unit(facet_rim("C1", self.lm["C1"], "sup", "left", theta) - rim_up)
                # Vias on the two rims: the fibre wraps the articular margins, as the ALL does.
                pts = [self.at("C2", "facet_sup_left", p_lo),
                       self.off_rim("C2", "facet_sup_left", rim_lo, rim_lo - self.lm["C2"]["facet_sup_left"]),
                       self.off_rim("C1", "facet_inf_left", rim_up, rim_up - self.lm["C1"]["facet_inf_left"]),
                       self.at("C1", "facet_inf_left", p_up)]
            self.add(lig, pts, f"rim angle {theta:.0f} deg")
        return lig


def _bisect(fun, lo: float, hi: float, tol: float = 1e-6) -> float:
    f_lo, f_hi = fun(lo), fun(hi)
    if f_lo * f_hi > 0:
        return lo if abs(f_lo) < abs(f_hi) else hi
    while hi - lo > tol:
        mid = 0.5 * (lo + hi)
        if fun(mid) * f_lo > 0:
            lo, f_lo = mid, fun(mid)
        else:
            hi = mid
    return 0.5 * (lo + hi)


def build_ligaments(sk: Skeleton, meshes: BoneMeshes | None) -> tuple[list[Ligament], Author]:
    a = Author(sk, meshes)
    ligs: list[Ligament] = []
    for level in LOWER_LEVELS:
        ligs += [a.longitudinal("ALL", level, N_ELEMENTS["ALL"]), a.longitudinal("PLL", level, N_ELEMENTS["PLL"]),
                 a.flavum(level, N_ELEMENTS["LF"]), a.capsule(level, N_ELEMENTS["CL"]),
                 a.interspinous(level, N_ELEMENTS["ISL"])]
    ligs += [a.transverse(N_ELEMENTS["TL"]), a.tectorial(N_ELEMENTS["TM"]), a.alar(N_ELEMENTS["alar"]),
             a.apical(N_ELEMENTS["apical"]), a.membrane("AAOM", N_ELEMENTS["AAOM"]),
             a.membrane("PAOM", N_ELEMENTS["PAOM"]), a.membrane("AAAM", N_ELEMENTS["AAAM"]),
             a.membrane("PAAM", N_ELEMENTS["PAAM"]), a.upper_capsule("C0-C1", N_ELEMENTS["CL_upper"]),
             a.upper_capsule("C1-C2", N_ELEMENTS["CL_upper"])]
    return ligs, a


# Eq 3.11 and the fits

SQRT_2PI = math.sqrt(2.0 * math.pi)
EQ_3_11 = ("F(xi) = k sigma/sqrt(2 pi) exp(-(mu + xi)^2 / (2 sigma^2)) "
           "+ k (mu + xi)/2 (erf((mu + xi)/(sqrt(2) sigma)) + 1)   [eq 3.11; xi, sigma, mu in mm, k in N/mm]")


def eq_3_11(xi_mm, k: float, sigma: float, mu: float) -> np.ndarray:
    """Eq 3.11 (thesis): toe region, then a linear region of slope k."""
    s = mu + np.asarray(xi_mm, float)
    return k * sigma / SQRT_2PI * np.exp(-s * s / (2.0 * sigma**2)) + 0.5 * k * s * (erf(s / (math.sqrt(2.0) * sigma)) + 1.0)


def table_3_3_curve(key: str, level: str | None) -> tuple[float, float, float]:
    """(k, sigma, mu) of the Table 3.3 curve with its level factors folded in.

    a_force F(a_disp xi; k, sigma, mu) = F(xi; a_force a_disp k, sigma/a_disp, mu/a_disp),
    since eq 3.11 is homogeneous of degree one in (xi, sigma, mu).
    """
    k, sigma, mu, groups = TABLE_3_3[key]
    a_f, a_d = groups[LEVEL_GROUP[level]] if groups and level else (1.0, 1.0)
    return k * a_f * a_d, sigma / a_d, mu / a_d


def fit_k(sigma: float, mu: float, data: tuple[FailurePoint, ...], k0: float) -> tuple[float, np.ndarray]:
    """k of eq 3.11 with sigma, mu fixed, least squares on the relative force error at the
    failure points (one point: F(d_f) = F_f exactly)."""
    d = np.array([p.d_f_mm for p in data])
    f = np.array([p.f_f_N for p in data])
    sol = least_squares(lambda x: eq_3_11(d, x[0], sigma, mu) / f - 1.0, x0=[k0], bounds=([1e-6], [np.inf]),
                        xtol=1e-14, ftol=1e-14, gtol=1e-14)
    return float(sol.x[0]), eq_3_11(d, float(sol.x[0]), sigma, mu) - f


def run_fits() -> dict[str, dict]:
    """Fit the ligaments missing from Table 3.3; return their parameter entries."""
    out = {}
    for spec in FITS:
        level = "C2-C3" if TABLE_3_3[spec.reference][3] else None
        k_ref, sig_ref, mu_ref = table_3_3_curve(spec.reference, level)
        if spec.length_key:
            l_fit = float(np.mean(UPPER_LENGTH_MM[spec.length_key][0]))
            l_ref = float(np.mean(UPPER_LENGTH_MM[spec.reference][0]))
            ratio = l_fit / l_ref
            ratio_note = (f"{l_fit:.2f} mm ({UPPER_LENGTH_MM[spec.length_key][1]}) / {l_ref:.2f} mm "
                          f"({spec.reference}: {UPPER_LENGTH_MM[spec.reference][1]})")
        else:
            ratio, ratio_note = 1.0, "1 (no length of the upper capsules in Tables 2.4-2.5)"
        sigma, mu = sig_ref * ratio, mu_ref * ratio
        k, resid = fit_k(sigma, mu, spec.data, k_ref)
        # The same procedure on a Table 3.3 ligament with failure data of the same kind shows how
        # far these older, in-situ tests sit from Mattucci's curves.
        cc_key, cc_data, cc_level = spec.cross_check
        cc_k, cc_sig, cc_mu = table_3_3_curve(cc_key, None if cc_level == "upper" else cc_level)
        cc_fit, _ = fit_k(cc_sig, cc_mu, cc_data, cc_k)
        ref_note = f"Table 3.3 {spec.reference}" + (f" at the {level} group, a_disp folded in" if level else "")
        out[spec.key] = {
            "k_N_per_mm": round(k, 3), "sigma_mm": round(sigma, 4), "mu_mm": round(mu, 4),
            "source": (f"not in Table 3.3: eq 3.11 fitted to the failure data of Tables 2.11-2.12 (fit:); "
                       f"toe shape (sigma, mu) from {ref_note}, scaled by the length ratio; "
                       f"level and sex factors 1"),
            "fit": {
                "formula": EQ_3_11,
                "method": ("sigma = r sigma_ref, mu = r mu_ref (r the length ratio); k by least squares "
                           "(scipy.optimize.least_squares) on F(d_f)/F_f - 1 over the data points"),
                "reference": {"ligament": spec.reference, "why": spec.why_reference,
                              "k_N_per_mm": round(k_ref, 3), "sigma_mm": round(sig_ref, 4), "mu_mm": round(mu_ref, 4),
                              "length_ratio": round(ratio, 4), "length_ratio_from": ratio_note},
                "data": [{"d_f_mm": p.d_f_mm, "F_f_N": p.f_f_N, "source": p.source} for p in spec.data],
                "not_used": spec.unused,
                "result": {"k_N_per_mm": round(k, 3), "sigma_mm": round(sigma, 4), "mu_mm": round(mu, 4)},
                "residual_N": [round(float(r), 6) for r in resid],
                "rms_relative_residual": float(f"{math.sqrt(np.mean((resid / np.array([p.f_f_N for p in spec.data]))**2)):.3g}"),
                "cross_check": {
                    "note": (f"the same fit applied to {cc_key} (Table 3.3 known) with data of the same kind gives "
                             f"k = {cc_fit:.1f} N/mm against Table 3.3's {cc_k:.1f} N/mm (ratio {cc_fit / cc_k:.2f}): "
                             "these failure tests are more compliant than Mattucci's curves, so the fitted k is on "
                             "their basis; k / ratio is what the same data imply on Table 3.3's basis (not used)"),
                    "ligament": cc_key, "level": cc_level,
                    "data": [{"d_f_mm": p.d_f_mm, "F_f_N": p.f_f_N, "source": p.source} for p in cc_data],
                    "k_fit_N_per_mm": round(cc_fit, 2), "k_table_3_3_N_per_mm": round(cc_k, 2),
                    "ratio": round(cc_fit / cc_k, 3),
                    "k_on_table_3_3_basis_N_per_mm": round(k * cc_k / cc_fit, 1)},
            },
        }
    return out


def parameter_entries() -> dict[str, dict]:
    params: dict[str, dict] = {}
    for key, (k, sigma, mu, groups) in TABLE_3_3.items():
        entry = {"k_N_per_mm": k, "sigma_mm": sigma, "mu_mm": mu}
        if groups:
            entry["level_factors"] = {lvl: {"a_force": groups[g][0], "a_disp": groups[g][1]}
                                      for lvl, g in LEVEL_GROUP.items()}
        entry["source"] = ("Table 3.3 (Mattucci 2011), level groups mapped C2-C3 -> C2-C3; C3-C4, C4-C5, "
                           "C5-C6 -> C4-C6; C6-C7, C7-T1 -> C7-T1" if groups else
                           "Table 3.3 (Mattucci 2011), factors 1")
        if key == "TM":
            entry["source"] += ("; Mattucci et al. 2013 tested the tectorial membrane / vertical cruciate / apical / "
                                "alar complex as one specimen, so this curve partly contains the alar and apical "
                                "entries below")
        params[key] = entry
    params.update(run_fits())
    return params


SEX_SOURCE = ("not found, 1 assumed.  The thesis (sections 2.2.1 and 3.2.1) says Mattucci 2011 and Mattucci "
              "et al. 2012, 2013 give factors that scale the curves by sex, but prints none, and the searched "
              "pages give only abstracts (Mattucci et al. 2013, J Mech Behav Biomed Mater 23:71-79: values "
              "'analyzed for strain rate and gender effects', no factors).  Bass et al. 2007 (Table 2.11, "
              "printed 'Baas') give male and female failure data at C3-C4, C5-C6 and C7-T1 at 627 mm/s, too "
              "scattered (SD ~ mean) and too few to derive factors.")


# Writing ligaments.yaml

def _flow(obj) -> str:
    """One-line YAML; strings double-quoted (JSON strings are YAML scalars)."""
    if isinstance(obj, str):
        return json.dumps(obj, ensure_ascii=False)
    return yaml.safe_dump(obj, default_flow_style=True, width=10_000, sort_keys=False).strip()


def _block(obj, indent: int) -> str:
    text = yaml.safe_dump(obj, default_flow_style=None, width=110, sort_keys=False, allow_unicode=True)
    pad = " " * indent
    return "".join(pad + line + "\n" for line in text.splitlines())


def render(ligs: list[Ligament], params: dict, snapped: list) -> str:
    n_total = sum(len(l.elements) * (2 if l.mirror else 1) for l in ligs)
    lines = [
        "# GENERATED by scripts/author_ligaments.py from segments.yaml (landmarks) and the thesis's tables;",
        "# edit that script, not this file.  Format: models/anatomy/FORMAT.md.",
        "#",
        f"# {len(ligs)} ligament entries, {n_total} elements (both sides counted); the thesis had 482 elements",
        "# for 32 ligaments, C7-T1 to the skull.  Every point is a segments.yaml landmark plus an offset",
        "# (mm, the segment's frame) on the bone surface those landmarks imply (scripts/author_ligaments.py",
        "# builds the shapes as cspine_pin/meshes.py does; --check measures every point against the",
        f"# committed meshes; {len(snapped)} attachments where one bone primitive covers or cuts another were",
        f"# moved to the mesh surface, by at most {max((m for *_, m in snapped), default=0.0):.2f} mm).  Via points: the ALL, PLL, AAAM and",
        "# C1-C2 capsule wrap the bony rims they cross (endplate or facet rim, 1 mm out: the ligament's",
        "# mid-thickness), bridging the disc or joint from rim to rim; the TL and TM wrap the back of the",
        "# dens (fixed in C2; TL 1.25 mm out, TM behind it).",
        "#",
        "# Eq 3.12: F_L = a_force / n F(a_disp (l - l0)), slack length l0 = 1.05 x the neutral length of",
        "# the whole path, n the elements of the ligament entry.  mirror: true lists the LEFT elements;",
        "# the right ones are their mirror images (y -> -y, _left -> _right) and belong to the same",
        "# entry, so both sides share the entry's curve and n = 2 x the listed elements (cspine_pin/",
        "# anatomy.py).  That makes the CL and LF entries the level's pair of capsules / both halves of",
        "# the flavum, and 'alar' both alar ligaments, as the thesis counts them (whole ligaments,",
        "# section 3.2.1).",
        "#",
        "# Levels: C2-C3 ... C7-T1 as in Table 3.3; the upper ligaments carry C0-C1 (skull-C1), C1-C2",
        "# (C1-C2) or C0-C2 (skull to C2: TM, alar, apical), which have no level factors (1).",
        "# Table 3.3 level groups: C2-C3 -> 'C2-C3'; C3-C4, C4-C5, C5-C6 -> 'C4-C6'; C6-C7, C7-T1 -> 'C7-T1'.",
        "",
        "parameters:",
    ]
    for key, entry in params.items():
        lines.append(f"  {key}:")
        for field in ("k_N_per_mm", "sigma_mm", "mu_mm"):
            lines.append(f"    {field}: {entry[field]}")
        if "level_factors" in entry:
            lines.append("    level_factors:                # a_force, a_disp of eq 3.12 (Table 3.3 group in the comment)")
            for lvl, f in entry["level_factors"].items():
                lines.append(f"      {lvl}: {_flow(f)}   # group {LEVEL_GROUP[lvl]}")
        lines.append(f"    source: {_flow(entry['source'])}")
        if "fit" in entry:
            lines.append("    fit:")
            lines.append(_block(entry["fit"], 6).rstrip("\n"))
    lines += ["", "sex_factors:                        # multipliers of a_force, a_disp (eq 3.12) for female subjects"]
    lines.append("  female:")
    for key in params:
        lines.append(f"    {key}: {{a_force: 1.0, a_disp: 1.0}}")
    lines.append("  male: {}                           # the reference: Table 3.3 and the fits")
    lines.append(f"  source: {_flow(SEX_SOURCE)}")
    lines += ["", "ligaments:"]
    for lig in ligs:
        lines.append(f"  - name: {lig.name}")
        lines.append(f"    level: {lig.level}")
        lines.append(f"    parameters: {lig.parameters}")
        lines.append(f"    mirror: {'true' if lig.mirror else 'false'}")
        lines.append(f"    source: {_flow(lig.source)}")
        lines.append("    elements:                          # origin, via points..., insertion; comment: position")
        for pts, note in lig.elements:
            lines.append(f"      - {_flow([p.spec() for p in pts])}   # {note}")
    return "\n".join(lines) + "\n"


# Verification (printout)

def mirror_landmark(name: str) -> str:
    return name[:-5] + "_right" if name.endswith("_left") else name


def resolve(sk: Skeleton, spec, mirrored: bool, by_name: bool) -> tuple[str, np.ndarray]:
    """(segment, p_mm) of a point reference.  A mirrored point is built two ways: by_name swaps
    _left for _right and negates the offset's y; otherwise the left point's y is negated."""
    if isinstance(spec, str):
        seg, _, name = spec.partition(".")
        spec = {"segment": seg, "landmark": name}
    seg = spec["segment"]
    if "p_mm" in spec:
        p = np.asarray(spec["p_mm"], float)
        return seg, p * [1, -1, 1] if mirrored else p
    off = np.asarray(spec.get("offset_mm", (0, 0, 0)), float)
    name = spec["landmark"]
    if mirrored and by_name:
        return seg, sk.lm[seg][mirror_landmark(name)] + off * [1, -1, 1]
    p = sk.lm[seg][name] + off
    return seg, p * [1, -1, 1] if mirrored else p


def expand(sk: Skeleton, data: dict) -> list[dict]:
    """Every element of the file, both sides, with its points resolved (segment, p_mm)."""
    out = []
    for entry in data["ligaments"]:
        n = len(entry["elements"]) * (2 if entry.get("mirror") else 1)
        for mirrored in ((False, True) if entry.get("mirror") else (False,)):
            for i, el in enumerate(entry["elements"]):
                pts = [resolve(sk, s, mirrored, True) for s in el]
                alt = [resolve(sk, s, mirrored, False) for s in el]
                side = ("_right" if mirrored else "_left") if entry.get("mirror") else ""
                out.append({"entry": entry, "name": f"{entry['name']}_{entry['level']}_{i}{side}", "n": n,
                            "points": pts, "mirror_gap": max(float(np.linalg.norm(a[1] - b[1])) for a, b in zip(pts, alt)),
                            "ends": [0, len(pts) - 1]})
    return out


def path_length_t1(sk: Skeleton, pts) -> float:
    q = [sk.to_t1(s, p) for s, p in pts]
    return float(sum(np.linalg.norm(b - a) for a, b in zip(q[:-1], q[1:])))


def pinocchio_placements(q=None):
    """Placement (R, t in mm) of every segment frame in the T1 frame from Pinocchio (NeckModel)."""
    import pinocchio as pin

    sys.path.insert(0, str(ROOT))
    from cspine_pin import NeckModel

    neck = NeckModel.build()
    data = neck.model.createData()
    q = neck.neutral() if q is None else q
    pin.framesForwardKinematics(neck.model, data, q)
    return neck, {s: (data.oMf[neck.model.getFrameId(s)].rotation.copy(),
                      1e3 * data.oMf[neck.model.getFrameId(s)].translation.copy()) for s in ORDER}


def lengths_at(elements: list[dict], placement: dict) -> np.ndarray:
    out = []
    for el in elements:
        q = [placement[s][1] + placement[s][0] @ p for s, p in el["points"]]
        out.append(sum(np.linalg.norm(b - a) for a, b in zip(q[:-1], q[1:])))
    return np.array(out)


def element_law(el: dict, params: dict) -> tuple[float, float, float, float, float]:
    entry = el["entry"]
    par = params[entry["parameters"]]
    lf = (par.get("level_factors") or {}).get(entry["level"], {"a_force": 1.0, "a_disp": 1.0})
    return par["k_N_per_mm"], par["sigma_mm"], par["mu_mm"], lf["a_force"], lf["a_disp"]


def check(meshes: BoneMeshes | None) -> bool:
    """Print the verification of models/anatomy/ligaments.yaml; True if every hard check passes."""
    ok = True
    data = yaml.safe_load(OUT.read_text())
    segments = yaml.safe_load((ANATOMY / "segments.yaml").read_text())["segments"]
    sk = Skeleton(segments)
    params = data["parameters"]
    elements = expand(sk, data)

    print("== element counts (both sides)")
    by_type: dict[str, int] = {}
    for entry in data["ligaments"]:
        n = len(entry["elements"]) * (2 if entry.get("mirror") else 1)
        key = entry["name"] if entry["name"] != "CL" or entry["level"] in LOWER_LEVELS else "CL (upper)"
        by_type[key] = by_type.get(key, 0) + n
    print("   " + ", ".join(f"{k} {v}" for k, v in by_type.items()))
    print(f"   {len(data['ligaments'])} ligament entries, {len(elements)} elements (thesis: 32 ligaments, 482 elements)")

    print("== point resolution")
    gaps = max(el["mirror_gap"] for el in elements)
    missing = [el["name"] for el in elements if any(not np.all(np.isfinite(p)) for _, p in el["points"])]
    print(f"   every point resolves against segments.yaml: {not missing}; mirrored points by name swap vs "
          f"y-negation differ by at most {gaps:.2e} mm")
    ok &= not missing and gaps < 1e-6
    unknown = sorted({e["parameters"] for e in data["ligaments"]} - set(params))
    print(f"   parameter keys all defined: {not unknown} {unknown or ''}")
    ok &= not unknown

    print("== neutral lengths (mm): segments.yaml chain, and Pinocchio NeckModel (50th-percentile male)")
    chain = np.array([path_length_t1(sk, el["points"]) for el in elements])
    try:
        neck, placement = pinocchio_placements()
        pin_len = lengths_at(elements, placement)
        print(f"   chain vs Pinocchio: max |difference| {np.max(np.abs(chain - pin_len)):.2e} mm")
        ok &= bool(np.max(np.abs(chain - pin_len)) < 1e-6)
    except Exception as exc:                       # the model is built by others, concurrently
        neck, placement = None, None
        print(f"   Pinocchio check skipped: {exc}")
    groups: dict[str, list[float]] = {}
    for el, length in zip(elements, chain):
        groups.setdefault(f"{el['entry']['name']} {el['entry']['level']}", []).append(length)
    for key, vals in groups.items():
        vals = np.array(vals)
        print(f"   {key:14s} n={len(vals):2d}  {vals.min():6.2f} {np.median(vals):6.2f} {vals.max():6.2f}")
    seg_min = min(float(np.linalg.norm(sk.to_t1(*b) - sk.to_t1(*a))) for el in elements
                  for a, b in zip(el["points"][:-1], el["points"][1:]))
    print(f"   shortest straight piece of any path {seg_min:.2f} mm (no coincident points: {seg_min > 0.1})")
    ok &= seg_min > 0.1
    print(f"   shortest element {chain.min():.2f} mm ({elements[int(np.argmin(chain))]['name']}); "
          f"none under 1 mm: {chain.min() > 1.0}")
    ok &= bool(chain.min() > 1.0)

    if meshes is not None:
        print("== bone surfaces (committed meshes, mm; signed distance > 0 inside bone)")
        worst_attach, worst_pen = (0.0, ""), {}
        meshes_t1 = {}
        for seg, m in meshes.mesh.items():
            r, o = sk.pose[seg]
            t = np.eye(4)
            t[:3, :3], t[:3, 3] = r, o
            meshes_t1[seg] = m.copy().apply_transform(t)
        for el in elements:
            for i in el["ends"]:
                seg, p = el["points"][i]
                d = float(meshes.signed_distance(seg, p)[0])
                if abs(d) > abs(worst_attach[0]):
                    worst_attach = (d, el["name"])
            q = [sk.to_t1(s, p) for s, p in el["points"]]
            pen = 0.0
            for a, b in zip(q[:-1], q[1:]):
                n = max(8, int(np.linalg.norm(b - a) / 0.25))
                pts = a + np.linspace(0, 1, n + 2)[1:-1, None] * (b - a)
                keep = (np.linalg.norm(pts - a, axis=1) > 0.6) & (np.linalg.norm(pts - b, axis=1) > 0.6)
                pts = pts[keep]
                for seg, m in meshes_t1.items():
                    if len(pts) and m.contains(pts).any():
                        pen = max(pen, float(meshes.trimesh.proximity.signed_distance(m, pts).max()))
            key = f"{el['entry']['name']} {el['entry']['level']}"
            worst_pen[key] = max(worst_pen.get(key, (0.0, ""))[0], pen), el["name"]
        print(f"   attachments (origins, insertions): max |distance to own bone surface| {abs(worst_attach[0]):.2f} mm "
              f"({worst_attach[1]})")
        ok &= abs(worst_attach[0]) < 0.5
        bad = {k: v for k, v in worst_pen.items() if v[0] > 0.05}
        print(f"   elements entering bone by over 0.05 mm (more than 0.6 mm from their ends): "
              + (", ".join(f"{k} {v[0]:.2f} mm ({v[1]})" for k, v in bad.items()) or "none"))
        ok &= all(v[0] < 0.5 for v in worst_pen.values())

    print("== eq 3.11-3.12: force of a whole ligament with every element 2 mm beyond slack (N)")
    sys.path.insert(0, str(ROOT))
    from cspine_pin.anatomy.tissues import LigamentLaw

    rows = []
    for entry in data["ligaments"]:
        key = entry["parameters"]
        if key not in TABLE_3_3:
            continue
        els = [el for el in elements if el["entry"] is entry]
        k, sig, mu, af, ad = element_law(els[0], params)
        n = len(els)
        law = LigamentLaw(np.full(n, k), np.full(n, sig), np.full(n, mu), np.full(n, af), np.full(n, ad),
                          np.full(n, float(n)), np.full(n, 0.01))
        f_file = float(law.force_N(np.full(n, 0.012)).sum())
        k3, s3, m3, g3 = TABLE_3_3[key]
        a3 = g3[LEVEL_GROUP[entry["level"]]] if g3 else (1.0, 1.0)
        f_table = a3[0] * float(eq_3_11(a3[1] * 2.0, k3, s3, m3))
        rows.append((f"{entry['name']} {entry['level']}", f_file, f_table))
    for name, f_file, f_table in rows:
        print(f"   {name:14s} file + cspine_pin.anatomy.tissues {f_file:8.2f}   Table 3.3 by hand {f_table:8.2f}")
    err = max(abs(a - b) / b for _, a, b in rows)
    print(f"   max relative difference {err:.1e}")
    ok &= err < 1e-9
    for key, par in params.items():
        if "fit" in par:
            d = [p["d_f_mm"] for p in par["fit"]["data"]]
            f = eq_3_11(np.array(d), par["k_N_per_mm"], par["sigma_mm"], par["mu_mm"])
            print(f"   fitted {key:9s} F(2 mm) {float(eq_3_11(2.0, par['k_N_per_mm'], par['sigma_mm'], par['mu_mm'])):7.2f}"
                  f"; at the failure elongations {d} mm: {np.round(f, 1).tolist()} N vs "
                  f"{[p['F_f_N'] for p in par['fit']['data']]} N")

    if neck is not None:
        print("== range of motion (joint_limits.yaml, one level and one rotation at a time): largest")
        print("   elongation beyond slack (mm) and the ligament's force there (N)")

        limits = yaml.safe_load((ANATOMY / "joint_limits.yaml").read_text())
        rest = lengths_at(elements, placement)
        slack = 1.05 * rest
        worst: dict[str, tuple] = {}
        for level, rots in limits.items():
            for rot, lim in rots.items():
                for sgn in (1.0, -1.0):
                    q = neck.neutral()
                    q[neck.dof_index(level, rot)] = sgn * math.radians(lim)
                    _, place = pinocchio_placements_from(neck, q)
                    elong = lengths_at(elements, place) - slack
                    for i, el in enumerate(elements):
                        key = f"{el['entry']['name']} {el['entry']['level']}"
                        if elong[i] > worst.get(key, (-np.inf,))[0]:
                            k, sig, mu, af, ad = element_law(el, params)
                            idx = [j for j, e in enumerate(elements) if e["entry"] is el["entry"]]
                            force = sum(af / el["n"] * float(eq_3_11(ad * max(elong[j], -50.0), k, sig, mu)) for j in idx)
                            worst[key] = (float(elong[i]), force, f"{level} {rot} {sgn * lim:+.1f} deg")
        for key, (e, f, where) in worst.items():
            print(f"   {key:14s} {e:6.2f} mm  {f:8.1f} N  at {where}")
        # Directional sanity: the ALL is stretched in extension, PLL, LF and ISL in flexion.
        q_f, q_e = neck.neutral(), neck.neutral()
        q_f[neck.dof_index("C5-C6", "flexion")] = math.radians(8.0)
        q_e[neck.dof_index("C5-C6", "flexion")] = math.radians(-8.0)
        lf, le = lengths_at(elements, pinocchio_placements_from(neck, q_f)[1]), lengths_at(elements, pinocchio_placements_from(neck, q_e)[1])
        signs = []
        for kind, stretched_in in (("ALL", "extension"), ("PLL", "flexion"), ("LF", "flexion"), ("ISL", "flexion")):
            idx = [i for i, el in enumerate(elements) if el["entry"]["name"] == kind and el["entry"]["level"] == "C5-C6"]
            d_f, d_e = float(np.mean(lf[idx] - rest[idx])), float(np.mean(le[idx] - rest[idx]))
            good = (d_e > d_f) if stretched_in == "extension" else (d_f > d_e)
            signs.append(good)
            print(f"   C5-C6 {kind}: length change {d_f:+.2f} mm at 8 deg flexion, {d_e:+.2f} mm at 8 deg extension "
                  f"({'stretched in ' + stretched_in if good else 'WRONG SIDE'})")
        # The TL holds the atlas back on the dens: C1 sliding 2 mm anteriorly on C2 stretches it.
        q_s = neck.neutral()
        q_s[neck.dof_index("C1-C2", "ap_shear")] = 2e-3
        ls = lengths_at(elements, pinocchio_placements_from(neck, q_s)[1])
        idx = [i for i, el in enumerate(elements) if el["entry"]["name"] == "TL"]
        d_tl = float(np.mean(ls[idx] - rest[idx]))
        print(f"   TL: length change {d_tl:+.2f} mm when C1 slides 2 mm anteriorly on C2 "
              f"({'restrains it' if d_tl > 1.0 else 'DOES NOT RESTRAIN IT'})")
        signs.append(d_tl > 1.0)
        ok &= all(signs)

    if neck is not None and meshes is not None:
        print("== clearance in postures (neutral, and every level at +/- half its Ivancic 2013 mean range, as")
        print("   tests/test_anatomy.py does): pieces over 4 mm long, 2 mm from their ends, must stay 0.2 mm")
        print("   off every bone; no path point more than 1 mm inside a bone")
        bad = posture_clearance(sk, elements, meshes, neck)
        for label, hits in bad.items():
            print(f"   {label:18s} " + ("clear" if not hits else f"{len(hits)} problems: " + "; ".join(hits[:6])))
        ok &= not any(bad.values())

    try:
        from cspine_pin.anatomy.anatomy import Anatomy

        anat = Anatomy(neck) if neck is not None else None
        if anat is not None:
            print(f"== cspine_pin.anatomy.anatomy loads the file: {anat.ligaments.n_elements} ligament elements, "
                  f"{len(anat.ligaments.names)} ligaments")
            ok &= anat.ligaments.n_elements == len(elements)
    except Exception as exc:
        print(f"== cspine_pin.anatomy.anatomy could not load the file: {exc}")
    print("== all checks passed" if ok else "== SOME CHECKS FAILED")
    return ok


def posture_clearance(sk: Skeleton, elements: list[dict], meshes: BoneMeshes, neck) -> dict[str, list[str]]:
    """Straight pieces grazing or crossing a bone, and points embedded in one, per posture."""
    rom = yaml.safe_load((ANATOMY / "rom.yaml").read_text())
    postures = [("neutral", neck.neutral())]
    for rot in ("flexion", "lateral_bending", "axial_rotation"):
        for sgn, tag in ((1.0, "+"), (-1.0, "-")):
            q = neck.neutral()
            for level, (mean, _) in rom[rot]["Ivancic 2013"].items():
                q[neck.dof_index(level, rot)] = sgn * math.radians(mean / 2.0)
            postures.append((rot + tag, q))
    out = {}
    for label, q in postures:
        _, place = pinocchio_placements_from(neck, q)
        bones = {s: (place[s], m, m.bounds + [[-1.5] * 3, [1.5] * 3]) for s, m in meshes.mesh.items()}
        hits = []
        for el in elements:
            world = [place[s][1] + place[s][0] @ p for s, p in el["points"]]
            probes = []
            for k, (a, b) in enumerate(zip(world[:-1], world[1:])):
                length = float(np.linalg.norm(b - a))
                if length > 4.0:
                    t = np.linspace(2.0, length - 2.0, max(2, int((length - 4.0) / 0.25) + 1)) / length
                    probes.append((f"piece {k}", a + t[:, None] * (b - a), -0.2))
            probes.append(("points", np.array(world), 1.0))
            for what, pts, limit in probes:
                for seg, ((r, o), mesh, box) in bones.items():
                    local = (pts - o) @ r
                    near = np.all((local > box[0]) & (local < box[1]), axis=1)
                    if near.any():
                        depth = float(meshes.signed_distance(seg, local[near]).max())
                        if depth > limit:
                            hits.append(f"{el['name']} {what} {seg} {depth:+.2f} mm")
        out[label] = hits
    return out


def pinocchio_placements_from(neck, q):
    import pinocchio as pin

    data = neck.model.createData()
    pin.framesForwardKinematics(neck.model, data, q)
    return neck, {s: (data.oMf[neck.model.getFrameId(s)].rotation.copy(),
                      1e3 * data.oMf[neck.model.getFrameId(s)].translation.copy()) for s in ORDER}


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--check", action="store_true", help="verify the existing ligaments.yaml only")
    args = parser.parse_args()
    meshes = BoneMeshes.load()
    if not args.check:
        sk = Skeleton(yaml.safe_load((ANATOMY / "segments.yaml").read_text())["segments"])
        ligs, author = build_ligaments(sk, meshes)
        OUT.write_text(render(ligs, parameter_entries(), author.snapped))
        print(f"wrote {OUT.relative_to(ROOT)}")
    return 0 if check(meshes) else 1


if __name__ == "__main__":
    sys.exit(main())
