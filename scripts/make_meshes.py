"""Write models/meshes/<segment>.stl (binary STL, metres, segment frames) from segments.yaml.

The bone shapes come from cspine_pin.anatomy.authoring.meshes.build_bone_meshes, placed by the landmarks that
scripts/author_segments.py wrote into models/anatomy/segments.yaml.  Rerun after that file
changes (tests/test_meshes.py checks that the committed meshes match it, by geometry):

    python scripts/make_meshes.py            # rewrites models/meshes/*.stl
    python scripts/make_meshes.py --check    # how far the committed meshes are from a rebuild

Another trimesh or manifold3d release triangulates the same solids differently (other vertex
counts, surfaces within 0.01 mm), so a rebuild changes the STL files without changing the bones;
rebuild when segments.yaml changes, not when a library does.
"""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

import trimesh
import yaml

from cspine_pin.anatomy.authoring.meshes import M_PER_MM, build_bone_meshes, surface_deviation_m

ROOT = Path(__file__).resolve().parents[1]
SEGMENTS_YAML = ROOT / "models" / "anatomy" / "segments.yaml"
MESH_DIR = ROOT / "models" / "meshes"
# tests/test_meshes.py's tolerance on the surface distance
CHECK_TOLERANCE_MM = 0.05


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--check", action="store_true",
                        help="compare the committed meshes with a rebuild instead of writing; "
                             f"exit 1 if a surface is more than {CHECK_TOLERANCE_MM} mm off")
    args = parser.parse_args(argv)
    segments = yaml.safe_load(SEGMENTS_YAML.read_text())["segments"]
    meshes = build_bone_meshes(segments)
    if args.check:
        print(f"{'segment':8s} {'vertices':>17s} {'surface distance (mm)':>22s}")
        worst_mm = 0.0
        for name, mesh in meshes.items():
            stored = trimesh.load(MESH_DIR / f"{name}.stl", force="mesh")
            distance_mm = surface_deviation_m(stored, mesh) / M_PER_MM
            worst_mm = max(worst_mm, distance_mm)
            print(f"{name:8s} {len(stored.vertices):7d} -> {len(mesh.vertices):6d} "
                  f"{distance_mm:22.4f}")
        return 1 if worst_mm > CHECK_TOLERANCE_MM else 0
    MESH_DIR.mkdir(parents=True, exist_ok=True)
    print(f"{'segment':8s} {'faces':>6s} {'vertices':>8s}   extents x, y, z (mm)")
    for name, mesh in meshes.items():
        mesh.export(MESH_DIR / f"{name}.stl", file_type="stl")
        ext_mm = mesh.extents / M_PER_MM
        print(f"{name:8s} {len(mesh.faces):6d} {len(mesh.vertices):8d}   "
              f"{ext_mm[0]:6.1f} {ext_mm[1]:6.1f} {ext_mm[2]:6.1f}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
