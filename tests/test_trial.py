"""Trial: time base, the three forms of kinematics, markers → ISB-consistent frames, EMG, repr."""

import numpy as np
import pytest
from scipy.spatial.transform import Rotation

from cspine_pin import InvalidInputError
from cspine_pin.model.kinematics import rotation_from_angles
from cspine_pin.io import trial as T
from cspine_pin.emg import EmgMap, EmgRecording

CHANNELS = EmgMap.default().channels
MUSCLES = ["levator_scapulae", "anterior_scalene", "middle_scalene", "posterior_scalene", "longissimus_cervicis",
           "longissimus_capitis", "semispinalis_capitis", "semispinalis_cervicis", "splenius_cervicis",
           "splenius_capitis", "sternocleidomastoid", "sternohyoid", "longus_colli_superior_oblique",
           "longus_colli_inferior_oblique", "longus_colli_longitudinal", "upper_trapezius"]


def emg(seconds, seed=0, gain=1.0, start_s=0.0, **kw):
    rng = np.random.default_rng(seed)
    return EmgRecording(gain * rng.standard_normal((int(seconds * 1500), len(CHANNELS))), CHANNELS, 1500.0,
                        start_s=start_s, **kw)


def angles(n=100, seed=0):
    rng = np.random.default_rng(seed)
    return np.column_stack([rng.uniform(-30, 30, n), rng.uniform(-20, 20, n), rng.uniform(-50, 50, n)])


# --- time base --------------------------------------------------------------------------------------
def test_time_base_from_rate_or_time_column():
    t, rate = T.time_base(5, 50.0, start_s=1.0)
    np.testing.assert_allclose(t, 1.0 + np.arange(5) / 50.0)
    assert rate == 50.0
    t2, rate2 = T.time_base(5, None, np.arange(5) / 50.0 + 2.0)
    assert rate2 == pytest.approx(50.0) and t2[0] == 2.0
    T.time_base(5, 50.1, np.arange(5) / 50.0)                                   # within 0.5 %


@pytest.mark.parametrize("time_s, rate, field", [
    (np.arange(10) / 50.0, 60.0, "angles_rate"),                                  # rates that disagree
    (np.r_[0.0, 0.02, 0.05, 0.06], None, "time_s"),                               # not uniform
    (np.r_[0.0, 0.02, 0.02, 0.04], None, "time_s"),                               # not increasing
    (None, None, "angles_rate"),                                                  # no time base at all
    (None, -50.0, "angles_rate"),
])
def test_time_base_errors(time_s, rate, field):
    with pytest.raises(InvalidInputError) as err:
        T.time_base(10 if time_s is None else len(time_s), rate, time_s, field="angles_rate")
    assert err.value.field == field


def test_trial_time_column_and_rate_must_agree():
    with pytest.raises(InvalidInputError) as err:
        T.Trial.from_angles(angles(10), 50.0, time_s=np.arange(10) / 100.0)
    assert err.value.field == "angles_rate"


# --- kinematics -----------------------------------------------------------------------------------------
def test_from_angles_holds_the_angles_read_only():
    a = angles()
    tr = T.Trial.from_angles(a, 50.0)
    np.testing.assert_array_equal(tr.angles_deg, a)
    assert tr.n_frames == 100 and tr.duration_s == pytest.approx(2.0) and tr.kinematics_from == "angles"
    with pytest.raises(ValueError):
        tr.angles_deg[0, 0] = 1.0
    np.testing.assert_allclose(tr.rotation_head_in_thorax, rotation_from_angles(np.radians(a)))


def test_from_rotations_and_from_markers_agree():
    rng = np.random.default_rng(1)
    thorax = Rotation.from_rotvec(rng.normal(0, 0.2, (50, 3))).as_matrix()
    rel = rotation_from_angles(np.radians(angles(50, seed=2)))
    head = thorax @ rel
    by_rot = T.Trial.from_rotations(head, thorax, 50.0)
    np.testing.assert_allclose(by_rot.angles_deg, angles(50, seed=2), atol=1e-9)
    markers = T.markers_from_rotations(head, thorax)
    by_markers = T.Trial.from_markers(markers, 50.0)
    np.testing.assert_allclose(by_markers.angles_deg, by_rot.angles_deg, atol=1e-9)
    np.testing.assert_allclose(by_markers.thorax_rotation, thorax, atol=1e-12)
    assert by_markers.kinematics_from == "markers" and set(by_markers.markers_m) == set(T.MARKERS)


def nominal_markers(head_turn=None):
    """An upright trunk whose marker frame is the lab's, and the helmet markers turned about the
    middle of the ear covers by ``head_turn`` (a physical motion, not through the frame code)."""
    m = T.markers_from_rotations(np.eye(3), np.eye(3))
    centre = (m["ear_left"] + m["ear_right"]) / 2
    local = {"ear_right": [0.0, -0.1, 0.0], "ear_left": [0.0, 0.1, 0.0], "helmet_top": [0.0, 0.0, 0.17]}
    for k, p in local.items():
        m[k] = centre + (head_turn.apply(p) if head_turn else np.array(p))
    return {k: np.repeat(v, 3, axis=0) for k, v in m.items()}


@pytest.mark.parametrize("rotvec_deg, column", [
    ((0, 0, 30), 2),              # face (x) turned to the left (+y): axial rotation +
    ((0, 25, 0), 0),              # top of the helmet forward (+x): flexion +
    ((-20, 0, 0), 1),             # top of the helmet to the left (+y): left bending +
])
def test_marker_angles_have_the_thesis_signs(rotvec_deg, column):
    turn = Rotation.from_rotvec(np.radians(rotvec_deg))
    np.testing.assert_allclose(T.Trial.from_markers(nominal_markers(), 50.0).angles_deg, 0.0, atol=1e-12)
    got = T.Trial.from_markers(nominal_markers(turn), 50.0).angles_deg[0]
    expected = np.zeros(3)
    expected[column] = np.abs(rotvec_deg).max()
    np.testing.assert_allclose(got, expected, atol=1e-9)


def test_neutral_trial_removes_the_marker_frames_offsets():
    # Real markers of an upright subject: the trunk frame, tilted back by the anterior xiphoid,
    # reads the level head as flexed; the neutral trial removes that.
    m = {k: np.repeat(np.array([v]), 4, axis=0) for k, v in T.NOMINAL_MARKERS_M.items()}
    for k in T.HEAD_MARKERS:
        m[k] = m[k] + [0.02, 0.0, 0.16]
    raw = T.Trial.from_markers(m, 50.0).angles_deg[0]
    assert raw[0] > 20.0
    neutral = {k: v[:1] for k, v in m.items()}
    np.testing.assert_allclose(T.Trial.from_markers(m, 50.0, neutral_markers=neutral).angles_deg, 0.0, atol=1e-9)
    # A 20-degree flexion of the head about the ears then reads 20 degrees.
    turn = Rotation.from_rotvec(np.radians([0, 20, 0]))
    centre = (m["ear_left"] + m["ear_right"]) / 2
    moved = dict(m)
    for k in T.HEAD_MARKERS:
        moved[k] = centre + turn.apply(m[k] - centre)
    np.testing.assert_allclose(T.Trial.from_markers(moved, 50.0, neutral_markers=neutral).angles_deg[0],
                               [20.0, 0.0, 0.0], atol=1e-9)


def test_head_frame_follows_the_ear_covers_and_the_top_of_the_helmet():
    m = nominal_markers()
    r = T.head_rotation_from_markers(m["ear_right"], m["ear_left"], m["helmet_top"])[0]
    np.testing.assert_allclose(r[:, 1], [0, 1, 0], atol=1e-12)                    # y through the ears, left
    assert r[2, 2] > 0.99 and r[0, 0] > 0.99                                       # z up, x forward
    np.testing.assert_allclose(r.T @ r, np.eye(3), atol=1e-12)
    assert np.linalg.det(r) == pytest.approx(1.0)


def test_marker_errors_name_the_marker():
    m = nominal_markers()
    m["c7"] = m["c7"].copy()
    m["c7"][1, 2] = np.nan
    with pytest.raises(InvalidInputError) as err:
        T.Trial.from_markers(m, 50.0)
    assert err.value.field == "c7" and "frame 1" in err.value.problem
    m = nominal_markers()
    del m["helmet_top"]
    with pytest.raises(InvalidInputError) as err:
        T.Trial.from_markers(m, 50.0)
    assert "helmet_top" in err.value.problem
    m = nominal_markers()
    m["ear_left"] = m["ear_right"]
    with pytest.raises(InvalidInputError) as err:
        T.Trial.from_markers(m, 50.0)
    assert err.value.field == "head markers"


def test_non_finite_angles_are_an_error():
    a = angles(10)
    a[4, 1] = np.inf
    with pytest.raises(InvalidInputError) as err:
        T.Trial.from_angles(a, 50.0)
    assert err.value.field == "angles" and "frame 4" in err.value.problem


# --- EMG, helmet, load, subject ------------------------------------------------------------------------
def test_emg_shorter_than_the_kinematics_is_an_error():
    with pytest.raises(InvalidInputError) as err:
        T.Trial.from_angles(angles(100), 50.0, emg=emg(1.5))
    assert err.value.field == "emg" and "shorter" in err.value.problem
    with pytest.raises(InvalidInputError):
        T.Trial.from_angles(angles(100), 50.0, emg=emg(2.0, start_s=0.1))         # starts too late
    T.Trial.from_angles(angles(100), 50.0, emg=emg(1.99))                          # covers the last frame


def test_mve_must_record_the_channels_in_the_same_units():
    short = EmgRecording(emg(2.0).samples[:, :9], CHANNELS[:9], 1500.0)
    with pytest.raises(InvalidInputError) as err:
        T.Trial.from_angles(angles(100), 50.0, emg=emg(2.0), mve=[short])
    assert err.value.field == "mve[L_UT]"
    with pytest.raises(InvalidInputError):
        T.Trial.from_angles(angles(100), 50.0, emg=emg(2.0), mve=[emg(2.0, units="V")])


def test_helmet_subject_and_external_load():
    f = np.tile([0.0, 0.0, -10.0], (100, 1))
    tr = T.Trial.from_angles(angles(), 50.0, helmet="hNVG", subject=T.Subject(95.0, "female"),
                             external_force_N=f, external_point_in_skull_m=[0.0, 0.0, 0.12], external_frame="world")
    assert tr.external_point_in_skull_m.shape == (100, 3)
    with pytest.raises(InvalidInputError) as err:
        tr.replace(helmet="bucket")
    assert err.value.field == "helmet"
    with pytest.raises(InvalidInputError) as err:
        tr.replace(external_force_N=f[:10])
    assert err.value.field == "external_force_N"
    with pytest.raises(InvalidInputError):
        tr.replace(external_frame="helmet")
    with pytest.raises(InvalidInputError):
        T.Subject(120.0)
    with pytest.raises(InvalidInputError):
        T.Subject(50.0, "x")


def test_repr_says_what_the_trial_holds():
    rec = EmgRecording.from_array(emg(2.0).samples, CHANNELS, 1500.0, exclude_channels=["R_SCM"])
    mve = EmgRecording.from_array(emg(2.0, seed=1, gain=2).samples, CHANNELS, 1500.0, exclude_channels=["R_SCM"])
    tr = T.Trial.from_angles(angles(), 50.0, emg=rec, mve=[mve], helmet="hOnly", name="s01_flex",
                             external_force_N=np.zeros((100, 3)))
    text = repr(tr)
    for part in ("s01_flex", "100 frames at 50 Hz", "2.00 s", "from angles", "9 channels at 1500 Hz", "mV",
                 "excluded R_SCM", "1 MVE trial", "hOnly", "50th-percentile male", "external load"):
        assert part in text, part


def test_trial_drives_the_muscles_end_to_end():
    tr = T.Trial.from_angles(angles(), 50.0, emg=emg(2.0), mve=[emg(3.0, seed=1, gain=2.0)])
    ma = tr.muscle_activation(MUSCLES)
    assert ma.activation.shape == (100, 2 * len(MUSCLES)) and ma.driven.all()
    assert 0 < ma.activation.max() < 1.0
    np.testing.assert_array_equal(ma.time_s, tr.time_s)
    ca = tr.channel_activation(model="zajac")
    assert ca.model == "zajac" and ca.activation.shape == (100, 10)
    with pytest.raises(InvalidInputError) as err:
        T.Trial.from_angles(angles(), 50.0).channel_activation()
    assert err.value.field == "emg"
    raw_only = T.Trial.from_angles(angles(), 50.0, emg=emg(2.0))
    with pytest.raises(InvalidInputError) as err:
        raw_only.channel_activation()
    assert err.value.field == "mve"
