"""Smoke tests of the benchmark scripts (their figures live in the README, not in tests)."""

import importlib.util
import json
import sys
from pathlib import Path

import numpy as np
import pytest

SCRIPTS = Path(__file__).resolve().parents[1] / "scripts"


def load_script(name):
    """scripts/<name>.py as a module."""
    spec = importlib.util.spec_from_file_location(name, SCRIPTS / f"{name}.py")
    module = importlib.util.module_from_spec(spec)
    sys.modules[name] = module                    # a script's dataclasses look their module up there
    spec.loader.exec_module(module)
    return module


def run_script(name, argv, capsys):
    """The script's output; its exit code (what ``main()`` returns, as ``sys.exit`` takes it) must be 0."""
    module = load_script(name)
    old = sys.argv
    sys.argv = [name, *argv]
    try:
        code = module.main()
    finally:
        sys.argv = old
    out = capsys.readouterr().out
    assert code in (None, 0), f"{name} exited {code}:\n{out[-2000:]}"
    return out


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


def test_passive_neck_smoke(capsys, tmp_path):
    out = run_script("passive_neck", ["--out", str(tmp_path / "p.png"), "--csv", str(tmp_path / "p.csv")], capsys)
    import pandas as pd
    frame = pd.read_csv(tmp_path / "p.csv")
    within = frame["within_2sd"].dropna().astype(bool)
    assert f"{int(within.sum())} of {len(within)} targets" in out
    assert (tmp_path / "p.png").read_bytes()[:8] == b"\x89PNG\r\n\x1a\n" and len(frame) == 141


def test_mvc_validation_smoke():
    module = load_script("mvc_validation")
    # the literature's values solved from §4.3.2's ratio and difference pairs
    assert module.CHOI_COMPRESSION_N["extension"] == pytest.approx(1740.0)
    assert module.THESIS_COMPRESSION_N["extension"] - module.CHOI_COMPRESSION_N["extension"] == pytest.approx(348.0)
    assert module.CHOI_AP_SHEAR_N["extension"] == pytest.approx(9.0 * module.THESIS_AP_SHEAR_N["extension"])
    out = module.validate(exertions=("extension",))
    (row,) = out["rows"]
    assert row["exertion"] == "extension" and row["solved_fraction"] == 1.0 and row["compression_N"] > row["mvc_N"]
    assert out["flexor_specific_tension_N_cm2"] is None and 1.0 < out["specific_tension_N_cm2"] < 200.0


def test_bench_viewer_smoke(capsys):
    out = json.loads(run_script("bench_viewer", ["--hold", "0.2", "--repeat", "1", "--json"], capsys))
    assert out["frames"] > 100 and 1 < out["keys"] <= 121 and out["best_s"] > 0 and out["MB"] > 1


def test_calibrate_passive_reproduces_the_committed_calibration(capsys):
    """--check reads the committed models/anatomy/passive_calibration.yaml back through Anatomy: its
    residuals are the fit's (README, The passive neck)."""
    out = json.loads(run_script("calibrate_passive", ["--check", "--json"], capsys))
    assert out["targets"] == 128 and out["within_thesis"] == 34 and out["within"] >= 116
    assert {r["level"] for r in out["split"]} == {"C0-C1", "C1-C2"}


def test_calibrate_passive_writes_a_calibration_anatomy_reads(capsys, tmp_path, monkeypatch):
    """The file a (short) fit writes is one Anatomy builds from: every entry's slack factor and every
    disc and articulation level as written."""
    import yaml

    import cspine_pin.anatomy.anatomy as anatomy_module
    from cspine_pin.anatomy import Anatomy
    from cspine_pin.model.neck import NeckModel
    out = json.loads(run_script("calibrate_passive", ["--max-evaluations", "3", "--out", str(tmp_path / "c.yaml"),
                                                      "--json"], capsys))
    text = (tmp_path / "c.yaml").read_text()
    assert text.startswith("# GENERATED by scripts/calibrate_passive.py") and "articulations:" in text
    assert out["written"] == str(tmp_path / "c.yaml") and out["within"] <= out["targets"] == 128
    written = yaml.safe_load(text)
    real = anatomy_module.load_yaml
    monkeypatch.setattr(anatomy_module, "load_yaml",
                        lambda name: written if name == anatomy_module.CALIBRATION_FILE else real(name))
    anat = Anatomy(NeckModel.build())
    lig = anat.ligaments
    factor = lig.law.slack_length_m / anat.rest_length_m[anat.ligament_slice()]
    for i, (name, level) in enumerate(zip(lig.names, lig.levels)):
        np.testing.assert_allclose(factor[lig.element_ligament == i], written["slack_factor"][f"{name}@{level}"],
                                   rtol=1e-12)
    levels = list(written["discs"]) + list(written["articulations"])
    assert list(anat.disc_levels) == levels
    springs = {**written["discs"], **written["articulations"]}
    np.testing.assert_allclose(anat.discs.b_axial, [springs[lvl]["B_Nm"]["axial_rotation"] for lvl in levels])
    np.testing.assert_allclose(anat.discs.a_flexion, [springs[lvl]["A_per_deg"]["flexion"] for lvl in levels])


def test_the_fit_s_moments_are_the_passive_module_s_and_its_centres_move_exactly(capsys):
    """The fit's precomputed geometry gives passive_moment_Nm's curves; rotating about another centre
    (translations prescribed) has moment arms equal to the lengths' derivative along the motion."""
    sys.path.insert(0, str(SCRIPTS))
    try:
        import calibrate_passive as cp
    finally:
        sys.path.remove(str(SCRIPTS))
    from cspine_pin.anatomy import Anatomy
    from cspine_pin.anatomy.passive import passive_moment_Nm
    from cspine_pin.model.neck import NeckModel
    anat = Anatomy(NeckModel.build())
    fit = cp.PassiveFit(anat)
    x = fit.x_of(anat)
    for level, direction in (("C1-C2", "rotation_left"), ("C4-C5", "extension"), ("C0-C1", "lateral_right")):
        ref = passive_moment_Nm(anat, level, direction, cp.GRID_DEG[:200:20])
        np.testing.assert_allclose(fit.moment_Nm(x, level, direction)[:200:20], ref, rtol=1e-9, atol=1e-9)
    moved = cp.PassiveFit(anat, cp.centre_offsets_m(anat, ("C1-C2",)))
    c = moved.curves[("C1-C2", "rotation_left")]
    fd = np.gradient(c.length_m, np.radians(cp.GRID_DEG), axis=0)
    assert np.median(np.abs(fd[1:-1] - c.arm_m[1:-1])) < 1e-6


def test_sensitivity_scripts_smoke(capsys):
    """Issue 18: the acceptance check, the benchmark and the findings, on 1-s holds."""
    out = json.loads(run_script("sensitivity_check", ["--quick", "--per-kind", "1", "--kinds", "disc_b,segment_mass",
                                                      "--workers", "0", "--json"], capsys))
    assert out["sampled"] == 2 and out["compared"] == 2 * 72 and out["disagree_unreported"] == 0
    assert out["reference_all_parameters_h_one_core"] > 0
    out = json.loads(run_script("bench_sensitivity", ["--quick", "--block", "1", "--json"], capsys))
    assert out["parameters"] > 7000 and out["local_s"] > 0 and out["reference_block_parameters"] == 1
    out = json.loads(run_script("sensitivity_findings", ["--quick", "--json"], capsys))
    assert out["compression"]["largest"]["S"] >= out["compression"]["largest_tissue"]["S"] > 0


def test_rotation_limits_smoke(capsys):
    """Issue 16's diagnosis of the rotated postures: its baseline is the subject's own hold shortfall (the
    script's postures mapped to the right angles), and its finding holds."""
    from cspine_pin.study.synthetic import SyntheticSubject
    out = json.loads(run_script("rotation_limits", ["--json"], capsys))
    subject = SyntheticSubject(seed=0)
    for name, angles in (("rot45flex45", (45.0, 0.0, 45.0)), ("rot60", (0.0, 0.0, 60.0))):
        r = subject.hold_shortfall_Nm(angles)
        assert out["postures"][name]["baseline"]["Nm"] == pytest.approx(np.abs(r).max(), abs=1e-3)
    assert set(out["postures"]["rot60"]) == {"baseline", "f_L = 1", "no muscle passive", "neutral moment arms",
                                             "sigma_max 50", "coupled bending", "coupled bending + extension"}
    assert out["postures"]["rot45"]["baseline"]["Nm"] == 0.0
    # the README's diagnosis: the muscles' moment arms at the posture limit the three postures not held
    for name in ("rot45ext30", "rot45flex45", "rot60"):
        rows = out["postures"][name]
        assert rows["baseline"]["Nm"] > 0.1 and rows["neutral moment arms"]["Nm"] == 0.0, (name, rows)
        assert rows["f_L = 1"]["Nm"] > 0.1, (name, rows)           # force-length is not what limits
    assert out["postures"]["rot60"]["sigma_max 50"]["Nm"] > out["postures"]["rot60"]["baseline"]["Nm"]
    # Ishii et al. 2004's coupled extension at C0-C2 (13.3° and 6.9°) makes every rotated posture worse
    for name in ("rot45ext30", "rot45flex45", "rot60"):
        rows = out["postures"][name]
        assert rows["coupled bending + extension"]["Nm"] > max(rows["baseline"]["Nm"], rows["coupled bending"]["Nm"])


def test_upper_centres_decides_for_the_thesis_point(capsys):
    """Issue 16, item 2: with the anatomical upper-cervical centres the muscles cannot hold even the neutral
    posture (a flexion moment at C1-C2 that its few flexors cannot give; in neutral no ligament is taut, so
    the tissues do not matter), where the thesis's point holds seven of the ten postures."""
    out = json.loads(run_script("upper_centres", ["--committed-tissues", "--json"], capsys))
    assert out["decision"] == "thesis" and out["held"]["thesis"] == 7 and out["held"]["anatomical"] < 7
    assert out["thesis"]["neutral"]["Nm"] == 0.0
    assert out["anatomical"]["neutral"]["Nm"] > 0.01 and out["anatomical"]["neutral"]["level"] == "C1-C2"
    assert 5.0 < out["moved_mm"]["C1-C2"][0] < 7.0          # the dens lies in front of the thesis's point


def test_sensitivity_check_counts_what_a_finer_reference_resolves():
    """The check's refinement: an unflagged disagreement the finer reference agrees with is the reference's
    truncation; one it does not is left unexplained; a flagged one is not counted."""
    import xarray as xr
    check = load_script("sensitivity_check")
    dims = ("parameter", "output", "level", "trial")

    def dataset(values, flags=None):
        values = np.asarray(values, float).reshape(-1, 1, 1, 1)
        ds = xr.Dataset({"normalised": (dims, values), "median_N": (dims[1:], np.full((1, 1, 1), 100.0))},
                        coords={"parameter": ["a", "b", "c"][:len(values)], "kind": ("parameter", ["k"] * len(values)),
                                "output": ["compression"], "level": ["C4-C5"], "trial": ["neutral"]})
        if flags is not None:
            ds["active_set_change"] = (dims, np.asarray(flags).reshape(-1, 1, 1, 1))
            ds["median_switch"] = (dims, np.zeros_like(ds["active_set_change"].values))
        return ds

    local = dataset([1.00, 1.00, 1.00], flags=[False, False, True])
    reference = dataset([1.10, 1.10, 1.10])              # all three disagree; c is flagged
    finer = dataset([1.005, 1.08])                        # a resolved (0.5 %), b not
    assert check.compare(local, reference)["disagree_unreported"] == 2
    assert check.resolved_by_finer(local, reference, finer) == (2, 1)
    assert check.resolved_by_finer(local, reference, finer, min_median_N=1000.0) == (0, 0)


def test_check_muscles_finds_no_problem_and_its_arms_are_the_package_s(capsys):
    """The authoring check's own r x u moment arms against the package's tendon excursions: both are
    means over the elements crossing a level (a stale rescaling reported 45 mm differences here)."""
    out = run_script("check_muscles", ["--quiet"], capsys)             # exit code 0
    assert "== 0 action mismatches, 0 other problems ==" in out
    worst = float(out.split("largest difference of tendon-excursion and r x u arms ")[1].split()[0])
    assert worst < 1e-3
