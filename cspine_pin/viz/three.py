"""three.js objects and meshcat commands that ``meshcat.geometry`` lacks, as meshcat lowers them.

meshcat sends a scene as msgpack commands whose objects are three.js JSON (format 4.5).  The viewer
needs a few things meshcat's Python classes do not make: a group of tubes sharing one material (an
element's via-point polyline, recoloured by one animation track), arrows, a textured plane, and
animation tracks as flat typed arrays (``times``/``values``, which ``THREE.KeyframeTrack.parse``
reads as they are) instead of meshcat's per-key dictionaries, about ten times smaller.
"""

from __future__ import annotations

import base64
import uuid
from typing import Any, Sequence

import numpy as np
import umsgpack

#: msgpack extension code meshcat's viewer decodes as a Float32Array.
FLOAT32_EXT = 0x17
#: Sides of a tube's cross-section: a hexagon reads as round at a millimetre's width.
TUBE_SIDES = 6


def _uuid() -> str:
    return str(uuid.uuid4())


def float32_array(values: np.ndarray) -> umsgpack.Ext:
    """A flat Float32Array for the viewer (C order)."""
    return umsgpack.Ext(FLOAT32_EXT, np.ascontiguousarray(values, dtype=np.float32).tobytes())


def matrix_list(transform: np.ndarray) -> list[float]:
    """A 4 × 4 transform as three.js's column-major list."""
    return [float(x) for x in np.asarray(transform, dtype=float).T.ravel()]


def quaternion_y_to(direction: np.ndarray) -> np.ndarray:
    """(..., 4) quaternions (x, y, z, w) turning +y onto the unit vectors ``direction`` (..., 3).

    q = normalise(ŷ × u, 1 + ŷ · u); for u = −ŷ, a half turn about x.
    """
    u = np.asarray(direction, dtype=float)
    q = np.stack([u[..., 2], np.zeros(u.shape[:-1]), -u[..., 0], 1.0 + u[..., 1]], axis=-1)
    norm = np.linalg.norm(q, axis=-1, keepdims=True)
    flipped = norm[..., 0] < 1e-9
    q[flipped] = (1.0, 0.0, 0.0, 0.0)
    norm[flipped] = 1.0
    return q / norm


def segment_placements(a: np.ndarray, b: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Position (midpoint), quaternion and scale (1, length, 1) that put a unit tube along +y
    (three.js's cylinder: height 1, centred) from points ``a`` to ``b`` (..., 3), in m."""
    delta = b - a
    length = np.linalg.norm(delta, axis=-1)
    safe = np.where(length > 1e-12, length, 1.0)
    quaternion = quaternion_y_to(delta / safe[..., None])
    scale = np.ones(a.shape)
    scale[..., 1] = np.maximum(length, 1e-9)
    return 0.5 * (a + b), quaternion, scale


def compose(position: np.ndarray, quaternion: np.ndarray, scale: np.ndarray) -> np.ndarray:
    """The 4 × 4 transform T(position) R(quaternion x, y, z, w) S(scale)."""
    x, y, z, w = quaternion
    rotation = np.array([[1 - 2 * (y * y + z * z), 2 * (x * y - z * w), 2 * (x * z + y * w)],
                         [2 * (x * y + z * w), 1 - 2 * (x * x + z * z), 2 * (y * z - x * w)],
                         [2 * (x * z - y * w), 2 * (y * z + x * w), 1 - 2 * (x * x + y * y)]])
    out = np.eye(4)
    out[:3, :3] = rotation * np.asarray(scale)[None, :]
    out[:3, 3] = position
    return out


def basic_material(rgb_int: int, **properties: Any) -> dict:
    """An unlit material: its pixels are its colour (the legend's colours, read back by the tests)."""
    return {"uuid": _uuid(), "type": "MeshBasicMaterial", "color": int(rgb_int), **properties}


class ObjectJson:
    """A three.js object (JSON 4.5) that meshcat's ``set_object`` carries as it is."""

    def __init__(self, obj: dict, geometries: Sequence[dict] = (), materials: Sequence[dict] = (),
                 textures: Sequence[dict] = (), images: Sequence[dict] = ()) -> None:
        self.data = {"metadata": {"version": 4.5, "type": "Object"}, "object": obj,
                     "geometries": list(geometries), "materials": list(materials)}
        if textures:
            self.data["textures"] = list(textures)
        if images:
            self.data["images"] = list(images)

    def lower(self) -> dict:
        return self.data


class SetObjectJson:
    """meshcat's ``set_object`` command for an :class:`ObjectJson` at ``path`` ("/meshcat/...")."""

    def __init__(self, obj: ObjectJson, path: str) -> None:
        self.obj, self.path = obj, path

    def lower(self) -> dict:
        return {"type": "set_object", "object": self.obj.lower(), "path": self.path}


def tube_polyline(name: str, points_m: np.ndarray, radius_m: float, rgb_int: int) -> ObjectJson:
    """A via-point polyline as a group of tubes ``s0``, ``s1``, ... (one per segment), one geometry
    and one material shared: recolouring ``s0.material`` recolours the element."""
    geometry = {"uuid": _uuid(), "type": "CylinderGeometry", "radiusTop": radius_m, "radiusBottom": radius_m,
                "height": 1.0, "radialSegments": TUBE_SIDES, "heightSegments": 1, "openEnded": True}
    material = basic_material(rgb_int)
    position, quaternion, scale = segment_placements(points_m[:-1], points_m[1:])
    children = [{"uuid": _uuid(), "type": "Mesh", "name": f"s{k}", "geometry": geometry["uuid"],
                 "material": material["uuid"], "matrix": matrix_list(compose(position[k], quaternion[k], scale[k]))}
                for k in range(len(position))]
    return ObjectJson({"uuid": _uuid(), "type": "Group", "name": name, "children": children,
                       "matrix": matrix_list(np.eye(4))}, [geometry], [material])


def sphere(name: str, radius_m: float, rgb_int: int, position_m: np.ndarray) -> ObjectJson:
    geometry = {"uuid": _uuid(), "type": "SphereGeometry", "radius": radius_m, "widthSegments": 16,
                "heightSegments": 10}
    material = basic_material(rgb_int)
    transform = np.eye(4)
    transform[:3, 3] = position_m
    return ObjectJson({"uuid": _uuid(), "type": "Mesh", "name": name, "geometry": geometry["uuid"],
                       "material": material["uuid"], "matrix": matrix_list(transform)}, [geometry], [material])


def arrow_mesh(shaft_radius_m: float, head_radius_m: float, head_fraction: float = 0.25,
               sides: int = 8) -> tuple[np.ndarray, np.ndarray]:
    """Vertices (n, 3) and triangles (m, 3) of an arrow from the origin to (0, 1, 0): a prism shaft
    and a cone head over the last ``head_fraction``; its radii stay when it is scaled along y."""
    angle = 2 * np.pi * np.arange(sides) / sides
    ring = np.stack([np.cos(angle), np.zeros(sides), np.sin(angle)], axis=1)
    neck = 1.0 - head_fraction
    vertices = np.concatenate([shaft_radius_m * ring, shaft_radius_m * ring + [0, neck, 0],
                               head_radius_m * ring + [0, neck, 0], [[0, 1.0, 0], [0, 0, 0]]])
    k = np.arange(sides)
    n = (k + 1) % sides
    tip, base = 3 * sides, 3 * sides + 1
    faces = np.concatenate([np.stack([k, n, sides + k], 1), np.stack([n, sides + n, sides + k], 1),
                            np.stack([2 * sides + k, 2 * sides + n, np.full(sides, tip)], 1),
                            np.stack([2 * sides + n, 2 * sides + k, sides + n], 1),
                            np.stack([n, k, np.full(sides, base)], 1)])
    return vertices, faces


def triangle_mesh(name: str, vertices: np.ndarray, faces: np.ndarray, material: dict,
                  transform: np.ndarray | None = None, render_order: int = 0) -> ObjectJson:
    geometry = {"uuid": _uuid(), "type": "BufferGeometry", "data": {
        "attributes": {"position": {"itemSize": 3, "type": "Float32Array", "normalized": False,
                                    "array": float32_array(vertices)}},
        "index": {"itemSize": 1, "type": "Uint32Array", "normalized": False,
                  "array": umsgpack.Ext(0x16, np.ascontiguousarray(faces, dtype=np.uint32).tobytes())}}}
    obj = {"uuid": _uuid(), "type": "Mesh", "name": name, "geometry": geometry["uuid"], "material": material["uuid"],
           "matrix": matrix_list(np.eye(4) if transform is None else transform), "renderOrder": render_order}
    return ObjectJson(obj, [geometry], [material])


def image_plane(name: str, png: bytes, width_m: float, height_m: float, transform: np.ndarray) -> ObjectJson:
    """A plane showing a PNG, drawn over everything (a legend fixed to the camera)."""
    image = {"uuid": _uuid(), "url": "data:image/png;base64," + base64.b64encode(png).decode("ascii")}
    texture = {"uuid": _uuid(), "image": image["uuid"], "wrap": [1001, 1001], "repeat": [1, 1],
               "minFilter": 1006, "magFilter": 1006}
    material = basic_material(0xFFFFFF, map=texture["uuid"], transparent=True, depthTest=False, depthWrite=False)
    geometry = {"uuid": _uuid(), "type": "PlaneGeometry", "width": width_m, "height": height_m}
    obj = {"uuid": _uuid(), "type": "Mesh", "name": name, "geometry": geometry["uuid"], "material": material["uuid"],
           "matrix": matrix_list(transform), "renderOrder": 1000}
    return ObjectJson(obj, [geometry], [material], [texture], [image])


class Track:
    """One animation track: ``name`` ("s0.position", ".quaternion", ...), three.js ``kind`` ("vector",
    "quaternion", "color", "bool"), key times (s) and values (keys × width, or bools)."""

    def __init__(self, name: str, kind: str, times_s: np.ndarray, values) -> None:
        self.name, self.kind, self.times_s, self.values = name, kind, times_s, values

    def lower(self, times: umsgpack.Ext | None = None) -> dict:
        values = [bool(v) for v in self.values] if self.kind == "bool" else float32_array(self.values)
        return {"name": self.name, "type": self.kind, "times": times if times is not None else float32_array(self.times_s),
                "values": values}


class SetAnimationJson:
    """meshcat's ``set_animation`` command: one clip per scene path, all played together (fps 1:
    the key times are in seconds).  ``path`` is where a server keeps the command in its tree (the
    viewer ignores it): a node made after every animated object, so that a browser connecting
    later gets the objects before the animation that binds to them (meshcat's root, the default,
    comes first)."""

    def __init__(self, clips: dict[str, list[Track]], play: bool = True, path: str = "") -> None:
        self.clips, self.play, self.path = clips, play, path

    def lower(self) -> dict:
        animations = []
        shared: dict[bytes, umsgpack.Ext] = {}
        for path, tracks in self.clips.items():
            lowered = []
            for track in tracks:
                key = np.asarray(track.times_s, dtype=np.float32).tobytes()
                times = shared.setdefault(key, umsgpack.Ext(FLOAT32_EXT, key))   # packed once per time base
                lowered.append(track.lower(times))
            animations.append({"path": path, "clip": {"fps": 1, "name": "default", "tracks": lowered}})
        return {"type": "set_animation", "animations": animations,
                "options": {"play": self.play, "repetitions": 1}, "path": self.path}
