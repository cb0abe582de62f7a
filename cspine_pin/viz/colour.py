"""The viewer's colour scale: an element's force (N) → RGB, one documented scale for every element type.

The scale runs linearly from 0 N to a full-scale force through five stops, each an RGB triple in
[0, 1], interpolated linearly in RGB:

    0 → blue (0.16, 0.38, 1.00), 0.25 → cyan (0.00, 0.80, 0.90), 0.5 → green (0.20, 0.85, 0.20),
    0.75 → yellow (1.00, 0.85, 0.00), 1 → red (1.00, 0.10, 0.05); above full scale: red.

A force that is not known (NaN: an unsolved frame) is grey (0.5, 0.5, 0.5).  Muscle and ligament
elements use the same stops, each with its own full-scale force (:meth:`ColourScale.for_forces`:
the 99th percentile of the forces shown, rounded up to 1, 2 or 5 × 10^k N), both in the legend.
"""

from __future__ import annotations

import dataclasses
import math

import numpy as np

#: (fraction of full scale, RGB) stops of the force scale.
STOPS: tuple[tuple[float, tuple[float, float, float]], ...] = (
    (0.0, (0.16, 0.38, 1.00)), (0.25, (0.00, 0.80, 0.90)), (0.5, (0.20, 0.85, 0.20)),
    (0.75, (1.00, 0.85, 0.00)), (1.0, (1.00, 0.10, 0.05)))
#: The colour of a force not known (an unsolved frame).
UNKNOWN_RGB = (0.5, 0.5, 0.5)
#: The percentile of the forces shown that the full scale covers.
FULL_SCALE_PERCENTILE = 99.0


def nice_ceiling(value: float) -> float:
    """The smallest of 1, 2, 5 × 10^k at or above ``value`` (> 0)."""
    exponent = math.floor(math.log10(value))
    for mantissa in (1.0, 2.0, 5.0, 10.0):
        candidate = mantissa * 10.0 ** exponent
        if candidate >= value * (1 - 1e-12):
            return candidate
    return 10.0 ** (exponent + 1)


@dataclasses.dataclass(frozen=True)
class ColourScale:
    """Force (N) → RGB on the stops of :data:`STOPS`, from 0 to ``full_scale_N``."""

    full_scale_N: float
    label: str = "force"

    @classmethod
    def for_forces(cls, forces_N: np.ndarray, label: str = "force", minimum_N: float = 1.0) -> "ColourScale":
        """The scale whose full scale is the 99th percentile of the finite ``forces_N``, rounded up
        (:func:`nice_ceiling`), at least ``minimum_N``."""
        finite = np.asarray(forces_N, dtype=float)
        finite = finite[np.isfinite(finite)]
        top = float(np.percentile(finite, FULL_SCALE_PERCENTILE)) if finite.size else 0.0
        return cls(nice_ceiling(max(top, minimum_N)), label)

    def rgb(self, force_N: np.ndarray) -> np.ndarray:
        """RGB in [0, 1], shape (..., 3), of forces (...,) in N; NaN → :data:`UNKNOWN_RGB`."""
        force = np.asarray(force_N, dtype=float)
        fraction = np.clip(force / self.full_scale_N, 0.0, 1.0)
        at = np.array([s[0] for s in STOPS])
        colours = np.array([s[1] for s in STOPS])
        out = np.stack([np.interp(fraction, at, colours[:, c]) for c in range(3)], axis=-1)
        out[~np.isfinite(force)] = UNKNOWN_RGB
        return out


def rgb_to_int(rgb) -> int:
    """0xRRGGBB of an RGB triple in [0, 1] (three.js's colour integer)."""
    r, g, b = (int(round(255 * float(np.clip(c, 0.0, 1.0)))) for c in rgb)
    return (r << 16) | (g << 8) | b
