"""Head-thorax angles → q: partition (Table 3.2), exact mode (IK), rates, angular velocity (§3.6)."""

import numpy as np
import pinocchio as pin
import pytest
from scipy.spatial.transform import Rotation

from cspine_pin import InvalidInputError
from cspine_pin.exceptions import OutOfRangeOfMotionError
from cspine_pin.model.kinematics import posture_from_rotations, rotation_from_angles
from cspine_pin.model import kinematics as K
from cspine_pin.signals import lowpass


def random_angles_deg(rng, n):
    return np.column_stack([rng.uniform(-40, 40, n), rng.uniform(-25, 25, n), rng.uniform(-60, 60, n)])


def test_partition_columns_sum_to_one(neck):
    np.testing.assert_allclose(neck.partition_coefficients.sum(axis=0), 1.0, atol=1e-12)


def test_level_angles_sum_to_the_head_thorax_angle(neck):
    angles = random_angles_deg(np.random.default_rng(0), 20)
    q = K.posture_from_angles(neck, angles)
    sums = np.degrees(q[:, neck.rotational_index].sum(axis=1))       # (N, 3)
    np.testing.assert_allclose(sums, angles, atol=1e-10)
    assert np.all(q[:, neck.translational_index.ravel()] == 0)


def test_signs_are_anatomical(neck):
    # Flexion brings the face down and forward; left bending moves the top to the left; left
    # rotation turns the face to the left.
    r = K.skull_rotations(neck, np.stack([neck.posture(30), neck.posture(0, 15), neck.posture(0, 0, 40)]))
    assert r[0][:, 0][2] < 0 and r[0][:, 2][0] > 0            # x axis dips, z axis leans forward
    assert r[1][:, 2][1] > 0                                    # z axis leans to the left (+y)
    assert r[2][:, 0][1] > 0                                    # face (x) turns to the left (+y)


def test_angle_decomposition_round_trip():
    a = np.radians(random_angles_deg(np.random.default_rng(1), 50))
    np.testing.assert_allclose(K.angles_from_rotation(rotation_from_angles(a)), a, atol=1e-12)


def test_angles_from_head_and_thorax_orientations(neck):
    rng = np.random.default_rng(2)
    rel_deg = random_angles_deg(rng, 10)
    thorax = Rotation.random(10, random_state=3).as_matrix()
    head = thorax @ rotation_from_angles(np.radians(rel_deg))
    np.testing.assert_allclose(np.degrees(K.head_thorax_angles(head, thorax)), rel_deg, atol=1e-9)
    q = posture_from_rotations(neck, head, thorax)
    np.testing.assert_allclose(q, K.posture_from_angles(neck, rel_deg), atol=1e-10)


def test_exact_mode_matches_the_skull_orientation_and_stays_closest_to_the_partition(neck):
    angles = random_angles_deg(np.random.default_rng(4), 12)
    q_part = K.posture_from_angles(neck, angles)
    q_exact = K.posture_from_angles(neck, angles, exact=True)
    target = rotation_from_angles(np.radians(angles))
    approx = K.skull_rotations(neck, q_part)
    exact = K.skull_rotations(neck, q_exact)
    err_part = [np.linalg.norm(pin.log3(t.T @ r)) for t, r in zip(target, approx)]
    err_exact = [np.linalg.norm(pin.log3(t.T @ r)) for t, r in zip(target, exact)]
    assert max(err_exact) < 1e-6
    assert max(err_part) > 1e-3          # the partition alone is not exact (eq 3.7)
    # KKT: the weighted deviation from the partition is a combination of the constraint gradients.
    ik = K.SkullOrientationIK(neck)
    d = neck.model.createData()
    for q, qp, t in zip(q_exact, q_part, target):
        pin.framesForwardKinematics(neck.model, d, q)
        e_rot = t.T @ d.oMf[ik.skull].rotation
        je = pin.Jlog3(e_rot) @ pin.computeFrameJacobian(neck.model, d, q, ik.skull, pin.LOCAL)[3:, ik.rot]
        grad = (q[ik.rot] - qp[ik.rot]) / ik.w
        lam, *_ = np.linalg.lstsq(je.T, grad, rcond=None)
        assert np.linalg.norm(je.T @ lam - grad) < 1e-8 * max(1.0, np.linalg.norm(grad))


def test_exact_mode_changes_nothing_in_pure_flexion(neck):
    # Sagittal tilts and flexion axes are all parallel: the partition is already exact.
    np.testing.assert_allclose(neck.posture(35, exact=True), neck.posture(35), atol=1e-12)


def test_three_angular_velocity_methods_agree(neck):
    # A smooth head movement sampled at 1 kHz; the angle-rate (Goldstein), rotation-matrix (eq 3.10)
    # and quaternion methods, and Pinocchio's joint-rate kinematics of the partitioned neck.
    rate = 1000.0
    t = np.arange(0, 1.0, 1 / rate)
    angles = np.column_stack([0.5 * np.sin(2 * t), 0.3 * np.sin(3 * t + 0.4), 0.8 * np.sin(1.5 * t + 1.0)])
    rates_exact = np.column_stack([np.cos(2 * t), 0.9 * np.cos(3 * t + 0.4), 1.2 * np.cos(1.5 * t + 1.0)])
    r = rotation_from_angles(angles)
    w1 = K.angular_velocity_from_angle_rates(angles, K.differentiate(angles, rate))
    w2 = K.angular_velocity_from_rotations(r, rate)
    w3 = K.angular_velocity_from_quaternions(r, rate)
    np.testing.assert_allclose(w2, w1, atol=1e-8)
    np.testing.assert_allclose(w3, w1, atol=1e-8)
    np.testing.assert_allclose(w1, K.angular_velocity_from_angle_rates(angles, rates_exact), atol=1e-8)
    # The partitioned neck's skull: Pinocchio's joint-rate velocity against its sampled orientation.
    q = K.partition(neck, angles[::10])
    v = K.differentiate(q, rate / 10)
    skull_r = K.skull_rotations(neck, q)
    np.testing.assert_allclose(K.skull_angular_velocity(neck, q, v),
                               K.angular_velocity_from_rotations(skull_r, rate / 10), atol=1e-6)


def test_lowpass_is_zero_lag_and_minus_3_db_at_the_cutoff():
    rate, fc = 50.0, 6.0
    # Measured on the filter itself: the gain of the forward-backward filter at fc, from the
    # response to a long sinusoid at fc.
    t = np.arange(0, 60, 1 / rate)
    y = lowpass(np.sin(2 * np.pi * fc * t), rate, fc)
    gain = np.sqrt(2) * np.std(y[500:-500])
    assert gain == pytest.approx(1 / np.sqrt(2), rel=0.02)
    t = np.arange(0, 20, 1 / rate)
    x = np.sin(2 * np.pi * 0.5 * t)
    y = lowpass(x, rate, fc)
    inner = slice(100, -100)
    np.testing.assert_allclose(y[inner], x[inner], atol=2e-3)          # no phase lag at 0.5 Hz


def test_rates_of_a_sampled_trajectory(neck):
    rate = 50.0
    t = np.arange(0, 4, 1 / rate)
    angles = np.column_stack([30 * np.sin(np.pi * t / 4) ** 2, np.zeros_like(t), np.zeros_like(t)])
    q = K.posture_from_angles(neck, angles)
    qf, v, a = K.rates(q, rate, cutoff_hz=6.0)
    j = neck.dof_index("C5-C6", "flexion")
    coef = np.radians(30) * neck.partition_coefficients[5, 0]
    v_exact = coef * np.pi / 4 * np.sin(np.pi * t / 2)
    a_exact = coef * (np.pi / 4) * (np.pi / 2) * np.cos(np.pi * t / 2)
    inner = slice(25, -25)
    np.testing.assert_allclose(v[inner, j], v_exact[inner], atol=2e-3 * coef)
    np.testing.assert_allclose(a[inner, j], a_exact[inner], atol=1e-2 * coef)


def test_bad_kinematic_input(neck):
    with pytest.raises(InvalidInputError, match="head_rotation"):
        K.head_thorax_angles(np.full((2, 3, 3), np.nan), np.eye(3))
    with pytest.raises(InvalidInputError, match="not a rotation"):
        K.head_thorax_angles(np.eye(3) * 1.01, np.eye(3))
    with pytest.raises(InvalidInputError, match="not a rotation"):
        K.head_thorax_angles(np.diag([1.0, 1.0, -1.0]), np.eye(3))
    with pytest.raises(OutOfRangeOfMotionError) as err:
        neck.posture(flexion=150)     # C5-C6 gets 19.3° against a ±10.4° range: the worst level
    assert err.value.field == "C5-C6 flexion" and "frame 0" in str(err.value)
    with pytest.raises(OutOfRangeOfMotionError, match="C1-C2 axial_rotation"):
        neck.posture(axial_rotation=-120)
    neck.posture(axial_rotation=80)                   # a full head turn is fine
    with pytest.raises(InvalidInputError, match="angles"):
        K.posture_from_angles(neck, [[np.inf, 0, 0]])
    with pytest.raises(InvalidInputError, match="rate_hz"):
        K.rates(np.zeros((10, 48)), 0.0)
