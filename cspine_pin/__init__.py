"""cspine-pin: loads inside the human neck, skull to T1, from head-thorax motion and EMG.

An implementation on Pinocchio of the EMG-driven whole-cervical-spine model of the thesis in
``shared/seed`` (chapters 3-5).  The public API:

* :class:`NeckModel` - the 48-DOF multibody model of a subject (percentile, sex, helmet);
* :func:`posture_from_angles`, :func:`posture_from_rotations`, :func:`rates` - kinematics;
* :class:`InverseDynamics`, :func:`inverse_dynamics` - net joint loads at every level;
* :class:`Anatomy` - muscles, ligaments and discs with their via-point paths (:class:`PathSet`);
* :class:`Trial`, readers and writers, :func:`process_emg`, :func:`map_to_muscles` - trial input;
* :class:`Solver`, :data:`SOLVERS` - the indeterminacy solvers (eq 3.29-3.31);
* :func:`run_trial` → :class:`TrialResult` - compression and shear at every level, frame by frame;
* :func:`run_batch`, :func:`read_manifest` - a cohort on Dask;
* :class:`SyntheticSubject` - the thesis's protocol on a synthetic subject; :func:`run_demo`.
"""

from .emg import ACTIVATION_MODELS, activation_model, critically_damped_lowpass
from .anatomy.anatomy import Anatomy, capacity_Nm, muscle_summary
from .io.manifest import read_manifest
from .study.batch import run_batch
from .study.demo import run_demo
from .model.dynamics import InverseDynamics, NetJointLoads, inverse_dynamics
from .emg import (ChannelActivation, EmgMap, EmgRecording, MuscleActivation, cci_falconer_winter, cci_rudolph,
                  map_to_muscles, process_emg)
from .exceptions import (ConvergenceError, CspinePinError, InvalidInputError, ModelBuildError,
                         OutOfRangeOfMotionError)
from .io import (C3dData, read_angles_csv, read_c3d, read_emg_csv, read_trial_csv, trial_from_c3d, write_c3d,
                 write_trial_c3d)
from .model.kinematics import (head_thorax_angles, posture_from_angles, posture_from_rotations, rates,
                         rotation_from_angles)
from .model.neck import DOFS, NeckModel
from .solve.optimization import SOLVERS, Solver, SolverResult, solve
from .anatomy.paths import PathPoint, PathSet
from .pipeline import NeckEvaluator, TrialResult, run_trial
from .model.range_of_motion import LEVELS
from .model.scaling import segment_scale_factors
from .study.synthetic import SyntheticSubject
from .io.trial import Subject, Trial

__version__ = "0.1.0"

__all__ = [
    "ACTIVATION_MODELS", "Anatomy", "C3dData", "ChannelActivation", "ConvergenceError", "CspinePinError", "DOFS",
    "EmgMap", "EmgRecording", "InvalidInputError", "InverseDynamics", "LEVELS", "ModelBuildError",
    "MuscleActivation", "NeckEvaluator", "NeckModel", "NetJointLoads", "OutOfRangeOfMotionError", "PathPoint",
    "PathSet", "SOLVERS", "Solver", "SolverResult", "Subject", "SyntheticSubject", "Trial", "TrialResult", "activation_model", "capacity_Nm", "cci_falconer_winter", "cci_rudolph", "critically_damped_lowpass",
    "head_thorax_angles", "inverse_dynamics", "map_to_muscles", "muscle_summary", "posture_from_angles",
    "posture_from_rotations", "process_emg", "rates", "read_angles_csv", "read_c3d", "read_emg_csv",
    "read_manifest", "read_trial_csv", "rotation_from_angles", "run_batch", "run_demo", "run_trial",
    "segment_scale_factors", "solve", "trial_from_c3d", "write_c3d", "write_trial_c3d",
]
