"""The bridge to OpenSim (issue 19), checked by OpenSim itself: the exported model's bodies,
kinematics, path lengths, moment arms, inverse dynamics and tissue laws against ours; OpenSim's
motion files through our reader; our storage files through OpenSim's."""

from __future__ import annotations

import json

import numpy as np
import opensim as osim
import pinocchio as pin
import pytest

from cspine_pin import NeckModel, SyntheticSubject, run_trial
from cspine_pin.anatomy import Anatomy
from cspine_pin.anatomy.opensim_forces import (PASSIVE_CLAMP, ligament_cutoff_force_N, muscle_elements)
from cspine_pin.anatomy.tissues import muscle_force_N
from cspine_pin.cli import main
from cspine_pin.exceptions import InvalidInputError
from cspine_pin.io.manifest import load_trial, read_manifest, write_manifest
from cspine_pin.io.opensim_files import ROTATION_COORDINATES, read_motion, read_storage, write_storage
from cspine_pin.io.tables import thesis_emg_channels
from cspine_pin.io.trial_files import read_trial_files
from cspine_pin.model.dynamics import inverse_dynamics
from cspine_pin.model.kinematics import angles_from_rotation, posture_from_angles, rates, skull_rotations
from cspine_pin.names import LEVELS, ROTATIONS

osim.Logger.removeFileSink()            # OpenSim would write opensim.log into the working directory
osim.Logger.setLevelString("warn")

N_POSTURES = 10
MOMENT_ARM_POSTURES = 3


@pytest.fixture(scope="module")
def neck() -> NeckModel:
    return NeckModel.build(helmet="hNVG")


@pytest.fixture(scope="module")
def anatomy(neck) -> Anatomy:
    return Anatomy(neck)


@pytest.fixture(scope="module")
def exported(anatomy, tmp_path_factory):
    """(directory, the whole model, the multibody system alone, the multibody system with the muscles)."""
    d = tmp_path_factory.mktemp("osim")
    full = anatomy.to_osim(d / "neck.osim")
    skeleton = anatomy.neck.to_osim(d / "skeleton.osim")
    muscles = anatomy.neck.to_osim(d / "muscles.osim", muscle_elements(anatomy))
    return d, full, skeleton, muscles


@pytest.fixture(scope="module")
def postures(neck) -> np.ndarray:
    """(10, 48) random postures within the joint limits, translations zero."""
    rng = np.random.default_rng(19)
    q = np.zeros((N_POSTURES, 48))
    q[:, neck.rotational_index] = rng.uniform(-1.0, 1.0, (N_POSTURES, 8, 3)) * neck.rotation_limits_rad
    return q


def load(path) -> tuple[osim.Model, osim.State]:
    model = osim.Model(str(path))
    return model, model.initSystem()


def set_state(model: osim.Model, state: osim.State, names, q: np.ndarray, v: np.ndarray | None = None) -> None:
    coordinates = model.getCoordinateSet()
    for j, name in enumerate(names):
        c = coordinates.get(name)
        c.setValue(state, float(q[j]), False)
        c.setSpeedValue(state, 0.0 if v is None else float(v[j]))
    model.realizeVelocity(state)


def mobility_index(model: osim.Model, state: osim.State, names) -> np.ndarray:
    """The index in the state's u of each coordinate in ``names`` (a speed of 1 set alone)."""
    out = []
    coordinates = model.getCoordinateSet()
    for name in names:
        state.updU().setToZero()
        coordinates.get(name).setSpeedValue(state, 1.0)
        out.append(int(np.argmax([state.getU().get(i) for i in range(state.getNU())])))
    state.updU().setToZero()
    return np.array(out)


def opensim_inverse_dynamics(model, state, names, q, v, a, gravity=None, controls=None) -> np.ndarray:
    """OpenSim's InverseDynamicsSolver at one frame, in the order of ``names``."""
    if gravity is not None:
        model.setGravity(osim.Vec3(*gravity))
        state = model.initSystem()
    index = mobility_index(model, state, names)
    set_state(model, state, names, q, v)
    if controls is not None:
        values = model.updControls(state)
        muscles = model.getMuscles()
        for name, value in controls.items():
            muscles.get(name).setControls(osim.Vector(1, float(value)), values)
        model.setControls(state, values)
    udot = osim.Vector(state.getNU(), 0.0)
    for j, k in enumerate(index):
        udot.set(int(k), float(a[j]))
    tau = osim.InverseDynamicsSolver(model).solve(state, udot)
    return np.array([tau.get(i) for i in range(tau.size())])[index]


# --- the model -------------------------------------------------------------------------------------
def test_exported_model_initialises_with_the_urdf_bodies_joints_and_meshes(neck, anatomy, exported):
    d, full, _, _ = exported
    model, state = load(full)
    assert model.getNumBodies() == 10                          # T1 ... skull and the helmet
    assert model.getNumCoordinates() == 48
    coordinates = model.getCoordinateSet()
    locked = [coordinates.get(i).getName() for i in range(48) if coordinates.get(i).getLocked(state)]
    assert sorted(locked) == sorted(n for n in neck.dof_names if not n.endswith(ROTATIONS))
    assert model.getMuscles().getSize() == anatomy.n_muscle_elements == 220
    ligaments = [model.getForceSet().get(i) for i in range(model.getForceSet().getSize())
                 if model.getForceSet().get(i).getConcreteClassName() == "Ligament"]
    assert len(ligaments) == anatomy.n_ligament_elements
    # masses, centres of mass, inertias: Pinocchio's (its skull carries the helmet welded to it)
    bodies = model.getBodySet()
    for seg, level in (("C7", "C7-T1"), ("C4", "C4-C5"), ("C1", "C1-C2")):
        inertia = neck.model.inertias[neck.model.getJointId(f"{level.replace('-', '_')}_axial_rotation")]
        body = bodies.get(seg)
        com = body.getMassCenter()
        moments, products = body.getInertia().getMoments(), body.getInertia().getProducts()
        assert body.getMass() == pytest.approx(inertia.mass, rel=1e-15)
        assert np.allclose([com.get(i) for i in range(3)], inertia.lever, rtol=0, atol=1e-16)
        about_com = np.array([[moments.get(0), products.get(0), products.get(1)],
                              [products.get(0), moments.get(1), products.get(2)],
                              [products.get(1), products.get(2), moments.get(2)]])
        assert np.allclose(about_com, inertia.inertia, rtol=1e-14, atol=1e-20)
    above_t1 = sum(bodies.get(i).getMass() for i in range(bodies.getSize()) if bodies.get(i).getName() != "T1")
    assert above_t1 == pytest.approx(neck.total_mass_kg, rel=1e-14)
    assert bodies.get("helmet").getMass() > 0
    for seg in ("T1", "C4", "skull"):
        assert (d / "Geometry" / f"{seg}.stl").is_file()
        mesh = osim.Mesh.safeDownCast(bodies.get(seg).get_attached_geometry(0))
        assert mesh.get_mesh_file() == f"Geometry/{seg}.stl"
        scale = mesh.get_scale_factors()
        assert np.allclose([scale.get(i) for i in range(3)], neck.scale_factors[seg], rtol=1e-15)


def test_kinematics_match_pinocchio_and_the_joint_angles_compose_the_skull(neck, exported, postures):
    model, state = load(exported[2])
    data = neck.model.createData()
    worst = 0.0
    for q in postures:
        set_state(model, state, neck.dof_names, q)
        pin.framesForwardKinematics(neck.model, data, q)
        for seg in ("C6", "C3", "C1", "skull"):
            t = model.getBodySet().get(seg).getTransformInGround(state)
            rotation = np.array([[t.R().get(i, j) for j in range(3)] for i in range(3)])
            position = np.array([t.p().get(i) for i in range(3)])
            placement = data.oMf[neck.frame_id(seg)]
            worst = max(worst, np.abs(rotation - placement.rotation).max(), np.abs(position - placement.translation).max())
    assert worst < 1e-12


def test_muscle_and_ligament_lengths_equal_ours_at_random_postures(anatomy, exported, postures):
    model, state = load(exported[1])
    muscles = model.getMuscles()
    forces = model.getForceSet()
    data = anatomy.paths.create_data()
    worst_muscle = worst_ligament = 0.0
    for q in postures:
        set_state(model, state, anatomy.neck.dof_names, q)
        ours = anatomy.paths.lengths(data, q)
        theirs_m = np.array([muscles.get(n).getLength(state) for n in anatomy.muscles.element_names])
        theirs_l = np.array([osim.Ligament.safeDownCast(forces.get(n)).getLength(state)
                             for n in anatomy.ligaments.element_names])
        worst_muscle = max(worst_muscle, np.abs(theirs_m - ours[anatomy.muscle_slice()]).max())
        worst_ligament = max(worst_ligament, np.abs(theirs_l - ours[anatomy.ligament_slice()]).max())
    # the tolerance is 1e-6 m; the two agree to rounding (measured 2e-16 m)
    assert worst_muscle < 1e-6 and worst_ligament < 1e-6
    assert worst_muscle < 1e-12 and worst_ligament < 1e-12


def test_opensim_moment_arms_equal_our_minus_dl_dq_on_every_rotation(anatomy, exported, postures):
    neck = anatomy.neck
    model, state = load(exported[3])             # the muscles alone: computeMomentArm copies the state
    muscles = model.getMuscles()
    coordinates = model.getCoordinateSet()
    full, full_state = load(exported[1])
    solver = osim.MomentArmSolver(full)
    forces = full.getForceSet()
    ligament_paths = [osim.Ligament.safeDownCast(forces.get(n)).getGeometryPath()
                      for n in anatomy.ligaments.element_names]
    data = anatomy.paths.create_data()
    rot = neck.rotational_index.ravel()
    worst_muscle = worst_ligament = 0.0
    for q in postures[:MOMENT_ARM_POSTURES]:
        set_state(model, state, neck.dof_names, q)
        set_state(full, full_state, neck.dof_names, q)
        ours = -anatomy.paths.evaluate(data, q).jacobian[:, rot]          # (elements, 24), m
        for k, j in enumerate(rot):
            c = coordinates.get(neck.dof_names[j])
            arms = np.array([muscles.get(n).computeMomentArm(state, c) for n in anatomy.muscles.element_names])
            worst_muscle = max(worst_muscle, np.abs(arms - ours[anatomy.muscle_slice(), k]).max())
            c_full = full.getCoordinateSet().get(neck.dof_names[j])
            arms = np.array([solver.solve(full_state, c_full, p) for p in ligament_paths])
            worst_ligament = max(worst_ligament, np.abs(arms - ours[anatomy.ligament_slice(), k]).max())
    assert worst_muscle < 1e-6 and worst_ligament < 1e-6
    assert worst_muscle < 1e-12 and worst_ligament < 1e-12          # measured about 1e-16 m


def test_opensim_inverse_dynamics_equals_our_rnea_on_a_synthetic_trial_helmet_included(neck, exported):
    st = SyntheticSubject(seed=1).trial("rot45flex45", helmet="hNVG", hold_s=0.5)
    trial = st.trial
    q, v, a = rates(posture_from_angles(neck, trial.angles_deg), trial.rate_hz)
    frames = np.arange(0, trial.n_frames, 10)
    ours = inverse_dynamics(neck, q[frames], v[frames], a[frames], trunk_rotation=trial.thorax_rotation[frames]).tau
    model, state = load(exported[2])
    theirs = np.array([opensim_inverse_dynamics(model, state, neck.dof_names, q[i], v[i], a[i],
                                                # a still trunk tilted by the marker noise: gravity in T1's frame
                                                gravity=trial.thorax_rotation[i].T @ [0.0, 0.0, -9.81])
                       for i in frames])
    rot, trans = neck.rotational_index.ravel(), neck.translational_index.ravel()
    assert np.abs(ours[:, rot]).max() > 1.0                       # the head is carried: moments of N·m
    err = np.abs(theirs - ours) / np.maximum(np.abs(ours), 1.0)
    assert err[:, rot].max() < 1e-6
    assert err[:, trans].max() < 1e-6                              # and the net joint forces on the locked DOF
    assert err.max() < 1e-12                                       # measured about 1e-15


def test_the_tissue_laws_map_exactly_but_for_opensims_clamp_of_the_passive_muscle_force(anatomy, exported):
    """OpenSim's inverse dynamics with every muscle (random activations and velocities), ligament and
    disc against the skeleton's: the difference is their generalized forces, which must be ours."""
    neck = anatomy.neck
    rng = np.random.default_rng(7)
    full, full_state = load(exported[1])
    skeleton, skeleton_state = load(exported[2])
    data = anatomy.paths.create_data()
    ms, ls = anatomy.muscle_slice(), anatomy.ligament_slice()
    f_max = anatomy.muscles.element_f_max_N
    clamped = 0
    for _ in range(3):
        q, v, a = np.zeros(48), np.zeros(48), np.zeros(48)
        q[neck.rotational_index] = rng.uniform(-0.8, 0.8, (8, 3)) * neck.rotation_limits_rad
        v[neck.rotational_index] = rng.normal(0.0, 1.0, (8, 3))
        a[neck.rotational_index] = rng.normal(0.0, 10.0, (8, 3))
        activation = rng.uniform(0.0, 1.0, anatomy.n_muscle_elements)
        tau_full = opensim_inverse_dynamics(full, full_state, neck.dof_names, q, v, a,
                                            controls=dict(zip(anatomy.muscles.element_names, activation)))
        tau_skeleton = opensim_inverse_dynamics(skeleton, skeleton_state, neck.dof_names, q, v, a)
        state = anatomy.paths.evaluate(data, q, v)
        active, passive = muscle_force_N(activation, state.length_m[ms], state.velocity_m_s[ms],
                                         anatomy.rest_length_m[ms], f_max, anatomy.hill)
        passive = passive * anatomy.muscles.element_passive        # none for the hyoid muscles, as the pipeline
        clamped += int(np.sum(passive > PASSIVE_CLAMP * f_max))
        passive = np.minimum(passive, PASSIVE_CLAMP * f_max)
        ligament = anatomy.ligaments.law.force_N(state.length_m[ls])
        tissue = -state.jacobian[ms].T @ (active + passive) - state.jacobian[ls].T @ ligament
        tissue[anatomy.disc_index.ravel()] += anatomy.disc_moments_Nm(q).ravel()
        assert np.abs(tissue).max() > 10.0
        err = np.abs((tau_skeleton - tau_full) - tissue) / np.maximum(np.abs(tissue), 1.0)
        assert err.max() < 1e-9                                    # measured about 1e-14
        full.realizeDynamics(full_state)
        tension = np.array([full.getMuscles().get(n).getTendonForce(full_state) for n in anatomy.muscles.element_names])
        assert np.allclose(tension, active + passive, rtol=1e-12, atol=1e-9)
    assert clamped <= 10                         # a few elements stretched beyond 2.05 rest lengths
    assert ligament_cutoff_force_N(anatomy).max() < 1e-12         # what OpenSim's Ligament leaves out below rest


def test_specific_tension_sets_f_max_and_the_cli_writes_a_model_opensim_loads(tmp_path):
    out = tmp_path / "model" / "neck.osim"
    assert main(["export-osim", "--out", str(out), "--helmet", "hOnly", "--specific-tension", "50"]) == 0
    model, _ = load(out)
    anatomy = Anatomy(NeckModel.build(helmet="hOnly", specific_tension_N_cm2=50.0))
    muscle = model.getMuscles().get(anatomy.muscles.element_names[0])
    assert muscle.getMaxIsometricForce() == pytest.approx(50.0 * anatomy.muscles.element_pcsa_cm2[0], rel=1e-15)
    assert model.getBodySet().get("helmet").getMass() > 0


def test_export_refuses_bad_options_in_one_line(tmp_path, capsys):
    assert main(["export-osim", "--out", str(tmp_path / "a.osim"), "--specific-tension", "250"]) == 2
    err = capsys.readouterr().err.strip()
    assert err.count("\n") == 0 and "--specific-tension" in err
    (tmp_path / "d").mkdir()
    assert main(["export-osim", "--out", str(tmp_path / "d")]) == 2
    assert "--out" in capsys.readouterr().err
    assert not (tmp_path / "a.osim").exists()


# --- motion files --------------------------------------------------------------------------------
def _trajectory_table(model: osim.Model, state: osim.State, neck: NeckModel, q: np.ndarray) -> osim.TimeSeriesTable:
    trajectory = osim.StatesTrajectory()
    for i, qi in enumerate(q):
        state.setTime(0.02 * i)
        set_state(model, state, neck.dof_names, qi)
        trajectory.append(state)
    return trajectory.exportToTable(model)


def test_a_motion_opensim_writes_round_trips_into_the_same_joint_angles(neck, exported, postures, tmp_path):
    model, state = load(exported[2])
    table = _trajectory_table(model, state, neck, postures)
    table.addTableMetaDataString("inDegrees", "no")
    osim.STOFileAdapter.write(table, str(tmp_path / "radians.sto"))
    table = _trajectory_table(model, state, neck, postures)
    model.getSimbodyEngine().convertRadiansToDegrees(table)         # OpenSim's own: inDegrees=yes
    osim.STOFileAdapter.write(table, str(tmp_path / "degrees.mot"))
    expected = np.degrees(postures[:, neck.rotational_index])
    for name in ("radians.sto", "degrees.mot"):
        trial = read_motion(tmp_path / name, helmet="hNVG")
        assert trial.kinematics_from == "joint_angles"
        assert np.abs(trial.joint_angles_deg - expected).max() < 1e-9
        assert np.allclose(trial.time_s, 0.02 * np.arange(len(postures)), atol=1e-15)
        # the head-thorax angles said with it are the skull's orientation, as Pinocchio composes it
        skull = np.degrees(angles_from_rotation(skull_rotations(neck, postures)))
        assert np.abs(trial.angles_deg - skull).max() < 1e-9
    # and run_trial takes the levels' angles as the posture itself (no Table 3.2 split)
    result = run_trial(neck, trial, "static_optimization", cutoff_hz=None, plausibility=False, muscles=False)
    loads = inverse_dynamics(neck, postures, *rates(postures, trial.rate_hz, None)[1:])
    assert np.allclose(result.dataset["net_moment_Nm"].values, loads.moment_Nm, rtol=1e-12, atol=1e-12)


def test_head_thorax_columns_of_another_model_through_a_coordinate_map(tmp_path):
    t = np.arange(12) / 50.0
    flexion, bending_right, rotation = 20 * np.sin(t), 5 * t, -3 * t
    write_storage(tmp_path / "other.mot", t, {"neck_flexion": flexion, "neck_bending": bending_right,
                                               "neck_rotation": rotation, "pelvis_tx": t}, in_degrees=True)
    trial = read_motion(tmp_path / "other.mot", "flexion=neck_flexion,lateral_bending=-neck_bending,"
                                                "axial_rotation=neck_rotation")
    assert trial.kinematics_from == "angles" and trial.joint_angles_deg is None
    assert np.array_equal(trial.angles_deg, np.column_stack([flexion, -bending_right, rotation]))
    write_storage(tmp_path / "named.sto", t, dict(zip(ROTATIONS, (flexion, bending_right, rotation))))
    trial = read_motion(tmp_path / "named.sto")                      # inDegrees=no: radians read as such
    assert np.allclose(trial.angles_deg, np.degrees(np.column_stack([flexion, bending_right, rotation])), rtol=1e-15)


def test_bad_motion_files_are_one_line_errors_naming_the_field(exported, neck, postures, tmp_path, capsys):
    t = np.arange(8) / 50.0
    write_storage(tmp_path / "other.mot", t, {"neck_flexion": t, "neck_bending": t}, in_degrees=True)
    with pytest.raises(InvalidInputError, match="C0_C1_flexion.*no column for 24 of the exported model's"):
        read_motion(tmp_path / "other.mot")
    with pytest.raises(InvalidInputError, match="column neck_rotation: not in the file"):
        read_motion(tmp_path / "other.mot", "flexion=neck_flexion,lateral_bending=neck_bending,"
                                            "axial_rotation=neck_rotation")
    with pytest.raises(InvalidInputError, match="unknown coordinate 'C8_T1_flexion'"):
        read_motion(tmp_path / "other.mot", "C8_T1_flexion=neck_flexion")
    with pytest.raises(InvalidInputError, match="no column for axial_rotation"):
        read_motion(tmp_path / "other.mot", "flexion=neck_flexion,lateral_bending=neck_bending")
    # OpenSim's own states file says nothing of its unit (radians): refused, not read as degrees
    model, state = load(exported[2])
    osim.STOFileAdapter.write(_trajectory_table(model, state, neck, postures), str(tmp_path / "states.sto"))
    with pytest.raises(InvalidInputError, match="states.sto: inDegrees: the header does not say"):
        read_motion(tmp_path / "states.sto")
    text = (tmp_path / "other.mot").read_text().replace("inDegrees=yes", "inDegrees=maybe")
    (tmp_path / "maybe.mot").write_text(text)
    with pytest.raises(InvalidInputError, match="inDegrees: must be yes or no"):
        read_storage(tmp_path / "maybe.mot")
    lines = (tmp_path / "other.mot").read_text().splitlines()
    cells = lines[8].split("\t")
    lines[8] = "\t".join([cells[0], "abc"] + cells[2:])
    (tmp_path / "text.mot").write_text("\n".join(lines))
    with pytest.raises(InvalidInputError, match="line 9, column neck_flexion: not a number"):
        read_storage(tmp_path / "text.mot")
    uneven = tmp_path / "uneven.mot"
    write_storage(uneven, np.r_[0.0, 0.02, 0.05, 0.06], {r: np.zeros(4) for r in ROTATIONS}, in_degrees=True)
    with pytest.raises(InvalidInputError, match="uneven.mot: time: frames are not uniformly spaced"):
        read_motion(uneven)
    # a translation the exported model keeps locked (OpenSim itself refuses to move it)
    angles = np.degrees(postures[:, neck.rotational_index]).reshape(len(postures), -1)
    columns = dict(zip(ROTATION_COORDINATES, angles.T))
    columns["C4_C5_compression"] = np.full(len(postures), 1e-3)
    write_storage(tmp_path / "moved.mot", 0.02 * np.arange(len(postures)), columns, in_degrees=True)
    with pytest.raises(InvalidInputError, match="column C4_C5_compression: 0.001 m: the exported model's translations"):
        read_motion(tmp_path / "moved.mot")
    # on the command line: exit 2, one line naming the field, nothing written
    for argv, field in ((["--motion", str(tmp_path / "states.sto")], "inDegrees"),
                        (["--motion", str(tmp_path / "other.mot"), "--motion-columns", "C8_T1_flexion=x"],
                         "--motion-columns"),
                        (["--motion", str(tmp_path / "other.mot")], "C0_C1_flexion"),
                        (["--motion", str(tmp_path / "other.mot"), "--angles", str(tmp_path / "other.mot")],
                         "--angles")):
        out = tmp_path / "out"
        assert main(["run", *argv, "--solver", "static_optimization", "--out", str(out)]) == 2
        err = capsys.readouterr().err.strip()
        assert err.count("\n") == 0 and field in err, err
        assert not (out / "result.nc").exists()


def test_a_motion_on_the_command_line_with_its_loads_as_sto(neck, tmp_path, capsys):
    n = 30
    angles = np.zeros((n, 8, 3))
    angles[:, :, 0] = np.linspace(0.0, 1.0, n)[:, None] * np.degrees(neck.rotation_limits_rad[:, 0]) * 0.3
    q = np.zeros((n, 48))
    q[:, neck.rotational_index] = np.radians(angles)
    columns = {c: angles.reshape(n, -1)[:, k] for k, c in enumerate(ROTATION_COORDINATES)}
    write_storage(tmp_path / "flex.mot", np.arange(n) / 50.0, columns, in_degrees=True)
    out = tmp_path / "out"
    code = main(["run", "--motion", str(tmp_path / "flex.mot"), "--solver", "static_optimization", "--helmet",
                 "hNVG", "--out", str(out), "--sto"])
    assert code in (0, 1), capsys.readouterr().err
    for name in ("result.nc", "summary.csv", "joint_loads.sto", "muscle_forces.sto"):
        assert (out / name).is_file()
    loads = osim.TimeSeriesTable(str(out / "joint_loads.sto"))
    assert loads.getNumRows() == n
    labels = list(loads.getColumnLabels())
    assert labels == [f"{lvl}_{c}_N" for lvl in LEVELS for c in ("compression", "ap_shear", "ml_shear")]
    forces = osim.TimeSeriesTable(str(out / "muscle_forces.sto"))
    assert list(forces.getColumnLabels()) == list(Anatomy(neck).muscles.element_names)
    # with EMG, the EMG-assisted solver (the motion's time column is the trial's clock)
    emg_t = np.arange(int(0.6 * 1500)) / 1500.0
    channels = thesis_emg_channels()
    np.savetxt(tmp_path / "emg.csv", np.column_stack([emg_t, 0.05 + 0.01 * np.sin(
        2 * np.pi * np.outer(emg_t, 1.0 + np.arange(len(channels))))]),
               delimiter=",", header=",".join(("time_s",) + channels), comments="", fmt="%.9g")
    code = main(["run", "--motion", str(tmp_path / "flex.mot"), "--emg", str(tmp_path / "emg.csv"), "--emg-units",
                 "fraction", "--helmet", "hNVG", "--out", str(tmp_path / "emg_out")])
    assert code in (0, 1) and (tmp_path / "emg_out" / "result.nc").is_file()
    trial = read_trial_files(motion=tmp_path / "flex.mot", helmet="hNVG", emg_required=False)
    result = run_trial(neck, trial, "static_optimization")
    result.to_sto(tmp_path)
    back = read_storage(tmp_path / "joint_loads.sto")
    expected = result.dataset["joint_load_N"].values.reshape(n, -1)
    assert np.array_equal(np.isnan(back.values), np.isnan(expected))
    assert np.allclose(back.values, expected, rtol=0, atol=0, equal_nan=True)     # 17 digits: exact
    column = osim.TimeSeriesTable(str(tmp_path / "joint_loads.sto")).getDependentColumn("C5-C6_compression_N")
    assert np.allclose([column[i] for i in range(n)], result.dataset["joint_load_N"].sel(
        level="C5-C6", component="compression").values, rtol=0, atol=0, equal_nan=True)


def test_a_manifest_runs_a_motion_with_its_coordinate_map(tmp_path):
    t = np.arange(40) / 50.0
    write_storage(tmp_path / "other.mot", t, {"neck_flexion": 20 * np.sin(t), "neck_bending": 4 * t,
                                               "neck_rotation": -5 * t}, in_degrees=True)
    (tmp_path / "manifest.csv").write_text(
        "trial,motion,motion_columns,solver,posture\n"
        "m1,other.mot,flexion=neck_flexion;lateral_bending=-neck_bending;axial_rotation=neck_rotation,"
        "static_optimization,nod\n")
    manifest = read_manifest(tmp_path / "manifest.csv")
    spec = manifest.trials[0]
    assert spec.motion == (tmp_path / "other.mot").resolve() and spec.motion in spec.files
    write_manifest(tmp_path / "again.csv", manifest.trials)
    assert read_manifest(tmp_path / "again.csv").trials == manifest.trials
    trial = load_trial(spec, emg_required=False)
    assert trial.name == "m1" and np.allclose(trial.angles_deg[:, 1], -4 * t, rtol=1e-15)
    assert main(["batch", str(tmp_path / "manifest.csv"), "--out", str(tmp_path / "out"), "--workers", "0",
                 "--sto"]) == 0
    done = tmp_path / "out" / "trials" / "m1"
    assert (done / "result.nc").is_file()
    # --sto: the loads beside result.nc as OpenSim storage, equal to result.nc's (float32 on disk)
    import xarray as xr
    with xr.open_dataset(done / "result.nc") as ds:
        loads = ds["joint_load_N"].sel(level="C5-C6", component="compression").values
    sto = read_storage(done / "joint_loads.sto")
    np.testing.assert_allclose(sto.values[:, sto.labels.index("C5-C6_compression_N")], loads, rtol=1e-6)
    assert (done / "muscle_forces.sto").is_file()
    record = json.loads((done / "trial.json").read_text())
    assert {"joint_loads.sto", "muscle_forces.sto"} <= set(record["outputs"])
    for row, column in (("m2,other.mot,flexion=x;axial_rotation=y,,\n", "motion_columns"),
                        ("m2,,flexion=neck_flexion,,\n", "motion_columns")):
        (tmp_path / "bad.csv").write_text("trial,motion,motion_columns,angles,posture\n" + row)
        with pytest.raises(InvalidInputError, match=f"bad.csv line 2 \\(trial m2\\), column {column}"):
            read_manifest(tmp_path / "bad.csv")
    (tmp_path / "bad.csv").write_text("trial,motion,angles\nm3,other.mot,other.mot\n")
    with pytest.raises(InvalidInputError, match="column angles: does not apply with a motion file"):
        read_manifest(tmp_path / "bad.csv")


def test_gravity_of_a_tilted_still_trunk_and_bad_gravity(neck, tmp_path):
    tilt = np.array([0.0, 0.0, -9.81]) @ np.array([[1.0, 0.0, 0.0], [0.0, 0.8, -0.6], [0.0, 0.6, 0.8]])
    model, _ = load(neck.to_osim(tmp_path / "tilted.osim", gravity_m_s2=tilt))
    gravity = model.getGravity()
    assert np.allclose([gravity.get(i) for i in range(3)], tilt, rtol=1e-15)
    with pytest.raises(InvalidInputError, match="gravity_m_s2: must be three finite numbers"):
        neck.to_osim(tmp_path / "bad.osim", gravity_m_s2=(0.0, np.nan, -9.81))
    assert not (tmp_path / "bad.osim").exists()
