"""Motion capture of a synthetic subject: the §4.2.1 markers at 50 Hz with Gaussian noise.

The markers follow from the head and thorax orientations
(:func:`cspine_pin.io.trial.markers_from_rotations`); the thorax faces ``heading_rad`` about the
lab's vertical, not the lab's x.  Every coordinate carries noise of SD ``noise_m`` and is rounded as
a C3D file in mm stores it.
"""

from __future__ import annotations

from typing import Mapping

import numpy as np

from ...io.trial import MARKERS, markers_from_rotations
from ...model.kinematics import rot_z
from .protocol import as_float32


def markers_float32(markers_m: Mapping[str, np.ndarray]) -> dict[str, np.ndarray]:
    """Markers rounded as a C3D in mm stores them, read back to m as the reader does."""
    return {k: as_float32(np.asarray(v) * 1000.0) * 1e-3 for k, v in markers_m.items()}


class MarkerSynthesis:
    """The noisy markers of a subject whose thorax faces ``heading_rad`` (rad, about the lab's z)."""

    def __init__(self, heading_rad: float, noise_m: float) -> None:
        self.heading_rad, self.noise_m = heading_rad, noise_m

    def thorax(self, n: int) -> np.ndarray:
        """(n, 3, 3) the upright thorax in the lab, facing the heading."""
        return np.repeat(rot_z(np.array([self.heading_rad])), n, axis=0)

    def moving(self, rng: np.random.Generator, head_rotation: np.ndarray, thorax_rotation: np.ndarray
               ) -> dict[str, np.ndarray]:
        """The markers of (n, 3, 3) head and thorax orientations in the lab, with noise."""
        clean = markers_from_rotations(head_rotation, thorax_rotation)
        return markers_float32({r: clean[r] + self.noise_m * rng.standard_normal(clean[r].shape) for r in MARKERS})

    def still(self, rng: np.random.Generator, n: int) -> tuple[dict[str, np.ndarray], np.ndarray]:
        """(markers, thorax (n, 3, 3)) of the subject sitting still in the neutral posture for n frames."""
        thorax = self.thorax(n)
        return self.moving(rng, thorax, thorax), thorax

    def __repr__(self) -> str:
        return f"MarkerSynthesis(heading {np.degrees(self.heading_rad):.1f}°, noise {1000 * self.noise_m:g} mm)"


__all__ = ["MarkerSynthesis", "markers_float32"]
