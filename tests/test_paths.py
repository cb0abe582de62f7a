"""The path layer: analytic ∂ℓ/∂q against the thesis's finite differences, generic and on the neck."""

from importlib import metadata

import numpy as np
import pinocchio as pin
import pytest

from cspine_pin.anatomy.paths import PathPoint, PathSet, finite_difference_jacobian


def example_robot(name: str) -> pin.Model:
    files = [f for f in metadata.files("example-robot-data") if str(f).endswith(name)]
    assert files, f"example-robot-data has no {name}"
    return pin.buildModelFromUrdf(str(files[0].locate()))


@pytest.mark.parametrize("seed", range(4))
def test_paths_on_a_ur5_match_finite_differences(seed):
    model = example_robot("ur_description/urdf/ur5_robot.urdf")
    rng = np.random.default_rng(seed)
    shoulder, forearm, wrist = (model.getJointId(n) for n in ("shoulder_lift_joint", "elbow_joint", "wrist_2_joint"))
    paths = [[PathPoint(0, tuple(rng.normal(0, 0.1, 3))), PathPoint(wrist, tuple(rng.normal(0, 0.05, 3)))],
             [PathPoint(shoulder, tuple(rng.normal(0, 0.1, 3))), PathPoint(forearm, tuple(rng.normal(0, 0.1, 3))),
              PathPoint(wrist, tuple(rng.normal(0, 0.05, 3)))]]
    ps = PathSet(model, paths, ["base_to_wrist", "shoulder_via_forearm_to_wrist"])
    data = ps.create_data()
    # within the limits, from the seeded generator (pin.randomConfiguration draws from Pinocchio's own)
    q = rng.uniform(model.lowerPositionLimit, model.upperPositionLimit)
    v = rng.normal(size=model.nv)
    state = ps.evaluate(data, q, v)
    np.testing.assert_allclose(state.jacobian, finite_difference_jacobian(ps, data, q), atol=1e-6)
    np.testing.assert_allclose(state.length_m, ps.lengths(data, q), atol=1e-15)
    # Lengthening velocity equals the time derivative of the length along q + t v.
    h = 1e-6
    fd_v = (ps.lengths(data, pin.integrate(model, q, h * v))
            - ps.lengths(data, pin.integrate(model, q, -h * v))) / (2 * h)
    np.testing.assert_allclose(state.velocity_m_s, fd_v, atol=1e-6)
    # Points are Pinocchio frames too.
    d = model.createData()
    pin.framesForwardKinematics(model, d, q)
    np.testing.assert_allclose(d.oMf[model.getFrameId("base_to_wrist/1")].translation, state.points_world_m[1], atol=1e-14)


def test_paths_across_the_neck_match_finite_differences(neck):
    model = pin.Model(neck.model)
    j = {s: model.getJointId(f"{lvl}_axial_rotation") for s, lvl in
         [("C7", "C7_T1"), ("C5", "C5_C6"), ("C3", "C3_C4"), ("C1", "C1_C2"), ("skull", "C0_C1")]}
    paths = [[PathPoint(0, (0.05, 0.02, -0.04)), PathPoint(j["C5"], (0.03, 0.015, 0.01)), PathPoint(j["skull"], (0.08, 0.03, 0.0))],
             [PathPoint(j["C7"], (-0.04, 0.0, 0.0)), PathPoint(j["C3"], (-0.03, 0.005, 0.0)), PathPoint(j["C1"], (-0.02, 0.0, 0.0))],
             [PathPoint(j["C3"], (0.01, 0.0, 0.0)), PathPoint(j["C3"], (0.02, 0.0, 0.01))]]
    ps = PathSet(model, paths, ["anterior", "posterior", "within_C3"])
    data = ps.create_data()
    rng = np.random.default_rng(1)
    for _ in range(3):
        q = neck.posture(*rng.uniform([-30, -15, -40], [30, 15, 40]))
        q[neck.translational_index.ravel()] = rng.uniform(-1e-3, 1e-3, 24)
        jac = ps.evaluate(data, q).jacobian
        np.testing.assert_allclose(jac, finite_difference_jacobian(ps, data, q), atol=1e-6)
        assert np.abs(jac[2]).max() < 1e-14          # a path within one body never changes length
        # The anterior path shortens in flexion at every level it crosses: positive flexion arm.
        assert np.all(-jac[0, neck.rotational_index[:, 0]] > 0)


def test_batch_evaluation_equals_frame_by_frame(neck):
    """evaluate_batch over several frames gives each frame what it gives that frame alone (evaluate is
    a batch of one; the finite-difference tests above check that): no mix-up across frames."""
    from cspine_pin import Anatomy

    anat = Anatomy(neck)
    ps = anat.paths
    rng = np.random.default_rng(7)
    n = 7
    q = np.array([neck.posture(*rng.uniform([-30, -15, -40], [30, 15, 40])) for _ in range(n)])
    q[:, neck.translational_index.ravel()] = rng.uniform(-1e-3, 1e-3, (n, 24))
    v = rng.normal(size=(n, neck.model.nv))
    data = ps.create_data()
    batch = ps.evaluate_batch(data, q, v)
    dense = batch.jacobian()
    force = rng.uniform(0.0, 100.0, (n, ps.n_paths))
    rot = neck.rotational_index.ravel()
    muscles = anat.muscle_slice()
    for i in range(n):
        state = ps.evaluate(data, q[i], v[i])
        np.testing.assert_allclose(batch.length_m[i], state.length_m, rtol=0, atol=1e-15)
        np.testing.assert_allclose(batch.velocity_m_s[i], state.velocity_m_s, rtol=0, atol=1e-13)
        np.testing.assert_allclose(dense[i], state.jacobian, rtol=0, atol=1e-15)
        # a sum over ~640 elements that cancels (entries 1e-5 of the largest): rounding is bounded by
        # the sum of the terms' magnitudes, whatever order the BLAS adds them in
        bound = np.abs(state.jacobian).T @ np.abs(force[i])
        assert np.all(np.abs(batch.transpose_product(force)[i] - state.jacobian.T @ force[i]) <= 1e-12 * bound)
        np.testing.assert_allclose(batch.jacobian(muscles, rot)[i], state.jacobian[muscles][:, rot], rtol=0, atol=1e-15)


def test_a_path_set_is_a_description_and_each_data_its_own_workspace(neck):
    """As pin.Model and pin.Data: the PathSet holds no Data, buffer or cache and its arrays are
    read-only; two PathData of one PathSet, used in turn or in two threads at once, give what each
    gives alone; a PathData of another PathSet is refused."""
    from concurrent.futures import ThreadPoolExecutor

    from cspine_pin import Anatomy, InvalidInputError
    from cspine_pin.anatomy.paths import PathData

    anat = Anatomy(neck)
    ps = anat.paths
    assert not [k for k, v in vars(ps).items() if isinstance(v, (pin.Data, PathData, dict))]
    with pytest.raises(ValueError, match="read-only"):
        ps.point_local[0, 0] = 1.0
    with pytest.raises(ValueError, match="read-only"):
        ps.jacobian_pattern[0][0] = 1
    rng = np.random.default_rng(3)
    q = np.array([neck.posture(*rng.uniform([-30, -15, -40], [30, 15, 40])) for _ in range(40)])
    v = rng.normal(size=(40, neck.model.nv))
    muscles, rot = anat.muscle_slice(), neck.rotational_index.ravel()

    def run(data, frames):
        out = []
        for k in frames:
            batch = ps.evaluate_batch(data, q[k:k + 5], v[k:k + 5])
            out.append((batch.length_m, batch.velocity_m_s, batch.jacobian(muscles, rot)))
        return out

    alone = run(ps.create_data(), range(0, 40, 5))
    first, second = ps.create_data(), ps.create_data()
    assert first.pin_data is not second.pin_data and "PathData" in repr(first)
    # in turn: the other data's evaluation in between changes nothing
    for k, expected in zip(range(0, 40, 5), alone):
        run(second, [(k + 20) % 40])
        for got, want in zip(run(first, [k])[0], expected):
            np.testing.assert_array_equal(got, want)
    with ThreadPoolExecutor(4) as pool:
        results = list(pool.map(lambda d: run(d, range(0, 40, 5)), [ps.create_data() for _ in range(4)] * 3))
    for result in results:
        for got, want in zip(result, alone):
            for a, b in zip(got, want):
                np.testing.assert_array_equal(a, b)
    other = PathSet(pin.Model(neck.model), [[PathPoint(0, (0.0, 0.0, 0.0)), PathPoint(1, (0.0, 0.0, 0.1))]], ["x"])
    with pytest.raises(InvalidInputError, match="another PathSet"):
        ps.evaluate(other.create_data(), q[0])
    with pytest.raises(InvalidInputError, match="another PathSet"):
        finite_difference_jacobian(other, ps.create_data(), q[0])
