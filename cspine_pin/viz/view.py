"""The viewer's entry points: a model or a result, as an offline HTML file or on a live server."""

from __future__ import annotations

from pathlib import Path
from typing import Sequence

import meshcat
import numpy as np
import xarray as xr

from ..anatomy.anatomy import Anatomy
from ..exceptions import InvalidInputError
from ..files import check_output, write_atomically
from ..model.neck import NeckModel
from .animation import MAX_KEYS, draw_result
from .legend import model_legend
from .recorder import SceneRecorder
from .result_file import model_of, open_result, select_frames
from .scene import NeckScene


def _dataset(result, field: str) -> xr.Dataset:
    """A TrialResult, its dataset or a result.nc path → the dataset (checked)."""
    if isinstance(result, (str, Path)):
        return open_result(result, field)
    ds = getattr(result, "dataset", result)
    if not isinstance(ds, xr.Dataset) or "q" not in ds.data_vars:
        raise InvalidInputError(field, "not a TrialResult, its dataset or a result.nc file")
    return ds


def draw_model(viewer: meshcat.Visualizer, neck: NeckModel, q: np.ndarray | None = None,
               anatomy: Anatomy | None = None) -> NeckScene:
    """The model in posture q (default neutral): bones, elements, centres, helmet, legend."""
    scene = NeckScene(viewer, neck, anatomy)
    q = neck.neutral() if q is None else np.asarray(q, dtype=float)
    title = f"{neck.percentile:g}th-percentile {neck.sex}, helmet {neck.helmet}"
    scene.draw(q, legend_png=model_legend(title))
    return scene


def draw_result_file(viewer: meshcat.Visualizer, result, frames: str | Sequence[int] | None = None,
                     max_keys: int = MAX_KEYS, field: str = "RESULT") -> dict:
    """A result (TrialResult, dataset or result.nc) animated over ``frames`` (see ``select_frames``);
    returns the ``scene``, the ``dataset`` and what :func:`~cspine_pin.viz.animation.draw_result` drew."""
    ds = _dataset(result, field)
    chosen = _frames(frames, ds.sizes["time"])
    neck = model_of(ds, field)
    anatomy = Anatomy(neck)
    if list(ds["muscle_element"].values) != list(anatomy.muscles.element_names) or \
            list(ds["ligament_element"].values) != list(anatomy.ligaments.element_names):
        raise InvalidInputError(field, "its muscle or ligament elements are not this version's model's")
    scene = NeckScene(viewer, neck, anatomy)
    return {"scene": scene, "dataset": ds, **draw_result(scene, ds, chosen, max_keys)}


def _frames(frames, n_frames: int) -> np.ndarray:
    if frames is None or isinstance(frames, str):
        return select_frames(frames, n_frames)
    chosen = np.asarray(frames, dtype=int)
    if chosen.size == 0 or chosen.min() < 0 or chosen.max() >= n_frames:
        raise InvalidInputError("frames", f"outside the trial (frames 0-{n_frames - 1})")
    return chosen


def write_html(recorder: SceneRecorder, path: str | Path, title: str) -> Path:
    path = Path(path)
    html = recorder.static_html(title)
    write_atomically(path, lambda tmp: Path(tmp).write_text(html, encoding="utf-8"))
    return path


def export_result_html(result, path: str | Path, frames: str | Sequence[int] | None = None,
                       max_keys: int = MAX_KEYS) -> dict:
    """Write a result's animation as one offline HTML file (meshcat's static export); returns what
    :func:`draw_result_file` drew and ``path``."""
    check_output(path, "html", "file")
    recorder = SceneRecorder()
    drawn = draw_result_file(meshcat.Visualizer(window=recorder), result, frames, max_keys)
    title = f"cspine view: {drawn['dataset'].attrs.get('trial', '')}".strip()
    return {**drawn, "path": write_html(recorder, path, title)}


def export_model_html(neck: NeckModel, path: str | Path, q: np.ndarray | None = None) -> Path:
    """Write the model in posture q as one offline HTML file."""
    check_output(path, "html", "file")
    recorder = SceneRecorder()
    draw_model(meshcat.Visualizer(window=recorder), neck, q)
    return write_html(recorder, path, f"cspine view: {neck!r}")
