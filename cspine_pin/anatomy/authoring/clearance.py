"""Do muscle and ligament paths stay out of the bones?  Checked with coal against the bone meshes.

A path segment that cuts through a vertebral body or the skull gives a line of action no muscle
has (de Jager's extensors cutting through the vertebrae in flexion, thesis §2.4).  Two checks,
in any posture:

* ``crossings``: each straight path segment, shortened by ``end_margin_m`` at both ends (its
  ends sit on bone surfaces by design), as a thin coal capsule against every bone mesh's BVH;
* ``embedded_points``: path points deeper than ``depth_m`` inside a bone (a BVH tests surfaces,
  so a segment wholly inside a bone is found here).
"""

from __future__ import annotations

import dataclasses

import coal
import numpy as np
import pinocchio as pin
import trimesh

from ..anatomy import SEGMENT_JOINT, Anatomy
from ...resources import meshes_dir
from ...model.scaling import SEGMENTS

_M_PER_MM = 1e-3


@dataclasses.dataclass(frozen=True)
class Crossing:
    """A path segment (``segment`` = index along the element's path) passing through ``bone``."""

    element: str
    segment: int
    bone: str


@dataclasses.dataclass(frozen=True)
class EmbeddedPoint:
    element: str
    point: int
    bone: str
    depth_mm: float


def _rotation_z_to(direction: np.ndarray) -> np.ndarray:
    """A rotation taking +z to the unit ``direction`` (capsules in coal lie along z)."""
    z = direction / np.linalg.norm(direction)
    helper = np.array([1.0, 0.0, 0.0]) if abs(z[0]) < 0.9 else np.array([0.0, 1.0, 0.0])
    x = np.cross(helper, z)
    x /= np.linalg.norm(x)
    return np.column_stack([x, np.cross(z, x), z])


class BoneClearance:
    """Bone meshes of an Anatomy's subject, scaled by its eq 3.1 factors, ready for coal queries."""

    def __init__(self, anatomy: Anatomy, capsule_radius_m: float = 2e-4) -> None:
        self.anatomy = anatomy
        self.model = anatomy.model
        self.data = self.model.createData()
        self.radius = capsule_radius_m
        # (joint id, BVH in metres, the mesh in millimetres for trimesh's distance queries)
        self.bones: dict[str, tuple[int, coal.BVHModelOBBRSS, trimesh.Trimesh]] = {}
        for seg in SEGMENTS:
            mesh = trimesh.load(meshes_dir() / f"{seg}.stl", force="mesh")
            mesh.apply_scale(anatomy.neck.scale_factors[seg])
            bvh = coal.BVHModelOBBRSS()
            bvh.beginModel(len(mesh.faces), len(mesh.vertices))
            bvh.addVertices(np.asarray(mesh.vertices, dtype=float))
            bvh.addTriangles(np.asarray(mesh.faces, dtype=np.int64))
            bvh.endModel()
            jid = 0 if SEGMENT_JOINT[seg] == "universe" else self.model.getJointId(SEGMENT_JOINT[seg])
            # trimesh before 5.2.4 places points against triangles with an absolute 1e-12
            # tolerance on squared lengths, up to 0.2 mm off in metres; exact in millimetres.
            mesh.apply_scale(1.0 / _M_PER_MM)
            self.bones[seg] = (jid, bvh, mesh)
        self._names = anatomy.paths.names
        self.path_data = anatomy.paths.create_data()
        ps = anatomy.paths
        self._seg_index = np.arange(len(ps.seg_a)) - ps.seg_start[ps.seg_path]

    def _placements(self, q: np.ndarray) -> dict[str, pin.SE3]:
        pin.forwardKinematics(self.model, self.data, q)
        return {seg: self.data.oMi[jid] for seg, (jid, _, _) in self.bones.items()}

    def crossings(self, q: np.ndarray, end_margin_m: float = 2e-3) -> list[Crossing]:
        """Path segments that pass through a bone in posture q (segments shorter than 2 margins skipped)."""
        ps = self.anatomy.paths
        p = ps.evaluate(self.path_data, q).points_world_m
        poses = self._placements(q)
        request, out = coal.CollisionRequest(), []
        for s, (a, b) in enumerate(zip(ps.seg_a, ps.seg_b)):
            d = p[b] - p[a]
            length = float(np.linalg.norm(d))
            if length <= 2 * end_margin_m:
                continue
            capsule = coal.Capsule(self.radius, length - 2 * end_margin_m)
            tf_cap = coal.Transform3s(_rotation_z_to(d), 0.5 * (p[a] + p[b]))
            for bone, (_, bvh, _) in self.bones.items():
                pose = poses[bone]
                result = coal.CollisionResult()
                if coal.collide(capsule, tf_cap, bvh, coal.Transform3s(pose.rotation, pose.translation),
                                request, result):
                    out.append(Crossing(self._names[ps.seg_path[s]], int(self._seg_index[s]), bone))
        return out

    def embedded_points(self, q: np.ndarray, depth_m: float = 1e-3) -> list[EmbeddedPoint]:
        """Path points more than ``depth_m`` inside a bone in posture q."""
        ps = self.anatomy.paths
        p = ps.evaluate(self.path_data, q).points_world_m
        poses = self._placements(q)
        owners: dict[int, tuple[str, int]] = {}
        for s in range(len(ps.seg_a)):
            name = self._names[ps.seg_path[s]]
            owners.setdefault(int(ps.seg_a[s]), (name, int(self._seg_index[s])))
            owners.setdefault(int(ps.seg_b[s]), (name, int(self._seg_index[s]) + 1))
        out = []
        for bone, (_, _, mesh) in self.bones.items():
            pose = poses[bone]
            local_mm = (p - pose.translation) @ pose.rotation / _M_PER_MM
            lo_mm, hi_mm = mesh.bounds
            depth_mm = depth_m / _M_PER_MM
            near = np.flatnonzero(np.all((local_mm > lo_mm - depth_mm)
                                         & (local_mm < hi_mm + depth_mm), axis=1))
            if not len(near):
                continue
            depth = trimesh.proximity.signed_distance(mesh, local_mm[near])     # mm, > 0 inside
            for i, dep in zip(near[depth > depth_mm], depth[depth > depth_mm]):
                name, k = owners[int(i)]
                out.append(EmbeddedPoint(name, k, bone, float(dep)))
        return out
