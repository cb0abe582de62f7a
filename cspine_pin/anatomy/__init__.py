"""Muscles, ligaments and discs on a NeckModel: via-point paths with analytic Jacobians (a PathSet
describes them, its PathData is the workspace they are evaluated in) and the tissue laws of
eq 3.11-3.17; ``authoring`` builds the bone meshes and checks paths against them."""

from .anatomy import Anatomy, capacity_Nm, muscle_summary
from .paths import PathBatch, PathData, PathPoint, PathSet, PathState, finite_difference_jacobian
from .tissues import DiscLaw, HillParameters, LigamentLaw, muscle_force_N

__all__ = ["Anatomy", "DiscLaw", "HillParameters", "LigamentLaw", "PathBatch", "PathData", "PathPoint", "PathSet",
           "PathState", "capacity_Nm", "finite_difference_jacobian", "muscle_force_N", "muscle_summary"]
