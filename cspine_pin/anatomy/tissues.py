"""Tissue laws: Hill muscle (eq 3.14-3.17), ligament (eq 3.11-3.12), intervertebral disc (eq 3.13).

Each law is a pure, vectorised function of arrays (one entry per element) and owns its
parameters as a small frozen dataclass whose defaults are the thesis's values.
"""

from __future__ import annotations

import dataclasses

import numpy as np
from scipy.special import erf

SQRT_2PI = float(np.sqrt(2.0 * np.pi))


@dataclasses.dataclass(frozen=True)
class HillParameters:
    """Table 3.6.  Lengths are normalised by the rest length (the neutral-posture length).

    sigma_max_N_cm2: maximal isometric stress, 35 N/cm² (Table 3.6 prints "35 MPa", a unit slip:
        35 MPa would make the neck's muscles a hundred times stronger than measured).
    k_pe, l_max: passive shape (Winters 1995): F_PE = 1 at a strain of l_max.
    s_k, l_opt: active force-length Gaussian (Winters and Woo 1990), peak at 1.05.
    v_max: maximal shortening velocity, rest lengths per second; a_f, alpha: force-velocity shape;
    beta = a_f (alpha - 1) / (a_f + 1) makes the curve continuous at v = 0 (Panzer 2006).
    """

    sigma_max_N_cm2: float = 35.0
    k_pe: float = 3.0
    l_max: float = 0.6
    s_k: float = 6.25
    l_opt: float = 1.05
    v_max: float = 5.0
    a_f: float = 0.55
    alpha: float = 1.3

    @property
    def beta(self) -> float:
        return self.a_f * (self.alpha - 1.0) / (self.a_f + 1.0)


def max_isometric_force_N(pcsa_cm2: np.ndarray, params: HillParameters = HillParameters()) -> np.ndarray:
    """F_max = σ_max · PCSA (N)."""
    return params.sigma_max_N_cm2 * np.asarray(pcsa_cm2, dtype=float)


def passive_force_length(l_norm: np.ndarray, params: HillParameters = HillParameters()) -> np.ndarray:
    """Normalised passive force (eq 3.14 in the Thelen 2003 form it cites), 0 at and below rest.

    F_PE = (exp(k_PE (l̃ - 1) / l_max) - 1) / (exp(k_PE) - 1) for l̃ > 1, else 0.  Eq 3.14 as
    printed lacks the "- 1" and would give 0.05 at rest (DESIGN.md errata).
    """
    strain = np.maximum(np.asarray(l_norm, dtype=float) - 1.0, 0.0)
    return np.expm1(params.k_pe * strain / params.l_max) / np.expm1(params.k_pe)


def active_force_length(l_norm: np.ndarray, params: HillParameters = HillParameters()) -> np.ndarray:
    """f_l = exp(-S_K (l̃ - l_0)²) (eq 3.15), peak 1 at l̃ = 1.05."""
    return np.exp(-params.s_k * (np.asarray(l_norm, dtype=float) - params.l_opt) ** 2)


def force_velocity(shortening_velocity: np.ndarray, params: HillParameters = HillParameters()) -> np.ndarray:
    """f_v of eq 3.16 (concentric, v > 0) and 3.17 (eccentric, v < 0).

    Args:
        shortening_velocity: contractile shortening velocity in rest lengths per second
            (positive when the muscle shortens).
    """
    x = np.asarray(shortening_velocity, dtype=float) / params.v_max
    concentric = np.maximum((1.0 - x) / (1.0 + x / params.a_f), 0.0)
    xe = np.minimum(x, 0.0)
    eccentric = (1.0 - xe * params.alpha / params.beta) / (1.0 - xe / params.beta)
    return np.where(x >= 0.0, concentric, eccentric)


def muscle_force_N(activation: np.ndarray, length_m: np.ndarray, velocity_m_s: np.ndarray,
                   rest_length_m: np.ndarray, f_max_N: np.ndarray,
                   params: HillParameters = HillParameters()) -> tuple[np.ndarray, np.ndarray]:
    """Active and passive Hill force of each element (N).

    F_active = F_max · a · f_l(l̃) · f_v(v), F_passive = F_max · F_PE(l̃), with l̃ = ℓ/ℓ_rest and the
    shortening velocity −ℓ̇/ℓ_rest.  The musculotendon is treated as a contractile element whose
    rest length is its neutral length (DESIGN.md).

    Args:
        activation: activation in [0, 1]; velocity_m_s: lengthening velocity ℓ̇ (m/s).
    """
    l_norm = np.asarray(length_m) / rest_length_m
    v_short = -np.asarray(velocity_m_s) / rest_length_m
    active = f_max_N * np.asarray(activation) * active_force_length(l_norm, params) * force_velocity(v_short, params)
    passive = f_max_N * passive_force_length(l_norm, params)
    return active, passive


@dataclasses.dataclass(frozen=True)
class LigamentLaw:
    """Eq 3.11-3.12 for a set of elements (arrays, one entry per element).

    k_N_mm: effective collagen stiffness; sigma_mm, mu_mm: spread and mean of the fibre slack
    lengths; a_force, a_disp: level and sex factors; n: number of elements of the element's
    ligament; slack_length_m: the thesis's 1.05 × neutral length, or the passive calibration's factor.
    """

    k_N_mm: np.ndarray
    sigma_mm: np.ndarray
    mu_mm: np.ndarray
    a_force: np.ndarray
    a_disp: np.ndarray
    n: np.ndarray
    slack_length_m: np.ndarray

    def force_N(self, length_m: np.ndarray) -> np.ndarray:
        """F_L(ℓ) = (a_force / n) F(a_disp (ℓ − ℓ_0)) with ℓ in mm inside F (eq 3.12)."""
        xi = self.a_disp * (np.asarray(length_m) - self.slack_length_m) * 1e3
        return self.a_force / self.n * ligament_curve_N(xi, self.k_N_mm, self.sigma_mm, self.mu_mm)


def ligament_curve_N(xi_mm: np.ndarray, k_N_mm: np.ndarray, sigma_mm: np.ndarray, mu_mm: np.ndarray) -> np.ndarray:
    """Eq 3.11: F(ξ) = kσ/√(2π) exp(−(μ+ξ)²/(2σ²)) + k(μ+ξ)/2 (erf((μ+ξ)/(√2 σ)) + 1).

    The expected force of fibres of stiffness k whose slack lengths are normal(−μ, σ): a toe
    region then a linear region of slope k; it tends to 0 as the ligament goes slack.
    """
    s = np.asarray(mu_mm) + np.asarray(xi_mm)
    return (k_N_mm * sigma_mm / SQRT_2PI * np.exp(-s * s / (2.0 * sigma_mm**2))
            + 0.5 * k_N_mm * s * (erf(s / (np.sqrt(2.0) * sigma_mm)) + 1.0))


@dataclasses.dataclass(frozen=True)
class DiscLaw:
    """Eq 3.13, M = B (e^{A φ} − 1) per direction, restoring (Table 3.4).

    Arrays of shape (discs,) per direction.  ``A_per_deg``: Table 3.4 prints the unit 1/rad, but
    read that way a disc carries under 0.015 N·m (1e-5 N·m in flexion) at the segmental ranges
    of motion that Tables 2.14-2.16 measured under 1.5 N·m; read in 1/deg it carries 0.05-2.5
    N·m in extension, bending and rotation there, a disc's share of the applied load
    (tests/test_tissues.py checks both readings).  φ enters in degrees.
    """

    a_flexion: np.ndarray
    a_extension: np.ndarray
    a_lateral: np.ndarray
    a_axial: np.ndarray
    b_flexion: np.ndarray
    b_extension: np.ndarray
    b_lateral: np.ndarray
    b_axial: np.ndarray

    def moment_Nm(self, angles_rad: np.ndarray) -> np.ndarray:
        """Restoring moments (..., discs, 3) on flexion, lateral bending, axial rotation DOF.

        Args:
            angles_rad: (..., discs, 3) level angles (flexion, lateral bending, axial rotation).
        """
        deg = np.degrees(np.asarray(angles_rad, dtype=float))
        f, lb, ax = deg[..., 0], deg[..., 1], deg[..., 2]
        flex = np.where(f >= 0, -self.b_flexion * np.expm1(self.a_flexion * f),
                        self.b_extension * np.expm1(-self.a_extension * f))
        lat = -np.sign(lb) * self.b_lateral * np.expm1(self.a_lateral * np.abs(lb))
        rot = -np.sign(ax) * self.b_axial * np.expm1(self.a_axial * np.abs(ax))
        return np.stack([flex, lat, rot], axis=-1)
