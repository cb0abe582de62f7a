"""Activation dynamics: from rectified EMG (or a neural excitation) to muscle activation (§2.3.1).

Every function here is a pure function of a sampled signal ``x`` of shape (N,) or (N, C), time
along axis 0 and one column per channel, and is vectorised over channels and samples.  The
models of the thesis, by name (:data:`ACTIVATION_MODELS`):

==============  ==============================================  ==================================
name            smoothing (linear, before MVE normalisation)    dynamics (after normalisation)
==============  ==============================================  ==================================
winter          critically damped 2nd-order low-pass (eq 2.8)   none: the linear envelope is A
hof             moving average, τ1 = 25 ms                      peak hold + exponential decay, eq 2.7
zajac           critically damped low-pass (u = envelope)       eq 2.9, backward Euler
opensim         critically damped low-pass (u = envelope)       eq 2.10, forward Euler
winters_stark   eq 2.11-2.12, backward Euler (u = rectified)    none
buchanan        dual-pass Butterworth, 6 Hz (Buchanan's e)      eq 2.15, then eq 2.17 (or eq 2.16)
==============  ==============================================  ==================================

The split into a linear *smoothing* and a possibly nonlinear *dynamics* stage is what lets the
EMG pipeline (:mod:`cspine_pin.emg.processing`) normalise to the MVE peak in between: the nonlinear models
(eq 2.9, 2.10, 2.16, 2.17) need an input in [0, 1].  The numerical schemes are the thesis's
(Figure 2.30): backward Euler for Zajac and Winters-Stark, forward Euler for OpenSim.

Default time constants, where the thesis gives none, are stated on each function; each ODE starts
in the steady state of its first input sample so that a trial does not begin with a transient.
"""

from __future__ import annotations

import dataclasses
import functools
import math
from typing import Any, Callable, Mapping

import numpy as np
from scipy.ndimage import maximum_filter1d
from scipy.signal import bilinear, lfilter, lfilter_zi

from ..exceptions import ConvergenceError, InvalidInputError
from ..signals import lowpass, validate_rate

#: Winter's correction for one pass of a critically damped 2nd-order filter, C = √(2^(1/2n) − 1), n = 1.
CRITICAL_DAMPING_CORRECTION = math.sqrt(2.0 ** 0.5 - 1.0)
#: §3.2.3: the electromechanical delay assumed where none was measured, and its cut-off.
DEFAULT_ELECTROMECHANICAL_DELAY_S = 0.040
DEFAULT_CUTOFF_HZ = 1.0 / (2.0 * math.pi * DEFAULT_ELECTROMECHANICAL_DELAY_S)


# --- helpers ----------------------------------------------------------------------------------
def _signal(x: np.ndarray, field: str = "emg") -> tuple[np.ndarray, bool]:
    """(N, C) float view of x and whether it was 1-D; finite samples only."""
    a = np.asarray(x, dtype=float)
    was_1d = a.ndim == 1
    if was_1d:
        a = a[:, None]
    if a.ndim != 2 or a.shape[0] == 0:
        raise InvalidInputError(field, f"must have shape (N,) or (N, C) with N > 0, got {np.shape(x)}")
    if not np.all(np.isfinite(a)):
        n, c = np.argwhere(~np.isfinite(a))[0]
        raise InvalidInputError(field, f"non-finite sample {a[n, c]} at sample {n} of column {c}")
    return a, was_1d


def _shape_back(y: np.ndarray, was_1d: bool) -> np.ndarray:
    return y[:, 0] if was_1d else y


def _positive(value: float, field: str) -> float:
    v = float(value)
    if not np.isfinite(v) or v <= 0:
        raise InvalidInputError(field, f"must be a positive number, got {value!r}")
    return v


def _per_channel(value: float | np.ndarray, n_channels: int, field: str) -> np.ndarray:
    v = np.broadcast_to(np.asarray(value, dtype=float), (n_channels,)) if np.ndim(value) == 0 \
        else np.asarray(value, dtype=float)
    if v.shape != (n_channels,):
        raise InvalidInputError(field, f"need one value per channel ({n_channels}), got shape {v.shape}")
    if not np.all(np.isfinite(v)) or np.any(v <= 0):
        raise InvalidInputError(field, f"must be positive numbers, got {v}")
    return v


def linear_recurrence(c: np.ndarray, d: np.ndarray, x_initial: np.ndarray) -> np.ndarray:
    """Solve x_n = c_n x_{n-1} + d_n (n = 0 … N−1, x_{−1} = ``x_initial``) along axis 0.

    A time-varying first-order recursion cannot go through ``lfilter``; it is solved here by an
    inclusive parallel-prefix scan (Hillis-Steele) of the affine maps x ↦ c x + d, which compose
    as (c₂, d₂)∘(c₁, d₁) = (c₂c₁, c₂d₁ + d₂): ⌈log₂ N⌉ vectorised passes and no loop over samples.
    Stable for |c| ≤ 1, where products only shrink.  Blocked: the scan runs inside blocks of
    ``block`` samples, then over the block ends, so the full array is swept log₂(block) + 1 times.
    """
    c = np.asarray(c, dtype=float)
    d = np.array(d, dtype=float)
    d[0] = d[0] + c[0] * x_initial
    n, block = len(c), 128
    n_blocks = -(-n // block)
    pad = n_blocks * block - n
    # Padding with the identity map (c = 1, d = 0) leaves the carried value unchanged.
    cb = np.concatenate([c, np.ones((pad,) + c.shape[1:])]).reshape((n_blocks, block) + c.shape[1:])
    db = np.concatenate([d, np.zeros((pad,) + d.shape[1:])]).reshape((n_blocks, block) + d.shape[1:])
    _scan(cb, db, axis=1)
    ce, de = cb[:, -1].copy(), db[:, -1].copy()
    _scan(ce, de, axis=0)
    carry = np.concatenate([np.zeros((1,) + de.shape[1:]), de[:-1]])     # value entering each block
    out = db + cb * carry[:, None]
    return out.reshape((n_blocks * block,) + c.shape[1:])[:n]


def _scan(c: np.ndarray, d: np.ndarray, axis: int) -> None:
    """In-place inclusive scan of affine maps along ``axis`` (0 or 1), Hillis-Steele."""
    k, n = 1, c.shape[axis]
    while k < n:
        hi = (slice(None),) * axis + (slice(k, None),)
        lo = (slice(None),) * axis + (slice(None, -k),)
        d[hi] = d[hi] + c[hi] * d[lo]
        c[hi] = c[hi] * c[lo]
        k *= 2


# --- Winter: critically damped low-pass (eq 2.8, §3.2.3) ---------------------------------------
def cutoff_from_delay_hz(electromechanical_delay_s: float | np.ndarray) -> float | np.ndarray:
    """f_c = 1 / (2π T) from a twitch time or electromechanical delay T in s (eq 2.8, Table 3.5)."""
    t = np.asarray(electromechanical_delay_s, dtype=float)
    if not np.all(np.isfinite(t)) or np.any(t <= 0):
        raise InvalidInputError("electromechanical_delay_s", f"must be positive, got {electromechanical_delay_s!r}")
    f = 1.0 / (2.0 * np.pi * t)
    return float(f) if f.ndim == 0 else f


@functools.lru_cache(maxsize=256)
def critically_damped_coefficients(cutoff_hz: float, rate_hz: float) -> tuple[np.ndarray, np.ndarray]:
    """(b, a) of Winter's single-pass critically damped 2nd-order low-pass, -3 dB at ``cutoff_hz``.

    Analog prototype H(s) = ω₀² / (s + ω₀)², a double real pole: no overshoot, the shape of a
    muscle twitch (Milner-Brown et al. 1973).  One such section is -3 dB at ω₀·√(√2 − 1), so ω₀
    is the requested cut-off divided by Winter's correction C = √(2^(1/2n) − 1) for n = 1 pass
    (Winter 2009, §3.4.4.4), pre-warped for the bilinear transform so that the *digital* filter is
    -3 dB exactly at ``cutoff_hz``:

        ω₀ = 2 f_s · tan(π f_c / f_s) / C,      (b, a) = bilinear(ω₀², s² + 2ω₀ s + ω₀²)

    which reproduces Winter's closed-form coefficients (a₀ = K₂/(1 + K₁ + K₂), K₁ = 2ω_c, K₂ = ω_c²).
    The digital double pole (1 − k)/(1 + k), k = tan(π f_c/f_s)/C, must stay positive for the
    impulse response to stay non-negative, which bounds f_c below ≈ 0.18 f_s.
    """
    rate_hz = validate_rate(rate_hz)
    cutoff_hz = _positive(cutoff_hz, "cutoff_hz")
    k = math.tan(math.pi * cutoff_hz / rate_hz) / CRITICAL_DAMPING_CORRECTION if cutoff_hz < rate_hz / 2 else math.inf
    if not k < 1.0:
        limit = rate_hz * math.atan(CRITICAL_DAMPING_CORRECTION) / math.pi
        raise InvalidInputError("cutoff_hz", f"{cutoff_hz:g} Hz is too close to the sampling rate {rate_hz:g} Hz: "
                                             f"a critically damped single pass needs f_c < {limit:.1f} Hz "
                                             "or it would ring")
    omega0 = 2.0 * rate_hz * k
    b, a = bilinear([omega0 ** 2], [1.0, 2.0 * omega0, omega0 ** 2], fs=rate_hz)
    b, a = np.asarray(b, dtype=float), np.asarray(a, dtype=float)
    b.flags.writeable = a.flags.writeable = False          # cached: shared by every caller
    return b, a


def critically_damped_lowpass(x: np.ndarray, rate_hz: float, cutoff_hz: float | np.ndarray = DEFAULT_CUTOFF_HZ,
                              start: str = "steady") -> np.ndarray:
    """Winter's linear envelope: one causal pass of the critically damped filter, per channel.

    Args:
        x: (N,) or (N, C) signal, usually the full-wave rectified EMG.
        rate_hz: sampling rate.
        cutoff_hz: -3 dB frequency, one value or one per channel (f_c = 1/(2π EMD), Table 3.5).
        start: ``"steady"`` starts each channel in the filter's steady state for the mean of its
            first twitch time 1/(2π f_c) of samples (a start from rest would add a spurious rise
            over the first ~100 ms of every trial); ``"rest"`` starts from zero.

    The single pass delays the envelope on purpose: the lag stands for the electromechanical delay.
    """
    a_x, was_1d = _signal(x)
    rate_hz = validate_rate(rate_hz)
    if start not in ("steady", "rest"):
        raise InvalidInputError("start", f"must be 'steady' or 'rest', got {start!r}")
    fc = _per_channel(cutoff_hz, a_x.shape[1], "cutoff_hz")
    y = np.empty_like(a_x)
    # Channels sharing a cut-off share one lfilter call (a loop over a handful of groups, not samples).
    for value in np.unique(fc):
        cols = np.flatnonzero(fc == value)
        b, a = critically_damped_coefficients(float(value), float(rate_hz))
        if start == "rest":
            zi = np.zeros((2, len(cols)))
        else:
            n0 = max(1, int(round(rate_hz / (2.0 * np.pi * value))))
            zi = lfilter_zi(b, a)[:, None] * a_x[:n0, cols].mean(axis=0)[None, :]
        y[:, cols], _ = lfilter(b, a, a_x[:, cols], axis=0, zi=zi)
    return _shape_back(y, was_1d)


# --- Hof and Van den Berg (eq 2.7) ----------------------------------------------------------------
def moving_average(x: np.ndarray, rate_hz: float, window_s: float = 0.025) -> np.ndarray:
    """Causal moving average over the last ``window_s`` (Hof and Van den Berg's τ₁ = 25 ms).

    y_n = (1/w) Σ_{k=n−w+1..n} x_k with w = round(window_s · rate_hz); the first w − 1 samples
    average what has been recorded so far.
    """
    a_x, was_1d = _signal(x)
    w = max(1, int(round(_positive(window_s, "window_s") * validate_rate(rate_hz))))
    csum = np.cumsum(a_x, axis=0)
    y = np.empty_like(a_x)
    head = min(w, len(a_x))
    y[:head] = csum[:head] / np.arange(1, head + 1)[:, None]
    y[w:] = (csum[w:] - csum[:-w]) / w
    return _shape_back(y, was_1d)


def hof_active_state(u: np.ndarray, rate_hz: float, tau2_s: float = 0.040, tau3_s: float = 0.050) -> np.ndarray:
    """Eq 2.7 (Hof and Van den Berg 1981): peak hold for τ₂, then exponential decay with τ₃.

        A(t) = max over Δt ≥ 0 of  u(t − Δt)                          for 0 ≤ Δt < τ₂
                                   u(t − Δt) · exp(−(Δt − τ₂)/τ₃)      for τ₂ ≤ Δt

    Vectorised: the first branch is a causal running maximum over τ₂; the second is
    w(t − τ₂) with w_n = max_{k ≤ n} u_k e^{−(n−k)h/τ₃}, a cumulative maximum in the log domain
    (log u_k + k h/τ₃), which never overflows.  Defaults (the thesis gives no values): τ₂ = 40 ms,
    the §3.2.3 electromechanical delay that the window is meant to induce; τ₃ = 50 ms, the
    deactivation time constant used with the OpenSim model.
    """
    a_u, was_1d = _signal(u)
    if np.any(a_u < 0):
        raise InvalidInputError("u", "eq 2.7 needs a non-negative input (rectified EMG)")
    rate_hz = validate_rate(rate_hz)
    h = 1.0 / rate_hz
    m2 = max(1, int(round(_positive(tau2_s, "tau2_s") * rate_hz)))
    decay = h / _positive(tau3_s, "tau3_s")
    held = maximum_filter1d(a_u, size=m2, axis=0, origin=(m2 - 1) // 2, mode="nearest")
    k = np.arange(len(a_u))[:, None] * decay
    with np.errstate(divide="ignore"):
        log_w = np.maximum.accumulate(np.log(a_u) + k, axis=0) - k
    decayed = np.zeros_like(a_u)
    decayed[m2:] = np.exp(log_w[:-m2])
    return _shape_back(np.maximum(held, decayed), was_1d)


# --- first-order ODE models (eq 2.9, 2.10) and Winters-Stark (eq 2.11-2.13) -----------------------
def zajac_activation(u: np.ndarray, rate_hz: float, tau_act_s: float = 0.015, beta: float = 0.3) -> np.ndarray:
    """Eq 2.9 (Zajac 1989), backward Euler as in Figure 2.30:

        dA/dt + (1/τ_act)(β + (1 − β) u) A = u / τ_act
        A_n = (A_{n−1} + h u_n/τ_act) / (1 + h (β + (1 − β) u_n)/τ_act)

    The deactivation time constant is τ_act/β (the thesis prints β/τ_act).  Defaults: τ_act = 15 ms,
    β = 0.3 (deactivation 50 ms), within Zajac's ranges.  u is the normalised linear envelope.
    """
    a_u, was_1d = _signal(u)
    rate_hz = validate_rate(rate_hz)
    tau = _positive(tau_act_s, "tau_act_s")
    if not 0 < beta <= 1:
        raise InvalidInputError("beta", f"must lie in (0, 1], got {beta!r}")
    h = 1.0 / rate_hz
    c = 1.0 / (1.0 + h * (beta + (1.0 - beta) * a_u) / tau)
    d = c * h * a_u / tau
    u0 = a_u[0]
    a0 = u0 / (beta + (1.0 - beta) * u0)
    # A_{-1} is the steady state for u_0, so a constant input gives a constant activation.
    y = linear_recurrence(c, d, a0)
    return _shape_back(y, was_1d)


def opensim_activation(u: np.ndarray, rate_hz: float, tau_a_s: float = 0.015, tau_d_s: float = 0.050,
                       max_iterations: int = 200) -> np.ndarray:
    """Eq 2.10 (OpenSim, Delp et al. 2007), forward Euler as in Figure 2.30:

        dA/dt = (u − A)(u/τ_a + (1 − u)/τ_d)   if u ≥ A
                (u − A)/τ_d                    if u < A

    One step maps A_n to p₁(A_n) (activation branch) or p₂(A_n) (deactivation branch), two affine
    maps that meet at A = u_n.  For u ≥ 0 and τ_a ≤ τ_d the activation slope is the steeper, so
    the branch taken is the larger of the two: A_{n+1} = max(p₁(A_n), p₂(A_n)).  That recursion is
    solved without a loop over samples by policy iteration: fix the branch of every sample, solve
    the linear recursion by :func:`linear_recurrence`, re-pick the branches; the iterates rise
    monotonically to the solution and stop, exactly, when no branch changes (a few passes).
    Defaults τ_a = 15 ms, τ_d = 50 ms (Thelen 2003, as used with OpenSim).
    """
    a_u, was_1d = _signal(u)
    if np.any(a_u < 0):
        raise InvalidInputError("u", "eq 2.10 needs a non-negative excitation")
    rate_hz = validate_rate(rate_hz)
    tau_a, tau_d = _positive(tau_a_s, "tau_a_s"), _positive(tau_d_s, "tau_d_s")
    if tau_a > tau_d:
        raise InvalidInputError("tau_a_s", f"activation ({tau_a} s) must not be slower than deactivation ({tau_d} s)")
    h = 1.0 / rate_hz
    k_act = a_u / tau_a + (1.0 - a_u) / tau_d
    if h * max(float(k_act.max()), 1.0 / tau_d) >= 1.0:
        raise InvalidInputError("rate_hz", f"{rate_hz:g} Hz is too slow for a stable forward Euler step "
                                           f"with τ_a = {tau_a} s")
    # Step n+1 uses u_n: shift so that row n of (c, d) advances A_{n-1} to A_n.
    un, ka = a_u[:-1], k_act[:-1]
    c_act, d_act = 1.0 - h * ka, h * ka * un
    c_dea, d_dea = np.full_like(un, 1.0 - h / tau_d), h * un / tau_d
    a0 = a_u[0]
    branch = np.zeros(un.shape, dtype=bool)            # start from the lower bound: deactivation only
    for _ in range(max_iterations):
        rest = linear_recurrence(np.where(branch, c_act, c_dea), np.where(branch, d_act, d_dea), a0)
        a = np.vstack([a0[None], rest])
        new = un >= a[:-1]
        if np.array_equal(new, branch):
            return _shape_back(a, was_1d)
        branch = new
    raise ConvergenceError(f"eq 2.10 policy iteration did not settle in {max_iterations} passes")


def winters_stark_activation(u: np.ndarray, rate_hz: float, tau_a_s: float = 0.015,
                             tau_d_s: float = 0.050) -> np.ndarray:
    """Eq 2.11-2.12 (Winters and Stark 1985), backward Euler as in Figure 2.30:

        dE/dt = (u − E)/τ_d,        dA/dt = (E − A)/τ_a

    i.e. τ_a τ_d Ä + (τ_a + τ_d) Ȧ + A = u (eq 2.13): Winter's critically damped filter when
    τ_a = τ_d.  Each backward-Euler stage is y_n = (y_{n−1} + (h/τ) x_n)/(1 + h/τ), an LTI filter.
    The time constants enter as the thesis writes them (τ_d drives E); defaults 15 ms and 50 ms.
    u is the rectified EMG, so this model is its own smoothing.
    """
    a_u, was_1d = _signal(u)
    rate_hz = validate_rate(rate_hz)
    h = 1.0 / rate_hz
    y = a_u
    for tau in (_positive(tau_d_s, "tau_d_s"), _positive(tau_a_s, "tau_a_s")):
        g = (h / tau) / (1.0 + h / tau)
        b, a = np.array([g]), np.array([1.0, -(1.0 - g)])
        y, _ = lfilter(b, a, y, axis=0, zi=lfilter_zi(b, a)[:, None] * y[0][None, :])
    return _shape_back(y, was_1d)


# --- Buchanan et al. (eq 2.14-2.17) ---------------------------------------------------------------
def buchanan_neural_activation(e: np.ndarray, rate_hz: float, gamma1: float = -0.5, gamma2: float = -0.5,
                               delay_s: float = 0.040) -> np.ndarray:
    """Eq 2.15: u_i = α e_{i−d} − β₁ u_{i−1} − β₂ u_{i−2}, the digital form of eq 2.14.

    β₁ = γ₁ + γ₂, β₂ = γ₁γ₂, α = β₁ + β₂ + 1 (unit gain at rest); |γ₁|, |γ₂| < 1 for stability
    (the poles are z = −γ₁, −γ₂).  d = round(delay_s · rate_hz) frames of electromechanical delay.
    γ is per sample, so it depends on the rate; the defaults (−0.5, a double pole at 0.5, about a
    millisecond at 1500 Hz) keep the shape of e and leave the lag to d = 40 ms, the §3.2.3 delay.
    """
    a_e, was_1d = _signal(e)
    rate_hz = validate_rate(rate_hz)
    for name, g in (("gamma1", gamma1), ("gamma2", gamma2)):
        if not (np.isfinite(g) and abs(g) < 1):
            raise InvalidInputError(name, f"must satisfy |{name}| < 1 for a stable filter, got {g!r}")
    if not (np.isfinite(delay_s) and delay_s >= 0):
        raise InvalidInputError("delay_s", f"must be >= 0, got {delay_s!r}")
    beta1, beta2 = gamma1 + gamma2, gamma1 * gamma2
    alpha = beta1 + beta2 + 1.0
    d = int(round(delay_s * rate_hz))
    delayed = np.vstack([np.repeat(a_e[:1], d, axis=0), a_e[:len(a_e) - d]]) if d else a_e
    delayed = delayed[:len(a_e)]
    b, a = np.array([alpha]), np.array([1.0, beta1, beta2])
    y, _ = lfilter(b, a, delayed, axis=0, zi=lfilter_zi(b, a)[:, None] * delayed[0][None, :])
    return _shape_back(y, was_1d)


def buchanan_exponential(u: np.ndarray, kappa: float = -2.0) -> np.ndarray:
    """Eq 2.17: A = (e^{κu} − 1)/(e^{κ} − 1); κ < 0 bends the curve up (Lloyd and Besier 2003
    bound it by −3 < κ < 0; the default is mid-range); κ → 0 is the identity."""
    a_u = np.asarray(u, dtype=float)
    if not np.isfinite(kappa):
        raise InvalidInputError("kappa", f"must be finite, got {kappa!r}")
    if abs(kappa) < 1e-9:
        return a_u.copy()
    return np.expm1(kappa * a_u) / np.expm1(kappa)


def buchanan_log_linear(u: np.ndarray, c: float = 10.0, d: float | None = None, m: float | None = None,
                        b: float | None = None) -> np.ndarray:
    """Eq 2.16: A = d ln(c u + 1) for 0 ≤ u < 0.3,  A = m u + b for u ≥ 0.3.

    Given only the curvature c, d, m and b follow (Manal and Buchanan 2003) from A(1) = 1 and the
    value and slope matching at u = 0.3:  m = d c/(0.3 c + 1), b = 1 − m,
    d = 1 / (ln(0.3 c + 1) + 0.7 c/(0.3 c + 1)).  The linear branch continues above u = 1.
    """
    a_u = np.asarray(u, dtype=float)
    if np.any(a_u < 0):
        raise InvalidInputError("u", "eq 2.16 is defined for u >= 0")
    given = [v is not None for v in (d, m, b)]
    if any(given) and not all(given):
        raise InvalidInputError("d, m, b", "give all three of eq 2.16's d, m, b, or none to derive them from c")
    c = _positive(c, "c")
    if d is None:
        d = 1.0 / (math.log(0.3 * c + 1.0) + 0.7 * c / (0.3 * c + 1.0))
        m = d * c / (0.3 * c + 1.0)
        b = 1.0 - m
    return np.where(a_u < 0.3, d * np.log1p(c * a_u), m * a_u + b)


# --- models by name ---------------------------------------------------------------------------------
Smoothing = Callable[[np.ndarray, float, np.ndarray], np.ndarray]
Dynamics = Callable[[np.ndarray, float], np.ndarray]


def _identity(u: np.ndarray, rate_hz: float) -> np.ndarray:
    return np.asarray(u, dtype=float)


def _winter_smoothing(x: np.ndarray, rate_hz: float, cutoff_hz: np.ndarray) -> np.ndarray:
    return critically_damped_lowpass(x, rate_hz, cutoff_hz)


@dataclasses.dataclass(frozen=True)
class ActivationModel:
    """An activation model of §2.3.1: a linear smoothing, MVE normalisation, then dynamics.

    Attributes:
        name: one of :data:`ACTIVATION_MODELS`.
        equation: the thesis equations it implements.
        input: ``"rectified_emg"`` (the model starts from full-wave rectified EMG) or
            ``"excitation"`` (its equation is driven by a neural excitation u, which from EMG is
            the normalised linear envelope, §2.3.1).
        smooth: (x, rate_hz, cutoff_hz per channel) → smoothed x; linear, so it commutes with the
            MVE normalisation that follows.
        dynamics: (u, rate_hz) → A, applied to the normalised signal.
        params: the parameter values in use.
    """

    name: str
    equation: str
    input: str
    smooth: Smoothing
    dynamics: Dynamics
    params: Mapping[str, Any]

    def respond(self, signal: np.ndarray, rate_hz: float, cutoff_hz: float | np.ndarray = DEFAULT_CUTOFF_HZ) -> np.ndarray:
        """The model's response to its own kind of input (what Figure 2.30 plots for a box).

        Rectified-EMG models smooth then run their dynamics; excitation models (Zajac, OpenSim)
        take ``signal`` as u directly.
        """
        a, was_1d = _signal(signal, "signal")
        if self.input == "excitation":
            return _shape_back(self.dynamics(a, rate_hz), was_1d)
        fc = _per_channel(cutoff_hz, a.shape[1], "cutoff_hz")
        return _shape_back(self.dynamics(self.smooth(a, rate_hz, fc), rate_hz), was_1d)

    def __repr__(self) -> str:
        p = ", ".join(f"{k}={v:g}" if isinstance(v, float) else f"{k}={v!r}" for k, v in self.params.items())
        return f"ActivationModel({self.name!r}, {self.equation}, input={self.input}{', ' + p if p else ''})"


_DEFAULTS: dict[str, dict[str, Any]] = {
    "winter": {},
    "hof": {"tau1_s": 0.025, "tau2_s": 0.040, "tau3_s": 0.050},
    "zajac": {"tau_act_s": 0.015, "beta": 0.3},
    "opensim": {"tau_a_s": 0.015, "tau_d_s": 0.050},
    "winters_stark": {"tau_a_s": 0.015, "tau_d_s": 0.050},
    "buchanan": {"envelope_cutoff_hz": 6.0, "gamma1": -0.5, "gamma2": -0.5, "delay_s": 0.040,
                 "nonlinearity": "exponential", "kappa": -2.0, "c": 10.0},
}
#: The activation models available by name.
ACTIVATION_MODELS: tuple[str, ...] = tuple(_DEFAULTS)


def _buchanan_dynamics(u: np.ndarray, rate_hz: float, gamma1: float, gamma2: float, delay_s: float,
                       nonlinearity: str, kappa: float, c: float) -> np.ndarray:
    # The dual-pass Butterworth undershoots after a fall; a neural activation below zero has no
    # meaning, so it is clipped before the nonlinearity (eq 2.16-2.17 start at u = 0).
    neural = np.maximum(buchanan_neural_activation(u, rate_hz, gamma1, gamma2, delay_s), 0.0)
    if nonlinearity == "exponential":
        return buchanan_exponential(neural, kappa)
    return buchanan_log_linear(neural, c)


def activation_model(name: str, **params: Any) -> ActivationModel:
    """The named model of §2.3.1 with its defaults, any of which ``params`` overrides.

    Parameters by model (defaults in :data:`_DEFAULTS`): hof: tau1_s, tau2_s, tau3_s; zajac:
    tau_act_s, beta; opensim and winters_stark: tau_a_s, tau_d_s; buchanan: envelope_cutoff_hz
    (the dual-pass Butterworth of e), gamma1, gamma2, delay_s, nonlinearity ("exponential" =
    eq 2.17 with kappa, "log_linear" = eq 2.16 with c).  Winter's cut-off comes per channel from
    the electromechanical delays (see :func:`cspine_pin.emg.processing.process_emg`).
    """
    if name not in _DEFAULTS:
        raise InvalidInputError("model", f"unknown activation model {name!r}; known: {', '.join(ACTIVATION_MODELS)}")
    unknown = set(params) - set(_DEFAULTS[name])
    if unknown:
        raise InvalidInputError("params", f"{name} has no parameter {', '.join(sorted(unknown))}; "
                                          f"its parameters: {', '.join(_DEFAULTS[name]) or 'none'}")
    p = {**_DEFAULTS[name], **params}
    if name == "winter":
        return ActivationModel(name, "eq 2.8 (§3.2.3)", "rectified_emg", _winter_smoothing, _identity, p)
    if name == "hof":
        def smooth(x: np.ndarray, rate_hz: float, cutoff_hz: np.ndarray) -> np.ndarray:
            return moving_average(x, rate_hz, p["tau1_s"])
        return ActivationModel(name, "eq 2.7", "rectified_emg", smooth,
                               functools.partial(_call_rate, hof_active_state, tau2_s=p["tau2_s"], tau3_s=p["tau3_s"]), p)
    if name == "zajac":
        return ActivationModel(name, "eq 2.9", "excitation", _winter_smoothing,
                               functools.partial(_call_rate, zajac_activation, tau_act_s=p["tau_act_s"], beta=p["beta"]), p)
    if name == "opensim":
        return ActivationModel(name, "eq 2.10", "excitation", _winter_smoothing,
                               functools.partial(_call_rate, opensim_activation, tau_a_s=p["tau_a_s"], tau_d_s=p["tau_d_s"]), p)
    if name == "winters_stark":
        def smooth_ws(x: np.ndarray, rate_hz: float, cutoff_hz: np.ndarray) -> np.ndarray:
            return winters_stark_activation(x, rate_hz, p["tau_a_s"], p["tau_d_s"])
        return ActivationModel(name, "eq 2.11-2.13", "rectified_emg", smooth_ws, _identity, p)
    if p["nonlinearity"] not in ("exponential", "log_linear"):
        raise InvalidInputError("nonlinearity", f"must be 'exponential' (eq 2.17) or 'log_linear' (eq 2.16), "
                                                f"got {p['nonlinearity']!r}")

    def smooth_b(x: np.ndarray, rate_hz: float, cutoff_hz: np.ndarray) -> np.ndarray:
        # Buchanan's e(t): a zero-lag 2nd-order Butterworth run forward and backward (4th order).
        return lowpass(x, rate_hz, p["envelope_cutoff_hz"])
    dyn = functools.partial(_call_rate, _buchanan_dynamics, gamma1=p["gamma1"], gamma2=p["gamma2"],
                            delay_s=p["delay_s"], nonlinearity=p["nonlinearity"], kappa=p["kappa"], c=p["c"])
    return ActivationModel(name, "eq 2.14-2.17", "rectified_emg", smooth_b, dyn, p)


def _call_rate(fn: Callable[..., np.ndarray], u: np.ndarray, rate_hz: float, **kw: Any) -> np.ndarray:
    return fn(u, rate_hz, **kw)
