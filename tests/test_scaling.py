"""Percentile scaling by least squares (eq 3.1-3.2)."""

import numpy as np
import pytest
from scipy.stats import norm

from cspine_pin.model.scaling import (dimension_deltas_mm, dimension_targets_mm, fit_segment_factors,
                                segment_scale_factors)


def test_fifty_percent_male_is_unscaled():
    for seg, f in segment_scale_factors(50, "male").items():
        np.testing.assert_allclose(f, 1.0, atol=1e-7, err_msg=seg)


def test_least_squares_recovers_known_factors():
    rng = np.random.default_rng(0)
    deltas = rng.normal(size=(7, 3)) * [15, 20, 12]
    truth = np.array([0.93, 1.07, 1.12])
    targets = np.sqrt((deltas**2) @ truth**2)
    np.testing.assert_allclose(fit_segment_factors(deltas, targets), truth, rtol=1e-10)


def test_targets_use_the_z_score():
    # At Φ(1) = 84.13 % every target is mean + 1 SD (Table 2.1, C5 SBD 15.5 (1.7)).
    t = dimension_targets_mm("C5", 100 * norm.cdf(1.0), "male")
    assert t[0] == pytest.approx(15.5 + 1.7, abs=1e-9)


def test_female_uses_table_2_3_where_given():
    # C2 total height, Marlow and Pastor 2011: 38.97 (2.26) male, 36.18 (2.09) female.
    names = ["IBD", "ABH", "PBH", "IBW", "TPW", "total_height"]
    t = dimension_targets_mm("C2", 50, "female")
    assert t[names.index("total_height")] == pytest.approx(36.18, abs=1e-9)


def test_scaled_dimensions_move_toward_the_targets():
    for p in (5, 95):
        f = segment_scale_factors(p, "male")["C4"]
        d = dimension_deltas_mm("C4")
        scaled = np.sqrt((d**2) @ f**2)
        t = dimension_targets_mm("C4", p, "male")
        unscaled = np.linalg.norm(d, axis=1)
        assert np.linalg.norm(scaled - t) < 0.5 * np.linalg.norm(unscaled - t)


def test_factors_grow_with_percentile():
    lo, mid, hi = (segment_scale_factors(p, "male") for p in (5, 50, 95))
    for seg in mid:
        assert np.all(lo[seg] < mid[seg] + 1e-12) and np.all(mid[seg] < hi[seg] + 1e-12), seg
