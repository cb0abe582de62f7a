"""The multibody model of a subject: scaling (eq 3.1), ranges of motion (Tables 2.14-2.16), the
NeckModel (xacro → URDF → Pinocchio), kinematics (Table 3.2, eq 3.3-3.10) and inverse dynamics."""

from .dynamics import InverseDynamics, NetJointLoads, inverse_dynamics
from .kinematics import (head_thorax_angles, posture_from_angles, posture_from_rotations, rates,
                         rotation_from_angles)
from .neck import NeckModel
from .range_of_motion import joint_limits_deg
from .scaling import segment_scale_factors

__all__ = ["InverseDynamics", "NeckModel", "NetJointLoads", "head_thorax_angles", "inverse_dynamics",
           "joint_limits_deg", "posture_from_angles", "posture_from_rotations", "rates", "rotation_from_angles",
           "segment_scale_factors"]
