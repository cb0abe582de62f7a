"""From a trial to compression and shear at every level (thesis §3.3-3.4, Figure 3.5).

Per frame, with q, v, a from the trial's kinematics:

1. paths: element lengths ℓ, lengthening velocities ℓ̇ and J = ∂ℓ/∂q (paths.PathSet);
2. tissues: EMG-predicted Hill forces of the muscle elements (eq 3.14-3.17) from their
   activation, ligament forces (eq 3.11-3.12), disc moments (eq 3.13);
3. RNEA: generalized forces τ (48) with gravity from the trunk orientation, the helmet, the
   prescribed thorax motion and any load on the head (dynamics.InverseDynamics);
4. moment balance on the 24 rotary DOF (eq 3.25, 3.30):  A (g ∘ F) = b  with
   A = −(J_m,rot)ᵀ (the moment arms) and b = τ_rot − τ_lig,rot − τ_disc,rot, solved for the gains
   by the chosen solver (optimization);
5. bone-on-bone load on the 24 translational DOF (eq 3.28): the net joint force minus what the
   muscles and ligaments carry, C = τ_trans + (J_m,trans)ᵀ F_m + (J_l,trans)ᵀ F_l (tension pulls
   a path shorter: its generalized force is −Jᵀ F), in each level's frame.

Reported with DESIGN.md's signs: compression = C_z (> 0 pressing the bones together),
ap_shear = C_x (> 0 anterior), ml_shear = −C_y (> 0 toward the right), the force the inferior
vertebra exerts on the superior one.
"""

from __future__ import annotations

import dataclasses
import json
from pathlib import Path
from typing import Sequence

import numpy as np
import pandas as pd
import xarray as xr
from threadpoolctl import threadpool_limits
from tqdm import tqdm

from .anatomy.anatomy import Anatomy
from .anatomy.paths import finite_difference_jacobian
from .anatomy.tissues import muscle_force_N
from .emg import EmgMap
from .exceptions import InvalidInputError
from .files import write_atomically
from .io.opensim_files import write_storage
from .io.plausibility import bridge, check_kinematics, hold
from .model.dynamics import InverseDynamics
from .model.kinematics import posture_from_angles, posture_from_joint_angles, rates
from .model.neck import NeckModel
from .names import COMPONENTS, ROTATIONS
from .resources import model_data_digest
from .solve.optimization import SOLVERS, Solver

#: How NeckEvaluator computes the paths' Jacobians ∂ℓ/∂q.
JACOBIANS: tuple[str, ...] = ("analytic", "finite_difference")


@dataclasses.dataclass
class FrameProblem:
    """Everything one frame's solve needs and what turns its forces into loads.

    A_muscle (24 × E_m): moment arms of the muscle elements on the rotary DOF (N·m per N);
    b_Nm (24,): the moment the muscles must supply; force_active_N, force_passive_N (E_m,):
    EMG-predicted Hill forces; f_max_N (E_m,); ligament_force_N (E_l,); disc_moment_Nm (discs, 3);
    tau (48,): RNEA; the translational parts are kept for the bone-on-bone load.
    """

    A_muscle: np.ndarray
    b_Nm: np.ndarray
    force_active_N: np.ndarray
    force_passive_N: np.ndarray
    f_max_N: np.ndarray
    ligament_force_N: np.ndarray
    disc_moment_Nm: np.ndarray
    tau: np.ndarray
    P_muscle: np.ndarray
    ligament_trans_N: np.ndarray

    @property
    def force_N(self) -> np.ndarray:
        """Total EMG-predicted muscle force (active + passive), N."""
        return self.force_active_N + self.force_passive_N

    def __getitem__(self, i: int) -> FrameProblem:
        """Frame i of a batch (:meth:`NeckEvaluator.frames`); f_max_N has no frame axis."""
        return FrameProblem(**{f.name: getattr(self, f.name) if f.name == "f_max_N" else getattr(self, f.name)[i]
                               for f in dataclasses.fields(self)})


class NeckEvaluator:
    """Per-frame physics of one subject; the workspaces (Pinocchio data, paths) live here.

    Args:
        model: the subject's NeckModel.
        anatomy: its Anatomy (built if not given); ``muscles=False`` / ``ligaments=False`` drop
            the tissues (e.g. to check that gravity alone gives RNEA's joint forces).
        jacobian: "analytic" (``PathSet.evaluate_batch``) or "finite_difference", the thesis's
            tendon excursions by perturbing every DOF (eq 3.26-3.27), for its reference method.
    """

    def __init__(self, model: NeckModel, anatomy: Anatomy | None = None, *, muscles: bool = True,
                 ligaments: bool = True, discs: bool = True, jacobian: str = "analytic") -> None:
        if jacobian not in JACOBIANS:
            raise InvalidInputError("jacobian", f"one of {', '.join(JACOBIANS)}, got {jacobian!r}")
        self.jacobian = jacobian
        self.neck = model
        self.anatomy = anatomy or Anatomy(model)
        self.dynamics = InverseDynamics(model)
        self.use_muscles, self.use_ligaments, self.use_discs = muscles, ligaments, discs
        self.rot = model.rotational_index.ravel()
        self.trans = model.translational_index.ravel()
        a = self.anatomy
        self.n_muscle = a.n_muscle_elements if muscles else 0
        self.n_ligament = a.n_ligament_elements if ligaments else 0
        self.muscle_slice = a.muscle_slice()
        self.ligament_slice = a.ligament_slice()
        self.rest_length_m = a.rest_length_m[self.muscle_slice]
        self.f_max = a.muscles.element_f_max_N
        self.passive_mask = a.muscles.element_passive.astype(float)
        self.path_data = a.paths.create_data()

    def element_activation(self, muscles: Sequence[str], sides: Sequence[str], activation: np.ndarray) -> np.ndarray:
        """(N, E_m) element activations from (N, columns) per (muscle, side) activations."""
        t = self.anatomy.muscles
        col = {(m, s): i for i, (m, s) in enumerate(zip(muscles, sides))}
        idx = np.array([col[(t.names[mi], t.sides[mi])] for mi in t.element_muscle], dtype=int)
        return np.asarray(activation)[:, idx]

    def frame(self, q: np.ndarray, v: np.ndarray, tau: np.ndarray, activation: np.ndarray) -> FrameProblem:
        """The frame's moment-balance problem (steps 1-4 of the module docstring): :meth:`frames` of one.

        Args:
            q, v: (48,) posture and rates; tau: (48,) RNEA generalized forces of the frame;
            activation: (E_m,) element activations in [0, 1].
        """
        return self.frames(q[None], v[None], tau[None], np.asarray(activation)[None])[0]

    def frames(self, q: np.ndarray, v: np.ndarray, tau: np.ndarray, activation: np.ndarray) -> FrameProblem:
        """The moment-balance problems of N frames (arrays of :meth:`frame` with a leading frame axis).

        The paths are evaluated frame by frame (one kinematics pass each); the tissue laws, the
        assembly of A and b and the translational parts are vectorised over the frames.
        """
        a = self.anatomy
        n = len(q)
        if self.jacobian == "finite_difference":
            # the thesis's method: finite-difference tendon excursions, frame by frame
            jac = np.stack([finite_difference_jacobian(a.paths, self.path_data, qi) for qi in q])
            length = np.stack([a.paths.lengths(self.path_data, qi) for qi in q])
            vel = np.einsum("nej,nj->ne", jac, v)

            def jacobian(rows: slice, columns: np.ndarray) -> np.ndarray:
                return jac[:, rows][:, :, columns]

            def transpose_product(force: np.ndarray, rows: slice) -> np.ndarray:
                return np.einsum("nej,ne->nj", jac[:, rows], force)
        else:
            batch = a.paths.evaluate_batch(self.path_data, q, v)
            length, vel = batch.length_m, batch.velocity_m_s
            jacobian, transpose_product = batch.jacobian, batch.transpose_product
        tau_tissue = np.zeros_like(tau)
        if self.use_ligaments and self.n_ligament:
            f_l = a.ligaments.law.force_N(length[:, self.ligament_slice])
            jtf = transpose_product(f_l, self.ligament_slice)
            tau_tissue -= jtf
            lig_trans = jtf[:, self.trans]
        else:
            f_l = np.zeros((n, a.n_ligament_elements))
            lig_trans = np.zeros((n, len(self.trans)))
        n_disc = len(a.disc_levels)
        disc = a.disc_moments_Nm(q) if self.use_discs else np.zeros((n, n_disc, 3))
        if self.use_discs:
            tau_tissue[:, a.disc_index.ravel()] += disc.reshape(n, -1)
        b = tau[:, self.rot] - tau_tissue[:, self.rot]
        if self.use_muscles and self.n_muscle:
            act, pas = muscle_force_N(activation, length[:, self.muscle_slice], vel[:, self.muscle_slice],
                                      self.rest_length_m, self.f_max, a.hill)
            pas = pas * self.passive_mask          # the hyoid muscles have none (anatomy.NO_PASSIVE_GROUPS)
            A = -jacobian(self.muscle_slice, self.rot).transpose(0, 2, 1)
            P = jacobian(self.muscle_slice, self.trans)
        else:
            act = pas = np.zeros((n, 0))
            A = np.zeros((n, len(self.rot), 0))
            P = np.zeros((n, 0, len(self.trans)))
        return FrameProblem(A, b, act, pas, self.f_max[: act.shape[1]], f_l, disc, tau, P, lig_trans)

    def joint_loads_N(self, problem: FrameProblem, muscle_force_N: np.ndarray) -> np.ndarray:
        """(8, 3) compression, AP shear, ML shear per level, top to bottom (eq 3.28, DESIGN.md signs)."""
        tau, P, f = problem.tau, problem.P_muscle, np.asarray(muscle_force_N)
        if tau.ndim == 2:                       # a batch of frames (from :meth:`frames`)
            c = tau[:, self.trans] + np.einsum("nem,ne->nm", P, f) + problem.ligament_trans_N
        else:
            c = tau[self.trans] + P.T @ f + problem.ligament_trans_N
        c = c.reshape(c.shape[:-1] + (8, 3))    # level frame x (anterior), y (left), z (superior)
        return np.stack([c[..., 2], c[..., 0], -c[..., 1]], axis=-1)


class TrialResult:
    """The loads of one trial, frame by frame, as an ``xarray.Dataset`` with named dimensions.

    Dimensions: ``time``, ``level`` (C0-C1 ... C7-T1), ``component`` (compression, ap_shear,
    ml_shear), ``axis`` (x, y, z of the level frame), ``rot_dof`` (the 24 rotary DOF),
    ``muscle_element``, ``muscle`` (per muscle and side), ``ligament_element``, ``disc``,
    ``rotation``.  Variables (units in their names): ``joint_load_N``, ``net_force_N``,
    ``net_moment_Nm``, ``emg_force_N``, ``gained_force_N``, ``gain``, ``median_gain``,
    ``ligament_force_N``, ``disc_moment_Nm``, ``status``, ``status_note``, ``solved``,
    ``emg_masked``, ``moment_residual_Nm``, ``max_moment_residual_Nm``, and ``q`` (time, ``dof``: the
    posture analysed, Pinocchio's q of the fixed-base model, rad and m, the low-passed kinematics).

    A frame's ``status`` is "solved" (the balance met, KKT-verified), "soft" (the muscles cannot
    meet the balance: the minimal moment residual, then the solver's cost around it; its residual
    is in ``moment_residual_Nm``), "infeasible" (the same without the soft fallback,
    ``soft=False``), "failed" (nothing could be computed; ``status_note`` says why) or
    "marker_gap" (the trial has no kinematics there, ``Trial.unmeasured``) or "implausible" (motion
    no head makes, :mod:`cspine_pin.io.plausibility`; ``status_note`` says which marker or angle,
    the value and the limit).  Loads of
    solved and soft frames are in ``joint_load_N``; those of the others are NaN there (kept in
    ``joint_load_unsolved_N`` for inspection).  ``emg_masked``: a channel's dropout reached the
    frame and its muscles followed the undriven rule (``EmgRecording.gaps="mask"``).  Attributes
    include ``soft`` (the fallback on), ``percentile``, ``sex``, ``helmet`` and ``scale_factors`` (JSON: the
    model, rebuilt by ``NeckModel.build`` with them), ``undriven`` (the rule the undriven muscles followed, e.g.
    "constant 0.02") and ``emg_masked_channels``.
    """

    def __init__(self, dataset) -> None:
        self.dataset = dataset

    @property
    def solved_fraction(self) -> float:
        return float(self.dataset["solved"].mean())

    def status_counts(self, window: tuple[float, float] | None = None) -> dict[str, int]:
        """Frames per status ("solved", "soft", "unsolved": infeasible or failed) in a time window."""
        status = self._window(window)["status"].values
        solved, soft = int(np.sum(status == "solved")), int(np.sum(status == "soft"))
        return {"solved": solved, "soft": soft, "unsolved": status.size - solved - soft}

    def _window(self, window: tuple[float, float] | None):
        return self.dataset if window is None else self.dataset.sel(time=slice(*window))

    def summary(self, window: tuple[float, float] | None = None):
        """Median compression and shears per level over a time window (a hold), over its solved and
        soft frames (those with loads).

        Returns a pandas DataFrame with columns level, compression_N, ap_shear_N, ml_shear_N and
        solved_fraction, soft_fraction, unsolved_fraction (of the window's frames).
        """
        ds = self._window(window)
        counts = self.status_counts(window)
        fractions = {f"{k}_fraction": v / max(ds.sizes["time"], 1) for k, v in counts.items()}
        med = ds["joint_load_N"].median("time", skipna=True)
        return pd.DataFrame([{"level": str(lvl), **{f"{c}_N": float(med.sel(level=lvl, component=c)) for c in COMPONENTS},
                              **fractions} for lvl in ds["level"].values])

    def to_dataframe(self):
        """Tidy joint loads: one row per time, level and component (columns time_s, level, component, load_N, status)."""
        ds = self.dataset
        df = ds["joint_load_N"].to_dataframe(name="load_N").reset_index()
        status = ds["status"].to_series()
        df["status"] = df["time"].map(status)
        return df.rename(columns={"time": "time_s"})

    #: kept float64 on disk: the balance residuals (about 1e-14 to 1e-6 N·m on solved frames, read as
    #: evidence of the balance) and the coordinates; every other float variable is stored float32
    FLOAT64_VARIABLES = ("moment_residual_Nm", "max_moment_residual_Nm")
    #: NetCDF-4 compression of every numeric and boolean variable
    COMPRESSION = {"zlib": True, "shuffle": True, "complevel": 4}
    #: float32 variables are rounded to 2**-18 (< 1e-5) of their unit
    LEAST_SIGNIFICANT_DIGIT = 5

    def netcdf_encoding(self) -> dict[str, dict]:
        """The per-variable encoding :meth:`to_netcdf` writes with: zlib level 4 with shuffle for every
        numeric and boolean variable; the float variables but :attr:`FLOAT64_VARIABLES` as float32
        rounded to 2**-18 of their unit (NetCDF ``least_significant_digit=5``), which is what makes
        the muscle and ligament forces compressible.

        Precision read back: within 4e-6 of the unit plus 2e-7 of the value (the rounding is done in
        float32): a load up to 5,000 N within 1e-3 N, a 1 N force within 4.2e-6 N, likewise moments
        (N·m) and gains; NaN stays NaN.  The moment residuals and coordinates (``time``) stay float64, exact;
        strings (``status``, ``status_note``) and booleans keep their types and values.
        """
        encoding: dict[str, dict] = {}
        for name, var in self.dataset.data_vars.items():
            if var.dtype.kind not in "biuf":
                continue
            enc: dict = dict(self.COMPRESSION)
            if var.dtype.kind == "f" and name not in self.FLOAT64_VARIABLES:
                enc.update(dtype="float32", least_significant_digit=self.LEAST_SIGNIFICANT_DIGIT)
            encoding[name] = enc
        return encoding

    def to_netcdf(self, path) -> None:
        """Write the dataset to NetCDF-4 atomically (a temporary file renamed into place), compressed
        and float32 where the precision allows (:meth:`netcdf_encoding`); about 2 MB per 1,000
        frames where float64 uncompressed took 10 MB (README, "Output size")."""
        encoding = self.netcdf_encoding()
        write_atomically(path, lambda tmp: self.dataset.to_netcdf(tmp, engine="netcdf4", encoding=encoding))

    #: The OpenSim storage files :meth:`to_sto` writes.
    STO_FILES = ("joint_loads.sto", "muscle_forces.sto")

    def to_sto(self, directory: str | Path) -> list[Path]:
        """The joint loads and muscle forces as OpenSim storage files in ``directory`` (beside result.nc).

        ``joint_loads.sto``: the bone-on-bone load of every level, N, columns ``<level>_<component>_N``
        (``C5-C6_compression_N``, ``C5-C6_ap_shear_N``, ``C5-C6_ml_shear_N``; DESIGN.md's signs);
        ``muscle_forces.sto``: every muscle element's force from the solver (``gained_force_N``), N,
        columns named as the exported model's muscles (``Anatomy.to_osim``).  NaN where the
        frame has no loads.  Each written atomically; returns the paths.
        """
        out = Path(directory)
        self.write_joint_loads_sto(out / self.STO_FILES[0])
        self.write_muscle_forces_sto(out / self.STO_FILES[1])
        return [out / name for name in self.STO_FILES]

    def write_joint_loads_sto(self, path: str | Path) -> None:
        """joint_loads.sto of :meth:`to_sto` at ``path``, atomically."""
        ds = self.dataset
        loads = ds["joint_load_N"]
        columns = {f"{lvl}_{c}_N": loads.sel(level=lvl, component=c).values
                   for lvl in ds["level"].values for c in ds["component"].values}
        write_storage(path, ds["time"].values, columns, name="joint_loads")

    def write_muscle_forces_sto(self, path: str | Path) -> None:
        """muscle_forces.sto of :meth:`to_sto` at ``path``, atomically."""
        ds = self.dataset
        forces = ds["gained_force_N"]
        write_storage(path, ds["time"].values,
                      {str(m): forces.sel(muscle_element=m).values for m in ds["muscle_element"].values},
                      name="muscle_forces")

    def __repr__(self) -> str:
        ds = self.dataset
        return (f"TrialResult({ds.sizes['time']} frames, {ds.sizes['level']} levels, "
                f"{ds.sizes['muscle_element']} muscle elements, solved {100 * self.solved_fraction:.1f} %, "
                f"solver {ds.attrs.get('solver', '?')!r})")


def run_trial(model: NeckModel, trial, solver: str = "emg_assisted", *, anatomy: Anatomy | None = None,
              exact: bool = False, cutoff_hz: float | None = 6.0, activation_model: str = "winter",
              exclude_channels: Sequence[str] = (), undriven: str | None = None, undriven_value: float | None = None,
              rom_tolerance_deg: float = 2.0, muscles: bool = True, ligaments: bool = True, discs: bool = True,
              progress: bool = False, evaluator: NeckEvaluator | None = None, jacobian: str = "analytic",
              plausibility: bool = True, **solver_options) -> TrialResult:
    """Compression and shear at every level, frame by frame, for one trial.

    Args:
        model: the subject's NeckModel (its helmet is the trial's load on the head).
        trial: a :class:`cspine_pin.io.trial.Trial`; its EMG drives the muscles (without EMG only
            ``static_optimization`` solvers apply).
        solver: a name of ``optimization.SOLVERS``; ``solver_options`` go to it (bounds,
            gain_active_only, ...; ``soft`` is True here: a frame the muscles cannot balance gets the
            minimal moment residual and the solver's cost around it, status "soft"; ``soft=False``
            leaves it "infeasible", its loads NaN).  The thesis's method, for verification and benchmarks, is
            ``SOLVERS[solver].reference_name`` (scipy's generic solvers on every frame, cold) with
            ``jacobian="finite_difference"``.
        exact: refine q so the skull orientation equals the measured one (kinematics).
        cutoff_hz: low-pass cut-off of the kinematics before differentiating (None: no filter).
        activation_model, exclude_channels, undriven, undriven_value: the EMG pipeline's options
            (dropouts of the trial's EMG, ``EmgRecording.gaps="mask"``, follow the undriven rule).
        muscles, ligaments, discs: include these tissues (all by default).
        progress: show a progress bar.
        evaluator: a NeckEvaluator to reuse (a batch worker builds it once); its ``jacobian`` must
            be the one asked for.
        jacobian: see ``NeckEvaluator``.
        plausibility: check the kinematics (:mod:`cspine_pin.io.plausibility`): frames with
            motion no head makes (marker jumps, a rigid cluster deforming, head-thorax angular
            velocity or acceleration beyond human limits) are bridged before filtering and
            reported with status "implausible", their loads NaN.  False solves them as measured.

    The trial's helmet and subject must be the model's (InvalidInputError naming the field): the
    model's masses are the load, the trial says what was worn.
    """
    check_conditions(model, trial)
    solver_options = {"soft": True, **solver_options}
    # the frames' matrices are small (24 × 220): more BLAS threads would only contend
    with threadpool_limits(limits=1):
        return _run_trial(model, trial, solver, anatomy=anatomy, exact=exact, cutoff_hz=cutoff_hz,
                          activation_model=activation_model, exclude_channels=exclude_channels, undriven=undriven,
                          undriven_value=undriven_value, rom_tolerance_deg=rom_tolerance_deg, muscles=muscles,
                          ligaments=ligaments, discs=discs, progress=progress, evaluator=evaluator,
                          jacobian=jacobian, plausibility=plausibility, **solver_options)


@dataclasses.dataclass
class TrialInputs:
    """What a trial gives every frame before the solve (:func:`trial_inputs`): the posture analysed q,
    its rates v, a (N, 48), RNEA's ``loads`` (with ``tau``), the element activations (N, E_m), the
    implausible frames and their ``check``, the EMG masking and the undriven rule said with the result;
    ``dynamics`` the keyword arguments RNEA was called with beyond q, v, a (the thorax, the load on the head)."""

    q: np.ndarray
    v: np.ndarray
    a: np.ndarray
    loads: object
    activation: np.ndarray
    implausible: np.ndarray
    check: object
    emg_masked: np.ndarray
    masked_channels: list
    undriven: str
    dynamics: dict


def trial_inputs(model: NeckModel, trial, ev: NeckEvaluator, *, solver: str = "emg_assisted", exact: bool = False,
                 cutoff_hz: float | None = 6.0, activation_model: str = "winter", exclude_channels: Sequence[str] = (),
                 undriven: str | None = None, undriven_value: float | None = None, rom_tolerance_deg: float = 2.0,
                 plausibility: bool = True) -> TrialInputs:
    """The kinematics, inverse dynamics and activations of a trial, as :func:`run_trial` computes them
    before its solve (the same arguments); what an analysis that re-solves frames needs."""
    anat = ev.anatomy
    n = trial.n_frames
    check = None
    angles, thorax = trial.angles_deg, trial.thorax_rotation
    joint_angles = getattr(trial, "joint_angles_deg", None)
    if joint_angles is not None and exact:
        raise InvalidInputError("exact", "applies to head-thorax angles; this trial gives every level's own angles "
                                         "(the posture itself, nothing to refine)")
    implausible = np.zeros(n, dtype=bool)
    if plausibility:
        check = check_kinematics(trial.angles_deg, trial.rate_hz, trial.markers_m, trial.unmeasured)
        implausible = check.flagged
        if check.any:
            # bridged before the low-pass, so the fault does not leak into its neighbours
            angles = bridge(angles, implausible)
            joint_angles = None if joint_angles is None else bridge(joint_angles, implausible)
            thorax = None if thorax is None else hold(thorax, implausible)
    if joint_angles is not None:
        q_raw = posture_from_joint_angles(model, joint_angles, rom_tolerance_deg=rom_tolerance_deg)
    else:
        q_raw = posture_from_angles(model, angles, exact=exact, rom_tolerance_deg=rom_tolerance_deg)
    q, v, a = rates(q_raw, trial.rate_hz, cutoff_hz)
    dynamics = dict(trunk_rotation=thorax, external_force_N=trial.external_force_N,
                    external_moment_Nm=trial.external_moment_Nm,
                    external_point_in_skull_m=trial.external_point_in_skull_m, external_frame=trial.external_frame)
    loads = ev.dynamics.compute(q, v, a, **dynamics)
    t = anat.muscles
    muscle_names = list(dict.fromkeys(t.names))
    n_muscle = ev.n_muscle
    if n_muscle and trial.emg is not None:
        groups = dict(zip(t.names, t.groups))
        ma = trial.muscle_activation(muscle_names, activation_model, undriven=undriven, undriven_value=undriven_value,
                                     exclude_channels=exclude_channels, groups=groups)
        act = ev.element_activation(ma.muscles, ma.sides, np.clip(ma.activation, 0.0, 1.0))
        emg_masked = ma.masked.any(axis=1)
        masked_channels = sorted({d for d, m in zip(ma.driven_by, ma.masked.any(axis=0)) if m})
        # the rule the undriven muscles followed, said with the result (the map's default unless asked)
        rule = ma.undriven_rule
        value = float(EmgMap.default().undriven_value if undriven_value is None else undriven_value)
        undriven_said = f"{rule} {value:g}" if rule == "constant" else rule
    else:
        if n_muscle and SOLVERS[solver].needs_emg:
            raise InvalidInputError("emg", f"solver {solver} needs EMG; trial {trial.name!r} has none "
                                           "(use static_optimization)")
        act = np.zeros((n, n_muscle))
        emg_masked, masked_channels = np.zeros(n, dtype=bool), []
        undriven_said = "none (no EMG)"
    return TrialInputs(q, v, a, loads, act, implausible, check, emg_masked, masked_channels, undriven_said, dynamics)


def check_conditions(model: NeckModel, trial) -> None:
    """InvalidInputError unless the trial's helmet, percentile and sex are the model's."""
    for field, recorded, modelled in (("helmet", trial.helmet, model.helmet),
                                      ("percentile", trial.subject.percentile, model.percentile),
                                      ("sex", trial.subject.sex, model.sex)):
        if recorded != modelled:
            raise InvalidInputError(f"trial.{'subject.' * (field != 'helmet')}{field}",
                                    f"trial {trial.name or ''} has {field} {recorded!r} but the model {modelled!r}: "
                                    f"build the model for the trial (NeckModel.build({field}={recorded!r}, ...))")


def _run_trial(model: NeckModel, trial, solver: str, *, anatomy: Anatomy | None, exact: bool, cutoff_hz: float | None,
               activation_model: str, exclude_channels: Sequence[str], undriven: str | None,
               undriven_value: float | None, rom_tolerance_deg: float, muscles: bool, ligaments: bool, discs: bool,
               progress: bool, evaluator: NeckEvaluator | None, jacobian: str, plausibility: bool = True,
               **solver_options) -> TrialResult:
    if evaluator is not None and evaluator.jacobian != jacobian:
        raise InvalidInputError("jacobian", f"jacobian={jacobian!r} but the evaluator was built with "
                                            f"jacobian={evaluator.jacobian!r}")
    ev = evaluator or NeckEvaluator(model, anatomy, muscles=muscles, ligaments=ligaments, discs=discs,
                                    jacobian=jacobian)
    anat = ev.anatomy
    n = trial.n_frames
    inputs = trial_inputs(model, trial, ev, solver=solver, exact=exact, cutoff_hz=cutoff_hz,
                          activation_model=activation_model, exclude_channels=exclude_channels, undriven=undriven,
                          undriven_value=undriven_value, rom_tolerance_deg=rom_tolerance_deg,
                          plausibility=plausibility)
    q, v, loads, act = inputs.q, inputs.v, inputs.loads, inputs.activation
    implausible, check = inputs.implausible, inputs.check
    emg_masked, masked_channels, undriven_said = inputs.emg_masked, inputs.masked_channels, inputs.undriven
    t = anat.muscles
    n_muscle = ev.n_muscle
    qp = Solver(solver, **solver_options) if n_muscle else None
    n_ligament = anat.n_ligament_elements
    out = {k: np.full(s, np.nan) for k, s in {
        "joint_load_N": (n, 8, 3), "emg_force_N": (n, n_muscle), "gained_force_N": (n, n_muscle),
        "gain": (n, n_muscle),
        "ligament_force_N": (n, n_ligament), "disc_moment_Nm": (n, len(anat.disc_levels), 3),
        "moment_residual_Nm": (n, 24)}.items()}
    status = np.empty(n, dtype=object)
    note = np.full(n, "", dtype=object)
    bar = None
    if progress:
        bar = tqdm(total=n, desc=trial.name or "frames", unit="frame", leave=False)
    chunk = 50                                   # frames per batch: its arrays stay in cache
    for start in range(0, n, chunk):
        sl = slice(start, min(start + chunk, n))
        batch = ev.frames(q[sl], v[sl], loads.tau[sl], act[sl])
        f_m = np.zeros((sl.stop - start, n_muscle))
        emg_force = batch.force_N
        if qp is None:
            # no muscles: the tissues and gravity balance or they do not
            residual = -batch.b_Nm
            out["moment_residual_Nm"][sl] = residual
            status[sl] = np.where(np.abs(residual).max(axis=1) < 1e-6, "solved", "infeasible")
        else:
            # the chunk's frames together, each warm-started from its neighbours (Solver.solve_batch)
            res = qp.solve_batch(batch.A_muscle, batch.b_Nm, force_N=emg_force, max_force_N=batch.f_max_N,
                                 passive_force_N=batch.force_passive_N)
            f_m[:] = res.force_N
            status[sl] = res.status
            note[sl] = res.note
            out["moment_residual_Nm"][sl] = res.moment_residual_Nm
            if res.gain is not None:
                out["gain"][sl] = res.gain
        out["emg_force_N"][sl] = emg_force
        out["gained_force_N"][sl] = f_m
        out["ligament_force_N"][sl] = batch.ligament_force_N
        out["disc_moment_Nm"][sl] = batch.disc_moment_Nm
        out["joint_load_N"][sl] = ev.joint_loads_N(batch, f_m)
        if bar is not None:
            bar.update(sl.stop - start)
    if bar is not None:
        bar.close()
    if getattr(trial, "unmeasured", None) is not None:
        status[trial.unmeasured] = "marker_gap"     # a marker gap left unfilled: no kinematics measured (io.gaps)
        note[trial.unmeasured] = "a marker gap longer than the largest filled (max_gap_s): no kinematics measured"
    if implausible.any():
        status[implausible] = "implausible"     # motion no head makes (io.plausibility): bridged, not measured
        note[implausible] = check.note[implausible]
    solved = status == "solved"
    unsolved_loads = out["joint_load_N"].copy()
    # an infeasible or failed frame's load is never reported; a soft one's is, with its residual
    out["joint_load_N"][~(solved | (status == "soft"))] = np.nan
    muscle_ids = [f"{m}_{s}" for m, s in zip(t.names, t.sides)]
    median_gain = np.full(len(muscle_ids), np.nan)
    if n_muscle and solved.any():
        g = out["gain"][solved]
        for mi in range(len(muscle_ids)):
            cols = np.flatnonzero(t.element_muscle == mi)
            vals = g[:, cols]
            vals = vals[np.isfinite(vals)]
            if vals.size:
                median_gain[mi] = np.median(vals)
    levels = list(model.levels)
    rot_names = [model.dof_names[k] for k in ev.rot]
    ds = xr.Dataset(
        {
            "joint_load_N": (("time", "level", "component"), out["joint_load_N"]),
            "joint_load_unsolved_N": (("time", "level", "component"), unsolved_loads),
            "net_force_N": (("time", "level", "axis"), loads.force_N),
            "net_moment_Nm": (("time", "level", "axis"), loads.moment_Nm),
            "emg_force_N": (("time", "muscle_element"), out["emg_force_N"]),
            "gained_force_N": (("time", "muscle_element"), out["gained_force_N"]),
            "gain": (("time", "muscle_element"), out["gain"]),
            "median_gain": (("muscle",), median_gain),
            "ligament_force_N": (("time", "ligament_element"), out["ligament_force_N"]),
            "disc_moment_Nm": (("time", "disc", "rotation"), out["disc_moment_Nm"]),
            "status": (("time",), status.astype(str)),
            "status_note": (("time",), note.astype(str)),
            "solved": (("time",), solved),
            "emg_masked": (("time",), emg_masked),
            "moment_residual_Nm": (("time", "rot_dof"), out["moment_residual_Nm"]),
            "max_moment_residual_Nm": (("time",), np.max(np.abs(out["moment_residual_Nm"]), axis=1)),
            # the posture analysed, so that a result can be shown without its trial (cspine view)
            "q": (("time", "dof"), q),
        },
        coords={"time": trial.time_s, "level": levels, "component": list(COMPONENTS), "axis": ["x", "y", "z"],
                "rot_dof": rot_names, "muscle_element": list(t.element_names[:n_muscle]),
                "muscle": muscle_ids, "ligament_element": list(anat.ligaments.element_names),
                "disc": list(anat.disc_levels), "rotation": list(ROTATIONS), "dof": list(model.dof_names)},
        attrs={"solver": solver, "soft": int(bool(solver_options.get("soft"))),
               "emg_masked_channels": ",".join(masked_channels), "undriven": undriven_said, "trial": trial.name, "model": repr(model), "helmet": model.helmet,
               "specific_tension_N_cm2": float(anat.hill.sigma_max_N_cm2),
               "passive_tissues": anat.passive, "model_data_digest": model_data_digest(),
               "flexor_specific_tension_N_cm2": float(anat.muscles.specific_tension_N_cm2[anat.muscles.flexor][0]),
               "percentile": float(model.percentile), "sex": model.sex,
               "scale_factors": json.dumps({k: [float(x) for x in v] for k, v in model.scale_factors.items()}),
               "exact_kinematics": int(exact), "plausibility": int(bool(plausibility)), "sign_convention": "compression > 0 pressing the bones together; "
               "ap_shear > 0 anterior; ml_shear > 0 toward the right; force of the inferior on the superior vertebra, "
               "level frame"},
    )
    return TrialResult(ds)
