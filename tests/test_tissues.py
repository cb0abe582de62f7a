"""Tissue laws against the thesis's parameters (Tables 3.3, 3.4, 3.6)."""

import math

import numpy as np
import pytest

from cspine_pin.resources import anatomy
from cspine_pin.anatomy.tissues import (DiscLaw, HillParameters, LigamentLaw, active_force_length, force_velocity,
                                ligament_curve_N, max_isometric_force_N, muscle_force_N, passive_force_length)

HILL = HillParameters()


def table_3_3_force(xi_mm, k, sigma, mu):
    """Eq 3.11 evaluated by hand with math.erf."""
    s = mu + xi_mm
    return (k * sigma / math.sqrt(2 * math.pi) * math.exp(-s * s / (2 * sigma * sigma))
            + k * s / 2 * (math.erf(s / (math.sqrt(2) * sigma)) + 1))


@pytest.mark.parametrize("k, sigma, mu", [(140, 0.33, -1.01), (215, 0.148, -0.44), (13.4, 0.590, -1.18),
                                          (140, 0.813, -3.00), (85.8, 0.229, -0.621), (220, 0.358, -0.978)])
def test_ligament_force_at_2_mm_reproduces_table_3_3(k, sigma, mu):
    assert ligament_curve_N(2.0, k, sigma, mu) == pytest.approx(table_3_3_force(2.0, k, sigma, mu), rel=1e-12)
    # ALL at 2 mm: the linear region, about k (2 + μ) = 138.6 N.
    if (k, mu) == (140, -1.01):
        assert ligament_curve_N(2.0, k, sigma, mu) == pytest.approx(138.6, abs=0.1)
    # Toe region: negligible when slack, slope k far past the toe.
    assert ligament_curve_N(-5.0, k, sigma, mu) < 1e-6 * k
    slope = (ligament_curve_N(10.0 + 1e-4, k, sigma, mu) - ligament_curve_N(10.0, k, sigma, mu)) / 1e-4
    assert slope == pytest.approx(k, rel=1e-6)


def test_ligament_element_law_uses_slack_level_factors_and_element_count():
    # ISL C7-T1 (Table 3.3: a_force 1.27, a_disp 1.4), 4 elements, slack at 1.05 x 10 mm.
    law = LigamentLaw(np.array([13.4]), np.array([0.590]), np.array([-1.18]), np.array([1.27]),
                      np.array([1.4]), np.array([4.0]), np.array([0.0105]))
    f = law.force_N(np.array([0.0105 + 0.002]))[0]
    assert f == pytest.approx(1.27 / 4 * table_3_3_force(1.4 * 2.0, 13.4, 0.590, -1.18), rel=1e-12)


def test_hill_force_length_peak_and_passive_rest():
    l = np.linspace(0.5, 1.6, 11001)
    assert l[np.argmax(active_force_length(l))] == pytest.approx(1.05, abs=1e-4)
    assert active_force_length(1.05) == pytest.approx(1.0)
    assert passive_force_length(1.0) == 0.0 and passive_force_length(0.8) == 0.0
    assert passive_force_length(1.0 + HILL.l_max) == pytest.approx(1.0)      # F_PE = 1 at l_max strain
    assert passive_force_length(1.1) > 0


def test_force_velocity_is_continuous_at_zero():
    assert HILL.beta == pytest.approx(0.1065, abs=1e-4)                       # Table 3.6
    eps = 1e-7
    assert force_velocity(0.0) == 1.0
    assert force_velocity(eps) == pytest.approx(1.0, abs=1e-6)
    assert force_velocity(-eps) == pytest.approx(1.0, abs=1e-6)
    d_conc = (force_velocity(eps) - 1.0) / eps
    d_ecc = (1.0 - force_velocity(-eps)) / eps
    assert d_conc == pytest.approx(d_ecc, rel=1e-4)                           # smooth as well
    assert force_velocity(HILL.v_max) == pytest.approx(0.0)
    assert force_velocity(-100 * HILL.v_max) == pytest.approx(HILL.alpha, rel=1e-2)


def test_muscle_force_uses_35_N_per_cm2():
    assert max_isometric_force_N(4.92) == pytest.approx(172.2)                 # SCM, Table 2.8
    active, passive = muscle_force_N(np.array([0.5]), np.array([0.105]), np.array([0.0]), np.array([0.1]),
                                     np.array([100.0]))
    assert active[0] == pytest.approx(50.0) and passive[0] == pytest.approx(100 * passive_force_length(1.05))


def disc_law(scale_per_unit):
    d = anatomy("discs.yaml")
    a, b = d["A_per_deg"], d["B_Nm"]
    one = np.ones(1)
    return DiscLaw(a["flexion"] * one * scale_per_unit, a["extension"] * one * scale_per_unit,
                   a["lateral_bending"] * one * scale_per_unit, a["axial_rotation"] * one * scale_per_unit,
                   b["flexion"] * one, b["extension"] * one, b["lateral_bending"] * one, b["axial_rotation"] * one)


def test_disc_unit_of_A_decided_against_the_ranges_of_motion():
    # Ivancic 2013 ranges (Tables 2.14-2.16, under 1.5 N·m), half of mean + 2 SD, at the disc levels.
    rom = anatomy("rom.yaml")
    per_deg, per_rad = disc_law(1.0), disc_law(np.pi / 180.0)
    for lvl in anatomy("discs.yaml")["levels"]:
        for k, direction in enumerate(["flexion", "lateral_bending", "axial_rotation"]):
            mean, sd = rom[direction]["Ivancic 2013"][lvl]
            half = np.radians((mean + 2 * sd) / 2)
            for sign in (1.0, -1.0):
                ang = np.zeros((1, 3))
                ang[0, k] = sign * half
                m_deg = -sign * per_deg.moment_Nm(ang)[0, k]
                m_rad = -sign * per_rad.moment_Nm(ang)[0, k]
                assert 0 <= m_rad < 0.015                # 1/rad: under 1 % of the 1.5 N·m applied
                assert m_deg < 2.5                       # never more than the tables' largest load
                if not (k == 0 and sign > 0):            # flexion's B (2.1e-4 N·m) is tiny either way
                    assert m_deg > 0.05, (lvl, direction, sign, m_deg)


def test_disc_moments_are_restoring_and_zero_in_neutral():
    law = disc_law(1.0)
    assert np.all(law.moment_Nm(np.zeros((1, 3))) == 0)
    ang = np.radians([[5.0, 4.0, -6.0]])
    m = law.moment_Nm(ang)[0]
    assert m[0] < 0 and m[1] < 0 and m[2] > 0
