"""Smoke tests of the benchmark scripts (their figures live in the README, not in tests)."""

import importlib.util
import json
import sys
from pathlib import Path

import pytest

SCRIPTS = Path(__file__).resolve().parents[1] / "scripts"


def run_script(name, argv, capsys):
    spec = importlib.util.spec_from_file_location(name, SCRIPTS / f"{name}.py")
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    old = sys.argv
    sys.argv = [name, *argv]
    try:
        module.main()
    finally:
        sys.argv = old
    return capsys.readouterr().out


def test_bench_paths_smoke(capsys):
    out = json.loads(run_script("bench_paths", ["--frames", "20", "--json"], capsys))
    assert out["elements"] > 600 and out["ms_per_frame"] > 0 and out["reference_ms_per_frame"] > 0
    # a wall-clock ratio: reported and consistent, not compared
    assert out["speedup"] == pytest.approx(out["reference_ms_per_frame"] / out["ms_per_frame"])


def test_bench_batch_smoke(capsys, tmp_path):
    out = json.loads(run_script("bench_batch", ["--trials", "2", "--seconds", "0.2", "--workers", "1", "--dir",
                                                str(tmp_path), "--json"], capsys))
    (run,) = out["runs"]
    assert run["workers"] == 1 and run["trials"] == 2 and run["trials_per_s"] > 0 and run["ratio"] == 1.0
    assert run["solved_fraction"] == 1.0 and list(tmp_path.iterdir()) == []


def test_level_profile_smoke(capsys):
    out = json.loads(run_script("level_profile", ["--quick", "--json"], capsys))
    (run,) = out["runs"]
    assert out["levels"][0] == "C0-C1" and out["levels"][4] == "C4-C5" and len(out["levels"]) == 8
    # holding the head up in neutral needs extension at every level (its centre of mass lies in front
    # of every centre of rotation: DESIGN.md's reference geometry)
    assert all(m < 0 for m in out["neutral_demand_Nm"])
    c = run["neutral"]["compression_N"]
    assert run["rise"] == pytest.approx(c[4] / c[0], abs=1e-3)
    assert run["spread"] == pytest.approx(max(c[5:]) / c[4], abs=1e-3)
    assert run["finding"] == (run["rise"] >= out["rise_min"] and run["spread"] <= out["spread_max"])
    assert run["neutral"]["status"] == run["flex45"]["status"] == "solved"


def test_bench_storage_smoke(capsys, tmp_path):
    out = json.loads(run_script("bench_storage", ["--frames", "50", "--total", "120", "--dir", str(tmp_path),
                                                  "--json"], capsys))
    assert out["frames"] == 120 and out["within_precision"] and 0 < out["ratio"] < 1
    assert list(tmp_path.iterdir()) == []


def test_bench_viewer_smoke(capsys):
    out = json.loads(run_script("bench_viewer", ["--hold", "0.2", "--repeat", "1", "--json"], capsys))
    assert out["frames"] > 100 and 1 < out["keys"] <= 121 and out["best_s"] > 0 and out["MB"] > 1
