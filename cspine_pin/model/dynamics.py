"""Inverse dynamics: net joint forces and moments at every level (thesis §3.3, eq 3.18-3.19).

The recursive Newton-Euler algorithm of Pinocchio runs on the neck under a free-flyer root at the
thorax: the root's orientation is the trunk orientation of the frame, so gravity (−9.81 m/s² along
the lab's z) enters in the right direction whatever the trunk posture, and the root's velocity
and acceleration are the prescribed thorax motion (a cockpit: the limitation of §5.4.3).  The
translational DOF stay at zero, so each level's first joint frame is the level's joint frame at
its centre of rotation, fixed in the inferior vertebra, and the spatial force Pinocchio transmits
through that joint is the net joint load: the force and moment the inferior segment exerts on
everything above it, expressed in the level frame, moment about the centre of rotation.
The 48 generalized forces ``tau`` are the same loads projected on each joint axis.
"""

from __future__ import annotations

import dataclasses

import numpy as np
import pinocchio as pin

from ..exceptions import InvalidInputError
from .kinematics import validate_rotations
from .neck import DOFS, NeckModel

FRAMES = ("skull", "thorax", "world")


@dataclasses.dataclass(frozen=True)
class NetJointLoads:
    """Net joint loads of N frames.

    Attributes:
        levels: level names, top to bottom.
        force_N: (N, 8, 3) force on the superior side, level frame (x anterior, y left, z superior).
        moment_Nm: (N, 8, 3) moment about the centre of rotation, level frame.
        tau: (N, 48) generalized forces in q order (N on prismatic, N·m on revolute DOF).
        dof_names: the joint names of tau's columns.
    """

    levels: tuple[str, ...]
    force_N: np.ndarray
    moment_Nm: np.ndarray
    tau: np.ndarray
    dof_names: tuple[str, ...]

    def by_level(self, frame: int = 0) -> dict[str, dict[str, float]]:
        """``{level: {fx_N, fy_N, fz_N, mx_Nm, my_Nm, mz_Nm}}`` of one frame."""
        keys = ("fx_N", "fy_N", "fz_N", "mx_Nm", "my_Nm", "mz_Nm")
        return {lvl: dict(zip(keys, map(float, np.r_[self.force_N[frame, i], self.moment_Nm[frame, i]])))
                for i, lvl in enumerate(self.levels)}

    def __repr__(self) -> str:
        return f"NetJointLoads({self.force_N.shape[0]} frames × {len(self.levels)} levels)"


def _frames(x: np.ndarray | None, n: int, shape: tuple[int, ...], field: str) -> np.ndarray:
    if x is None:
        return np.zeros((n,) + shape)
    a = np.asarray(x, dtype=float)
    if a.shape == shape:
        a = np.broadcast_to(a, (n,) + shape)
    if a.shape != (n,) + shape:
        raise InvalidInputError(field, f"expected shape {shape} or {(n,) + shape}, got {a.shape}")
    if not np.all(np.isfinite(a)):
        raise InvalidInputError(field, "contains non-finite values")
    return a


class InverseDynamics:
    """Reusable RNEA workspace for one NeckModel (the data lives here, not in the model)."""

    def __init__(self, model: NeckModel) -> None:
        self.neck = model
        self.fm = model.floating_model
        self.data = self.fm.createData()
        self.skull_joint = self.fm.getJointId("C0_C1_axial_rotation")
        self.level_joints = tuple([self.fm.getJointId(f"{lvl.replace('-', '_')}_ap_shear")
                                      for lvl in model.levels])
        self.nq = model.model.nq

    def compute(self, q: np.ndarray, v: np.ndarray | None = None, a: np.ndarray | None = None, *,
                trunk_rotation: np.ndarray | None = None,
                thorax_linear_acceleration_m_s2: np.ndarray | None = None,
                thorax_angular_velocity_rad_s: np.ndarray | None = None,
                thorax_angular_acceleration_rad_s2: np.ndarray | None = None,
                external_force_N: np.ndarray | None = None,
                external_moment_Nm: np.ndarray | None = None,
                external_point_in_skull_m: np.ndarray | None = None,
                external_frame: str = "skull") -> NetJointLoads:
        """Net joint loads for N frames.

        Args:
            q, v, a: (N, 48) or (48,) joint positions, velocities, accelerations (rad, m, s).
            trunk_rotation: (N, 3, 3) or (3, 3) orientation of the thorax in the lab (columns:
                thorax x anterior, y left, z up); default upright (identity).
            thorax_linear_acceleration_m_s2: (N, 3) acceleration of the T1 origin, lab frame
                (what a cockpit accelerometer reads plus gravity), default 0.
            thorax_angular_velocity_rad_s, thorax_angular_acceleration_rad_s2: (N, 3), lab frame.
            external_force_N, external_moment_Nm: (N, 3) load applied to the head (a load cell),
                in ``external_frame`` ("skull", "thorax" or "world" = lab); the moment is about
                the application point.
            external_point_in_skull_m: (3,) or (N, 3) application point in the skull frame;
                default the skull frame origin (the C0-C1 centre).
        """
        q = np.atleast_2d(np.asarray(q, dtype=float))
        n = len(q)
        if q.shape[1] != self.nq:
            raise InvalidInputError("q", f"expected {self.nq} columns, got {q.shape[1]}")
        v = _frames(v, n, (self.nq,), "v")
        a = _frames(a, n, (self.nq,), "a")
        if not np.all(np.isfinite(q)):
            raise InvalidInputError("q", "contains non-finite values")
        if trunk_rotation is None:
            rt = np.broadcast_to(np.eye(3), (n, 3, 3))
        else:
            rt = validate_rotations(trunk_rotation, "trunk_rotation")
            if len(rt) == 1:
                rt = np.broadcast_to(rt[0], (n, 3, 3))
            elif len(rt) != n:
                raise InvalidInputError("trunk_rotation", f"{len(rt)} frames for {n} frames of q")
        lin = _frames(thorax_linear_acceleration_m_s2, n, (3,), "thorax_linear_acceleration_m_s2")
        omega = _frames(thorax_angular_velocity_rad_s, n, (3,), "thorax_angular_velocity_rad_s")
        alpha = _frames(thorax_angular_acceleration_rad_s2, n, (3,), "thorax_angular_acceleration_rad_s2")
        has_ext = external_force_N is not None or external_moment_Nm is not None
        f_ext = _frames(external_force_N, n, (3,), "external_force_N")
        m_ext = _frames(external_moment_Nm, n, (3,), "external_moment_Nm")
        p_ext = _frames(external_point_in_skull_m, n, (3,), "external_point_in_skull_m")
        if external_frame not in FRAMES:
            raise InvalidInputError("external_frame", f"must be one of {', '.join(FRAMES)}, got {external_frame!r}")

        fm, d = self.fm, self.data
        force = np.empty((n, len(self.level_joints), 3))
        moment = np.empty_like(force)
        tau = np.empty((n, self.nq))
        qf = np.empty(fm.nq)
        vf = np.empty(fm.nv)
        af = np.empty(fm.nv)
        fext = [pin.Force.Zero() for _ in range(fm.njoints)]
        # the base's state in its own frame, every frame at once; one quaternion when the trunk is still
        quat = np.array([pin.Quaternion(r).coeffs() for r in (rt[:1] if rt.strides[0] == 0 else rt)])
        omega_b = np.einsum("nji,nj->ni", rt, omega)
        lin_b = np.einsum("nji,nj->ni", rt, lin)
        alpha_b = np.einsum("nji,nj->ni", rt, alpha)
        spatial = np.empty((len(self.level_joints), 6))
        qf[:3] = 0.0
        # Base velocity in the base frame.  The T1 origin's own velocity is set to zero: the
        # loads do not depend on it (Galilean invariance), and with it zero Pinocchio's
        # spatial acceleration of the base equals the classical one.
        vf[:3] = 0.0
        for i in range(n):
            qf[3:7] = quat[0] if len(quat) == 1 else quat[i]
            qf[7:] = q[i]
            vf[3:6] = omega_b[i]
            vf[6:] = v[i]
            af[:3] = lin_b[i]
            af[3:6] = alpha_b[i]
            af[6:] = a[i]
            if has_ext:
                fl, ml = f_ext[i], m_ext[i]
                if external_frame != "skull":
                    pin.framesForwardKinematics(fm, d, qf)
                    r_skull = d.oMi[self.skull_joint].rotation
                    to_skull = r_skull.T if external_frame == "world" else r_skull.T @ rt[i]
                    fl, ml = to_skull @ fl, to_skull @ ml
                fext[self.skull_joint] = pin.Force(fl, ml + np.cross(p_ext[i], fl))
                tau_f = pin.rnea(fm, d, qf, vf, af, fext)
            else:
                tau_f = pin.rnea(fm, d, qf, vf, af)
            tau[i] = tau_f[6:]
            joint_forces = d.f
            spatial[:] = [joint_forces[j].vector for j in self.level_joints]
            force[i], moment[i] = spatial[:, :3], spatial[:, 3:]
        return NetJointLoads(self.neck.levels, force, moment, tau, self.neck.dof_names)


def inverse_dynamics(model: NeckModel, q: np.ndarray, v: np.ndarray | None = None,
                     a: np.ndarray | None = None, **kwargs) -> NetJointLoads:
    """One-shot :class:`InverseDynamics` ``compute`` (see there for the arguments)."""
    return InverseDynamics(model).compute(q, v, a, **kwargs)


__all__ = ["DOFS", "InverseDynamics", "NetJointLoads", "inverse_dynamics"]
