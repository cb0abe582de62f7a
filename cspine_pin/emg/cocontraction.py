"""Co-contraction indices of two muscles' normalised envelopes (the thesis's PyBiomech offered such
metrics, §3.5.1): Falconer and Winter (1985) and Rudolph et al. (2000)."""

from __future__ import annotations

import numpy as np

from ..exceptions import InvalidInputError


def _pair(a: np.ndarray, b: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    x, y = np.asarray(a, dtype=float), np.asarray(b, dtype=float)
    if x.shape != y.shape or x.ndim == 0 or len(x) == 0:
        raise InvalidInputError("emg", f"the two muscles need the same non-empty shape, got {x.shape} and {y.shape}")
    for name, v in (("emg_a", x), ("emg_b", y)):
        if not np.all(np.isfinite(v)) or np.any(v < 0):
            raise InvalidInputError(name, "must be finite, non-negative envelopes (normalised EMG)")
    return x, y


def cci_falconer_winter(emg_a: np.ndarray, emg_b: np.ndarray) -> float | np.ndarray:
    """Co-contraction index of Falconer and Winter (1985), in %, over the window (axis 0).

        CCI = 2 · I_ant / (I_ago + I_ant) · 100 %,   I_ant = ∫ min(a, b) dt,   I_ago + I_ant = ∫ (a + b) dt

    computed, as Winter's "common area", with the antagonist at each instant the less active of
    the two muscles: 100 % for identical activity, 0 % when one is silent.  The sampling is
    uniform, so sums stand for the integrals.  Inputs: normalised envelopes, (N,) or (N, ...).
    """
    a, b = _pair(emg_a, emg_b)
    total = (a + b).sum(axis=0)
    if np.any(total <= 0):
        raise InvalidInputError("emg", "no activity in the window: the Falconer-Winter index is undefined")
    out = 200.0 * np.minimum(a, b).sum(axis=0) / total
    return float(out) if np.ndim(out) == 0 else out


def cci_rudolph(emg_a: np.ndarray, emg_b: np.ndarray, per_sample: bool = False) -> float | np.ndarray:
    """Co-contraction index of Rudolph, Axe and Snyder-Mackler (2000), mean over the window.

        CCI_n = (lower_n / higher_n) · (lower_n + higher_n)

    at every sample n, lower and higher being the less and the more active muscle; the index is
    its mean over axis 0 (``per_sample=True`` returns CCI_n).  The ratio weighs how balanced the
    two are, the sum how strongly both are on; a sample with both silent contributes 0.
    Inputs: normalised envelopes (fraction of MVE).
    """
    a, b = _pair(emg_a, emg_b)
    lo, hi = np.minimum(a, b), np.maximum(a, b)
    ratio = np.divide(lo, hi, out=np.zeros_like(lo), where=hi > 0)
    cci = ratio * (lo + hi)
    if per_sample:
        return cci
    out = cci.mean(axis=0)
    return float(out) if np.ndim(out) == 0 else out
