"""The neck as a meshcat scene: bones, every muscle and ligament element, centres of rotation, the helmet.

Scene paths (meshcat's tree, world frame = the model's: T1 at the origin, x anterior, y left, z up):

* ``/meshcat/cspine/visuals/<segment>_0``: the 9 bone meshes of the URDF, drawn by Pinocchio's
  ``MeshcatVisualizer``;
* ``/meshcat/cspine/muscles/<element>``, ``/meshcat/cspine/ligaments/<element>``: one object per
  element, its via-point polyline as tubes (muscles 0.8 mm in radius, ligaments 0.4 mm);
* ``/meshcat/cspine/centres/<level>``: each level's centre of rotation, a 1.5-mm white sphere;
* ``/meshcat/cspine/helmet``: the helmet's point mass (Table 5.1), an orange sphere of 4 mm (none
  without a helmet);
* ``/meshcat/cspine/loads/<level>``: the bone-on-bone force arrows of a result (see
  :mod:`cspine_pin.viz.animation`);
* ``/Cameras/default/rotated/<object>/legend``: the legend, fixed to the camera.

The camera looks at the middle of the neck from the subject's front left, the neck filling the
view (``/meshcat/cspine`` is translated so that this middle is meshcat's origin, which its orbit
controls look at); meshcat's grid and axes are off.
"""

from __future__ import annotations

import contextlib
import dataclasses
import functools
import io
import xml.etree.ElementTree as ElementTree

import meshcat
import numpy as np
import pinocchio as pin
import trimesh
from PIL import Image
from pinocchio.visualize import MeshcatVisualizer

from ..anatomy.anatomy import Anatomy
from ..model.neck import NeckModel
from ..names import LEVELS
from .colour import rgb_to_int
from .three import SetObjectJson, image_plane, sphere, tube_polyline

ROOT = "/meshcat/cspine"
MUSCLE_RADIUS_M = 0.8e-3
LIGAMENT_RADIUS_M = 0.4e-3
CENTRE_RADIUS_M = 1.5e-3
HELMET_RADIUS_M = 4e-3
#: colours of the model drawn without a result
MUSCLE_RGB = (0.85, 0.22, 0.18)
LIGAMENT_RGB = (0.55, 0.78, 1.0)
CENTRE_RGB = (1.0, 1.0, 1.0)
HELMET_RGB = (1.0, 0.55, 0.0)
BACKGROUND_RGB = (0.13, 0.14, 0.17)
#: the camera's vertical field of view (deg) and the world direction it looks from (front left, a little above)
CAMERA_FOV_DEG = 40.0
CAMERA_FROM = np.array([0.55, 0.80, 0.12])
#: the legend's plane: this far in front of the camera (m), its height a fraction of the view's
LEGEND_DISTANCE_M = 0.1
LEGEND_HEIGHT_FRACTION = 0.4
CAMERA_PATH = "/Cameras/default/rotated/<object>"


@dataclasses.dataclass(frozen=True)
class Placements:
    """Where everything is in K postures (world frame, m).

    bones (K, 9, 4, 4): the bone meshes' transforms, in the visual model's order; points (K, P, 3):
    the path points (the PathSet's order); levels (K, 8, 4, 4): each level's joint frame (origin the
    centre of rotation, axes those of its loads), top to bottom; helmet (K, 3) or None.
    """

    bones: np.ndarray
    points: np.ndarray
    levels: np.ndarray
    helmet: np.ndarray | None


def helmet_point_in_skull_m(urdf: str) -> np.ndarray | None:
    """The helmet's point mass in the skull frame (m), from the URDF's ``helmet`` link; None without one."""
    root = ElementTree.fromstring(urdf)
    for link in root.iter("link"):
        if link.get("name") == "helmet":
            return np.array([float(x) for x in link.find("inertial/origin").get("xyz").split()])
    return None


class NeckScene:
    """One subject's neck drawn into a meshcat ``Visualizer`` (a live server's or a :class:`SceneRecorder`'s).

    Args:
        viewer: the meshcat Visualizer to draw into.
        neck: the subject's NeckModel; anatomy: its Anatomy (built if not given).
    """

    def __init__(self, viewer: meshcat.Visualizer, neck: NeckModel, anatomy: Anatomy | None = None) -> None:
        self.viewer = viewer
        self.neck = neck
        self.anatomy = anatomy or Anatomy(neck)
        self.visual_model = pin.buildGeomFromUrdfString(neck.model, neck.urdf, pin.GeometryType.VISUAL)
        self.visualizer = MeshcatVisualizer(neck.model, None, self.visual_model)
        self._data = self.anatomy.model.createData()
        paths = self.anatomy.paths
        self.n_muscle = self.anatomy.n_muscle_elements
        self.element_paths = [f"{ROOT}/{'muscles' if i < self.n_muscle else 'ligaments'}/{name}"
                              for i, name in enumerate(paths.names)]
        # each element's points, in path order (a path's segments are contiguous, seg_a → seg_b)
        self.element_points = [np.r_[paths.seg_a[paths.seg_path == i][:1], paths.seg_b[paths.seg_path == i]]
                               for i in range(paths.n_paths)]
        self.helmet_in_skull_m = helmet_point_in_skull_m(neck.urdf)
        self.skull_joint = neck.model.getJointId("C0_C1_axial_rotation")

    @functools.cached_property
    def bone_corners_m(self) -> np.ndarray:
        """(9, 8, 3) corners of each bone mesh's bounding box in its own frame (m)."""
        out = []
        for g in self.visual_model.geometryObjects:
            low, high = trimesh.load_mesh(g.meshPath).bounds * np.asarray(g.meshScale)
            out.append([[(low, high)[i][0], (low, high)[j][1], (low, high)[k][2]]
                        for i in (0, 1) for j in (0, 1) for k in (0, 1)])
        return np.array(out)

    @property
    def bone_paths(self) -> list[str]:
        return [f"{ROOT}/visuals/{g.name}" for g in self.visual_model.geometryObjects]

    def placements(self, q: np.ndarray) -> Placements:
        """Placements of K postures q (K, 48): one kinematics pass each, the points vectorised."""
        q = np.atleast_2d(q)
        model, data, paths = self.anatomy.model, self._data, self.anatomy.paths
        full = np.empty((len(q), model.njoints, 4, 4))
        for k, qk in enumerate(q):                       # Pinocchio's C++, once per posture
            pin.forwardKinematics(model, data, qk)
            full[k] = [data.oMi[j].homogeneous for j in range(model.njoints)]
        at_points = full[:, paths.point_joint]
        rot, trans = at_points[..., :3, :3], at_points[..., :3, 3]
        points = np.einsum("kpij,pj->kpi", rot, paths.point_local) + trans
        geometry = self.visual_model.geometryObjects
        parent = np.array([g.parentJoint for g in geometry])
        placement = np.array([g.placement.homogeneous for g in geometry])
        bones = full[:, parent] @ placement
        levels = full[:, self.neck.level_joint_ids]
        helmet = None
        if self.helmet_in_skull_m is not None:
            skull = full[:, self.skull_joint]
            helmet = np.einsum("kij,j->ki", skull[:, :3, :3], self.helmet_in_skull_m) + skull[:, :3, 3]
        return Placements(bones, points, levels, helmet)

    def draw(self, q: np.ndarray, muscle_rgb: np.ndarray | None = None, ligament_rgb: np.ndarray | None = None,
             legend_png: bytes | None = None) -> Placements:
        """Draw the neck in posture q (48,): bones, elements (coloured ``muscle_rgb`` (E_m, 3) and
        ``ligament_rgb`` (E_l, 3), or the model's colours), centres, helmet, legend, camera."""
        with contextlib.redirect_stdout(io.StringIO()):          # Pinocchio's loader prints nothing useful
            self.visualizer.initViewer(viewer=self.viewer)
            self.visualizer.loadViewerModel(rootNodeName="cspine")
        at = self.placements(q)
        for path, transform in zip(self.bone_paths, at.bones[0]):
            self.viewer[path].set_transform(transform)
        n_ligament = self.anatomy.n_ligament_elements
        muscle_rgb = np.tile(MUSCLE_RGB, (self.n_muscle, 1)) if muscle_rgb is None else muscle_rgb
        ligament_rgb = np.tile(LIGAMENT_RGB, (n_ligament, 1)) if ligament_rgb is None else ligament_rgb
        colours = np.concatenate([muscle_rgb, ligament_rgb])
        names = self.anatomy.paths.names
        for i, (path, points) in enumerate(zip(self.element_paths, self.element_points)):
            radius = MUSCLE_RADIUS_M if i < self.n_muscle else LIGAMENT_RADIUS_M
            self.send(SetObjectJson(tube_polyline(names[i], at.points[0, points], radius, rgb_to_int(colours[i])), path))
        for level, frame in zip(LEVELS, at.levels[0]):
            self.send(SetObjectJson(sphere(level, CENTRE_RADIUS_M, rgb_to_int(CENTRE_RGB), np.zeros(3)),
                                    f"{ROOT}/centres/{level}"))
            self.viewer[f"{ROOT}/centres/{level}"].set_transform(translation(frame[:3, 3]))
        if at.helmet is not None:
            self.send(SetObjectJson(sphere("helmet", HELMET_RADIUS_M, rgb_to_int(HELMET_RGB), np.zeros(3)),
                                    f"{ROOT}/helmet"))
            self.viewer[f"{ROOT}/helmet"].set_transform(translation(at.helmet[0]))
        self._stage(at)
        if legend_png is not None:
            self.hud_image("legend", legend_png, anchor=(-1.0, -1.0))
        return at

    def send(self, command) -> None:
        self.viewer.window.send(command)

    def hud_image(self, name: str, png: bytes, anchor: tuple[float, float], height_fraction: float = LEGEND_HEIGHT_FRACTION,
                  aspect: float | None = None) -> str:
        """A PNG on a plane fixed to the camera, its corner at ``anchor`` (−1..1 of the view's half
        height in x and y; the width taken for a square view, so it stays inside any wider one)."""
        width_px, height_px = Image.open(io.BytesIO(png)).size
        half = LEGEND_DISTANCE_M * np.tan(np.radians(CAMERA_FOV_DEG) / 2)
        height = 2 * half * height_fraction
        width = height * (aspect or width_px / height_px)
        x = anchor[0] * half + (width / 2 if anchor[0] < 0 else -width / 2) * 1.02
        y = anchor[1] * half + (height / 2 if anchor[1] < 0 else -height / 2) * 1.02
        path = f"{CAMERA_PATH}/{name}"
        self.send(SetObjectJson(image_plane(name, png, width, height, translation([x, y, -LEGEND_DISTANCE_M])), path))
        return path

    def _stage(self, at: Placements) -> None:
        """Camera framed on the bones, grid and axes off, a plain background."""
        # framed on the neck: the vertebrae (T1 to C1, not the skull) fill the view's middle half
        vertebrae = [i for i, g in enumerate(self.visual_model.geometryObjects) if not g.name.startswith("skull")]
        bones = at.bones[0, vertebrae]
        corners = np.einsum("bij,bcj->bci", bones[:, :3, :3], self.bone_corners_m[vertebrae]) + bones[:, None, :3, 3]
        low, high = corners.reshape(-1, 3).min(axis=0), corners.reshape(-1, 3).max(axis=0)
        centre = 0.5 * (low + high)
        radius = 0.5 * float(np.linalg.norm(high - low))
        distance = radius / (0.5 * np.tan(np.radians(CAMERA_FOV_DEG) / 2))
        offset = distance * CAMERA_FROM / np.linalg.norm(CAMERA_FROM)
        # OrbitControls look at the world origin: the neck is moved there, not the camera's target
        self.viewer[ROOT].set_transform(translation(-centre))
        # the camera sits in meshcat's y-up "rotated" frame: world (x, y, z) is (x, z, -y) there
        self.viewer[CAMERA_PATH].set_property("position", [float(offset[0]), float(offset[2]), float(-offset[1])])
        self.viewer[CAMERA_PATH].set_property("fov", CAMERA_FOV_DEG)
        self.viewer["/Grid"].set_property("visible", False)
        self.viewer["/Axes"].set_property("visible", False)
        self.viewer["/Background"].set_property("top_color", list(BACKGROUND_RGB))
        self.viewer["/Background"].set_property("bottom_color", list(BACKGROUND_RGB))


def translation(p) -> np.ndarray:
    """The 4 × 4 transform moving by ``p`` (m)."""
    out = np.eye(4)
    out[:3, 3] = p
    return out
