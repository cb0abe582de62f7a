"""The command line: `cspine urdf`, `cspine run`, `cspine bench`."""

import json
import subprocess
import sys
from pathlib import Path

import numpy as np
import pandas as pd
import pinocchio as pin
import pytest
import xarray as xr
from scipy.spatial.transform import Rotation

from cspine_pin import LEVELS
from cspine_pin.study.benchmark import bench_trial
from cspine_pin.cli import build_parser, main
from cspine_pin.io import C3dData, thesis_emg_channels, write_c3d, write_trial_c3d
from cspine_pin.pipeline import TrialResult, run_trial
from cspine_pin.io.trial import MARKERS, markers_from_rotations

from conftest import build

CHANNELS = thesis_emg_channels()


def test_urdf_command_writes_a_loadable_urdf(tmp_path, capsys):
    out = tmp_path / "neck.urdf"
    assert main(["urdf", "--percentile", "25", "--sex", "female", "--helmet", "hNVG", "--out", str(out)]) == 0
    model = pin.buildModelFromXML(out.read_text())
    assert model.nq == 48
    assert "25th-percentile female" in capsys.readouterr().out


def test_urdf_command_rejects_bad_input_and_writes_nothing(tmp_path, capsys):
    out = tmp_path / "neck.urdf"
    assert main(["urdf", "--helmet", "HGU-56", "--out", str(out)]) == 2
    assert "helmet" in capsys.readouterr().err
    assert main(["urdf", "--percentile", "100", "--out", str(out)]) == 2
    assert "percentile" in capsys.readouterr().err
    assert not out.exists() and list(tmp_path.iterdir()) == []


# --- cspine run -------------------------------------------------------------------------------------------
N_FRAMES = 30
SUMMARY_COLUMNS = ["level", "compression_N", "ap_shear_N", "ml_shear_N", "solved_fraction", "soft_fraction",
                   "unsolved_fraction"]


def thesis_files(tmp_path, n_frames=N_FRAMES, seed=0):
    """Headerless files in the thesis's layout: angles (lateral bending, axial rotation, flexion) at
    50 Hz, normalised EMG (fraction of MVE) on the ten channels at 1500 Hz; from bench_trial."""
    trial = bench_trial(n_frames)
    angles = tmp_path / "angles.csv"
    emg = tmp_path / "emg.csv"
    np.savetxt(angles, trial.angles_deg[:, [1, 2, 0]], delimiter=",", fmt="%.9g")
    np.savetxt(emg, trial.emg.samples, delimiter=",", fmt="%.9g")
    return trial, angles, emg


def run_args(angles, emg, out, *extra):
    # the default undriven rule (2 % MVE): with the thesis's passive rule the upper levels miss the
    # balance by a few mN·m and no frame would be solved
    return ["run", "--angles", str(angles), "--emg", str(emg), "--emg-units", "fraction", "--out", str(out), *extra]


def test_run_writes_the_result_and_the_summary(tmp_path, capsys):
    trial, angles, emg = thesis_files(tmp_path)
    out = tmp_path / "out"
    assert main(run_args(angles, emg, out)) == 0
    printed = capsys.readouterr().out
    assert sorted(p.name for p in out.iterdir()) == ["result.nc", "summary.csv"]
    with xr.open_dataset(out / "result.nc") as ds:
        ds.load()
    result = TrialResult(ds)
    assert ds.sizes["time"] == N_FRAMES and ds["solved"].all() and ds.attrs["solver"] == "emg_assisted"
    np.testing.assert_allclose(ds["time"].values, trial.time_s)
    summary = pd.read_csv(out / "summary.csv")
    assert list(summary.columns) == SUMMARY_COLUMNS
    assert list(summary["level"]) == list(LEVELS)
    expected = result.summary()
    for column in SUMMARY_COLUMNS[1:]:
        np.testing.assert_allclose(summary[column], expected[column], rtol=2e-7, atol=4e-6)     # result.nc: float32 (netcdf_encoding)
    assert (summary["compression_N"] > 0).all() and (summary["solved_fraction"] == 1.0).all()
    for level in LEVELS:
        assert level in printed
    assert "compression_N" in printed and f"{N_FRAMES} frames, {N_FRAMES} solved, 0 soft, 0 unsolved; undriven muscles: constant 0.02" in printed


@pytest.mark.parametrize("soft", [True, False])
def test_run_with_unsolved_frames_exits_non_zero_but_writes(tmp_path, capsys, soft):
    """Frames the muscles cannot balance: soft by default (loads reported with their residual),
    infeasible with --no-soft (loads NaN); exit 1 either way, the worst residual finite on stderr."""
    _, angles, emg = thesis_files(tmp_path, 8)
    out = tmp_path / "out"
    # gains within Gagnon's 0.5-1.5 cannot turn 5-20 % EMG into the moments of the movement
    extra = ["--solver", "emg_assisted_bounded"] + ([] if soft else ["--no-soft"])
    assert main(run_args(angles, emg, out, *extra)) == 1
    err = capsys.readouterr().err.strip()
    assert len(err.splitlines()) == 1
    status = "soft" if soft else "infeasible"
    assert f"of 8 frames, 8 {status}" in err and "moment residual up to" in err and "residual up to nan" not in err, err
    summary = pd.read_csv(out / "summary.csv")
    assert list(summary.columns) == SUMMARY_COLUMNS
    assert (summary["solved_fraction"] == 0.0).all()
    assert summary["compression_N"].notna().all() if soft else summary["compression_N"].isna().all()
    assert (summary["soft_fraction"] == float(soft)).all() and (summary["unsolved_fraction"] == float(not soft)).all()
    with xr.open_dataset(out / "result.nc") as ds:
        assert np.isfinite(ds["joint_load_N"].values).all() if soft else np.isnan(ds["joint_load_N"].values).all()
        assert (ds["max_moment_residual_Nm"].values > 1e-6).all()
        assert float(ds["max_moment_residual_Nm"].max()) == pytest.approx(float(err.split("up to ")[1].split()[0]),
                                                                          rel=1e-2)

def _bad(tmp_path, case):
    """Arguments of a bad ``cspine run`` and the field its error must name."""
    _, angles, emg = thesis_files(tmp_path, 10)
    data = np.loadtxt(emg, delimiter=",")
    if case == "missing file":
        return run_args(tmp_path / "nope.csv", emg, tmp_path / "out"), "nope.csv"
    if case == "NaN EMG":
        data[100, 4] = np.nan
        np.savetxt(emg, data, delimiter=",", fmt="%.9g")
        return run_args(angles, emg, tmp_path / "out"), "R_SPL"
    if case == "wrong channel count":
        np.savetxt(emg, data[:, :9], delimiter=",", fmt="%.9g")
        return run_args(angles, emg, tmp_path / "out"), "emg_channels"
    if case == "unknown helmet":
        return run_args(angles, emg, tmp_path / "out", "--helmet", "HGU-56"), "helmet"
    if case == "beyond the range of motion":
        np.savetxt(angles, np.tile([0.0, 0.0, 110.0], (10, 1)), delimiter=",")      # 110° of flexion
        return run_args(angles, emg, tmp_path / "out"), "flexion"
    if case == "unknown EMG units":
        return run_args(angles, emg, tmp_path / "out", "--emg-units", "volts"), "--emg-units"
    if case == "raw EMG without MVE":
        args = run_args(angles, emg, tmp_path / "out")
        args[args.index("--emg-units") + 1] = "raw"
        return args, "mve"
    if case == "C3D and CSV":
        return run_args(angles, emg, tmp_path / "out", "--c3d", str(tmp_path / "t.c3d")), "--angles"
    if case == "unparsable rate":
        return run_args(angles, emg, tmp_path / "out", "--angles-rate", "fast"), "--angles-rate"
    raise AssertionError(case)


@pytest.mark.parametrize("case", ["missing file", "NaN EMG", "wrong channel count", "unknown helmet",
                                  "beyond the range of motion", "unknown EMG units", "raw EMG without MVE",
                                  "C3D and CSV", "unparsable rate"])
def test_run_rejects_bad_input_and_writes_nothing(tmp_path, capsys, case):
    args, field = _bad(tmp_path, case)
    before = sorted(tmp_path.iterdir())
    assert main(args) == 2
    captured = capsys.readouterr()
    err = captured.err.strip()
    assert len(err.splitlines()) == 1 and "error" in err and field in err, err
    assert sorted(tmp_path.iterdir()) == before and not (tmp_path / "out").exists()


def test_run_leaves_an_existing_output_directory_untouched_on_bad_input(tmp_path, capsys):
    _, angles, emg = thesis_files(tmp_path, 10)
    out = tmp_path / "out"
    out.mkdir()
    (out / "summary.csv").write_text("an earlier run\n")
    assert main(run_args(angles, emg, out, "--sex", "other")) == 2
    assert "sex" in capsys.readouterr().err
    assert [p.name for p in out.iterdir()] == ["summary.csv"]
    assert (out / "summary.csv").read_text() == "an earlier run\n"


def test_run_reads_a_c3d_trial_with_its_helmet(tmp_path, capsys):
    trial = bench_trial(12).replace(helmet="hNVG")
    write_trial_c3d(tmp_path / "trial.c3d", trial)
    out = tmp_path / "out"
    assert main(["run", "--c3d", str(tmp_path / "trial.c3d"), "--out", str(out)]) == 0
    assert "helmet='hNVG'" in capsys.readouterr().out
    with xr.open_dataset(out / "result.nc") as ds:
        assert ds.attrs["helmet"] == "hNVG" and ds["solved"].all() and ds.sizes["time"] == 12


def test_run_normalises_raw_emg_by_the_mve_files(tmp_path, capsys):
    trial, angles, _ = thesis_files(tmp_path, 12)
    rng = np.random.default_rng(1)
    raw = trial.emg.samples * rng.standard_normal(trial.emg.samples.shape)          # mV, envelope ∝ activation
    np.savetxt(tmp_path / "raw.csv", raw, delimiter=",", fmt="%.9g")
    np.savetxt(tmp_path / "mve.csv", 2.0 * rng.standard_normal((3000, 10)), delimiter=",", fmt="%.9g")
    out = tmp_path / "out"
    args = ["run", "--angles", str(angles), "--emg", str(tmp_path / "raw.csv"), "--mve", str(tmp_path / "mve.csv"),
            "--emg-units", "raw", "--exclude-channel", "L_UT", "--out", str(out)]
    assert main(args) == 0
    with xr.open_dataset(out / "result.nc") as ds:
        assert ds["solved"].all()


HELP_WORDS = {"urdf": (), "info": (), "run": (), "bench": (), "batch": ("--scheduler", "Exit status"),
              "demo": ("--quick", "--out", "summary.csv"), "calibrate-strength": ("--specific-tension", "Exit status")}
HELP_WORDS["export-osim"] = ("--specific-tension", "--out", "Exit status")       # issue 19
HELP_WORDS["view"] = ("--model", "--html", "--frames", "Exit status")          # issue 17
HELP_WORDS["sensitivity"] = ("--method", "--scheduler", "--quick", "Exit status")     # issue 18


def test_the_help_covers_every_command():
    commands = set(build_parser()._subparsers._group_actions[0].choices)
    assert commands == set(HELP_WORDS)


@pytest.mark.parametrize("command", list(HELP_WORDS))
def test_every_command_has_help(command, capsys):
    with pytest.raises(SystemExit) as exit_:
        main([command, "--help"])
    assert exit_.value.code == 0
    out = capsys.readouterr().out
    assert f"usage: cspine {command}" in out and all(word in out for word in HELP_WORDS[command])


def test_bench_json_has_the_figures(capsys):
    assert main(["bench", "--json", "--frames", "20"]) == 0
    out = json.loads(capsys.readouterr().out)
    for key in ("frames_per_s", "reference_frames_per_s", "speedup", "muscle_elements", "ligament_elements"):
        assert key in out
    # the rates are wall-clock figures (the README's, not a test's): reported and consistent, not compared
    assert out["frames_per_s"] > 0 and out["reference_frames_per_s"] > 0
    assert out["speedup"] == pytest.approx(out["frames_per_s"] / out["reference_frames_per_s"])
    assert out["muscle_elements"] == 220 and out["ligament_elements"] == 418
    assert out["frames"] == 20 and out["solved_fraction"] == 1.0 and out["max_gain_difference"] < 1e-5
    assert set(out["threads"].values()) == {"1"}


def test_bench_rejects_too_few_frames(capsys):
    assert main(["bench", "--frames", "3"]) == 2
    assert "--frames" in capsys.readouterr().err


def test_bench_pipeline_script_smoke():
    script = Path(__file__).resolve().parents[1] / "scripts" / "bench_pipeline.py"
    proc = subprocess.run([sys.executable, str(script), "--frames", "10", "--stages", "--json"], capture_output=True,
                          text=True, check=True)
    out = json.loads(proc.stdout)
    assert out["frames"] == 10 and out["solved_fraction"] == 1.0 and out["max_gain_difference"] < 1e-5
    # wall-clock figures: reported and consistent, not compared (a loaded machine is no regression)
    assert out["frames_per_s"] > 0 and out["reference_frames_per_s"] > 0
    assert out["speedup"] == pytest.approx(out["frames_per_s"] / out["reference_frames_per_s"])
    assert set(out["stages"]["ms_per_frame"]) == {"posture_and_rates", "rnea", "emg", "paths_and_tissues", "solver",
                                                  "loads"}


def test_run_removes_the_marker_offsets_of_a_neutral_trial(tmp_path, capsys):
    # marker frames leaning 30° back from the anatomy (as the xiphoid makes the trunk's): the static
    # trial, recorded with the same lean, removes it; without it the trunk leans, and gravity with it
    lean = Rotation.from_euler("y", -30, degrees=True).as_matrix()
    trial = bench_trial(12)
    moving = markers_from_rotations(trial.rotation_head_in_thorax @ lean, np.repeat(lean[None], 12, axis=0))
    static = markers_from_rotations(np.repeat(lean[None], 3, axis=0), np.repeat(lean[None], 3, axis=0))

    def points_mm(markers):
        return np.stack([markers[r] for r in MARKERS], axis=1) * 1e3

    write_c3d(tmp_path / "trial.c3d", C3dData(points_mm(moving), MARKERS, 50.0, trial.emg.samples, CHANNELS, 1500.0,
                                              analog_units=("fraction_mve",) * len(CHANNELS)))
    write_c3d(tmp_path / "static.c3d", C3dData(points_mm(static), MARKERS, 50.0, np.zeros((0, 0)), (), 50.0))
    loads = {}
    for label, extra in (("with", ["--neutral", str(tmp_path / "static.c3d")]), ("without", [])):
        out = tmp_path / label
        assert main(["run", "--c3d", str(tmp_path / "trial.c3d"), "--out", str(out),
                     *extra]) == 0
        with xr.open_dataset(out / "result.nc") as ds:
            loads[label] = ds["net_force_N"].values.copy()
    capsys.readouterr()
    expected = run_trial(build(), trial).dataset["net_force_N"].values
    np.testing.assert_allclose(loads["with"], expected, atol=1e-3)
    assert np.abs(loads["without"] - expected).max() > 1.0
    assert main(["run", "--angles", "a.csv", "--emg", "e.csv", "--neutral", "s.c3d", "--out", str(tmp_path / "x")]) == 2
    assert "--neutral" in capsys.readouterr().err
