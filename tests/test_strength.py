"""Isometric head-force strength (cspine_pin.study.strength): the LP against an independent solver, the
moments against a hand calculation, and what the model's strength says against measured strength."""

import numpy as np
import pinocchio as pin
import pytest

from cspine_pin import NeckModel
from cspine_pin.exceptions import InvalidInputError
from cspine_pin.solve.optimization import solve
from cspine_pin.pipeline import NeckEvaluator
from cspine_pin.study.strength import EXERTIONS, isometric_strength, load_problem, strength_table
from cspine_pin.study.synthetic import SyntheticSubject, CoContraction


@pytest.fixture(scope="module")
def neck():
    return NeckModel.build()


@pytest.fixture(scope="module")
def ev(neck):
    return NeckEvaluator(neck)


@pytest.fixture(scope="module")
def table(neck, ev):
    return strength_table(neck, evaluator=ev)


def held(ev, exertion, load):
    """Whether ProxSuite's static optimisation (a ∈ [0, 1]) balances every level under ``load``."""
    problems, per_unit, _ = load_problem(ev, exertion)
    b = problems.b_Nm[0] + load * per_unit
    res = solve("static_optimization", problems.A_muscle[0], b, max_force_N=problems.force_active_N[0],
                passive_force_N=problems.force_passive_N[0], bounds=(0.0, 1.0))
    return res.solved


@pytest.mark.parametrize("exertion", list(EXERTIONS))
def test_the_maximum_is_the_edge_of_what_an_independent_solver_can_hold(ev, table, exertion):
    # HiGHS's optimum against ProxSuite's static optimisation: held just below it, not just above
    load = table[exertion].load
    assert load > 0
    assert held(ev, exertion, 0.995 * load)
    assert not held(ev, exertion, 1.02 * load)


@pytest.mark.parametrize("exertion", ["flexion", "extension", "rotation_left"])
def test_the_activations_balance_every_level_at_the_maximum(ev, table, exertion):
    r = table[exertion]
    problems, per_unit, _ = load_problem(ev, exertion)
    force = problems.force_passive_N[0] + problems.force_active_N[0] * r.element_activation
    residual = problems.A_muscle[0] @ force - (problems.b_Nm[0] + r.load * per_unit)
    assert np.abs(residual).max() < 1e-6
    assert r.element_activation.min() >= -1e-9 and r.element_activation.max() <= 1 + 1e-9


def test_the_reported_moment_is_the_pad_force_times_its_lever(neck, table):
    # by hand: the flexion pad force (backward, on the forehead) about the C7-T1 and C4-C5 centres,
    # from Pinocchio's placements, about the level's y axis
    d = neck.model.createData()
    pin.forwardKinematics(neck.model, d, neck.neutral())
    skull = d.oMi[int(neck.level_joint_ids[neck.levels.index("C0-C1")])]
    direction, point = EXERTIONS["flexion"]
    r = table["flexion"]
    p = skull.act(np.asarray(point) * np.asarray(neck.scale_factors["skull"]))
    force = skull.rotation @ (r.load * np.asarray(direction))
    for lvl in ("C4-C5", "C7-T1"):
        frame = d.oMi[int(neck.level_joint_ids[neck.levels.index(lvl)])]
        load_moment = frame.rotation.T @ np.cross(p - frame.translation, force)
        assert r.moment_Nm[lvl] == pytest.approx(-load_moment[1], rel=1e-9)     # the neck opposes it


def test_left_and_right_are_mirror_images(table):
    for a, b in (("lateral_left", "lateral_right"), ("rotation_left", "rotation_right")):
        assert table[a].load == pytest.approx(table[b].load, rel=1e-6)


def test_the_lp_agrees_with_the_synthetic_subjects_bisection(table):
    # synthetic.SyntheticSubject.mvc_peak_force_N bisects on its own static optimisation (to 0.5 N)
    subject = SyntheticSubject(co_contraction=CoContraction(0.0, 0.0, 0.0), mvc_fraction=1.0)
    for exertion in ("flexion", "extension"):
        assert subject.mvc_peak_force_N(exertion) == pytest.approx(table[exertion].load, abs=0.6)


def test_a_co_contraction_floor_costs_strength(neck, ev, table):
    assert isometric_strength(neck, "flexion", evaluator=ev, floor=0.02).load < table["flexion"].load


def test_flexion_is_limited_above_and_extension_below(table):
    # de Bruijn et al. 2016 and Mortensen et al. 2018: the upper cervical flexors limit a neck
    # model's flexion strength; here the extensors of the lower levels limit extension
    assert "C0-C1" in table["flexion"].limiting_levels
    assert "C7-T1" in table["extension"].limiting_levels and "C0-C1" not in table["extension"].limiting_levels


# Maximal isometric moments of 9 young men (Fice, Siegmund and Blouin 2014, Ann Biomed Eng 42:2397):
# flexion 30 ± 6, lateral bending 32 ± 9, extension 51 ± 11, axial rotation 13 ± 5 N·m.  Compared
# at C7-T1, the lowest centre a head-force moment can be referred to.
MEASURED_NM = {"flexion": 30.0, "extension": 51.0, "lateral_right": 32.0, "lateral_left": 32.0,
               "rotation_left": 13.0, "rotation_right": 13.0}


def test_extension_is_the_strongest_and_its_ratio_to_flexion_is_physiological(table):
    at = {e: r.moment_Nm["C7-T1"] for e, r in table.items()}
    assert at["extension"] == max(at.values())
    assert 1.5 <= at["extension"] / at["flexion"] <= 3.5      # measured: 1.7 (Fice 2014; Jordan et al. 1999)


@pytest.mark.parametrize("exertion", ["extension"])
def test_strength_within_a_factor_of_two_of_measured(table, exertion):
    assert MEASURED_NM[exertion] / 2 <= table[exertion].moment_Nm["C7-T1"] <= 2 * MEASURED_NM[exertion]


# The model holds 0.41-0.59 of the measured moments at C7-T1 (flexion 14.4, lateral 15.5, rotation 5.3 N·m):
# under half in these three directions (issue 3 stays open on strength).  Strict: fails loudly once fixed.
@pytest.mark.xfail(strict=True, reason="model strength under half the measured in flexion, bending, rotation")
@pytest.mark.parametrize("exertion", ["flexion", "lateral_right", "rotation_left"])
def test_weak_directions_within_a_factor_of_two_of_measured(table, exertion):
    assert MEASURED_NM[exertion] / 2 <= table[exertion].moment_Nm["C7-T1"] <= 2 * MEASURED_NM[exertion]


def test_bad_input_names_the_field(neck, ev):
    with pytest.raises(InvalidInputError) as err:
        isometric_strength(neck, "shrug", evaluator=ev)
    assert err.value.field == "exertion"
    with pytest.raises(InvalidInputError) as err:
        isometric_strength(neck, "flexion", evaluator=ev, floor=1.0)
    assert err.value.field == "floor"


def test_info_reports_the_strength(capsys, table):
    import json

    from cspine_pin.cli import main

    assert main(["info", "--json", "--strength"]) == 0
    info = json.loads(capsys.readouterr().out)["strength"]
    assert set(info) == set(EXERTIONS)
    for e, r in table.items():
        assert info[e]["load"] == pytest.approx(r.load, rel=1e-9)
        assert info[e]["moment_Nm"]["C7-T1"] == pytest.approx(r.moment_Nm["C7-T1"], rel=1e-9)
    assert info["flexion"]["unit"] == "N" and info["rotation_left"]["unit"] == "N·m"
    assert main(["info", "--strength"]) == 0 and "isometric strength" in capsys.readouterr().out
