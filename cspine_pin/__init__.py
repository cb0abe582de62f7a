"""cspine-pin: loads inside the human neck, skull to T1, from head-thorax motion and EMG.

An implementation on Pinocchio of the EMG-driven whole-cervical-spine model of the thesis in
``shared/seed`` (chapters 3-5).  The public API, here:

* :class:`NeckModel`, :func:`posture_from_angles`, :func:`inverse_dynamics` - the 48-DOF model of
  a subject (percentile, sex, helmet), its postures and net joint loads;
* :class:`Anatomy` - muscles, ligaments and discs with their via-point paths;
* :class:`Trial`, :class:`Subject`, :func:`read_trial_files`, :func:`read_trial_csv`,
  :func:`trial_from_c3d` - a trial and its files;
* :data:`SOLVERS`, :class:`Solver` - the indeterminacy solvers (eq 3.29-3.31);
* :func:`run_trial` → :class:`TrialResult`, with :class:`NeckEvaluator` - compression and shear
  at every level, frame by frame;
* :func:`run_batch`, :func:`read_manifest` - a cohort on Dask;
* :class:`SyntheticSubject`, :func:`run_demo` - the thesis's protocol on a subject with a known
  muscle solution;
* :data:`LEVELS`, :data:`DOFS` and the errors :class:`CspinePinError` (the base),
  :class:`InvalidInputError`, :class:`ConvergenceError`.

Everything else is importable from the sub-packages, which are the layers of the data flow
(docs/architecture.md): ``cspine_pin.model``, ``.anatomy``, ``.emg``, ``.io``, ``.solve``,
``.pipeline``, ``.study``.
"""

from .anatomy import Anatomy
from .exceptions import ConvergenceError, CspinePinError, InvalidInputError
from .io import Subject, Trial, read_trial_csv, read_trial_files, trial_from_c3d
from .io.manifest import read_manifest
from .model import NeckModel, inverse_dynamics, posture_from_angles
from .names import DOFS, LEVELS
from .pipeline import NeckEvaluator, TrialResult, run_trial
from .solve.optimization import SOLVERS, Solver
from .study.batch import run_batch
from .study.demo import run_demo
from .study.synthetic import SyntheticSubject

__version__ = "0.1.0"

__all__ = [
    "Anatomy", "ConvergenceError", "CspinePinError", "DOFS", "InvalidInputError", "LEVELS", "NeckEvaluator",
    "NeckModel", "SOLVERS", "Solver", "Subject", "SyntheticSubject", "Trial", "TrialResult", "inverse_dynamics",
    "posture_from_angles", "read_manifest", "read_trial_csv", "read_trial_files", "run_batch", "run_demo",
    "run_trial", "trial_from_c3d",
]
