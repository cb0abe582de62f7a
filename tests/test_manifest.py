"""cspine_pin.io.manifest and cspine_pin.io.load_cell: the one manifest format written and read back,
the load cell's columns and files, and errors that name the file, the line and the column or channel."""

from pathlib import Path

import numpy as np
import pytest

from cspine_pin import InvalidInputError
from cspine_pin.io.load_cell import LOAD_CELL_COLUMNS, read_load_cell, with_load_cell, write_load_cell_csv
from cspine_pin.io.manifest import MANIFEST_COLUMNS, TrialSpec, load_trial, number_text, read_manifest, write_manifest
from cspine_pin.io import C3dData, read_c3d, write_c3d

RATE_HZ = 50.0
LOAD_RATE_HZ = 1500.0
N_FRAMES = 20


@pytest.fixture()
def files(tmp_path):
    """An angle file, an EMG file (fractions of MVE) and a load-cell CSV, 0.4 s of each."""
    t = np.arange(N_FRAMES) / RATE_HZ
    angles = np.column_stack([t, 10 * t, 0 * t, 0 * t])
    np.savetxt(tmp_path / "angles.csv", angles, delimiter=",", header="time_s,flexion,lateral_bending,axial_rotation",
               comments="", fmt="%.9g")
    ts = np.arange(N_FRAMES * 30) / LOAD_RATE_HZ
    np.savetxt(tmp_path / "emg.csv", np.column_stack([ts, 0.02 + 0.01 * ts]), delimiter=",", header="time_s,R_SCM",
               comments="", fmt="%.9g")
    force = np.column_stack([-100.0 * ts, 0 * ts, 1 + 0 * ts])
    write_load_cell_csv(tmp_path / "force.csv", force, LOAD_RATE_HZ)
    return tmp_path, force


def spec(d: Path, **fields) -> TrialSpec:
    return TrialSpec(trial="t1", angles=(d / "angles.csv").resolve(), emg=(d / "emg.csv").resolve(),
                     emg_units="fraction", **fields)


def test_a_written_manifest_reads_back_equal_with_its_conditions(files):
    d, _ = files
    specs = [spec(d, hold_start_s=0.1, hold_end_s=0.3, emg_channels=("R_SCM",), undriven_value=0.02,
                  helmet="hNVG", percentile=25.0, conditions={"posture": "flexed", "site": "lab B"}),
             TrialSpec(trial="t2", angles=(d / "angles.csv").resolve(), solver="static_optimization",
                       conditions={"posture": "neutral", "site": "lab A"})]
    write_manifest(d / "sub" / "manifest.csv", specs)
    text = (d / "sub" / "manifest.csv").read_text()
    header = text.splitlines()[0].split(",")
    assert header == [c for c in MANIFEST_COLUMNS if c in header] + ["site"]
    assert "../angles.csv" in text and ",25," in text and "0.02" in text
    manifest = read_manifest(d / "sub" / "manifest.csv")
    # the typed subject columns become conditions too, as the manifest's text
    assert list(manifest) == [TrialSpec(**{**s.__dict__, "conditions": c}) for s, c in zip(
        specs, ({"helmet": "hNVG", "percentile": "25", "posture": "flexed", "site": "lab B"},
                {"helmet": "", "percentile": "", "posture": "neutral", "site": "lab A"}))]
    assert [s.line for s in manifest] == [2, 3]
    assert number_text(50.0) == "50" and number_text(0.1) == "0.1" and float(number_text(1 / 3)) == 1 / 3


def test_the_solver_column_is_checked_against_the_solvers_given(files):
    d, _ = files
    write_manifest(d / "m.csv", [spec(d, solver="simplex")])
    assert read_manifest(d / "m.csv").trials[0].solver == "simplex"
    with pytest.raises(InvalidInputError) as err:
        read_manifest(d / "m.csv", solvers=("emg_assisted", "static_optimization"))
    assert err.value.field == "m.csv line 2 (trial t1), column solver" and "simplex" in err.value.problem


def test_the_load_cell_columns_are_refused_unless_asked_for(files):
    d, force = files
    write_manifest(d / "mvc.csv", [spec(d, force=(d / "force.csv").resolve(), force_frame="skull",
                                        load_point_in_skull_m=(0.1, 0.0, 0.08))])
    with pytest.raises(InvalidInputError) as err:
        read_manifest(d / "mvc.csv")
    assert err.value.field == "mvc.csv line 1, column force"
    (row,) = read_manifest(d / "mvc.csv", load_cell=True)
    assert row.load_point_in_skull_m == (0.1, 0.0, 0.08) and row.force in row.files
    trial = load_trial(row)
    assert trial.name == "t1" and trial.external_frame == "skull"
    # the CSV's times are rounded to 0.1 µs: 10 µN on this 100 N/s ramp
    np.testing.assert_allclose(trial.external_force_N, force[::30], atol=1e-5)
    np.testing.assert_allclose(trial.external_point_in_skull_m[0], (0.1, 0.0, 0.08))


@pytest.mark.parametrize("cells, column", [("force.csv,skull,0.1,,0.08", "load_point_y_m"),
                                           (",skull,0.1,0,0.08", "force"),
                                           ("force.csv,head,0.1,0,0.08", "force_frame"),
                                           ("nope.csv,skull,0.1,0,0.08", "force"),
                                           ("force.csv,skull,0.1,0,far", "load_point_z_m")])
def test_a_bad_load_cell_row_names_its_line_and_column(files, cells, column):
    d, _ = files
    (d / "mvc.csv").write_text("trial,angles,force,force_frame,load_point_x_m,load_point_y_m,load_point_z_m\n"
                               f"t1,angles.csv,{cells}\n")
    with pytest.raises(InvalidInputError) as err:
        read_manifest(d / "mvc.csv", load_cell=True)
    assert err.value.field == f"mvc.csv line 2 (trial t1), column {column}"


def test_the_load_cell_reads_from_a_c3d_file(tmp_path):
    n, ratio = 10, 30
    force = np.column_stack([np.linspace(0, 90, n * ratio), np.zeros(n * ratio), np.ones(n * ratio)])
    data = C3dData(np.zeros((n, 1, 3)), ("P",), RATE_HZ, np.zeros((n * ratio, 1)), ("EMG",), RATE_HZ * ratio,
                   analog_units=("mV",))
    write_c3d(tmp_path / "t.c3d", with_load_cell(data, force))
    back = read_load_cell(tmp_path / "t.c3d", np.arange(n) / RATE_HZ)
    np.testing.assert_allclose(back, force[::ratio], rtol=1e-6)
    write_c3d(tmp_path / "emg_only.c3d", data)
    with pytest.raises(InvalidInputError, match="LC_Fx, LC_Fy, LC_Fz") as err:
        read_load_cell(tmp_path / "emg_only.c3d", np.arange(n) / RATE_HZ)
    assert err.value.field == str(tmp_path / "emg_only.c3d")
    volts = read_c3d(tmp_path / "t.c3d")
    write_c3d(tmp_path / "volts.c3d", C3dData(volts.points, volts.point_labels, RATE_HZ, volts.analogs,
                                              volts.analog_labels, volts.analog_rate_hz,
                                              analog_units=("mV", "V", "N", "N")))
    with pytest.raises(InvalidInputError) as err:
        read_load_cell(tmp_path / "volts.c3d", np.arange(n) / RATE_HZ)
    assert err.value.field == f"{tmp_path / 'volts.c3d'} channel LC_Fx"


def test_a_bad_load_cell_csv_names_the_file_and_the_column(files):
    d, force = files
    frames = np.arange(N_FRAMES) / RATE_HZ
    (d / "header.csv").write_text("time_s,fx,fy,fz\n0,1,2,3\n")
    with pytest.raises(InvalidInputError, match=", ".join(LOAD_CELL_COLUMNS)):
        read_load_cell(d / "header.csv", frames)
    (d / "nan.csv").write_text("time_s,fx_N,fy_N,fz_N\n0,1,2,3\n0.1,1,nan,3\n")
    with pytest.raises(InvalidInputError) as err:
        read_load_cell(d / "nan.csv", [0.0, 0.1])
    assert err.value.field == f"{d / 'nan.csv'} column fy_N"
    with pytest.raises(InvalidInputError, match="covers"):
        read_load_cell(d / "force.csv", frames + 1.0)
    with pytest.raises(InvalidInputError) as err:
        read_load_cell(d / "missing.csv", frames)
    assert err.value.field == str(d / "missing.csv")
