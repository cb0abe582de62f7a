"""The passive neck level by level (cspine_pin.anatomy.passive, issue 16 item 1): the moment that holds
one level at an angle against an independent computation, its inversion, the in-vitro tables as the
thesis prints them, and `cspine info --passive`."""

import json

import numpy as np
import pytest

from cspine_pin.anatomy import Anatomy
from cspine_pin.anatomy.passive import (DIRECTIONS, IN_VITRO_ROM, MOTIONS, in_vitro_comparison, passive_angle_deg,
                                        passive_moment_Nm)
from cspine_pin.cli import main
from cspine_pin.exceptions import InvalidInputError
from cspine_pin.model.neck import NeckModel


@pytest.fixture(scope="module")
def anat():
    return Anatomy(NeckModel.build())


def moment_by_virtual_work(anat, level, direction, theta_deg, h=1e-6):
    """M = Σ F_e(ℓ_e) ∂ℓ_e/∂θ + the disc's: the lengths differentiated by central differences (no path
    Jacobian), the disc law called directly."""
    dof, sign = DIRECTIONS[direction]
    neck = anat.neck
    i = neck.dof_index(level, dof)
    data = anat.paths.create_data()
    q = neck.neutral()
    q[i] = sign * np.radians(theta_deg)
    lig = anat.ligament_slice()
    length = anat.paths.lengths(data, q)[lig]
    qp, qm = q.copy(), q.copy()
    qp[i] += sign * h
    qm[i] -= sign * h
    dl = (anat.paths.lengths(data, qp)[lig] - anat.paths.lengths(data, qm)[lig]) / (2 * h)
    m = float(anat.ligaments.law.force_N(length[None])[0] @ dl)
    disc = anat.disc_moments_Nm(q[None])[0].ravel()
    m -= sign * float(disc[anat.disc_index.ravel() == i].sum())
    return m


@pytest.mark.parametrize("level", ["C0-C1", "C1-C2", "C4-C5", "C7-T1"])
@pytest.mark.parametrize("direction", list(DIRECTIONS))
def test_the_moment_equals_the_virtual_work_of_ligaments_and_disc(anat, level, direction):
    angles = [3.0, 8.0, 15.0, 30.0]     # calibrated, C1-C2's rotation stays slack past 20°
    got = passive_moment_Nm(anat, level, direction, angles)
    want = [moment_by_virtual_work(anat, level, direction, a) for a in angles]
    np.testing.assert_allclose(got, want, rtol=1e-5, atol=1e-6)
    assert got[-1] > 0.05, "30° of a level loads its tissues"


@pytest.mark.parametrize("level", ["C0-C1", "C1-C2", "C2-C3", "C3-C4", "C4-C5", "C5-C6", "C6-C7", "C7-T1"])
def test_the_tissues_resist_more_the_further_a_level_turns_and_alike_to_either_side(anat, level):
    angles = np.linspace(0.0, 30.0, 31)
    curves = {d: passive_moment_Nm(anat, level, d, angles) for d in DIRECTIONS}
    for d, m in curves.items():
        # a ligament at exactly its slack length (calibrated factor 1.00) already has its toe's first
        # fibres engaged (eq 3.11): a few mN·m at neutral
        assert np.all(m >= -5e-3) and np.all(np.diff(m) >= -1e-6), (d, m)
    # the model is left-right symmetric
    for left, right in (("lateral_left", "lateral_right"), ("rotation_left", "rotation_right")):
        np.testing.assert_allclose(curves[left], curves[right], rtol=1e-6, atol=1e-9)


def test_the_angle_under_a_test_moment_inverts_the_curve(anat):
    for level, direction in (("C1-C2", "rotation_left"), ("C4-C5", "extension"), ("C0-C1", "flexion")):
        angle = passive_angle_deg(anat, level, direction, 1.5)
        assert 0.0 < angle < 90.0
        assert passive_moment_Nm(anat, level, direction, [angle])[0] == pytest.approx(1.5, abs=1e-5)
    assert passive_angle_deg(anat, "C4-C5", "flexion", 50.0, limit_deg=5.0) == float("inf")   # not within 5°


def test_the_in_vitro_tables_as_the_thesis_prints_them():
    by = {(r.table, r.study, r.level): r for r in IN_VITRO_ROM}
    assert {t: sum(r.table == t for r in IN_VITRO_ROM) for t in ("2.14", "2.15", "2.16")} == {
        "2.14": 61, "2.15": 40, "2.16": 40}
    r = by[("2.15", "Panjabi et al. 1988", "C1-C2")]
    assert (r.moment_Nm, r.rom_deg, r.sd_deg, r.motion) == (1.5, 77.8, 1.7, "axial_rotation")
    r = by[("2.14", "Ivancic 2013", "C7-T1")]
    assert (r.moment_Nm, r.rom_deg, r.sd_deg) == (1.5, 5.3, 1.3)
    assert by[("2.14", "Camacho et al. 1997", "C0-C1")].sd_deg is None
    assert by[("2.16", "Moroney et al. 1988a", "C2-C3")].rom_deg == 9.4
    assert {r.motion for r in IN_VITRO_ROM} == set(MOTIONS)


def test_the_comparison_sums_both_directions(anat):
    target = next(r for r in IN_VITRO_ROM if r.study == "Panjabi et al. 1988" and r.level == "C1-C2"
                  and r.motion == "axial_rotation")
    (c,) = in_vitro_comparison(anat, [target])
    assert set(c.angles_deg) == {"rotation_left", "rotation_right"}
    assert c.model_rom_deg == pytest.approx(sum(c.angles_deg.values()))
    assert c.within_2sd == (abs(c.model_rom_deg - 77.8) <= 3.4)


# Issue 16's acceptance: 90 % of the targets with an SD within mean ± 2 SD.  With the thesis's tissues
# 34 of 128 (C1-C2 turned 11° a side under 1.5 N·m, in vitro 39°; the lower levels bent sideways 2-4
# times further than measured); calibrated (scripts/calibrate_passive.py) 119.
def test_ninety_percent_of_the_in_vitro_targets_within_two_sd(anat):
    rows = [c for c in in_vitro_comparison(anat) if c.within_2sd is not None]
    assert sum(c.within_2sd for c in rows) >= 0.9 * len(rows)
    thesis = [c for c in in_vitro_comparison(Anatomy(anat.neck, passive="thesis")) if c.within_2sd is not None]
    assert sum(c.within_2sd for c in thesis) == 34


def test_the_calibration_turns_c1_c2_as_in_vitro(anat):
    """The C1-C2 axial rotation that held three protocol postures back: 11° a side under 1.5 N·m with the
    thesis's tissues, now within the in-vitro spread (Panjabi et al. 1991b: 71.4 ± 9.4° in all, Ivancic
    2013 62.9 ± 13.1°), and the C0-C1 and C1-C2 articulations resist as their springs say."""
    left = passive_angle_deg(anat, "C1-C2", "rotation_left", 1.5)
    assert 2 * left > 52.0
    thesis = Anatomy(anat.neck, passive="thesis")
    assert passive_angle_deg(thesis, "C1-C2", "rotation_left", 1.5) < 12.0
    assert anat.disc_levels[-2:] == ("C0-C1", "C1-C2") and thesis.disc_levels == anat.disc_levels[:-2]


def test_bad_input_is_named(anat):
    with pytest.raises(InvalidInputError, match="level"):
        passive_moment_Nm(anat, "C8-T1", "flexion", [1.0])
    with pytest.raises(InvalidInputError, match="direction"):
        passive_moment_Nm(anat, "C4-C5", "twist", [1.0])
    with pytest.raises(InvalidInputError, match="angles_deg"):
        passive_moment_Nm(anat, "C4-C5", "flexion", [np.nan])
    with pytest.raises(InvalidInputError, match="moment_Nm"):
        passive_angle_deg(anat, "C4-C5", "flexion", -1.0)


def test_info_passive(capsys):
    assert main(["info", "--passive", "--json"]) == 0
    passive = json.loads(capsys.readouterr().out)["passive"]
    assert passive["tissues"] == "calibrated"
    assert set(passive["moment_Nm"]) == {"C0-C1", "C1-C2", "C2-C3", "C3-C4", "C4-C5", "C5-C6", "C6-C7", "C7-T1"}
    assert set(passive["moment_Nm"]["C1-C2"]) == set(DIRECTIONS)
    assert len(passive["moment_Nm"]["C1-C2"]["flexion"]) == len(passive["angles_deg"])
    assert len(passive["in_vitro"]) == len(IN_VITRO_ROM)
    assert passive["targets_with_sd"] == sum(r.sd_deg is not None for r in IN_VITRO_ROM)
    assert passive["within_2sd"] == sum(bool(r["within_2sd"]) for r in passive["in_vitro"])
    assert main(["info", "--passive"]) == 0
    out = capsys.readouterr().out
    assert f"{passive['within_2sd']} of {passive['targets_with_sd']} targets" in out and "Panjabi et al. 1988" in out


def test_the_muscles_rest_at_their_neutral_length_and_their_passive_pull_in_flexion(neck_evaluator):
    """Table 3.6's ℓ_rest is taken "from muscle origin/insertion points": the neutral path length, so
    no muscle pulls passively in the neutral posture.  In 45° of head flexion the stretched extensors
    supply most of the extension moment C0-C1 needs (README, The passive neck); at 60° they supply more
    than it needs, which the flexors must then balance (issue 16, item 3, open)."""
    from cspine_pin.model.kinematics import posture_from_angles
    ev = neck_evaluator
    neck = ev.neck
    share = {}
    for flexion in (0.0, 45.0, 60.0):
        q = posture_from_angles(neck, np.array([[flexion, 0.0, 0.0]]))
        zero = np.zeros_like(q)
        loads = ev.dynamics.compute(q, zero, zero)
        pr = ev.frames(q, zero, loads.tau, np.zeros((1, ev.n_muscle)))
        need = pr.b_Nm[0].reshape(8, 3)[0, 0]                       # C0-C1 flexion row: what the muscles supply
        passive = (pr.A_muscle[0] @ pr.force_passive_N[0]).reshape(8, 3)[0, 0]
        if flexion == 0.0:
            assert np.all(np.abs(pr.force_passive_N[0]) < 1e-9) and need < 0     # the head hangs forward: extension
        share[flexion] = passive / need
    assert 0.8 < share[45.0] < 1.0 and share[60.0] > 1.0, share


def test_a_calibration_that_leaves_an_entry_out_is_named(monkeypatch):
    """The calibration must cover every ligament entry and disc level: a gap stops the build, naming it."""
    import cspine_pin.anatomy.anatomy as anatomy_module
    from cspine_pin.anatomy.anatomy import CALIBRATION_FILE
    from cspine_pin.exceptions import ModelBuildError
    real = anatomy_module.load_yaml
    neck = NeckModel.build()
    for section, key in (("slack_factor", "CL@C1-C2"), ("discs", "C4-C5")):
        def partial(name, section=section, key=key):
            data = real(name)
            if name != CALIBRATION_FILE:
                return data
            out = {k: dict(v) if isinstance(v, dict) else v for k, v in data.items()}
            del out[section][key]
            return out
        monkeypatch.setattr(anatomy_module, "load_yaml", partial)
        with pytest.raises(ModelBuildError, match=key):
            Anatomy(neck)
    monkeypatch.setattr(anatomy_module, "load_yaml", real)
    with pytest.raises(ModelBuildError, match="passive"):
        Anatomy(neck, passive="tuned")
