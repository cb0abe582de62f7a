"""The synthetic subject's models: a NeckModel and its NeckEvaluator per helmet, built once, and the
frame problems of its motion at full activation (what the known muscle solution solves)."""

from __future__ import annotations

import numpy as np

from ...anatomy.anatomy import MuscleTable
from ...io.trial import Subject
from ...model.neck import DEFAULT_SPECIFIC_TENSION_N_CM2, NeckModel, validate_specific_tension
from ...pipeline import FrameProblem, NeckEvaluator


class SubjectModels:
    """The NeckModel and NeckEvaluator of one subject (percentile, sex, σ_max) under each helmet, built on first use."""

    def __init__(self, subject: Subject, specific_tension_N_cm2: float = DEFAULT_SPECIFIC_TENSION_N_CM2) -> None:
        self.subject = subject
        self.specific_tension_N_cm2 = validate_specific_tension(specific_tension_N_cm2)
        self._models: dict[str, NeckModel] = {}
        self._evaluators: dict[str, NeckEvaluator] = {}

    def model(self, helmet: str = "none") -> NeckModel:
        """The subject's NeckModel wearing ``helmet`` (built once)."""
        if helmet not in self._models:
            self._models[helmet] = NeckModel.build(self.subject.percentile, self.subject.sex, helmet,
                                                   specific_tension_N_cm2=self.specific_tension_N_cm2)
        return self._models[helmet]

    def evaluator(self, helmet: str = "none") -> NeckEvaluator:
        """The NeckEvaluator of :meth:`model` (built once)."""
        if helmet not in self._evaluators:
            self._evaluators[helmet] = NeckEvaluator(self.model(helmet))
        return self._evaluators[helmet]

    @property
    def muscles(self) -> MuscleTable:
        """The muscle table (the same whatever the helmet: that of any evaluator built)."""
        return self.evaluator(next(iter(self._evaluators), "none")).anatomy.muscles

    def problems(self, helmet: str, q: np.ndarray, v: np.ndarray, a: np.ndarray, thorax_rotation: np.ndarray,
                 force_N: np.ndarray | None = None, point_in_skull_m: np.ndarray | None = None) -> FrameProblem:
        """The frame problems (batched) of n frames at full activation.

        Args:
            q, v, a: (n, 48) joint positions, velocities, accelerations.
            thorax_rotation: (n, 3, 3) thorax orientation in the lab.
            force_N: (n, 3) load on the head, skull frame, or None; point_in_skull_m: (3,) its point.
        """
        ev = self.evaluator(helmet)
        loads = ev.dynamics.compute(q, v, a, trunk_rotation=thorax_rotation, external_force_N=force_N,
                                    external_point_in_skull_m=point_in_skull_m, external_frame="skull")
        return ev.frames(q, v, loads.tau, np.ones((len(q), ev.n_muscle)))

    def __repr__(self) -> str:
        built = ", ".join(self._models) or "none yet"
        return (f"SubjectModels({self.subject.percentile:g}th-percentile {self.subject.sex}; "
                f"helmets built: {built})")


__all__ = ["SubjectModels"]
