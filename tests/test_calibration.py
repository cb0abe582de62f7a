"""σ_max as a model parameter and its calibration from MVC trials (issue 16, item 4): the synthetic
subject's own σ_max recovered from its MVC trials, the fit a least-squares minimum, named errors."""

import json

import numpy as np
import pytest

from cspine_pin import NeckModel
from cspine_pin.anatomy import Anatomy
from cspine_pin.cli import main
from cspine_pin.exceptions import ConvergenceError, InvalidInputError
from cspine_pin.pipeline import NeckEvaluator
from cspine_pin.study.strength import calibrate_strength, isometric_strength, mvc_force
from cspine_pin.study.synthetic import CoContraction, SyntheticSubject

EXERTIONS = ("flexion", "extension", "lateral_right")


@pytest.fixture(scope="module")
def ev(neck_evaluator):
    return neck_evaluator


@pytest.fixture(scope="module")
def strong_subject_trials():
    """MVC trials of a subject whose muscles have σ_max = 50 N/cm², pushing at its full strength without
    co-contraction and without load-cell noise: the model's strength at 50 is the truth."""
    s = SyntheticSubject(seed=1, specific_tension_N_cm2=50.0, co_contraction=CoContraction(0.0, 0.0, 0.0),
                         mvc_fraction=1.0, load_cell_noise_N=0.0)
    return [t.trial for t in s.mvc_trials(EXERTIONS)]


def test_sigma_max_scales_every_muscle_and_the_strength(neck):
    strong = NeckModel.build(specific_tension_N_cm2=70.0)
    assert strong.specific_tension_N_cm2 == 70.0 and "σ_max 70" in repr(strong)
    np.testing.assert_allclose(Anatomy(strong).muscles.element_f_max_N, 2.0 * Anatomy(neck).muscles.element_f_max_N)
    # gravity does not scale: strength grows by more than the factor of two
    assert isometric_strength(strong, "extension").load > 2.0 * isometric_strength(neck, "extension").load


def test_the_subjects_own_sigma_max_is_recovered_from_its_mvc_trials(neck, ev, strong_subject_trials):
    cal = calibrate_strength(neck, strong_subject_trials, evaluator=ev)
    # the MVC peaks are bisected to 0.5 N on 90-240 N: σ_max to better than 0.5 %
    assert cal.specific_tension_N_cm2 == pytest.approx(50.0, rel=5e-3)
    assert np.all(np.abs(cal.relative_error) < 5e-3) and cal.within_literature
    assert "σ_max = 50.0 N/cm² (within Table 3.6's 25-100" in cal.report()
    # the calibrated model is as strong as the subject, exertion by exertion
    strong = NeckModel.build(specific_tension_N_cm2=cal.specific_tension_N_cm2)
    for trial, exertion in zip(strong_subject_trials, EXERTIONS):
        assert isometric_strength(strong, exertion).load == pytest.approx(mvc_force(trial).peak_N, rel=5e-3)


def test_the_fit_is_the_least_squares_minimum_and_says_where_one_value_cannot_fit(neck, ev):
    """The default synthetic subject co-contracts its antagonists (20 % of the agonists) and pushes at
    90 % of that: strength that one σ_max cannot match in every direction at once."""
    trials = [t.trial for t in SyntheticSubject(seed=0).mvc_trials(EXERTIONS)]
    cal = calibrate_strength(neck, trials, evaluator=ev)
    err = cal.relative_error
    assert err.min() < 0 < err.max()                    # the optimum straddles the measurements
    cost = lambda e: float(np.sum(e ** 2))              # noqa: E731
    for sigma in (cal.specific_tension_N_cm2 - 1.0, cal.specific_tension_N_cm2 + 1.0):
        model = NeckModel.build(specific_tension_N_cm2=sigma)
        other_ev = NeckEvaluator(model)
        other = calibrate_strength(model, trials, evaluator=other_ev)
        shifted = np.array([isometric_strength(model, e, evaluator=other_ev).load
                            for e in EXERTIONS]) / np.array([f.peak_N for f in cal.forces]) - 1.0
        assert cost(shifted) > cost(err)
        assert other.specific_tension_N_cm2 == pytest.approx(cal.specific_tension_N_cm2, rel=1e-3)



def test_the_flexors_own_sigma_max_scales_them_alone(neck):
    both = NeckModel.build(specific_tension_N_cm2=40.0, flexor_specific_tension_N_cm2=20.0)
    t, ref = Anatomy(both).muscles, Anatomy(neck).muscles
    flexor = t.flexor[t.element_muscle]
    assert {"sternocleidomastoid", "longus_colli_longitudinal", "sternohyoid"} <= {
        n for n, f in zip(t.names, t.flexor) if f}
    assert not {"semispinalis_capitis", "anterior_scalene", "upper_trapezius"} & {n for n, f in zip(t.names, t.flexor) if f}
    np.testing.assert_allclose(t.element_f_max_N[flexor], ref.element_f_max_N[flexor] * 20.0 / 35.0)
    np.testing.assert_allclose(t.element_f_max_N[~flexor], ref.element_f_max_N[~flexor] * 40.0 / 35.0)


def test_both_groups_sigma_max_are_recovered(neck, ev):
    s = SyntheticSubject(seed=2, specific_tension_N_cm2=40.0, flexor_specific_tension_N_cm2=20.0,
                         co_contraction=CoContraction(0.0, 0.0, 0.0), mvc_fraction=1.0, load_cell_noise_N=0.0)
    cal = calibrate_strength(neck, [t.trial for t in s.mvc_trials(EXERTIONS)], groups="flexors", evaluator=ev)
    assert cal.specific_tension_N_cm2 == pytest.approx(40.0, rel=1e-2)
    assert cal.flexor_specific_tension_N_cm2 == pytest.approx(20.0, rel=1e-2)
    assert not cal.within_literature and "OUTSIDE" in cal.report()     # 20 N/cm² is below Table 3.6's 25


def test_the_default_subject_within_ten_percent_in_every_exertion_with_the_flexors_apart(neck, ev):
    """Issue 16's criterion: after calibration the model's strength in each exertion within ± 10 % of the
    MVC forces.  The default synthetic subject co-contracts (module docstring of its truth), which one
    σ_max cannot express (test above) and the flexors' own can."""
    trials = [t.trial for t in SyntheticSubject(seed=0).mvc_trials(("flexion", "extension", "lateral_right",
                                                                      "lateral_left"))]
    cal = calibrate_strength(neck, trials, groups="flexors", evaluator=ev)
    assert np.all(np.abs(cal.relative_error) <= 0.10), cal.report()
    calibrated = NeckModel.build(**cal.build_options())
    for trial, exertion in zip(trials, ("flexion", "extension", "lateral_right", "lateral_left")):
        assert isometric_strength(calibrated, exertion).load == pytest.approx(mvc_force(trial).peak_N, rel=0.10)

def test_bad_input_is_named(neck, ev, strong_subject_trials):
    for bad in (0.0, -5.0, 250.0, float("nan"), "strong"):
        with pytest.raises(InvalidInputError, match="specific_tension"):
            NeckModel.build(specific_tension_N_cm2=bad)
    no_cell = strong_subject_trials[0].replace(external_force_N=None, external_point_in_skull_m=None)
    with pytest.raises(InvalidInputError, match="external_force_N"):
        calibrate_strength(neck, [no_cell], evaluator=ev)
    with pytest.raises(InvalidInputError, match="mvc_trials"):
        calibrate_strength(neck, [], evaluator=ev)
    with pytest.raises(InvalidInputError, match="groups"):
        calibrate_strength(neck, strong_subject_trials, groups="per_muscle", evaluator=ev)
    with pytest.raises(InvalidInputError, match="flexor_specific_tension"):
        NeckModel.build(flexor_specific_tension_N_cm2=0.0)
    # a hundred times the subject's force: no σ_max up to 200 N/cm² holds it
    huge = strong_subject_trials[1].replace(external_force_N=100.0 * strong_subject_trials[1].external_force_N)
    with pytest.raises(ConvergenceError, match="specific_tension"):
        calibrate_strength(neck, [huge], evaluator=ev)


def test_the_command_line_and_the_result_carry_sigma_max(capsys):
    assert main(["info", "--json", "--specific-tension", "70"]) == 0
    info = json.loads(capsys.readouterr().out)
    assert "σ_max 70" in info["model"]
    assert main(["info", "--specific-tension", "500"]) == 2
    err = capsys.readouterr().err.strip()
    assert len(err.splitlines()) == 1 and "--specific-tension" in err and "(0, 200]" in err


def test_a_manifest_sets_sigma_max_per_trial(tmp_path):
    import xarray as xr

    from cspine_pin.study.batch import run_batch
    rng = np.random.default_rng(0)
    np.savetxt(tmp_path / "a.csv", np.zeros((20, 3)), delimiter=",")
    np.savetxt(tmp_path / "e.csv", 2.0 + rng.random((571, 10)), delimiter=",", fmt="%.6f")
    (tmp_path / "m.csv").write_text("trial,angles,emg,emg_units,specific_tension,flexor_specific_tension\n"
                                    "strong,a.csv,e.csv,percent,70,20\nplain,a.csv,e.csv,percent,,\n")
    result = run_batch(tmp_path / "m.csv", tmp_path / "out", workers=0)
    assert result.ok and sorted(result.done) == ["plain", "strong"]
    for trial, sigma, flexors in (("strong", 70.0, 20.0), ("plain", 35.0, None)):
        record = json.loads((tmp_path / "out" / "trials" / trial / "trial.json").read_text())
        assert record["specific_tension"] == sigma and record["flexor_specific_tension"] == flexors
        with xr.open_dataset(tmp_path / "out" / "trials" / trial / "result.nc") as ds:
            assert ds.attrs["specific_tension_N_cm2"] == sigma
            assert ds.attrs["flexor_specific_tension_N_cm2"] == (flexors or sigma)
    (tmp_path / "m.csv").write_text("trial,angles,emg,emg_units,specific_tension\nx,a.csv,e.csv,percent,350\n")
    with pytest.raises(InvalidInputError, match=r"line 2.*specific_tension"):
        run_batch(tmp_path / "m.csv", tmp_path / "out2", workers=0)


def test_calibrate_strength_command(tmp_path, capsys, strong_subject_trials):
    from cspine_pin.study.synthetic import write
    s = SyntheticSubject(seed=1, specific_tension_N_cm2=50.0, co_contraction=CoContraction(0.0, 0.0, 0.0),
                         mvc_fraction=1.0, load_cell_noise_N=0.0)
    write(tmp_path, s.mvc_trials(("flexion", "extension")))
    manifest = tmp_path / "mvc_manifest.csv"
    assert main(["calibrate-strength", str(manifest), "--json"]) == 0
    out = json.loads(capsys.readouterr().out)
    assert out["specific_tension_N_cm2"] == pytest.approx(50.0, rel=5e-3) and out["within_literature"]
    assert [t["trial"] for t in out["trials"]] == ["s1_mvc_flexion_none_1", "s1_mvc_extension_none_1"]
    assert main(["calibrate-strength", str(manifest)]) == 0
    assert f"--specific-tension {out['specific_tension_N_cm2']:.1f} (cspine run" in capsys.readouterr().out
    assert main(["calibrate-strength", str(manifest), "--groups", "flexors", "--json"]) == 0
    out = json.loads(capsys.readouterr().out)
    assert out["specific_tension_N_cm2"] == pytest.approx(50.0, rel=1e-2)
    assert out["flexor_specific_tension_N_cm2"] == pytest.approx(50.0, rel=1e-2)
    # a manifest whose rows lack the load cell: refused naming the trial and the field, exit 2
    rows = manifest.read_text().splitlines()
    header = rows[0].split(",")
    keep = [i for i, c in enumerate(header) if c not in ("force", "force_frame", "load_point_x_m", "load_point_y_m",
                                                           "load_point_z_m")]
    (tmp_path / "no_cell.csv").write_text("\n".join(",".join(r.split(",")[i] for i in keep) for r in rows) + "\n")
    assert main(["calibrate-strength", str(tmp_path / "no_cell.csv")]) == 2
    err = capsys.readouterr().err.strip()
    assert len(err.splitlines()) == 1 and "external_force_N" in err and "load cell" in err
