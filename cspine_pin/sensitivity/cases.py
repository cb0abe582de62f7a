"""The trials a sensitivity analysis is run on, as picklable sources a Dask worker loads itself, and the
hold medians of a model on them (what every method differentiates or samples).

A source is the synthetic subject's posture trial (regenerated from its seed, identical on every
worker) or a manifest row (read from its files).  The three trials of §4.2.5 are
:data:`THESIS_TRIALS`: neutral, 45° flexion with 45° rotation (``rot45flex45``), 20° left lateral
bending (``lat20``), without helmet.
"""

from __future__ import annotations

import dataclasses
import threading
from typing import Sequence

import numpy as np

from ..exceptions import InvalidInputError
from ..model.neck import NeckModel
from ..pipeline import run_trial
from ..study.batch import _check_window, read_trial
from ..study.synthetic import SyntheticSubject
from .parameters import Perturber

#: the thesis's three trials (§4.2.5), postures of the synthetic protocol
THESIS_TRIALS = ("neutral", "rot45flex45", "lat20")


@dataclasses.dataclass(frozen=True)
class TrialSource:
    """Where a trial comes from: ``synthetic`` (seed, posture, helmet, timing) or ``manifest`` (a TrialSpec)."""

    name: str
    kind: str
    seed: int = 1
    posture: str = ""
    helmet: str = "none"
    hold_s: float = 15.0
    move_s: float = 2.0
    rest_s: float = 1.0
    spec: object = None

    def load(self) -> tuple[object, tuple[float, float]]:
        """(Trial, hold window in s), cached in this process."""
        key = repr(self)
        with _LOCK:
            if key not in _TRIALS:
                _TRIALS[key] = self._load()
            return _TRIALS[key]

    def _load(self):
        if self.kind == "synthetic":
            st = _subject(self.seed).trial(self.posture, self.helmet, hold_s=self.hold_s, move_s=self.move_s,
                                            rest_s=self.rest_s)
            return st.trial, tuple(float(x) for x in st.hold_window_s)
        trial = read_trial(self.spec)
        _check_window(self.spec, trial)
        window = self.spec.window
        if window is None:
            window = (float(trial.time_s[0]), float(trial.time_s[-1]))
        return trial, tuple(float(x) for x in window)


_LOCK = threading.Lock()
_TRIALS: dict[str, tuple] = {}
_SUBJECTS: dict[int, SyntheticSubject] = {}


def _subject(seed: int) -> SyntheticSubject:
    if seed not in _SUBJECTS:
        _SUBJECTS[seed] = SyntheticSubject(seed=seed)
    return _SUBJECTS[seed]


def thesis_sources(seed: int = 1, quick: bool = False) -> list[TrialSource]:
    """The synthetic subject's three thesis trials (``quick``: a 1-s hold, 1-s moves, 0.5-s rests)."""
    timing = dict(hold_s=1.0, move_s=1.0, rest_s=0.5) if quick else {}
    return [TrialSource(p, "synthetic", seed=seed, posture=p, **timing) for p in THESIS_TRIALS]


def manifest_sources(manifest) -> list[TrialSource]:
    """One source per posture row of a manifest (``cspine_pin.io.manifest.Manifest``)."""
    return [TrialSource(spec.trial, "manifest", spec=spec) for spec in manifest.trials]


@dataclasses.dataclass(frozen=True)
class ModelKey:
    """The subject's conditions, from which every process builds the same base model."""

    percentile: float = 50.0
    sex: str = "male"
    helmet: str = "none"

    def perturber(self) -> Perturber:
        with _LOCK:
            if self not in _PERTURBERS:
                _PERTURBERS[self] = Perturber(NeckModel.build(self.percentile, self.sex, self.helmet))
            return _PERTURBERS[self]


_PERTURBERS: dict[ModelKey, Perturber] = {}


def model_key(sources: Sequence[TrialSource]) -> ModelKey:
    """The one subject of the sources (InvalidInputError if they are of several)."""
    keys = set()
    for s in sources:
        trial, _ = s.load()
        keys.add(ModelKey(float(trial.subject.percentile), trial.subject.sex, trial.helmet))
    if len(keys) != 1:
        raise InvalidInputError("trials", f"a sensitivity analysis is of one subject and helmet; these trials have "
                                          f"{len(keys)}: {sorted(map(str, keys))}")
    return keys.pop()


def hold_medians(key: ModelKey, sources: Sequence[TrialSource], values: np.ndarray | None) -> np.ndarray:
    """(trials, 24) the hold medians (levels × compression, AP, ML shear) of run_trial with the model of
    ``values`` (None: the base model); NaN where a hold has no loads."""
    perturber = key.perturber()
    neck, anatomy = perturber(perturber.values if values is None else values)
    out = np.full((len(sources), 24), np.nan)
    for i, s in enumerate(sources):
        trial, window = s.load()
        result = run_trial(neck, trial, anatomy=anatomy)
        ds = result.dataset.sel(time=slice(*window))
        out[i] = ds["joint_load_N"].median("time", skipna=True).values.reshape(-1)
    return out
