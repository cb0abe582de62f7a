"""The tissue laws written so that a complex step differentiates them exactly (to rounding).

Each function is the law of :mod:`cspine_pin.anatomy.tissues` with every branch decided on the
real part (``np.maximum`` and ``np.abs`` do not carry an imaginary part), so that
``f(x + i h).imag / h`` with h = 1e-30 is ∂f/∂x without truncation error (Squire and Trapp 1998):
the partial derivatives of the Hill law (eq 3.14-3.17) with respect to length, velocity, rest length,
F_max and each shape parameter, of the ligament law (eq 3.11-3.12) and of the disc law (eq 3.13),
for every element at once.  tests/test_sensitivity.py checks them against the laws themselves.
"""

from __future__ import annotations

from typing import Callable, Sequence

import numpy as np
from scipy.special import erf

from ..anatomy.tissues import SQRT_2PI

STEP = 1e-30


def _positive(x: np.ndarray) -> np.ndarray:
    return np.where(np.real(x) > 0.0, x, 0.0)


def hill_total_N(activation, length_m, velocity_m_s, rest_length_m, f_max_N, k_pe, l_max, s_k, l_opt, v_max, a_f,
                 alpha, passive_weight=1.0) -> np.ndarray:
    """F_active + passive_weight · F_passive of ``tissues.muscle_force_N`` (eq 3.14-3.17), complex-safe
    (``passive_weight`` 0 for an element the evaluator gives no passive force)."""
    l_norm = length_m / rest_length_m
    x = -velocity_m_s / rest_length_m / v_max
    f_l = np.exp(-s_k * (l_norm - l_opt) ** 2)
    concentric = _positive((1.0 - x) / (1.0 + x / a_f))
    beta = a_f * (alpha - 1.0) / (a_f + 1.0)
    xe = np.where(np.real(x) < 0.0, x, 0.0)
    eccentric = (1.0 - xe * alpha / beta) / (1.0 - xe / beta)
    f_v = np.where(np.real(x) >= 0.0, concentric, eccentric)
    passive = np.expm1(k_pe * _positive(l_norm - 1.0) / l_max) / np.expm1(k_pe)
    return f_max_N * (activation * f_l * f_v + passive_weight * passive)


def ligament_force_N(length_m, slack_length_m, k_N_mm, sigma_mm, mu_mm, a_force, a_disp, n) -> np.ndarray:
    """``LigamentLaw.force_N`` (eq 3.11-3.12), complex-safe."""
    s = mu_mm + a_disp * (length_m - slack_length_m) * 1e3
    curve = (k_N_mm * sigma_mm / SQRT_2PI * np.exp(-s * s / (2.0 * sigma_mm**2))
             + 0.5 * k_N_mm * s * (erf(s / (np.sqrt(2.0) * sigma_mm)) + 1.0))
    return a_force / n * curve


def disc_moment_Nm(angles_rad, a_flexion, a_extension, a_lateral, a_axial, b_flexion, b_extension, b_lateral,
                   b_axial) -> np.ndarray:
    """``DiscLaw.moment_Nm`` (eq 3.13), complex-safe: (..., discs, 3)."""
    deg = np.degrees(angles_rad)
    f, lb, ax = deg[..., 0], deg[..., 1], deg[..., 2]
    flex = np.where(np.real(f) >= 0, -b_flexion * np.expm1(a_flexion * f), b_extension * np.expm1(-a_extension * f))
    s_lb, s_ax = np.sign(np.real(lb)), np.sign(np.real(ax))
    lat = -s_lb * b_lateral * np.expm1(a_lateral * lb * s_lb)
    rot = -s_ax * b_axial * np.expm1(a_axial * ax * s_ax)
    return np.stack([flex, lat, rot], axis=-1)


def partials(law: Callable[..., np.ndarray], args: Sequence, which: Sequence[int]) -> list[np.ndarray]:
    """∂law/∂args[i] for each i in ``which``, elementwise (args broadcast together), by complex step."""
    out = []
    for i in which:
        shifted = list(args)
        shifted[i] = np.asarray(args[i], dtype=complex) + 1j * STEP
        out.append(np.imag(law(*shifted)) / STEP)
    return out
