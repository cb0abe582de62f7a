"""A trial result as a meshcat animation: the recorded motion, the forces in colour, the loads as arrows.

* Motion: the bones, every element's tubes, the centres and the helmet follow the result's posture
  ``q``.
* Colour: each muscle element by its gained force (``gained_force_N``, the solution), each ligament
  element by its force, on :mod:`cspine_pin.viz.colour`'s scale (full scales in the legend); grey
  on a frame without loads (not solved and not soft).
* Arrows (``/meshcat/cspine/loads/<level>``): at each level's centre of rotation, the bone-on-bone
  force the inferior vertebra exerts on the superior one (``joint_load_N``: compression along the
  level frame's z, AP shear along x, ML shear along −y), :data:`MM_PER_N` long per newton (10 N per
  mm); hidden on frames without loads.
* Marks: "soft frame" (orange) and "unsolved frame" (red) labels on the camera, shown exactly on
  those frames.

Decimation: the animation has at most :data:`MAX_KEYS` keys, evenly spaced over the frames shown
(every ``ceil(frames / MAX_KEYS)``-th, the last one kept), between which the viewer interpolates
(positions linearly, rotations by slerp, colours linearly); the status labels keep every change.
A key costs about 115 kB in the HTML file (1,403 tube segments, 638 colours), so a 60-s trial at
100 Hz makes the same ~17 MB file as the demo's 21-s trials, and the browser updates ~5,000 tracks per
frame however long the trial.  ``--frames START:STOP:STEP`` picks the frames shown (or one frame).
"""

from __future__ import annotations

import dataclasses
import math

import numpy as np
import xarray as xr
from scipy.spatial.transform import Rotation

from ..names import LEVELS
from .colour import ColourScale, rgb_to_int
from .legend import result_legend, status_label
from .scene import CAMERA_PATH, ROOT, NeckScene, Placements, translation
from .three import SetAnimationJson, SetObjectJson, Track, arrow_mesh, basic_material, segment_placements, triangle_mesh

#: the arrows' length per newton of bone-on-bone force (m per N: 0.1 mm per N, 10 N per mm)
MM_PER_N = 0.1
#: most animation keys in one file (see the module docstring)
MAX_KEYS = 120
ARROW_RGB = (1.0, 1.0, 1.0)
SOFT_RGB = (1.0, 0.6, 0.1)
UNSOLVED_RGB = (1.0, 0.2, 0.2)
#: statuses with loads (TrialResult: solved and soft frames)
WITH_LOADS = ("solved", "soft")
ANIMATION_PATH = "/cspine_animation"


def key_frames(frames: np.ndarray, max_keys: int = MAX_KEYS) -> np.ndarray:
    """Every ``ceil(len / max_keys)``-th of ``frames``, the last one kept."""
    step = max(1, math.ceil(len(frames) / max_keys))
    keys = frames[::step]
    return keys if keys[-1] == frames[-1] else np.r_[keys, frames[-1]]


@dataclasses.dataclass(frozen=True)
class ResultColours:
    """The scales and the colours (frames, elements, 3) of the muscle and ligament elements."""

    muscles: ColourScale
    ligaments: ColourScale
    muscle_rgb: np.ndarray
    ligament_rgb: np.ndarray


def result_colours(ds: xr.Dataset, frames: np.ndarray) -> ResultColours:
    """Colours of the elements on ``frames`` (grey where the frame has no loads)."""
    with_loads = np.isin(ds["status"].values[frames], WITH_LOADS)[:, None]
    muscle = np.where(with_loads, ds["gained_force_N"].values[frames], np.nan)
    ligament = np.where(with_loads, ds["ligament_force_N"].values[frames], np.nan)
    scale_m = ColourScale.for_forces(muscle, "gained")
    scale_l = ColourScale.for_forces(ligament, "tension")
    return ResultColours(scale_m, scale_l, scale_m.rgb(muscle), scale_l.rgb(ligament))


def _quaternions(transforms: np.ndarray) -> np.ndarray:
    return Rotation.from_matrix(transforms[..., :3, :3].reshape(-1, 3, 3)).as_quat().reshape(transforms.shape[:-2] + (4,))


def arrow_vectors_m(ds: xr.Dataset, frames: np.ndarray, levels: np.ndarray) -> np.ndarray:
    """(K, 8, 3) world vectors of the arrows (m): the load (compression, AP, ML) in each level frame
    (z, x, −y) turned into the world, times :data:`MM_PER_N`; NaN without loads."""
    load = ds["joint_load_N"].sel(level=list(LEVELS)).values[frames]          # (K, 8, 3)
    c = ds["component"].values.tolist()
    in_level = np.stack([load[..., c.index("ap_shear")], -load[..., c.index("ml_shear")],
                         load[..., c.index("compression")]], axis=-1)
    return np.einsum("klij,klj->kli", levels[..., :3, :3], in_level) * MM_PER_N * 1e-3


def draw_result(scene: NeckScene, ds: xr.Dataset, frames: np.ndarray, max_keys: int = MAX_KEYS) -> dict:
    """Draw the result on ``frames`` into the scene and animate it; returns what was drawn
    (``keys``: the frames keyed, ``times_s``: their animation times, ``colours``)."""
    keys = key_frames(frames, max_keys)
    time = ds["time"].values
    times = (time[keys] - time[frames[0]]).astype(float)
    colours = result_colours(ds, keys)
    q = ds["q"].values.astype(float)
    t0, t1 = float(time[frames[0]]), float(time[frames[-1]])
    label = (f"t = {t0:.2f} s" if len(frames) == 1 else
             f"{ds.attrs.get('trial', '')}: {t0:.2f}-{t1:.2f} s, {len(keys)} keys")
    legend = result_legend(colours.muscles, colours.ligaments, MM_PER_N, label)
    at = scene.draw(q[keys[0]], colours.muscle_rgb[0], colours.ligament_rgb[0], legend)
    placements = scene.placements(q[keys]) if len(keys) > 1 else at
    arrows = arrow_vectors_m(ds, keys, placements.levels)
    vertices, faces = arrow_mesh(0.5e-3, 1.4e-3)
    for level in LEVELS:
        material = basic_material(rgb_to_int(ARROW_RGB), depthTest=False, depthWrite=False)
        scene.send(SetObjectJson(triangle_mesh(level, vertices, faces, material, render_order=900),
                                 f"{ROOT}/loads/{level}"))
    _place_arrows(scene, placements, arrows, 0)
    status = ds["status"].values[frames]
    labels = {"soft": (status == "soft", SOFT_RGB, "soft frame"),
              "unsolved": (~np.isin(status, WITH_LOADS), UNSOLVED_RGB, "unsolved frame")}
    label_paths = {}
    for name, (mask, rgb, text) in labels.items():
        label_paths[name] = scene.hud_image(f"status_{name}", status_label(text, rgb), anchor=(-1.0, 1.0),
                                            height_fraction=0.08)
        scene.viewer[label_paths[name]].set_property("visible", bool(mask[0]))
    if len(keys) > 1:
        frame_times = (time[frames] - time[frames[0]]).astype(float)
        scene.send(SetAnimationJson(_clips(scene, placements, colours, arrows, times, label_paths, labels,
                                           frame_times), play=True, path=ANIMATION_PATH))
    return {"keys": keys, "times_s": times, "colours": colours}


def _place_arrows(scene: NeckScene, at: Placements, arrows: np.ndarray, k: int) -> None:
    for level, frame, vector in zip(LEVELS, at.levels[k], arrows[k]):
        path = f"{ROOT}/loads/{level}"
        finite = bool(np.all(np.isfinite(vector)))
        position, quaternion, scale = segment_placements(np.zeros(3), np.nan_to_num(vector))
        transform = translation(frame[:3, 3])
        transform[:3, :3] = Rotation.from_quat(quaternion).as_matrix() * scale[None, :]
        scene.viewer[path].set_transform(transform)
        scene.viewer[path].set_property("visible", finite)


def _clips(scene: NeckScene, at: Placements, colours: ResultColours, arrows: np.ndarray, times: np.ndarray,
           label_paths: dict, labels: dict, frame_times: np.ndarray) -> dict[str, list[Track]]:
    clips: dict[str, list[Track]] = {}
    for path, bones in zip(scene.bone_paths, at.bones.transpose(1, 0, 2, 3)):
        clips[path] = [Track(".position", "vector", times, bones[:, :3, 3]),
                       Track(".quaternion", "quaternion", times, _quaternions(bones))]
    rgb = np.concatenate([colours.muscle_rgb, colours.ligament_rgb], axis=1)       # (K, elements, 3)
    paths = scene.anatomy.paths
    # every segment of every element at every key at once; each element's segments are a contiguous run
    position, quaternion, scale = segment_placements(at.points[:, paths.seg_a], at.points[:, paths.seg_b])
    bounds = np.r_[paths.seg_start, len(paths.seg_path)]
    for i, path in enumerate(scene.element_paths):
        tracks = []
        for s, g in enumerate(range(bounds[i], bounds[i + 1])):
            tracks += [Track(f"s{s}.position", "vector", times, position[:, g]),
                       Track(f"s{s}.quaternion", "quaternion", times, quaternion[:, g]),
                       Track(f"s{s}.scale", "vector", times, scale[:, g])]
        tracks.append(Track("s0.material.color", "color", times, rgb[:, i]))
        clips[path] = tracks
    for j, level in enumerate(LEVELS):
        clips[f"{ROOT}/centres/{level}"] = [Track(".position", "vector", times, at.levels[:, j, :3, 3])]
        finite = np.all(np.isfinite(arrows[:, j]), axis=1)
        position, quaternion, scale = segment_placements(np.zeros_like(arrows[:, j]), np.nan_to_num(arrows[:, j]))
        clips[f"{ROOT}/loads/{level}"] = [Track(".position", "vector", times, at.levels[:, j, :3, 3]),
                                          Track(".quaternion", "quaternion", times, quaternion),
                                          Track(".scale", "vector", times, scale),
                                          *_switches(".visible", times, finite)]
    if at.helmet is not None:
        clips[f"{ROOT}/helmet"] = [Track(".position", "vector", times, at.helmet)]
    for name, (mask, _, _) in labels.items():
        clips[label_paths[name]] = _switches(".visible", frame_times, mask)
    return clips


def _switches(name: str, times: np.ndarray, on: np.ndarray) -> list[Track]:
    """A boolean track keyed where ``on`` changes (and at the first and last frame)."""
    change = np.r_[0, np.flatnonzero(np.diff(on.astype(np.int8))) + 1, len(on) - 1]
    change = np.unique(change)
    return [Track(name, "bool", times[change], on[change])]
