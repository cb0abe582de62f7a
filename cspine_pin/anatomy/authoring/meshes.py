"""Bone surface meshes of the segments T1 to skull, built from the landmarks of ``segments.yaml``.

Every bone is a union of simple primitives (convex hulls of sampled rings and ellipsoids, swept
bands) placed by the landmarks of its segment and joined with trimesh's manifold3d boolean engine,
so each result is a closed, manifold, non-self-intersecting triangle mesh.  The shapes are meant
for visualisation and for collision checks of muscle paths against bone, not for stress analysis.

Frames and units: each mesh is expressed in its segment's own frame (origin at the segment's
inferior centre of rotation, x anterior along the inferior endplate, y left, z superior), as the
landmarks are.  All construction happens in millimetres (names ending in ``_mm``); the returned
meshes are in metres, so ``landmark_mm * 1e-3`` lies where the landmark is on or in the mesh.

Public entry points: :func:`build_bone_meshes`, and :func:`surface_deviation_m` to compare two
meshes of the same bone by their geometry (a newer trimesh or manifold3d triangulates the same
solid differently: other vertex counts, the same surface).
"""

from __future__ import annotations

from collections.abc import Mapping

import numpy as np
import trimesh
from scipy.optimize import least_squares
from scipy.spatial import cKDTree

from ...model.kinematics import rot_y, rot_z
from ...names import SEGMENTS
from .shapes import (difference, ellipsoid_points_mm, elliptic_cylinder_mm, facet_disc_mm, hull,
                     octagon_section_mm, ring_mm, rotation_about, strut_mm, sweep, tidy_mm,
                     tip_ellipsoid_points_mm, union, unit)

__all__ = ["build_bone_meshes", "surface_deviation_m", "segment_pose_in_frame",
           "landmarks_in_frame_mm", "M_PER_MM", "SEGMENTS", "TYPICAL_VERTEBRAE"]

M_PER_MM = 1e-3
TYPICAL_VERTEBRAE = ("T1", "C7", "C6", "C5", "C4", "C3")

# Tessellation: multiples of 4, as shapes.RING_POINTS, so that rings have vertices at the
# landmarks that bound them.
_BODY_RING_POINTS = 32
_SWEEP_STATIONS_ATLAS = 40
_SWEEP_STATIONS_LAMINA = 14

# A rounded-box cross-section: cervical bodies look more like rounded rectangles than ellipses.
_BODY_SUPERELLIPSE_EXPONENT = 2.6

# Sagittal inclination of the facet joint planes to the segment's x axis, anterior edge up:
# typical adult values, about 45° in the mid-cervical spine and steeper towards T1.
_FACET_INCLINATION_DEG = {"T1": 55.0, "C7": 50.0, "C6": 45.0, "C5": 45.0, "C4": 45.0,
                          "C3": 45.0, "C2": 45.0}
_FACET_HALF_LENGTH_MM = 6.5      # in the facet plane, along its sagittal slope
_FACET_HALF_WIDTH_MM = 5.0       # in the facet plane, left-right

# The cut that keeps the spinal canal empty stops this far short of the body's posterior wall,
# so that the cut never grazes the body tangentially (a grazing cut leaves sliver triangles).
_CANAL_CUT_ANTERIOR_CLEARANCE_MM = 0.3
# Swept bands start this far inside the hole they surround; the hole's own cut then forms the
# inner wall, and the band never meets the cut tangentially.
_BAND_INNER_OVERLAP_MM = 0.5
# Vertices closer than this (metres) would be welded when an STL file is read back.
_MIN_VERTEX_GAP_M = 1e-7


# --------------------------------------------------------------------------------------------
# Frames
# --------------------------------------------------------------------------------------------

def _pose_in_root(segments: Mapping, name: str) -> tuple[np.ndarray, np.ndarray]:
    """Rotation and origin (mm) of segment ``name`` in the frame of the chain's root (T1)."""
    entry = segments[name]
    if "parent" not in entry:
        return np.eye(3), np.zeros(3)
    r_parent, o_parent_mm = _pose_in_root(segments, entry["parent"])
    r_in_parent = rot_y(np.radians(float(entry["pitch_in_parent_deg"])))
    o_in_parent_mm = np.asarray(entry["cor_in_parent_mm"], dtype=float)
    return r_parent @ r_in_parent, o_parent_mm + r_parent @ o_in_parent_mm


def segment_pose_in_frame(segments: Mapping, name: str, frame: str) -> tuple[np.ndarray, np.ndarray]:
    """Pose of segment ``name`` in segment ``frame`` for the neutral posture of segments.yaml.

    Returns ``(R, o_mm)`` such that ``p_in_frame_mm = o_mm + R @ p_in_segment_mm``.  Each entry's
    ``cor_in_parent_mm`` and ``pitch_in_parent_deg`` give the child frame in its parent frame
    (``p_parent = cor + R_y(pitch) p_child``, as scripts/author_segments.py writes them).
    """
    r_seg, o_seg_mm = _pose_in_root(segments, name)
    r_frame, o_frame_mm = _pose_in_root(segments, frame)
    return r_frame.T @ r_seg, r_frame.T @ (o_seg_mm - o_frame_mm)


def landmarks_in_frame_mm(segments: Mapping, name: str, frame: str) -> dict[str, np.ndarray]:
    """Landmarks of segment ``name`` expressed in segment ``frame`` (neutral posture, mm)."""
    rot, origin_mm = segment_pose_in_frame(segments, name, frame)
    return {k: origin_mm + rot @ np.asarray(v, dtype=float)
            for k, v in segments[name]["landmarks_mm"].items()}


def _landmarks_mm(entry: Mapping) -> dict[str, np.ndarray]:
    return {k: np.asarray(v, dtype=float) for k, v in entry["landmarks_mm"].items()}


# --------------------------------------------------------------------------------------------
# Vertebrae C2-T1
# --------------------------------------------------------------------------------------------

def _vertebral_body_mm(lm: Mapping[str, np.ndarray]) -> trimesh.Trimesh:
    """Convex hull of a rounded-box ring on each endplate, through the body_* landmarks.

    Without body_sup_left/right (C2) the superior ring takes the inferior width.
    """
    inf_c = 0.5 * (lm["body_inf_post"] + lm["body_inf_ant"])
    inf_u = 0.5 * (lm["body_inf_ant"] - lm["body_inf_post"])
    inf_v = np.array([0.0, 0.5 * (lm["body_inf_left"][1] - lm["body_inf_right"][1]), 0.0])
    sup_c = 0.5 * (lm["body_sup_post"] + lm["body_sup_ant"])
    sup_u = 0.5 * (lm["body_sup_ant"] - lm["body_sup_post"])
    if "body_sup_left" in lm:
        sup_v = np.array([0.0, 0.5 * (lm["body_sup_left"][1] - lm["body_sup_right"][1]), 0.0])
    else:
        sup_v = inf_v
    n, e = _BODY_RING_POINTS, _BODY_SUPERELLIPSE_EXPONENT
    return hull(ring_mm(inf_c, inf_u, inf_v, n, e), ring_mm(sup_c, sup_u, sup_v, n, e))


def _canal_ellipse_mm(lm: Mapping[str, np.ndarray]) -> tuple[np.ndarray, float, float]:
    """Centre (mm) and x/y semi-axes (mm) of the spinal canal through the canal_* landmarks."""
    centre = np.mean([lm[k] for k in ("canal_ant", "canal_post", "canal_left", "canal_right")],
                     axis=0)
    half_x = 0.5 * (lm["canal_ant"][0] - lm["canal_post"][0])
    half_y = 0.5 * (lm["canal_left"][1] - lm["canal_right"][1])
    return centre, half_x, half_y


def _vertebra_sizes_mm(name: str, lm: Mapping[str, np.ndarray]) -> dict[str, float]:
    """Thicknesses of the posterior elements, scaled with the body height where that is natural."""
    body_h = float(lm["body_sup_post"][2] - lm["body_inf_post"][2])
    big = name in ("C2", "C7", "T1")
    return {
        "lamina_thickness": 6.0 if name == "C2" else (5.0 if big else 4.5),
        "lamina_height": (0.7 if name == "C2" else 0.6) * body_h,
        "pedicle_half_h": 0.22 * body_h,
        "pedicle_half_w": 2.6 if not big else 3.2,
        "tp_root_half_ap": 4.0,
        "tp_root_half_h": 3.5,
        "tp_tip_half_ap": 4.0 if name in ("C7", "T1") else 3.2,
        "tp_tip_half_h": 3.0 if name in ("C7", "T1") else 2.4,
        "sp_base_half_w": 3.0 if not big else 3.5,
        "sp_tip_half": 4.0 if big else 3.0,
    }


def _neural_arch_mm(name: str, lm: Mapping[str, np.ndarray]) -> list[trimesh.Trimesh]:
    """Pedicles, articular pillars, laminae, transverse and spinous processes of a vertebra."""
    size = _vertebra_sizes_mm(name, lm)
    canal_c, canal_ax, canal_ay = _canal_ellipse_mm(lm)
    z_mid = float(canal_c[2])
    body_half_w = 0.5 * float(lm["body_inf_left"][1] - lm["body_inf_right"][1])
    x_post = float(lm["body_inf_post"][0])
    body_depth = float(lm["body_inf_ant"][0] - lm["body_inf_post"][0])
    parts: list[trimesh.Trimesh] = []
    incl = _FACET_INCLINATION_DEG[name]
    for side, sgn in (("left", 1.0), ("right", -1.0)):
        f_sup, f_inf = lm[f"facet_sup_{side}"], lm[f"facet_inf_{side}"]
        if name == "C2":
            # The axis's superior facets are large, nearly horizontal shelves facing up and
            # laterally beside the dens; its inferior facets are typical.
            sup_disc = facet_disc_mm(f_sup, 0.0, 7.5, 6.5, roll_deg=-sgn * 15.0)
        else:
            sup_disc = facet_disc_mm(f_sup, incl, _FACET_HALF_LENGTH_MM, _FACET_HALF_WIDTH_MM)
        inf_disc = facet_disc_mm(f_inf, incl, _FACET_HALF_LENGTH_MM, _FACET_HALF_WIDTH_MM)
        pillar_c = 0.5 * (f_sup + f_inf)
        # A horizontal waist section keeps the pillar a block rather than a thin lozenge when
        # the facet centres lie almost straight above one another.
        waist = ring_mm(pillar_c, np.array([_FACET_HALF_WIDTH_MM, 0.0, 0.0]),
                         np.array([0.0, _FACET_HALF_WIDTH_MM, 0.0]), 16)
        parts.append(hull(sup_disc, inf_disc, waist))

        corner = np.array([x_post + 0.25 * body_depth, sgn * 0.75 * body_half_w, z_mid])
        parts.append(strut_mm(corner, np.array([pillar_c[0], pillar_c[1], z_mid]),
                               size["pedicle_half_h"], size["pedicle_half_w"],
                               size["pedicle_half_h"] * 1.1, size["pedicle_half_w"] * 1.1))

        tp = lm[f"tp_{side}"]
        ap_t, h_t = size["tp_tip_half_ap"], size["tp_tip_half_h"]
        ap_r, h_r = size["tp_root_half_ap"], size["tp_root_half_h"]
        ex, ez = np.array([1.0, 0.0, 0.0]), np.array([0.0, 0.0, 1.0])
        root_body = np.array([tp[0] + 1.0, sgn * 0.8 * body_half_w, tp[2]])
        root_pillar = np.array([pillar_c[0], pillar_c[1] + sgn * 2.0, tp[2]])
        parts.append(hull(ring_mm(root_body, ap_r * ex, h_r * ez, 16),
                           ring_mm(root_pillar, 0.8 * ap_r * ex, h_r * ez, 16),
                           ring_mm(tp, ap_t * ex, h_t * ez, 16)))

    # Laminae: a band following the canal wall round its posterior half, pillar to pillar.
    stations = []
    t_lam, h_lam = size["lamina_thickness"], size["lamina_height"]
    for theta in np.linspace(0.5 * np.pi, 1.5 * np.pi, _SWEEP_STATIONS_LAMINA):
        p = canal_c + np.array([canal_ax * np.cos(theta), canal_ay * np.sin(theta), 0.0])
        normal = unit(np.array([np.cos(theta) / canal_ax, np.sin(theta) / canal_ay, 0.0]))
        stations.append(octagon_section_mm(p, normal, -_BAND_INNER_OVERLAP_MM, t_lam,
                                            z_mid - 0.5 * h_lam, z_mid + 0.5 * h_lam))
    parts.append(sweep(stations, closed=False))
    # A short strut joins each end of the band to its pillar.  At C3-T1 it lies inside the
    # pillar; C2's pillars stand well forward of the canal's widest point, and there it is the
    # pars interarticularis.
    for side, sgn in (("left", 1.0), ("right", -1.0)):
        end = canal_c + np.array([0.0, sgn * (canal_ay + 0.5 * t_lam), 0.0])
        pillar_c = 0.5 * (lm[f"facet_sup_{side}"] + lm[f"facet_inf_{side}"])
        parts.append(strut_mm(end, pillar_c, 0.5 * h_lam, 0.5 * t_lam, 0.5 * h_lam,
                               0.5 * t_lam))

    # Spinous process: tapered from the laminar junction behind the canal to sp_tip.
    base = np.array([lm["canal_post"][0] - 0.5 * t_lam, 0.0, z_mid])
    tip = lm["sp_tip"]
    d = unit(tip - base)
    v = unit(np.cross(d, np.array([0.0, 1.0, 0.0])))
    base_ring = ring_mm(base, 0.5 * h_lam * v, np.array([0.0, size["sp_base_half_w"], 0.0]), 16)
    r_tip = size["sp_tip_half"]
    parts.append(hull(base_ring, tip_ellipsoid_points_mm(tip, d, r_tip, 1.2 * r_tip, r_tip)))
    return parts


def _canal_cut_mm(lm: Mapping[str, np.ndarray], z0_mm: float, z1_mm: float) -> trimesh.Trimesh:
    """The spinal canal as a vertical elliptic cylinder, its front kept off the body's wall."""
    canal_c, canal_ax, canal_ay = _canal_ellipse_mm(lm)
    shrink = 0.5 * _CANAL_CUT_ANTERIOR_CLEARANCE_MM
    return elliptic_cylinder_mm(canal_c[:2] - np.array([shrink, 0.0]), canal_ax - shrink,
                                 canal_ay, z0_mm, z1_mm, 32)


def _vertebra_mm(name: str, lm: Mapping[str, np.ndarray]) -> trimesh.Trimesh:
    """A typical vertebra (T1, C3-C7) or, with its dens added after the canal cut, the axis C2."""
    body = _vertebral_body_mm(lm)
    bone = union([body, *_neural_arch_mm(name, lm)])
    z_lo, z_hi = bone.bounds[:, 2]
    bone = difference(bone, _canal_cut_mm(lm, z_lo - 5.0, z_hi + 5.0))
    if name == "C2":
        bone = union([bone, _dens_mm(lm)])
    return bone


def _dens_mm(lm: Mapping[str, np.ndarray]) -> trimesh.Trimesh:
    """The odontoid process: rounded column from dens_base to dens_tip.

    Horizontal elliptic sections: the upper one passes through dens_ant/post/left/right, the neck
    is slightly narrower (the dens waist), and a half-ellipsoidal cap ends at dens_tip.  The base
    section is sunk 3 mm into the body so the two fuse.
    """
    base, tip = lm["dens_base"], lm["dens_tip"]
    upper = 0.25 * (lm["dens_ant"] + lm["dens_post"] + lm["dens_left"] + lm["dens_right"])
    r_ap = 0.5 * float(lm["dens_ant"][0] - lm["dens_post"][0])
    r_ml = 0.5 * float(lm["dens_left"][1] - lm["dens_right"][1])
    ex, ey = np.array([1.0, 0.0, 0.0]), np.array([0.0, 1.0, 0.0])
    axis = tip - base
    sections = [ring_mm(base - 3.0 / axis[2] * axis, 0.9 * r_ap * ex, 0.9 * r_ml * ey),
                ring_mm(base + 0.3 * axis, 0.88 * r_ap * ex, 0.88 * r_ml * ey),
                ring_mm(upper, r_ap * ex, r_ml * ey)]
    for s in np.linspace(0.0, 1.0, 6)[1:-1]:
        k = np.sqrt(1.0 - s * s)
        sections.append(ring_mm(upper + s * (tip - upper), k * r_ap * ex, k * r_ml * ey))
    return hull(*sections, tip[None, :])


# --------------------------------------------------------------------------------------------
# Atlas C1
# --------------------------------------------------------------------------------------------

def _atlas_mm(lm: Mapping[str, np.ndarray]) -> trimesh.Trimesh:
    """The atlas: a ring round its foramen, lateral masses, transverse processes.

    The ring is a band swept round the foramen ellipse (through the foramen_* landmarks) whose
    radial thickness and height blend from the anterior arch (to ant_tubercle, between
    ant_arch_sup/inf) to the posterior arch (to post_tubercle, between post_arch_sup/inf).
    """
    f_c = np.mean([lm[k] for k in ("foramen_ant", "foramen_post", "foramen_left",
                                   "foramen_right")], axis=0)
    f_ax = 0.5 * float(lm["foramen_ant"][0] - lm["foramen_post"][0])
    f_ay = 0.5 * float(lm["foramen_left"][1] - lm["foramen_right"][1])
    t_ant = float(lm["ant_tubercle"][0] - lm["foramen_ant"][0])
    t_post = float(lm["foramen_post"][0] - lm["post_tubercle"][0])
    z_ant = (float(lm["ant_arch_inf"][2]), float(lm["ant_arch_sup"][2]))
    z_post = (float(lm["post_arch_inf"][2]), float(lm["post_arch_sup"][2]))
    stations = []
    # Stations sit half a step off the foramen cut's vertices: coincident vertices of band and
    # cut would leave near-duplicate vertices in the result.
    n = _SWEEP_STATIONS_ATLAS
    for theta in 2.0 * np.pi * (np.arange(n) + 0.5) / n:
        w_ant = 0.5 * (1.0 + np.cos(theta))
        t = w_ant * t_ant + (1.0 - w_ant) * t_post
        z0 = w_ant * z_ant[0] + (1.0 - w_ant) * z_post[0]
        z1 = w_ant * z_ant[1] + (1.0 - w_ant) * z_post[1]
        p = f_c + np.array([f_ax * np.cos(theta), f_ay * np.sin(theta), 0.0])
        normal = unit(np.array([np.cos(theta) / f_ax, np.sin(theta) / f_ay, 0.0]))
        stations.append(octagon_section_mm(p, normal, -_BAND_INNER_OVERLAP_MM, t, z0, z1))
    parts = [sweep(stations, closed=True)]

    ex, ez = np.array([1.0, 0.0, 0.0]), np.array([0.0, 0.0, 1.0])
    for side, sgn in (("left", 1.0), ("right", -1.0)):
        # Superior facets are long ovals converging anteriorly, like the occipital condyles that
        # sit on them; inferior facets are round.  Both tilt to face the midline.
        yaw = rot_z(np.radians(-sgn * 25.0))
        sup = ring_mm(lm[f"facet_sup_{side}"], yaw @ np.array([10.0, 0.0, 0.0]),
                       rotation_about(yaw @ ex, sgn * 15.0) @ (yaw @ np.array([0.0, 5.5, 0.0])), 20)
        inf = ring_mm(lm[f"facet_inf_{side}"], np.array([8.0, 0.0, 0.0]),
                       rotation_about(ex, -sgn * 15.0) @ np.array([0.0, 7.0, 0.0]), 20)
        parts.append(hull(sup, inf))
        lm_c, tp = lm[f"lateral_mass_{side}"], lm[f"tp_{side}"]
        root = np.array([tp[0], lm_c[1] + sgn * 3.0, tp[2]])
        parts.append(hull(ring_mm(root, 6.0 * ex, 5.0 * ez, 16),
                           ring_mm(tp, 5.0 * ex, 4.0 * ez, 16)))
    ring = union(parts)
    z_lo, z_hi = ring.bounds[:, 2]
    return difference(ring, elliptic_cylinder_mm(f_c[:2], f_ax, f_ay, z_lo - 5.0, z_hi + 5.0, 40))


# --------------------------------------------------------------------------------------------
# Skull
# --------------------------------------------------------------------------------------------

def _fit_cranium_ellipsoid_mm(lm: Mapping[str, np.ndarray]) -> tuple[np.ndarray, np.ndarray]:
    """Axis-aligned ellipsoid (centre in the midsagittal plane) through the vault landmarks.

    Least squares on the normalised radius for vertex, glabella, opisthocranion, both porions
    and, at half weight, inion.  Returns centre (mm) and semi-axes (mm).
    """
    names = ("vertex", "glabella", "opisthocranion", "porion_left", "porion_right", "inion")
    weights = np.array([1.0, 1.0, 1.0, 1.0, 1.0, 0.5])
    pts = np.array([lm[n] for n in names])

    def residual(q: np.ndarray) -> np.ndarray:
        cx, cz, a, b, c = q
        d = (pts - np.array([cx, 0.0, cz])) / np.array([a, b, c])
        return weights * (np.linalg.norm(d, axis=1) - 1.0)

    length = float(lm["glabella"][0] - lm["opisthocranion"][0])
    breadth = float(lm["porion_left"][1] - lm["porion_right"][1])
    x0 = [float(lm["vertex"][0]), float(lm["ear_canal"][2]) + 0.25 * length,
          0.5 * length, 0.55 * breadth, 0.5 * length]
    sol = least_squares(residual, x0=x0, x_scale=10.0)
    cx, cz, a, b, c = sol.x
    return np.array([cx, 0.0, cz]), np.array([a, b, c])


def _skull_mm(lm: Mapping[str, np.ndarray], spine_footprint_mm: np.ndarray | None,
              spine_top_z_mm: float | None) -> trimesh.Trimesh:
    """Cranium, skull base with an open foramen magnum, condyles, mastoids, face and mandible.

    ``spine_footprint_mm`` (x_min, x_max, y_min, y_max) and ``spine_top_z_mm`` bound C1 and C2 in
    the skull frame: nothing of the skull is left in that footprint below that height.
    """
    ear = lm["ear_canal"]
    centre, semi = _fit_cranium_ellipsoid_mm(lm)
    # The vault ends below at a plane under the porions and inion; the hull down to the foramen
    # magnum rim stands in for the occipital squama and the cranial base.
    z_clip = min(float(lm["porion_left"][2]), float(lm["inion"][2])) - 8.0
    vault = ellipsoid_points_mm(centre, np.diag(semi), 32, 16)
    vault = vault[vault[:, 2] >= z_clip]
    k = np.sqrt(max(1.0 - ((z_clip - centre[2]) / semi[2]) ** 2, 0.0))
    clip_ring = ring_mm(np.array([centre[0], 0.0, z_clip]), np.array([k * semi[0], 0.0, 0.0]),
                         np.array([0.0, k * semi[1], 0.0]), 32)

    basion, opisthion = lm["basion"], lm["opisthion"]
    fm_c = 0.5 * (basion + opisthion)
    fm_half_len = 0.5 * float(np.linalg.norm(basion - opisthion))
    # Foramen magnum breadth ~0.86 of its length (about 30 x 35 mm in adults).
    fm_half_w = 0.43 * 2.0 * fm_half_len
    fm_axis = unit(basion - opisthion)
    rim = ring_mm(fm_c, (fm_half_len + 5.0) * fm_axis, np.array([0.0, fm_half_w + 5.0, 0.0]), 24)
    neurocranium = hull(vault, clip_ring, rim)

    parts = [neurocranium]
    for side, sgn in (("left", 1.0), ("right", -1.0)):
        # Occipital condyles: ovals converging anteriorly, lowest point on the landmark.
        cond = lm[f"condyle_{side}"]
        yaw = rot_z(np.radians(-sgn * 25.0))
        parts.append(hull(ellipsoid_points_mm(cond + np.array([0.0, 0.0, 7.0]),
                                                (yaw @ np.array([10.0, 0.0, 0.0]),
                                                 yaw @ np.array([0.0, 5.5, 0.0]),
                                                 np.array([0.0, 0.0, 7.0])), 16, 8)))
        # Mastoid processes: cones pointing down to the mastoid landmark.
        mas = lm[f"mastoid_{side}"]
        root = mas + np.array([-3.0, -sgn * 2.0, 18.0])
        parts.append(hull(ellipsoid_points_mm(mas + np.array([0.0, 0.0, 4.0]),
                                                (np.array([4.5, 0, 0]), np.array([0, 4.0, 0]),
                                                 np.array([0, 0, 4.0])), 12, 6),
                           ring_mm(root, np.array([11.0, 0, 0]), np.array([0, 7.0, 0]), 16)))
    parts += _face_and_mandible_mm(lm, ear)
    skull = union(parts)
    z_lo = float(skull.bounds[0, 2])
    fm_z0 = min(float(basion[2]), float(opisthion[2])) - 20.0
    fm_cut = elliptic_cylinder_mm(fm_c[:2], fm_half_len, fm_half_w, fm_z0,
                                   max(float(basion[2]), float(opisthion[2])) + 20.0, 32)
    cutters = [fm_cut]
    if spine_footprint_mm is not None and spine_top_z_mm is not None:
        x0, x1, y0, y1 = spine_footprint_mm
        box = trimesh.creation.box(bounds=[[x0, y0, z_lo - 10.0], [x1, y1, spine_top_z_mm]])
        cutters.append(box)
    return difference(skull, *cutters)


def _face_and_mandible_mm(lm: Mapping[str, np.ndarray], ear: np.ndarray) -> list[trimesh.Trimesh]:
    """Midface (orbits, maxilla, zygomatic arches) and the mandible (rami, bodies, symphysis).

    Points not given as landmarks are placed from nasion, menton, gonion, porion and the ear canal
    by typical adult proportions; only nasion, menton and the gonions are matched exactly.  The
    mandible is built as separate rami and bodies so the oral cavity and pharynx stay open.
    """
    nasion, menton = lm["nasion"], lm["menton"]
    po_y = float(lm["porion_left"][1])
    go_l, go_r = lm["gonion_left"], lm["gonion_right"]
    h = float(nasion[2] - menton[2])

    def ball(centre_mm: np.ndarray, radius_mm: float) -> np.ndarray:
        return ellipsoid_points_mm(centre_mm, np.diag([radius_mm] * 3), 10, 5)

    # Midface: orbital margins, zygomatic bodies and the maxilla with its alveolar arch.
    midline = [nasion,
               nasion + np.array([-2.0, 0.0, -0.42 * h]),    # anterior nasal spine
               nasion + np.array([-5.0, 0.0, -0.56 * h]),    # prosthion
               nasion + np.array([-50.0, 0.0, 0.1 * h])]     # sphenoid body
    lateral = []
    for sgn in (1.0, -1.0):
        lateral += [nasion + np.array([-16.0, sgn * 0.78 * po_y, -6.0]),      # lateral orbital rim
                    nasion + np.array([-28.0, sgn * 0.85 * po_y, -0.32 * h]),  # zygomatic body
                    nasion + np.array([-6.0, sgn * 0.5 * po_y, -0.26 * h]),   # infraorbital rim
                    nasion + np.array([-12.0, sgn * 0.28 * po_y, -0.54 * h]),  # canine
                    nasion + np.array([-45.0, sgn * 0.48 * po_y, -0.55 * h]),  # maxillary molars
                    nasion + np.array([-55.0, sgn * 0.25 * po_y, -0.44 * h]),  # pterygoid plates
                    nasion + np.array([-55.0, sgn * 0.45 * po_y, -0.05 * h])]  # behind the orbit
    parts = [hull(np.array(midline + lateral))]
    for sgn in (1.0, -1.0):
        zygion = np.array([ear[0] + 0.35 * (nasion[0] - ear[0]), sgn * 1.02 * po_y, ear[2] - 5.0])
        root = np.array([ear[0] + 10.0, sgn * 0.93 * po_y, ear[2] - 2.0])
        parts.append(hull(ball(zygion, 4.0), ball(root, 4.0)))

    for go, sgn in ((go_l, 1.0), (go_r, -1.0)):
        # Angle of the mandible: a 5 mm ball whose surface passes through gonion.
        angle = go + 5.0 * unit(np.array([1.0, 0.0, 1.0]))
        condyle = np.array([ear[0] + 12.0, sgn * 0.8 * po_y, ear[2] - 5.0])
        coronoid = np.array([ear[0] + 35.0, go[1] - sgn * 2.0, ear[2] - 12.0])
        head = ellipsoid_points_mm(condyle, np.diag([5.0, 9.0, 4.5]), 12, 6)
        ramus_front = go + np.array([26.0, -sgn * 2.0, 12.0])
        parts.append(hull(head, ball(coronoid, 3.0), ball(angle, 5.0), ball(ramus_front, 4.0)))
        mental = menton + np.array([-10.0, sgn * 0.45 * abs(go[1]), 4.0])
        alveolar_post = go + np.array([18.0, -sgn * 3.0, 22.0])
        alveolar_ant = menton + np.array([-2.0, sgn * 0.4 * abs(go[1]), 30.0])
        parts.append(hull(ball(angle, 5.0), ball(mental, 5.0), ball(alveolar_post, 4.0),
                           ball(alveolar_ant, 4.0)))
    chin = menton + np.array([0.0, 0.0, 6.0])
    parts.append(hull(ball(chin, 6.0), ball(menton + np.array([2.0, 0.0, 28.0]), 4.5),
                       ball(menton + np.array([-9.0, 0.43 * abs(go_l[1]), 4.0]), 5.0),
                       ball(menton + np.array([-9.0, -0.43 * abs(go_r[1]), 4.0]), 5.0)))
    return parts


def _spine_clearance_mm(segments: Mapping) -> tuple[np.ndarray, float] | tuple[None, None]:
    """Horizontal footprint of C1 and C2 and the top of C1's superior facets, in the skull frame.

    Footprint (x_min, x_max, y_min, y_max), grown by 2 mm, and the height of the higher C1
    superior facet plus 0.5 mm: the skull must leave that region to the upper cervical spine.
    """
    if not all(s in segments for s in ("C1", "C2", "skull")):
        return None, None
    c1 = landmarks_in_frame_mm(segments, "C1", "skull")
    c2 = landmarks_in_frame_mm(segments, "C2", "skull")
    pts = np.array(list(c1.values()) + list(c2.values()))
    footprint = np.array([pts[:, 0].min() - 2.0, pts[:, 0].max() + 2.0,
                          pts[:, 1].min() - 2.0, pts[:, 1].max() + 2.0])
    top = max(float(c1["facet_sup_left"][2]), float(c1["facet_sup_right"][2])) + 0.5
    return footprint, top


# --------------------------------------------------------------------------------------------
# Public API
# --------------------------------------------------------------------------------------------

def build_bone_meshes(segments: dict) -> dict[str, trimesh.Trimesh]:
    """One closed bone mesh per segment, in metres, in that segment's frame.

    ``segments`` is the ``segments`` mapping of models/anatomy/segments.yaml (landmarks in mm in
    each segment's frame).  Returns ``{name: mesh}`` for every segment present among T1, C7-C3
    (typical vertebrae), C2 (axis), C1 (atlas) and skull.  Every mesh is watertight, manifold
    and positively oriented.  The skull is kept clear of C1 and C2 in the neutral posture.
    """
    meshes_mm: dict[str, trimesh.Trimesh] = {}
    for name in SEGMENTS:
        if name not in segments:
            continue
        lm = _landmarks_mm(segments[name])
        if name == "C1":
            meshes_mm[name] = _atlas_mm(lm)
        elif name == "skull":
            footprint, top = _spine_clearance_mm(segments)
            meshes_mm[name] = _skull_mm(lm, footprint, top)
        else:
            # A body pitched within its own frame (T1: the T1 slope) is built upright in the
            # body's frame, then pitched back.
            tilt = np.radians(float(segments[name].get("body_tilt_deg", 0.0)))
            c, s_ = np.cos(tilt), np.sin(tilt)
            pitch = np.array([[c, 0.0, s_], [0.0, 1.0, 0.0], [-s_, 0.0, c]])
            upright = {k: pitch.T @ v for k, v in lm.items()}
            mesh = _vertebra_mm(name, upright)
            transform = np.eye(4)
            transform[:3, :3] = pitch
            mesh.apply_transform(transform)
            meshes_mm[name] = mesh
    out: dict[str, trimesh.Trimesh] = {}
    for name, mesh in meshes_mm.items():
        mesh = tidy_mm(mesh)
        mesh.apply_scale(M_PER_MM)
        _check_closed_volume(name, mesh)
        out[name] = mesh
    return out


def _check_closed_volume(name: str, mesh_m: trimesh.Trimesh) -> None:
    """Raise unless the mesh is a closed, positive volume that survives a round trip via STL.

    STL keeps single-precision coordinates and loaders weld vertices closer than ~1e-8 m, so
    vertices that close would change the mesh's topology on reading it back.
    """
    if not (mesh_m.is_watertight and mesh_m.is_winding_consistent and mesh_m.volume > 0.0):
        raise RuntimeError(f"bone mesh of {name} is not a closed positive volume")
    gap_m = cKDTree(mesh_m.vertices).query(mesh_m.vertices, k=2)[0][:, 1].min()
    if gap_m < _MIN_VERTEX_GAP_M:
        raise RuntimeError(f"bone mesh of {name} has vertices {gap_m:.1e} m apart")


def surface_deviation_m(mesh_a: trimesh.Trimesh, mesh_b: trimesh.Trimesh,
                        samples: int = 1000, seed: int = 0) -> float:
    """Two-way nearest-surface distance between two meshes (m): a sampled Hausdorff distance.

    Every vertex of each mesh and ``samples`` points drawn uniformly by area on its surface
    (reproducible by ``seed``) are measured to the nearest point of the other surface; the
    largest distance over both directions is returned.  It is near zero for the same surface
    however it is triangulated (the chordal error of the two tessellations, here < 0.01 mm) and
    at least the displacement of any vertex or face that moved.  Both meshes in the same frame
    and unit (metres here).
    """
    # Measured in millimetres: trimesh before 5.2.4 classifies a point against a triangle's
    # regions with an absolute 1e-12 tolerance on squared lengths, which in metres misplaces
    # points on shared edges by up to 0.2 mm.
    worst_mm = 0.0
    streams = np.random.SeedSequence(seed).generate_state(2)
    meshes_mm = [mesh.copy() for mesh in (mesh_a, mesh_b)]
    for mesh in meshes_mm:
        mesh.apply_scale(1.0 / M_PER_MM)
    for (source, target), stream in zip((meshes_mm, meshes_mm[::-1]), streams):
        drawn, _ = trimesh.sample.sample_surface(source, samples, seed=int(stream))
        _, distance_mm, _ = trimesh.proximity.closest_point(target,
                                                            np.vstack([source.vertices, drawn]))
        worst_mm = max(worst_mm, float(np.max(distance_mm)))
    return worst_mm * M_PER_MM
