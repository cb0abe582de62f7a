"""Bone meshes in models/meshes/: closed volumes, reproducible from segments.yaml, placed by the
landmarks (bodies full, canals and foramina empty, skull clear of the upper cervical spine).

Meshes are in metres in their segment frames; landmarks are in millimetres in the same frames.
Inside/outside uses trimesh's signed distance (positive inside).
"""

from __future__ import annotations

import copy
import importlib.util
import itertools
from pathlib import Path

import numpy as np
import pytest
import trimesh
import yaml

from cspine_pin.anatomy.authoring.meshes import (M_PER_MM, SEGMENTS, TYPICAL_VERTEBRAE, build_bone_meshes,
                               landmarks_in_frame_mm, segment_pose_in_frame, surface_deviation_m)

ROOT = Path(__file__).resolve().parents[1]
SEGMENTS_YAML = ROOT / "models" / "anatomy" / "segments.yaml"
MESH_DIR = ROOT / "models" / "meshes"
VERTEBRAE_WITH_BODY = (*TYPICAL_VERTEBRAE, "C2")
NEIGHBOURS = [("T1", "C7"), ("C7", "C6"), ("C6", "C5"), ("C5", "C4"), ("C4", "C3"),
              ("C3", "C2"), ("C2", "C1"), ("C1", "skull"), ("C2", "skull")]
# The same solid triangulated by another trimesh/manifold3d release lies within 0.01 mm of the
# committed surface (measured: 0.003-0.009 mm with trimesh 5.2 / manifold3d 4.0 against meshes
# made with older releases); a landmark moved by 0.2 mm moves the surface by about that much.
SURFACE_TOLERANCE_M = 0.05 * M_PER_MM
BOUNDS_TOLERANCE_M = 0.01 * M_PER_MM
VOLUME_RTOL = 1e-3


@pytest.fixture(scope="module")
def segments() -> dict:
    return yaml.safe_load(SEGMENTS_YAML.read_text())["segments"]


@pytest.fixture(scope="module")
def committed() -> dict[str, trimesh.Trimesh]:
    return {name: trimesh.load(MESH_DIR / f"{name}.stl", force="mesh") for name in SEGMENTS}


@pytest.fixture(scope="module")
def regenerated(segments) -> dict[str, trimesh.Trimesh]:
    return build_bone_meshes(segments)


def landmarks_m(segments: dict, name: str) -> dict[str, np.ndarray]:
    return {k: np.asarray(v, dtype=float) * M_PER_MM
            for k, v in segments[name]["landmarks_mm"].items()}


def signed_distance_m(mesh: trimesh.Trimesh, points_m) -> np.ndarray:
    return trimesh.proximity.signed_distance(mesh, np.atleast_2d(points_m))


@pytest.mark.parametrize("name", SEGMENTS)
def test_committed_mesh_is_closed_volume(committed, name):
    mesh = committed[name]
    assert mesh.is_watertight
    assert mesh.is_winding_consistent
    assert mesh.is_volume
    assert mesh.volume > 0.0


def mesh_mismatches(committed: trimesh.Trimesh, regenerated: trimesh.Trimesh) -> list[str]:
    """What differs between two meshes of one bone beyond the triangulation (empty: the same)."""
    problems = []
    bounds_m = float(np.max(np.abs(committed.bounds - regenerated.bounds)))
    if bounds_m > BOUNDS_TOLERANCE_M:
        problems.append(f"bounds differ by {bounds_m / M_PER_MM:.3f} mm")
    volume_ratio = regenerated.volume / committed.volume
    if abs(volume_ratio - 1.0) > VOLUME_RTOL:
        problems.append(f"volume ratio {volume_ratio:.5f}")
    deviation_m = surface_deviation_m(committed, regenerated)
    if deviation_m > SURFACE_TOLERANCE_M:
        problems.append(f"surfaces {deviation_m / M_PER_MM:.3f} mm apart")
    return problems


@pytest.mark.parametrize("name", SEGMENTS)
def test_committed_mesh_matches_segments_yaml(committed, regenerated, name):
    """Rerun scripts/make_meshes.py if this fails after segments.yaml changed.

    The comparison is geometric (bounds, volume, two-way surface distance), not the vertex
    count: another trimesh or manifold3d release triangulates the same solid differently."""
    assert mesh_mismatches(committed[name], regenerated[name]) == []


def test_a_moved_landmark_fails_the_mesh_comparison(segments, committed):
    """The geometric comparison still catches a changed segments.yaml: C4's left transverse
    process tip moved 0.2 mm laterally, everything else as committed."""
    changed = copy.deepcopy(segments)
    tip_mm = changed["C4"]["landmarks_mm"]["tp_left"]
    changed["C4"]["landmarks_mm"]["tp_left"] = [tip_mm[0], tip_mm[1] + 0.2, tip_mm[2]]
    rebuilt = build_bone_meshes({"C4": changed["C4"]})
    problems = mesh_mismatches(committed["C4"], rebuilt["C4"])
    assert any("surfaces" in p for p in problems), problems
    deviation_mm = surface_deviation_m(committed["C4"], rebuilt["C4"]) / M_PER_MM
    assert 0.1 < deviation_mm < 0.3


def test_surface_deviation_is_zero_for_a_retriangulated_mesh_and_sees_a_shift(committed):
    """The same surface with every triangle split in four is 0 apart; shifted by 0.1 mm, 0.1."""
    mesh = committed["C5"]
    vertices, faces = trimesh.remesh.subdivide(mesh.vertices, mesh.faces)
    finer = trimesh.Trimesh(vertices, faces)
    assert len(finer.vertices) > 3 * len(mesh.vertices)
    assert surface_deviation_m(mesh, finer) < 1e-9
    shifted = mesh.copy()
    shifted.apply_translation([0.0, 0.0, 0.1 * M_PER_MM])
    assert surface_deviation_m(mesh, shifted) == pytest.approx(0.1 * M_PER_MM, rel=0.05)


@pytest.mark.parametrize("name", SEGMENTS)
def test_meshes_are_modest(committed, name):
    assert len(committed[name].faces) <= 4000


@pytest.mark.parametrize("name", VERTEBRAE_WITH_BODY)
def test_body_landmarks_inside(segments, committed, name):
    lm = landmarks_m(segments, name)
    body = {k: v for k, v in lm.items() if k.startswith("body_")}
    centre = np.mean(list(body.values()), axis=0)
    inner = [p + 1e-3 * (centre - p) / np.linalg.norm(centre - p) for p in body.values()]
    depth = signed_distance_m(committed[name], inner)
    assert np.all(depth > 0.0), dict(zip(body, depth))


@pytest.mark.parametrize("name", VERTEBRAE_WITH_BODY)
def test_spinal_canal_empty(segments, committed, name):
    lm = landmarks_m(segments, name)
    canal = np.array([lm[f"canal_{s}"] for s in ("ant", "post", "left", "right")])
    centre = canal.mean(axis=0)
    assert signed_distance_m(committed[name], centre)[0] < 0.0
    # Points 1 mm inside the canal wall are empty too: the bone rings the canal.
    inner = [p + 1e-3 * (centre - p) / np.linalg.norm(centre - p) for p in canal]
    assert np.all(signed_distance_m(committed[name], inner) < 0.0)


@pytest.mark.parametrize("name", (*VERTEBRAE_WITH_BODY, "C1"))
def test_transverse_processes_set_the_width(segments, committed, name):
    lm = landmarks_m(segments, name)
    span = np.linalg.norm(lm["tp_left"] - lm["tp_right"])
    assert abs(committed[name].extents[1] - span) <= 0.1 * span


def test_atlas_foramen_open(segments, committed):
    lm = landmarks_m(segments, "C1")
    centre = np.mean([lm[f"foramen_{s}"] for s in ("ant", "post", "left", "right")], axis=0)
    assert signed_distance_m(committed["C1"], centre)[0] < 0.0


def test_dens_passes_through_the_atlas(segments, committed):
    dens = landmarks_in_frame_mm(segments, "C2", "C1")
    points_m = np.array([dens[k] for k in ("dens_ant", "dens_post", "dens_left", "dens_right",
                                           "dens_tip")]) * M_PER_MM
    assert np.all(signed_distance_m(committed["C1"], points_m) < 0.0)


def test_skull_contains_centre_of_mass(segments, committed):
    assert signed_distance_m(committed["skull"], landmarks_m(segments, "skull")["com"])[0] > 0.0


def test_skull_stays_above_the_atlas_over_the_upper_spine(segments, committed):
    """Over the horizontal footprint of C1 and C2 the skull's lowest point is above C1's
    superior facets.  (The mandible reaches lower, in front of and beside that footprint.)"""
    c1 = landmarks_in_frame_mm(segments, "C1", "skull")
    c2 = landmarks_in_frame_mm(segments, "C2", "skull")
    pts_m = np.array(list(c1.values()) + list(c2.values())) * M_PER_MM
    skull = committed["skull"]
    z0, z1 = skull.bounds[:, 2]
    prism = trimesh.creation.box(bounds=[[*pts_m[:, :2].min(axis=0), z0 - 0.01],
                                         [*pts_m[:, :2].max(axis=0), z1 + 0.01]])
    over_spine = trimesh.boolean.intersection([skull, prism], engine="manifold")
    facet_top_m = max(c1["facet_sup_left"][2], c1["facet_sup_right"][2]) * M_PER_MM
    assert over_spine.volume > 0.0
    assert over_spine.bounds[0, 2] > facet_top_m


def test_foramen_magnum_open(segments, committed):
    lm = landmarks_m(segments, "skull")
    along = [lm["basion"] + s * (lm["opisthion"] - lm["basion"]) for s in np.linspace(0.1, 0.9, 5)]
    points_m = [p + np.array([0.0, 0.0, dz]) for p in along for dz in (-1e-3, 3e-3)]
    assert np.all(signed_distance_m(committed["skull"], points_m) < 0.0)


@pytest.mark.parametrize("lower, upper", NEIGHBOURS)
def test_neighbours_do_not_overlap_in_neutral_posture(segments, committed, lower, upper):
    rot, origin_mm = segment_pose_in_frame(segments, upper, lower)
    pose = np.eye(4)
    pose[:3, :3], pose[:3, 3] = rot, origin_mm * M_PER_MM
    moved = committed[upper].copy()
    moved.apply_transform(pose)
    overlap = trimesh.boolean.intersection([committed[lower], moved], engine="manifold")
    assert overlap.volume < 1e-9     # 1 mm³


def test_landmark_frames_round_trip(segments):
    for a, b in itertools.permutations(("T1", "C4", "C1", "skull"), 2):
        r_ab, o_ab = segment_pose_in_frame(segments, a, b)
        r_ba, o_ba = segment_pose_in_frame(segments, b, a)
        np.testing.assert_allclose(r_ab @ r_ba, np.eye(3), atol=1e-12)
        np.testing.assert_allclose(o_ab + r_ab @ o_ba, np.zeros(3), atol=1e-9)


def test_make_meshes_check_reports_the_committed_meshes_current(capsys):
    """`python scripts/make_meshes.py --check` (the README's rebuild check) exits 0 and prints a
    surface distance under the tolerance for every bone, without writing."""
    spec = importlib.util.spec_from_file_location("make_meshes", ROOT / "scripts" / "make_meshes.py")
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    before = {p.name: p.stat().st_mtime_ns for p in MESH_DIR.glob("*.stl")}
    assert module.main(["--check"]) == 0
    rows = [line.split() for line in capsys.readouterr().out.splitlines()[1:]]
    assert [r[0] for r in rows] == list(SEGMENTS)
    assert all(0.0 <= float(r[-1]) < SURFACE_TOLERANCE_M / M_PER_MM for r in rows)
    assert {p.name: p.stat().st_mtime_ns for p in MESH_DIR.glob("*.stl")} == before
