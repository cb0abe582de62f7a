"""Shape primitives for the bone meshes, in millimetres: rings, ellipsoids, hulls, swept bands, booleans.

Everything here works in the segment frame of the bone being built (x anterior, y left, z superior)
and in millimetres (names ending in ``_mm``).  Convex pieces are convex hulls of sampled rings and
ellipsoids; booleans are manifold3d's, through trimesh, so every result is a closed manifold.
"""

from __future__ import annotations

from collections.abc import Sequence

import manifold3d
import numpy as np
import trimesh

# Points of a ring: a multiple of 4, so that a ring has vertices exactly at its four extreme
# points, where the landmarks lie.
RING_POINTS = 28
# Clean-up after booleans: surfaces may move by at most this much (mm) to drop tiny edges.
TIDY_TOLERANCE_MM = 0.01


def unit(v: np.ndarray) -> np.ndarray:
    return v / np.linalg.norm(v)


def ring_mm(centre_mm: np.ndarray, half_u_mm: np.ndarray, half_v_mm: np.ndarray,
            n: int = RING_POINTS, exponent: float = 2.0) -> np.ndarray:
    """``n`` points of the superellipse ``centre + u c(t) + v s(t)`` (exponent 2: an ellipse).

    ``half_u_mm`` and ``half_v_mm`` are the semi-axis vectors; the first point is ``centre + u``.
    """
    t = 2.0 * np.pi * np.arange(n) / n
    c, s = np.cos(t), np.sin(t)
    c = np.sign(c) * np.abs(c) ** (2.0 / exponent)
    s = np.sign(s) * np.abs(s) ** (2.0 / exponent)
    return centre_mm + np.outer(c, half_u_mm) + np.outer(s, half_v_mm)


def ellipsoid_points_mm(centre_mm: np.ndarray, semi_axes_mm: Sequence[np.ndarray],
                        n_lon: int = 16, n_lat: int = 8) -> np.ndarray:
    """Points of an ellipsoid with semi-axis vectors ``(a, b, c)``, poles at ``centre +/- c``."""
    a, b, c = (np.asarray(x, dtype=float) for x in semi_axes_mm)
    pts = [centre_mm + c, centre_mm - c]
    for i in range(1, n_lat):
        phi = np.pi * i / n_lat - np.pi / 2.0
        for j in range(n_lon):
            lam = 2.0 * np.pi * j / n_lon
            pts.append(centre_mm + np.cos(phi) * (np.cos(lam) * a + np.sin(lam) * b)
                       + np.sin(phi) * c)
    return np.array(pts)


def hull(*point_sets_mm: np.ndarray) -> trimesh.Trimesh:
    """Convex hull of the union of the given point sets."""
    return trimesh.convex.convex_hull(np.vstack(point_sets_mm))


def sweep(sections_mm: Sequence[np.ndarray], closed: bool) -> trimesh.Trimesh:
    """Tube through cross-sections of equal point count, in order; capped at the ends if open.

    The sections must be convex planar polygons that do not cut one another (true for sections
    placed along the outward normals of a convex curve, which is how the callers use it).
    """
    k, m = len(sections_mm[0]), len(sections_mm)
    vertices = np.vstack(sections_mm)
    faces = []
    for i in range(m if closed else m - 1):
        j = (i + 1) % m
        for a in range(k):
            b = (a + 1) % k
            faces += [[i * k + a, i * k + b, j * k + b], [i * k + a, j * k + b, j * k + a]]
    if not closed:
        last = (m - 1) * k
        for a in range(1, k - 1):
            faces.append([0, a + 1, a])
            faces.append([last, last + a, last + a + 1])
    mesh = trimesh.Trimesh(vertices, np.array(faces), process=False)
    if mesh.volume < 0.0:
        mesh.invert()
    return mesh


def octagon_section_mm(origin_mm: np.ndarray, radial: np.ndarray, r0_mm: float, r1_mm: float,
                       z0_mm: float, z1_mm: float, chamfer: float = 0.28) -> np.ndarray:
    """Chamfered rectangle in the vertical plane through ``origin`` along the unit ``radial``.

    Spans ``r0..r1`` along ``radial`` and absolute heights ``z0..z1``; ``chamfer`` is the corner
    cut as a fraction of the smaller side.  Points run around the section in a fixed order.
    """
    c = chamfer * min(r1_mm - r0_mm, z1_mm - z0_mm)
    rz = [(r0_mm + c, z0_mm), (r1_mm - c, z0_mm), (r1_mm, z0_mm + c), (r1_mm, z1_mm - c),
          (r1_mm - c, z1_mm), (r0_mm + c, z1_mm), (r0_mm, z1_mm - c), (r0_mm, z0_mm + c)]
    base = np.array([origin_mm[0], origin_mm[1], 0.0])
    return np.array([base + r * radial + np.array([0.0, 0.0, z]) for r, z in rz])


def elliptic_cylinder_mm(centre_xy_mm: np.ndarray, half_x_mm: float, half_y_mm: float,
                         z0_mm: float, z1_mm: float, n: int = RING_POINTS) -> trimesh.Trimesh:
    """Vertical elliptic cylinder (axis along the segment's z) from ``z0`` to ``z1``."""
    ex, ey = np.array([half_x_mm, 0.0, 0.0]), np.array([0.0, half_y_mm, 0.0])
    lo = ring_mm(np.array([centre_xy_mm[0], centre_xy_mm[1], z0_mm]), ex, ey, n)
    hi = ring_mm(np.array([centre_xy_mm[0], centre_xy_mm[1], z1_mm]), ex, ey, n)
    return hull(lo, hi)


def union(meshes: Sequence[trimesh.Trimesh]) -> trimesh.Trimesh:
    return trimesh.boolean.union(list(meshes), engine="manifold")


def difference(mesh: trimesh.Trimesh, *cutters: trimesh.Trimesh) -> trimesh.Trimesh:
    return trimesh.boolean.difference([mesh, *cutters], engine="manifold")


def tidy_mm(mesh: trimesh.Trimesh) -> trimesh.Trimesh:
    """Collapse the sub-micrometre edges and slivers that booleans of near-touching parts leave.

    Manifold's simplification keeps the mesh manifold and moves no surface by more than
    ``TIDY_TOLERANCE_MM``.
    """
    solid = manifold3d.Manifold(mesh=manifold3d.Mesh(
        vert_properties=np.asarray(mesh.vertices, dtype=np.float32),
        tri_verts=np.asarray(mesh.faces, dtype=np.uint32)))
    out = solid.simplify(TIDY_TOLERANCE_MM).to_mesh()
    return trimesh.Trimesh(out.vert_properties[:, :3], out.tri_verts, process=False)


def facet_disc_mm(centre_mm: np.ndarray, inclination_deg: float, half_length_mm: float,
                  half_width_mm: float, roll_deg: float = 0.0) -> np.ndarray:
    """Elliptic disc of a facet surface.

    The disc rises anteriorly at ``inclination_deg`` to the segment's x axis and is rolled by
    ``roll_deg`` about that slope direction (positive: its left edge up).
    """
    a = np.radians(inclination_deg)
    slope = np.array([np.cos(a), 0.0, np.sin(a)])
    lateral = rotation_about(slope, roll_deg) @ np.array([0.0, 1.0, 0.0])
    return ring_mm(centre_mm, half_length_mm * slope, half_width_mm * lateral, 16)


def rotation_about(axis: np.ndarray, deg: float) -> np.ndarray:
    """Rotation matrix about the unit ``axis`` by ``deg`` (Rodrigues)."""
    k = unit(axis)
    kx = np.array([[0.0, -k[2], k[1]], [k[2], 0.0, -k[0]], [-k[1], k[0], 0.0]])
    t = np.radians(deg)
    return np.eye(3) + np.sin(t) * kx + (1.0 - np.cos(t)) * kx @ kx


def strut_mm(p0_mm: np.ndarray, p1_mm: np.ndarray, half_h0_mm: float, half_w0_mm: float,
             half_h1_mm: float, half_w1_mm: float) -> trimesh.Trimesh:
    """Tapered strut from ``p0`` to ``p1``: hull of two end ellipses normal to the strut.

    ``half_h`` is the semi-axis closest to the segment's z, ``half_w`` the horizontal one.
    """
    d = unit(p1_mm - p0_mm)
    up = np.array([0.0, 0.0, 1.0]) if abs(d[2]) < 0.9 else np.array([1.0, 0.0, 0.0])
    w = unit(np.cross(d, up))
    h = np.cross(w, d)
    return hull(ring_mm(p0_mm, half_h0_mm * h, half_w0_mm * w, 16),
                 ring_mm(p1_mm, half_h1_mm * h, half_w1_mm * w, 16))


def tip_ellipsoid_points_mm(tip_mm: np.ndarray, direction: np.ndarray, half_d_mm: float,
                            half_y_mm: float, half_v_mm: float) -> np.ndarray:
    """Points of an ellipsoid whose extreme point along ``direction`` is ``tip_mm``."""
    d = unit(direction)
    y = np.array([0.0, 1.0, 0.0])
    v = unit(np.cross(d, y))
    y = np.cross(v, d)
    return ellipsoid_points_mm(tip_mm - half_d_mm * d, (half_v_mm * v, half_y_mm * y, half_d_mm * d),
                                12, 6)
