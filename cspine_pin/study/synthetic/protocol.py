"""The protocol of thesis §4.2.1 as the synthetic subject performs it: postures, helmets, exertions,
sampling rates, movement profiles, the random streams, and the checks of a trial's conditions."""

from __future__ import annotations

import zlib

import numpy as np

from ...exceptions import InvalidInputError
from ...names import HELMETS
from ..strength import EXERTIONS

#: The 7 target postures of §4.2.1, head-thorax angles in degrees, columns (flexion,
#: lateral_bending, axial_rotation): flexion, bending to the left, rotation to the left positive.
POSTURES: dict[str, tuple[float, float, float]] = {
    "neutral": (0.0, 0.0, 0.0),
    "lat20": (0.0, 20.0, 0.0),
    "ext30": (-30.0, 0.0, 0.0),
    "flex45": (45.0, 0.0, 0.0),
    "rot45": (0.0, 0.0, 45.0),
    "rot45ext30": (-30.0, 0.0, 45.0),
    "rot45flex45": (45.0, 0.0, 45.0),
}
#: The helmet conditions of §4.2.1 and Table 5.1 (models/anatomy/helmets.yaml).
#: Sampling rates of §4.2.1: motion capture, and the EMG and load cell; EMG samples per frame.
RATE_HZ = 50.0
EMG_RATE_HZ = 1500.0
EMG_PER_FRAME = int(round(EMG_RATE_HZ / RATE_HZ))
#: MVE exertions (§4.2.1: flexion, extension, lateral bend; both sides here so that every channel
#: has a maximum): plateau activation by electrode on the (right, left) side.
MVE_EXERTIONS: dict[str, tuple[dict[str, float], dict[str, float]]] = {
    "flexion": ({"SCM": 1.0, "LS": 0.5, "CES": 0.15, "SPL": 0.15, "UT": 0.2},) * 2,
    "extension": ({"CES": 1.0, "SPL": 1.0, "UT": 1.0, "LS": 0.5, "SCM": 0.2},) * 2,
    "lateral_right": ({"LS": 1.0, "SCM": 0.7, "UT": 0.7, "SPL": 0.6, "CES": 0.6},
                      {"LS": 0.2, "SCM": 0.2, "UT": 0.2, "SPL": 0.2, "CES": 0.2}),
    "lateral_left": ({"LS": 0.2, "SCM": 0.2, "UT": 0.2, "SPL": 0.2, "CES": 0.2},
                     {"LS": 1.0, "SCM": 0.7, "UT": 0.7, "SPL": 0.6, "CES": 0.6}),
}
#: MVC exertions of §4.2.4 against the load cell: the pad exertions of
#: :data:`cspine_pin.study.strength.EXERTIONS` (the load's unit direction ON the head and the pad's point,
#: skull frame, m, unscaled, from the C0-C1 centre).
MVC_EXERTIONS: dict[str, tuple[tuple[float, float, float], tuple[float, float, float]]] = {
    name: (direction, point) for name, (direction, point) in EXERTIONS.items() if point is not None}


def minimum_jerk(tau: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """s(τ) = 10τ³ − 15τ⁴ + 6τ⁵ on τ ∈ [0, 1] (Flash and Hogan 1985) and its first two derivatives."""
    t = np.clip(np.asarray(tau, dtype=float), 0.0, 1.0)
    return (t**3 * (10.0 - 15.0 * t + 6.0 * t * t), 30.0 * t * t * (1.0 - t) ** 2,
            60.0 * t * (1.0 - t) * (1.0 - 2.0 * t))


def plateau_profile(time_s: np.ndarray, rest_s: float, move_s: float, hold_s: float
                    ) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """p(t), ṗ, p̈: 0 for ``rest_s``, minimum-jerk rise to 1 in ``move_s``, 1 for ``hold_s``, back, 0."""
    t = np.asarray(time_s, dtype=float)
    up = (t - rest_s) / move_s
    down = (t - rest_s - move_s - hold_s) / move_s
    s_up, d_up, dd_up = minimum_jerk(up)
    s_dn, d_dn, dd_dn = minimum_jerk(down)
    rising, falling = (up > 0) & (up < 1), (down > 0) & (down < 1)
    p = s_up - s_dn
    dp = np.where(rising, d_up, 0.0) - np.where(falling, d_dn, 0.0)
    ddp = np.where(rising, dd_up, 0.0) - np.where(falling, dd_dn, 0.0)
    return p, dp / move_s, ddp / move_s**2


def frame_times_s(rest_s: float, move_s: float, hold_s: float) -> np.ndarray:
    """The frame times (s, at :data:`RATE_HZ`) of a trial: rest, move, hold, move back, rest."""
    return np.arange(int(round((2 * rest_s + 2 * move_s + hold_s) * RATE_HZ))) / RATE_HZ


def stream(seed: int, *identity: str) -> np.random.Generator:
    """The generator of one thing (the subject's gains, an MVE exertion, a trial) for ``seed``."""
    return np.random.default_rng([seed] + [zlib.crc32(s.encode()) for s in identity])


def as_float32(x: np.ndarray) -> np.ndarray:
    """Values a C3D (4-byte floats) holds exactly."""
    return np.asarray(x, dtype=np.float32).astype(float)


def check_posture(posture: str, field: str = "posture") -> None:
    if posture not in POSTURES:
        raise InvalidInputError(field, f"unknown posture {posture!r}; known: {', '.join(POSTURES)}")


def check_helmet(helmet: str) -> None:
    if helmet not in HELMETS:
        raise InvalidInputError("helmet", f"unknown helmet {helmet!r}; known: {', '.join(HELMETS)}")


def check_exertion(exertion: str) -> None:
    if exertion not in MVC_EXERTIONS:
        raise InvalidInputError("exertion", f"unknown exertion {exertion!r}; known: {', '.join(MVC_EXERTIONS)}")


def check_repetition(repetition: int) -> int:
    if int(repetition) != repetition or repetition < 1:
        raise InvalidInputError("repetition", f"must be a whole number >= 1, got {repetition!r}")
    return int(repetition)


def check_timing(**durations_s: float) -> None:
    for field, value in durations_s.items():
        if not (np.isfinite(value) and value > 0):
            raise InvalidInputError(field, f"must be a positive duration in s, got {value!r}")
        if abs(value * RATE_HZ - round(value * RATE_HZ)) > 1e-9:
            raise InvalidInputError(field, f"must be a whole number of {1 / RATE_HZ:g}-s frames, got {value!r}")


__all__ = ["EMG_RATE_HZ", "HELMETS", "MVC_EXERTIONS", "MVE_EXERTIONS", "POSTURES", "RATE_HZ", "minimum_jerk",
           "plateau_profile"]
