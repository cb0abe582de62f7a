"""The neck's multibody system as an OpenSim 4 model (``.osim``): bodies, joints, coordinates, meshes, helmet.

Read from the NeckModel's own URDF, so the numbers are the ones Pinocchio uses:

* a body per segment (T1 ... skull) with the URDF's mass, centre of mass and inertia about the
  centre of mass in the body frame (OpenSim's ``<inertia>`` is ``Ixx Iyy Izz Ixy Ixz Iyz`` about
  the centre of mass, as URDF's), and its bone mesh, scaled as in the URDF;
* T1 welded to the ground (the thorax) by ``thorax``; gravity −9.81 m/s² along the ground's z, the
  trunk upright (a tilted, still trunk is the same gravity turned into the T1 frame, ``gravity_m_s2``);
* one ``CustomJoint`` per level, ``C0_C1`` ... ``C7_T1``, parent frame at the level's centre of
  rotation with the URDF's endplate pitch, child frame the superior body's own frame.  Its
  SpatialTransform has the URDF's three rotations in the URDF's order and axes (flexion about
  +y, lateral bending about −x, axial rotation about +z, each about the axis turned by those before
  it, as the URDF's chain of revolute joints) and its three translations along the parent frame's
  x, y, z (OpenSim applies a CustomJoint's translations in the parent frame, which is where the
  URDF's prismatic joints, first in the chain, act);
* coordinates named as the URDF's joints (``C5_C6_flexion``): the rotations with the URDF's limits,
  the translations locked at zero (their generalized forces are still the net joint forces, as
  in Pinocchio);
* the helmet of Table 5.1 as a body welded to the skull: its point mass at its URDF position.

Forces (muscles, ligaments, discs) come from the anatomy layer as XML elements
(:mod:`cspine_pin.anatomy.opensim_forces`); this module writes whatever it is given into the
ForceSet.  The meshes are copied into ``Geometry/`` beside the ``.osim`` file, where OpenSim
looks for them.
"""

from __future__ import annotations

import shutil
import xml.etree.ElementTree as ET
from pathlib import Path
from typing import TYPE_CHECKING, Iterable, Sequence

import numpy as np

from ..exceptions import InvalidInputError, ModelBuildError
from ..files import check_output, write_atomically
from ..names import DOFS, LEVELS, ROTATIONS, SEGMENTS

if TYPE_CHECKING:                   # the model is only an argument here; neck imports this module
    from .neck import NeckModel

#: OpenSim's document version of the 4.x format written here.
OSIM_DOCUMENT_VERSION = "40600"
#: Where OpenSim looks for a model's meshes, beside the .osim file.
GEOMETRY_DIR = "Geometry"
#: Axis of each DOF in the level's joint frame (the URDF's <axis>).
DOF_AXES: dict[str, tuple[float, float, float]] = {
    "flexion": (0.0, 1.0, 0.0), "lateral_bending": (-1.0, 0.0, 0.0), "axial_rotation": (0.0, 0.0, 1.0),
    "ap_shear": (1.0, 0.0, 0.0), "ml_shear": (0.0, 1.0, 0.0), "compression": (0.0, 0.0, 1.0)}


def number(x: float) -> str:
    """A float as the shortest text that reads back to the same double (OpenSim parses doubles)."""
    return repr(float(x))


def numbers(values: Iterable[float]) -> str:
    return " ".join(number(v) for v in values)


def sub(parent: ET.Element, tag: str, text: str | None = None, **attrib: str) -> ET.Element:
    """A child element with optional text (the XML helper every exporter module uses)."""
    el = ET.SubElement(parent, tag, attrib)
    if text is not None:
        el.text = text
    return el


def body_path(segment: str) -> str:
    """The component path of a segment's body (``/bodyset/C5``), as path points and joints name it."""
    return f"/bodyset/{segment}"


def coordinate_name(level: str, dof: str) -> str:
    """The OpenSim coordinate of ``dof`` at ``level``: the URDF joint's name, ``C5_C6_flexion``."""
    return f"{level.replace('-', '_')}_{dof}"


def _floats(text: str | None, n: int, what: str) -> np.ndarray:
    values = np.array([float(v) for v in (text or "").split()])
    if values.shape != (n,):
        raise ModelBuildError(f"URDF {what}: expected {n} numbers, got {text!r}")
    return values


class _Urdf:
    """The parts of the NeckModel's URDF the export needs: links' inertials and meshes, joints."""

    def __init__(self, text: str) -> None:
        root = ET.fromstring(text)
        self.links = {link.get("name"): link for link in root.iter("link")}
        self.joints = {joint.get("name"): joint for joint in root.iter("joint")}

    def inertial(self, link: str) -> tuple[float, np.ndarray, np.ndarray]:
        """(mass kg, centre of mass in the link frame m, inertia Ixx Iyy Izz Ixy Ixz Iyz about it kg·m²)."""
        inertial = self.links[link].find("inertial")
        origin = inertial.find("origin")
        if origin is not None and np.any(_floats(origin.get("rpy", "0 0 0"), 3, f"{link} inertial rpy")):
            raise ModelBuildError(f"URDF link {link}: a rotated inertial frame is not exported")
        com = _floats(origin.get("xyz") if origin is not None else "0 0 0", 3, f"{link} inertial xyz")
        i = inertial.find("inertia").attrib
        inertia = np.array([float(i[k]) for k in ("ixx", "iyy", "izz", "ixy", "ixz", "iyz")])
        return float(inertial.find("mass").get("value")), com, inertia

    def mesh(self, link: str) -> tuple[Path, np.ndarray] | None:
        mesh = self.links[link].find("visual/geometry/mesh")
        if mesh is None:
            return None
        return Path(mesh.get("filename")), _floats(mesh.get("scale", "1 1 1"), 3, f"{link} mesh scale")

    def placement(self, joint: str) -> tuple[np.ndarray, np.ndarray]:
        """(xyz m, rpy rad) of a joint's origin in its parent link."""
        origin = self.joints[joint].find("origin")
        if origin is None:
            return np.zeros(3), np.zeros(3)
        return (_floats(origin.get("xyz", "0 0 0"), 3, f"{joint} xyz"),
                _floats(origin.get("rpy", "0 0 0"), 3, f"{joint} rpy"))

    def limits(self, joint: str) -> tuple[float, float]:
        lim = self.joints[joint].find("limit")
        return float(lim.get("lower")), float(lim.get("upper"))


def _offset_frame(parent: ET.Element, name: str, socket: str, xyz: np.ndarray, rpy: np.ndarray) -> None:
    # URDF's rpy turns about fixed x, y, z; OpenSim's orientation about body-fixed X, Y, Z.  They
    # agree when at most one angle is nonzero, as every joint of the neck has (a pitch).
    if np.count_nonzero(rpy) > 1:
        raise ModelBuildError(f"frame {name}: a rotation about more than one axis is not exported")
    frame = sub(parent, "PhysicalOffsetFrame", name=name)
    sub(frame, "socket_parent", socket)
    sub(frame, "translation", numbers(xyz))
    sub(frame, "orientation", numbers(rpy))


def _body(bodies: ET.Element, urdf: _Urdf, link: str, mesh_name: str | None) -> None:
    mass, com, inertia = urdf.inertial(link)
    body = sub(bodies, "Body", name=link)
    if mesh_name is not None:
        geometry = sub(body, "attached_geometry")
        mesh = sub(geometry, "Mesh", name=f"{link}_mesh")
        sub(mesh, "socket_frame", "..")
        sub(mesh, "scale_factors", numbers(urdf.mesh(link)[1]))
        sub(mesh, "mesh_file", mesh_name)
    sub(body, "mass", number(mass))
    sub(body, "mass_center", numbers(com))
    sub(body, "inertia", numbers(inertia))


def _weld(joints: ET.Element, name: str, parent: str, child: str) -> None:
    joint = sub(joints, "WeldJoint", name=name)
    sub(joint, "socket_parent_frame", parent)
    sub(joint, "socket_child_frame", child)


def _level_joint(joints: ET.Element, urdf: _Urdf, level: str, parent: str, child: str) -> None:
    """The level's CustomJoint: rotations then translations of the SpatialTransform (module docstring)."""
    joint = sub(joints, "CustomJoint", name=level.replace("-", "_"))
    sub(joint, "socket_parent_frame", f"{parent}_offset")
    sub(joint, "socket_child_frame", f"{child}_offset")
    coordinates = sub(joint, "coordinates")
    for dof in ROTATIONS + DOFS[:3]:
        name = coordinate_name(level, dof)
        lower, upper = urdf.limits(name)
        c = sub(coordinates, "Coordinate", name=name)
        sub(c, "default_value", "0")
        sub(c, "default_speed_value", "0")
        sub(c, "range", numbers((lower, upper)))
        sub(c, "clamped", "false")
        sub(c, "locked", "false" if dof in ROTATIONS else "true")
    frames = sub(joint, "frames")
    xyz, rpy = urdf.placement(coordinate_name(level, DOFS[0]))
    _offset_frame(frames, f"{parent}_offset", body_path(parent), xyz, rpy)
    _offset_frame(frames, f"{child}_offset", body_path(child), np.zeros(3), np.zeros(3))
    for dof in DOFS[1:]:                          # the chain's other joints sit where the first does
        if np.any(np.concatenate(urdf.placement(coordinate_name(level, dof)))):
            raise ModelBuildError(f"URDF joint {coordinate_name(level, dof)} is offset from the level's first joint")
    transform = sub(joint, "SpatialTransform")
    for k, dof in enumerate(ROTATIONS + DOFS[:3]):
        axis = sub(transform, "TransformAxis", name=f"{'rotation' if k < 3 else 'translation'}{k % 3 + 1}")
        sub(axis, "coordinates", coordinate_name(level, dof))
        sub(axis, "axis", numbers(DOF_AXES[dof]))
        function = sub(axis, "LinearFunction", name="function")
        sub(function, "coefficients", "1 0")


def osim_document(neck: "NeckModel", forces: Sequence[ET.Element] = (), *,
                  gravity_m_s2: Sequence[float] | None = None, mesh_dir: str = GEOMETRY_DIR) -> ET.ElementTree:
    """The ``.osim`` document of ``neck`` (module docstring), with ``forces`` in its ForceSet.

    Args:
        neck: the subject's NeckModel.
        forces: OpenSim force elements (muscles, ligaments, ...) to put in the ForceSet.
        gravity_m_s2: gravity in the ground (thorax) frame; default the Pinocchio model's, (0, 0, −9.81).
        mesh_dir: where the mesh files are named to be, relative to the .osim file.
    """
    g = np.array(neck.model.gravity.linear if gravity_m_s2 is None else gravity_m_s2, dtype=float)
    if g.shape != (3,) or not np.all(np.isfinite(g)):
        raise InvalidInputError("gravity_m_s2", f"must be three finite numbers, got {gravity_m_s2!r}")
    urdf = _Urdf(neck.urdf)
    root = ET.Element("OpenSimDocument", Version=OSIM_DOCUMENT_VERSION)
    model = sub(root, "Model", name=f"cspine_{neck.percentile:g}th_{neck.sex}_{neck.helmet}")
    sub(model, "credits", "cspine-pin: exported from the subject's URDF (cspine_pin.model.opensim_model)")
    sub(model, "publications", repr(neck))
    sub(model, "length_units", "meters")
    sub(model, "force_units", "N")
    sub(model, "gravity", numbers(g))
    sub(model, "Ground", name="ground")
    bodies = sub(sub(model, "BodySet", name="bodyset"), "objects")
    for seg in SEGMENTS:
        mesh = urdf.mesh(seg)
        _body(bodies, urdf, seg, None if mesh is None else f"{mesh_dir}/{mesh[0].name}")
    if "helmet" in urdf.links:
        _body(bodies, urdf, "helmet", None)
    joints = sub(sub(model, "JointSet", name="jointset"), "objects")
    thorax = sub(joints, "WeldJoint", name="thorax")
    sub(thorax, "socket_parent_frame", "/ground")
    sub(thorax, "socket_child_frame", body_path("T1"))
    for level in reversed(LEVELS):                # from T1 up, parents before children
        parent = urdf.joints[coordinate_name(level, DOFS[0])].find("parent").get("link")
        child = urdf.joints[coordinate_name(level, ROTATIONS[-1])].find("child").get("link")
        _level_joint(joints, urdf, level, parent, child)
    if "helmet" in urdf.links:
        xyz, rpy = urdf.placement("helmet_mount")
        if np.any(xyz) or np.any(rpy):
            raise ModelBuildError("URDF joint helmet_mount: an offset mount is not exported")
        _weld(joints, "helmet_mount", body_path("skull"), body_path("helmet"))
    force_set = sub(sub(model, "ForceSet", name="forceset"), "objects")
    force_set.extend(forces)
    ET.indent(root, space="  ")
    return ET.ElementTree(root)


def write_osim(neck: "NeckModel", path: str | Path, forces: Sequence[ET.Element] = (), *,
               gravity_m_s2: Sequence[float] | None = None) -> Path:
    """Write ``neck`` (and ``forces``) as an OpenSim model to ``path``, its meshes to ``Geometry/`` beside it.

    Each file is written atomically; the path is checked before any work (InvalidInputError naming
    ``path``).  Returns the path written.
    """
    path = check_output(path, "path", "file")
    document = osim_document(neck, forces, gravity_m_s2=gravity_m_s2)
    urdf = _Urdf(neck.urdf)
    for seg in SEGMENTS:
        mesh = urdf.mesh(seg)
        if mesh is not None:
            write_atomically(path.parent / GEOMETRY_DIR / mesh[0].name,
                             lambda tmp, src=mesh[0]: shutil.copyfile(src, tmp))
    write_atomically(path, lambda tmp: document.write(tmp, encoding="UTF-8", xml_declaration=True))
    return path


__all__ = ["GEOMETRY_DIR", "body_path", "coordinate_name", "osim_document", "write_osim"]
