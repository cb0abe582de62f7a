"""The generated anatomy files are what their authoring scripts make from the current geometry.

Numbers are compared with a tolerance, not as text: the scripts run least-squares fits and
mesh queries whose last digits depend on the scipy, numpy, BLAS and trimesh releases.  The
tolerance (1e-4 mm, 1e-6 relative) is far below anything the files are used for and far above
that noise, so a changed script or geometry still fails.
"""

import importlib.util
import math
import re
import sys
from pathlib import Path

import pytest
import yaml

ROOT = Path(__file__).resolve().parents[1]
ANATOMY = ROOT / "models" / "anatomy"
ABS_TOL = 1e-4
REL_TOL = 1e-6
_NUMBER = re.compile(r"[-+]?(\d+\.\d*|\.\d+|\d+)([eE][-+]?\d+)?")


def differences(stored, fresh, where: str = "") -> list[str]:
    """Where two parsed YAML trees differ: structure, keys and text exactly, numbers within
    ABS_TOL or REL_TOL (whichever is looser)."""
    if isinstance(stored, bool) or isinstance(fresh, bool):
        return [] if stored == fresh else [f"{where}: {stored!r} != {fresh!r}"]
    if isinstance(stored, (int, float)) and isinstance(fresh, (int, float)):
        ok = math.isclose(stored, fresh, rel_tol=REL_TOL, abs_tol=ABS_TOL)
        return [] if ok else [f"{where}: {stored!r} != {fresh!r}"]
    if isinstance(stored, dict) and isinstance(fresh, dict):
        if list(stored) != list(fresh):
            return [f"{where}: keys {list(stored)} != {list(fresh)}"]
        return [d for k in stored for d in differences(stored[k], fresh[k], f"{where}/{k}")]
    if isinstance(stored, list) and isinstance(fresh, list):
        if len(stored) != len(fresh):
            return [f"{where}: {len(stored)} items != {len(fresh)}"]
        return [d for i, (a, b) in enumerate(zip(stored, fresh))
                for d in differences(a, b, f"{where}[{i}]")]
    return [] if stored == fresh else [f"{where}: {stored!r} != {fresh!r}"]


def comment_text(text: str) -> list[str]:
    """The comment lines of a YAML file with their numbers blanked (they quote fitted values)."""
    return [_NUMBER.sub("#", line.split("#", 1)[1]) for line in text.splitlines() if "#" in line]


def test_differences_sees_a_real_change_and_not_the_noise():
    tree = {"a": [1.0, {"b": 2.5, "name": "x"}], "c": 3}
    assert differences(tree, {"a": [1.0 + 1e-9, {"b": 2.5 * (1 + 1e-9), "name": "x"}], "c": 3}) == []
    assert differences(tree, {"a": [1.001, {"b": 2.5, "name": "x"}], "c": 3}) == ["/a[0]: 1.0 != 1.001"]
    assert differences(tree, {"a": [1.0, {"b": 2.5, "name": "y"}], "c": 3}) != []
    assert differences(tree, {"a": [1.0, {"name": "x", "b": 2.5}], "c": 3}) != []
    assert differences(tree, {"a": [1.0], "c": 3}) != []
    assert comment_text("k: 1.25   # fitted 0.123 mm, 8 points\n") == [" fitted # mm, # points"]


def load_script(name):
    spec = importlib.util.spec_from_file_location(name, ROOT / "scripts" / f"{name}.py")
    module = importlib.util.module_from_spec(spec)
    sys.modules[name] = module          # dataclasses in the scripts look their module up
    spec.loader.exec_module(module)
    return module


def test_muscles_and_landmarks_are_current():
    am = load_script("author_muscles")
    segments = yaml.safe_load((ANATOMY / "segments.yaml").read_text())["segments"]
    geo = am.Geometry(segments)
    marks = am.build_landmarks(geo)
    muscles = am.muscles(geo, marks)
    assert differences(yaml.safe_load((ANATOMY / "muscles.yaml").read_text()), yaml.safe_load(
        yaml.safe_dump({"muscles": muscles}, sort_keys=False))) == []
    assert differences(yaml.safe_load((ANATOMY / "landmarks.yaml").read_text()), yaml.safe_load(
        yaml.safe_dump({seg: m for seg, m in marks.marks.items() if m}, sort_keys=False))) == []


def test_ligaments_are_current():
    al = load_script("author_ligaments")
    sk = al.Skeleton(yaml.safe_load((ANATOMY / "segments.yaml").read_text())["segments"])
    ligs, author = al.build_ligaments(sk, al.BoneMeshes.load())
    fresh = al.render(ligs, al.parameter_entries(), author.snapped)
    stored = (ANATOMY / "ligaments.yaml").read_text()
    assert differences(yaml.safe_load(stored), yaml.safe_load(fresh)) == []
    assert comment_text(stored) == comment_text(fresh)


def test_segments_are_current():
    aus = load_script("author_segments")
    ref, table = aus.load()
    b, _ = aus.choose_depths(ref, table)
    b.build_c2()
    b.build_c1()
    b.build_skull()
    stored = yaml.safe_load((ANATOMY / "segments.yaml").read_text())["segments"]
    for seg, pts in b.points.items():
        for name, p in pts.items():
            assert stored[seg]["landmarks_mm"][name] == pytest.approx(
                [float(c) for c in p], rel=REL_TOL, abs=ABS_TOL), (seg, name)
