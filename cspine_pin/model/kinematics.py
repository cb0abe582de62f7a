"""Head-thorax kinematics → q, v, a of the 48-DOF neck (thesis §3.1.3, eq 3.3-3.10).

Angles.  The head's rotation relative to the thorax, ``R_thorax_head = R_thoraxᵀ R_head``, is
decomposed in the joints' own order, R = R_y(flexion) · R_x(-lateral_bending) · R_z(axial_rotation)
(eq 3.3 with this project's axes: x anterior, y left, z superior), and each angle is split over the
eight levels with the coefficients of Table 3.2 (eq 3.4-3.6).  As the thesis notes (eq 3.7), the
composed level rotations reproduce the head orientation only approximately; ``exact=True`` adds
the inverse-kinematics refinement named as the next step in §4.4.6.

Rates.  v and a come from low-pass filtering q with a zero-lag Butterworth filter (2nd order run
forward and backward, cut-off corrected for the two passes, Winter 2009 §3.4.4; 6 Hz by default,
Winter's choice for voluntary head and trunk motion) and differentiating an interpolating quintic
spline.  Zero lag keeps the kinematics aligned in time with the EMG that drives the model.

Angular velocities (§3.6) are available three ways, from the angle rates, from the rotation
matrices (eq 3.10) and from quaternions; tests check that they agree.
"""

from __future__ import annotations

from typing import TYPE_CHECKING

import numpy as np
import pinocchio as pin
from scipy.interpolate import make_interp_spline
from scipy.spatial.transform import Rotation

from ..exceptions import ConvergenceError, InvalidInputError, OutOfRangeOfMotionError
from ..resources import anatomy
from ..signals import lowpass, validate_rate
from .range_of_motion import LEVELS, ROTATIONS

if TYPE_CHECKING:                   # the model is only an argument here; neck imports this module
    from .neck import NeckModel

ORTHONORMAL_TOL = 1e-6


# --- rotations ------------------------------------------------------------------------------
def rot_x(angle_rad: np.ndarray) -> np.ndarray:
    c, s = np.cos(angle_rad), np.sin(angle_rad)
    o, z = np.ones_like(c), np.zeros_like(c)
    return np.stack([np.stack([o, z, z], -1), np.stack([z, c, -s], -1), np.stack([z, s, c], -1)], -2)


def rot_y(angle_rad: np.ndarray) -> np.ndarray:
    c, s = np.cos(angle_rad), np.sin(angle_rad)
    o, z = np.ones_like(c), np.zeros_like(c)
    return np.stack([np.stack([c, z, s], -1), np.stack([z, o, z], -1), np.stack([-s, z, c], -1)], -2)


def rot_z(angle_rad: np.ndarray) -> np.ndarray:
    c, s = np.cos(angle_rad), np.sin(angle_rad)
    o, z = np.ones_like(c), np.zeros_like(c)
    return np.stack([np.stack([c, -s, z], -1), np.stack([s, c, z], -1), np.stack([z, z, o], -1)], -2)


def rotation_from_angles(angles_rad: np.ndarray) -> np.ndarray:
    """R = R_y(flexion) R_x(-lateral_bending) R_z(axial_rotation) for (..., 3) angles in rad."""
    a = np.asarray(angles_rad, dtype=float)
    return rot_y(a[..., 0]) @ rot_x(-a[..., 1]) @ rot_z(a[..., 2])


def angles_from_rotation(rotation: np.ndarray) -> np.ndarray:
    """Inverse of :func:`rotation_from_angles`: (..., 3, 3) → (..., 3) angles in rad."""
    r = np.asarray(rotation, dtype=float)
    flat = r.reshape(-1, 3, 3)
    ang = Rotation.from_matrix(flat).as_euler("YXZ")      # intrinsic: R = R_Y R_X R_Z
    ang[:, 1] *= -1.0
    return ang.reshape(r.shape[:-2] + (3,))


def validate_rotations(rotation: np.ndarray, field: str) -> np.ndarray:
    """(N, 3, 3) finite, orthonormal, right-handed matrices, or InvalidInputError naming the frame."""
    r = np.asarray(rotation, dtype=float)
    if r.ndim == 2:
        r = r[None]
    if r.ndim != 3 or r.shape[1:] != (3, 3):
        raise InvalidInputError(field, f"must have shape (N, 3, 3), got {r.shape}")
    bad = ~np.all(np.isfinite(r), axis=(1, 2))
    if bad.any():
        raise InvalidInputError(field, f"non-finite values in frame {int(np.argmax(bad))}")
    err = np.abs(np.swapaxes(r, 1, 2) @ r - np.eye(3)).max(axis=(1, 2))
    det = np.linalg.det(r)
    bad = (err > ORTHONORMAL_TOL) | (det < 0)
    if bad.any():
        i = int(np.argmax(bad))
        raise InvalidInputError(field, f"frame {i} is not a rotation matrix "
                                       f"(|RᵀR - I| = {err[i]:.2e}, det = {det[i]:.6f})")
    return r


def head_thorax_angles(head_rotation: np.ndarray, thorax_rotation: np.ndarray) -> np.ndarray:
    """Head-thorax angles (N, 3) in rad from head and thorax orientations in the lab (eq 3.3).

    Args:
        head_rotation: (N, 3, 3) or (3, 3), columns = head axes (x anterior, y left, z up) in the lab.
        thorax_rotation: same for the thorax.
    """
    rh = validate_rotations(head_rotation, "head_rotation")
    rt = validate_rotations(thorax_rotation, "thorax_rotation")
    if len(rh) != len(rt) and len(rt) != 1:
        raise InvalidInputError("thorax_rotation", f"{len(rt)} frames for {len(rh)} head frames")
    return angles_from_rotation(np.swapaxes(rt, 1, 2) @ rh)


# --- partition and inverse kinematics ---------------------------------------------------------
def partition(model: NeckModel, angles_rad: np.ndarray) -> np.ndarray:
    """q (N, 48) from head-thorax angles (N, 3) in rad by Table 3.2 (eq 3.4-3.6)."""
    a = np.atleast_2d(np.asarray(angles_rad, dtype=float))
    q = np.zeros((len(a), model.model.nq))
    # level_angles[n, l, k] = coefficient[l, k] * angle[n, k]
    q[:, model.rotational_index] = model.partition_coefficients[None] * a[:, None, :]
    return q


def check_range_of_motion(model: NeckModel, q: np.ndarray, tolerance_deg: float = 2.0) -> None:
    """Raise OutOfRangeOfMotionError if a level angle exceeds its limit by more than the tolerance."""
    q = np.atleast_2d(q)
    angles = q[:, model.rotational_index]                           # (N, 8, 3)
    excess = np.abs(angles) - model.rotation_limits_rad[None] - np.radians(tolerance_deg)
    if np.any(excess > 0):
        n, lvl, k = np.unravel_index(int(np.argmax(excess)), excess.shape)
        raise OutOfRangeOfMotionError(
            f"{LEVELS[lvl]} {ROTATIONS[k]}",
            f"{np.degrees(angles[n, lvl, k]):.1f}° in frame {n} is beyond the ±"
            f"{np.degrees(model.rotation_limits_rad[lvl, k]):.1f}° range of motion "
            f"(Tables 2.14-2.16) by more than the {tolerance_deg:g}° tolerance")


class SkullOrientationIK:
    """Exact mode (§4.4.6): q closest to the partition such that the skull's orientation is exact.

    Solves  min_q  ½ Σ_i (q_i - p_i)² / w_i   s.t.  log3(R_targetᵀ R_skull(q)) = 0

    over the 24 rotary DOF, where p is the Table 3.2 partition and w_i the partition coefficient
    of DOF i, so that each level absorbs a share of the correction in proportion to its range of
    motion.  Newton iterations on the KKT system, each step being the minimum-W⁻¹-norm step that
    zeroes the linearised orientation error.
    """

    def __init__(self, model: NeckModel, tol_rad: float = 1e-12, max_iter: int = 30) -> None:
        self.neck = model
        self.data = model.model.createData()
        self.skull = model.frame_id("skull")
        self.rot = model.rotational_index.ravel()
        self.w = model.partition_coefficients.ravel()
        self.tol, self.max_iter = tol_rad, max_iter

    def solve(self, target_rotation: np.ndarray, q_partition: np.ndarray) -> np.ndarray:
        m, d = self.neck.model, self.data
        q = q_partition.copy()
        p = q_partition[self.rot]
        for _ in range(self.max_iter):
            pin.framesForwardKinematics(m, d, q)
            r = d.oMf[self.skull].rotation
            e_rot = target_rotation.T @ r
            err = pin.log3(e_rot)
            jac = pin.computeFrameJacobian(m, d, q, self.skull, pin.LOCAL)[3:, self.rot]
            je = pin.Jlog3(e_rot) @ jac
            dev = p - q[self.rot]
            wj = self.w[:, None] * je.T
            lam = np.linalg.solve(je @ wj, err + je @ dev)
            step = dev - wj @ lam
            # Converged when the orientation is exact and the step (the stationarity residual of
            # the KKT conditions) has vanished.
            if np.linalg.norm(err) < self.tol and np.linalg.norm(step) < self.tol:
                return q
            q[self.rot] += step
        raise ConvergenceError(f"skull-orientation IK: error {np.linalg.norm(err):.2e} rad after "
                               f"{self.max_iter} iterations")


def posture_from_angles(model: NeckModel, angles_deg: np.ndarray, exact: bool = False,
                        rom_tolerance_deg: float = 2.0) -> np.ndarray:
    """q (N, 48) from head-thorax angles (N, 3) in degrees (flexion, lateral bending, axial rotation)."""
    a = np.atleast_2d(np.asarray(angles_deg, dtype=float))
    if a.shape[-1] != 3:
        raise InvalidInputError("angles", f"need 3 columns (flexion, lateral_bending, axial_rotation), got {a.shape}")
    bad = ~np.all(np.isfinite(a), axis=1)
    if bad.any():
        raise InvalidInputError("angles", f"non-finite angle in frame {int(np.argmax(bad))}")
    rad = np.radians(a)
    q = partition(model, rad)
    if exact:
        ik = SkullOrientationIK(model)
        targets = rotation_from_angles(rad)
        q = np.stack([ik.solve(t, qi) for t, qi in zip(targets, q)])
    check_range_of_motion(model, q, rom_tolerance_deg)
    return q


def validate_joint_angles(joint_angles_deg: np.ndarray, field: str = "joint_angles") -> np.ndarray:
    """(N, 8, 3) finite level angles in degrees (levels top to bottom, columns flexion, lateral
    bending, axial rotation), or InvalidInputError naming ``field`` and the frame."""
    a = np.asarray(joint_angles_deg, dtype=float)
    if a.ndim != 3 or a.shape[1:] != (len(LEVELS), len(ROTATIONS)):
        raise InvalidInputError(field, f"need (N, {len(LEVELS)}, {len(ROTATIONS)}) level angles, got {a.shape}")
    bad = ~np.all(np.isfinite(a), axis=(1, 2))
    if bad.any():
        raise InvalidInputError(field, f"non-finite angle in frame {int(np.argmax(bad))}")
    return a


def level_pitches_rad() -> np.ndarray:
    """(8,) the endplate pitch of each level's joint frame in its inferior segment (segments.yaml,
    levels top to bottom; not scaled), the URDF's ``rpy="0 pitch 0"``."""
    by_level = {d["level"]: d["pitch_in_parent_deg"] for d in anatomy("segments.yaml")["segments"].values()
                if "level" in d}
    return np.radians([by_level[lvl] for lvl in LEVELS])


def skull_rotation_from_joint_angles(joint_angles_rad: np.ndarray) -> np.ndarray:
    """(N, 3, 3) skull orientation in the T1 (thorax) frame composed from the level angles (N, 8, 3) in rad.

    From T1 up, each level turns by its endplate pitch, then R_y(flexion) R_x(−lateral bending)
    R_z(axial rotation) (the URDF's chain); the pitches sum to zero, so q = 0 is the identity.
    What Pinocchio's forward kinematics gives (tests/test_osim.py checks it), without a model.
    """
    a = np.asarray(joint_angles_rad, dtype=float)
    pitch = rot_y(level_pitches_rad())
    out = np.broadcast_to(np.eye(3), (len(a), 3, 3)).copy()
    for lvl in reversed(range(len(LEVELS))):
        out = out @ pitch[lvl] @ rotation_from_angles(a[:, lvl])
    return out


def posture_from_joint_angles(model: NeckModel, joint_angles_deg: np.ndarray, rom_tolerance_deg: float = 2.0
                              ) -> np.ndarray:
    """q (N, 48) from the levels' own angles (N, 8, 3) in degrees (an OpenSim motion of the exported
    model's coordinates), translations zero, checked against the range of motion."""
    a = validate_joint_angles(joint_angles_deg)
    q = np.zeros((len(a), model.model.nq))
    q[:, model.rotational_index] = np.radians(a)
    check_range_of_motion(model, q, rom_tolerance_deg)
    return q


def posture_from_rotations(model: NeckModel, head_rotation: np.ndarray, thorax_rotation: np.ndarray,
                           exact: bool = False, rom_tolerance_deg: float = 2.0) -> np.ndarray:
    """q (N, 48) from head and thorax orientations in the lab."""
    angles = head_thorax_angles(head_rotation, thorax_rotation)
    return posture_from_angles(model, np.degrees(angles), exact=exact, rom_tolerance_deg=rom_tolerance_deg)


# --- rates -----------------------------------------------------------------------------------
def differentiate(x: np.ndarray, rate_hz: float, order: int = 1) -> np.ndarray:
    """Time derivative of samples along axis 0, by an interpolating quintic spline (O(h⁵))."""
    x = np.asarray(x, dtype=float)
    if len(x) < 6:
        raise InvalidInputError("frames", f"need at least 6 frames to differentiate, got {len(x)}")
    t = np.arange(len(x)) / validate_rate(rate_hz)
    return make_interp_spline(t, x, k=5, axis=0).derivative(order)(t)


def rates(q: np.ndarray, rate_hz: float, cutoff_hz: float | None = 6.0) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """(q, v, a) from sampled q (N, nq): low-pass (unless ``cutoff_hz`` is None) then differentiate."""
    qf = lowpass(q, rate_hz, cutoff_hz) if cutoff_hz is not None else np.asarray(q, dtype=float)
    return qf, differentiate(qf, rate_hz, 1), differentiate(qf, rate_hz, 2)


# --- angular velocity, three ways (§3.6) ---------------------------------------------------------
def vee(skew: np.ndarray) -> np.ndarray:
    return 0.5 * np.stack([skew[..., 2, 1] - skew[..., 1, 2], skew[..., 0, 2] - skew[..., 2, 0],
                           skew[..., 1, 0] - skew[..., 0, 1]], -1)


def angular_velocity_from_angle_rates(angles_rad: np.ndarray, angle_rates_rad_s: np.ndarray) -> np.ndarray:
    """ω (N, 3) in the thorax frame from the angles and their rates (Goldstein's relations).

    For R = R_y(F) R_x(-L) R_z(A):  ω = Ḟ e_y − L̇ R_y(F) e_x + Ȧ R_y(F) R_x(−L) e_z.
    """
    a = np.atleast_2d(angles_rad)
    ad = np.atleast_2d(angle_rates_rad_s)
    ry = rot_y(a[:, 0])
    ryx = ry @ rot_x(-a[:, 1])
    return (ad[:, [0]] * np.array([0.0, 1.0, 0.0]) - ad[:, [1]] * ry[:, :, 0] + ad[:, [2]] * ryx[:, :, 2])


def angular_velocity_from_rotations(rotation: np.ndarray, rate_hz: float) -> np.ndarray:
    """ω (N, 3) in the reference frame from sampled rotation matrices: [ω]× = Ṙ Rᵀ (eq 3.10)."""
    r = np.asarray(rotation, dtype=float)
    rdot = differentiate(r.reshape(len(r), 9), rate_hz).reshape(r.shape)
    return vee(rdot @ np.swapaxes(r, 1, 2))


def angular_velocity_from_quaternions(rotation: np.ndarray, rate_hz: float) -> np.ndarray:
    """ω (N, 3) in the reference frame from unit quaternions: ω = 2 (w v̇ − ẇ v + v × v̇)."""
    quat = Rotation.from_matrix(np.asarray(rotation, dtype=float)).as_quat()    # (x, y, z, w)
    flip = np.cumprod(np.where(np.sum(quat[1:] * quat[:-1], axis=1) < 0, -1.0, 1.0))
    quat[1:] *= flip[:, None]
    qd = differentiate(quat, rate_hz)
    v, w, vd, wd = quat[:, :3], quat[:, 3:], qd[:, :3], qd[:, 3:]
    return 2.0 * (w * vd - wd * v + np.cross(v, vd))


def skull_angular_velocity(model: NeckModel, q: np.ndarray, v: np.ndarray) -> np.ndarray:
    """ω (N, 3) of the skull in the thorax frame from joint positions and rates (Pinocchio)."""
    d = model.model.createData()
    fid = model.frame_id("skull")
    out = np.empty((len(q), 3))
    for i, (qi, vi) in enumerate(zip(q, v)):
        pin.forwardKinematics(model.model, d, qi, vi)
        out[i] = pin.getFrameVelocity(model.model, d, fid, pin.LOCAL_WORLD_ALIGNED).angular
    return out


def skull_rotations(model: NeckModel, q: np.ndarray) -> np.ndarray:
    """(N, 3, 3) skull orientation in the thorax frame for each q."""
    d = model.model.createData()
    fid = model.frame_id("skull")
    out = np.empty((len(q), 3, 3))
    for i, qi in enumerate(np.atleast_2d(q)):
        pin.framesForwardKinematics(model.model, d, qi)
        out[i] = d.oMf[fid].rotation
    return out
