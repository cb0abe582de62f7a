"""The multibody model: joints, inertias, reference geometry, scaling, limits, URDF round trips."""

import io
from xml.etree import ElementTree

import numpy as np
import pinocchio as pin
import pytest
import xacro
import yourdfpy

from cspine_pin import DOFS, LEVELS, InvalidInputError, NeckModel
from cspine_pin.model.neck import urdf_text
from cspine_pin import names
from cspine_pin.model.range_of_motion import joint_limits_deg
from cspine_pin.resources import anatomy, xacro_path
from cspine_pin.model.scaling import scale_table
from conftest import build

# DESIGN.md, reference neutral geometry: centres relative to C7-T1, (AP, superior) mm.
REFERENCE_MM = {"C7-T1": (0, 0), "C6-C7": (5, 20), "C5-C6": (10, 33), "C4-C5": (12, 48),
                "C3-C4": (11, 66), "C2-C3": (10, 84), "C1-C2": (4, 121), "C0-C1": (4, 121)}
TABLE_3_1 = {"C7": 0.22, "C6": 0.24, "C5": 0.23, "C4": 0.23, "C3": 0.24, "C2": 0.25, "C1": 0.22, "skull": 4.69}


def centres_mm(neck, q=None):
    d = neck.model.createData()
    pin.forwardKinematics(neck.model, d, neck.neutral() if q is None else q)
    return {lvl: d.oMi[int(j)].translation * 1e3 for lvl, j in zip(neck.levels, neck.level_joint_ids)}


def test_joints_links_and_dof(neck):
    m = neck.model
    assert m.nq == m.nv == 48
    names = [m.names[j] for j in range(1, m.njoints)]
    expected = [f"{lvl.replace('-', '_')}_{dof}" for lvl in reversed(LEVELS) for dof in DOFS]
    assert names == expected
    for j in range(1, m.njoints):
        kind = m.joints[j].shortname()
        assert kind.startswith("JointModelP" if j % 6 in (1, 2, 3) else "JointModelR"), (m.names[j], kind)
    for link in ["T1", "C7", "C6", "C5", "C4", "C3", "C2", "C1", "skull"]:
        assert m.existBodyName(link)


def test_inertias_are_table_3_1(neck):
    m = neck.model
    for seg, mass in TABLE_3_1.items():
        lvl = {"skull": "C0_C1"}.get(seg) or {"C7": "C7_T1", "C6": "C6_C7", "C5": "C5_C6", "C4": "C4_C5",
                                              "C3": "C3_C4", "C2": "C2_C3", "C1": "C1_C2"}[seg]
        inertia = m.inertias[m.getJointId(f"{lvl}_axial_rotation")]
        assert inertia.mass == pytest.approx(mass, rel=1e-6)
    skull = m.inertias[m.getJointId("C0_C1_axial_rotation")]
    np.testing.assert_allclose(skull.inertia * 1e4, [[181, 0, 71], [0, 236, 0], [71, 0, 173]], rtol=1e-6, atol=1e-6)
    np.testing.assert_allclose(skull.lever * 1e3, [22, 0, 63], atol=1e-5)


def test_neutral_centres_of_rotation_match_the_reference(neck):
    for lvl, p in centres_mm(neck).items():
        ref = np.array([REFERENCE_MM[lvl][0], 0.0, REFERENCE_MM[lvl][1]])
        assert np.linalg.norm(p - ref) < 3.0, (lvl, p, ref)
        assert np.linalg.norm(p - ref) < 1e-3   # built from it: far tighter than the 3 mm asked


def test_endplate_tilts_give_the_level_frames(neck):
    tilts = {"C7-T1": 20, "C6-C7": 16, "C5-C6": 13, "C4-C5": 5, "C3-C4": 3, "C2-C3": 10, "C1-C2": -2, "C0-C1": 0}
    d = neck.model.createData()
    pin.forwardKinematics(neck.model, d, neck.neutral())
    for lvl, j in zip(neck.levels, neck.level_joint_ids):
        r = d.oMi[int(j)].rotation
        np.testing.assert_allclose(r, pin.utils.rpyToMatrix(0, np.radians(tilts[lvl]), 0), atol=1e-12)


def neck_length_mm(neck):
    c = centres_mm(neck)
    return np.linalg.norm(c["C0-C1"] - c["C7-T1"]) + 0.0


def test_percentiles_order_the_neck_and_sex_matters():
    lengths = [neck_length_mm(build(p)) for p in (5, 50, 95)]
    assert lengths[0] < lengths[1] < lengths[2]
    assert lengths[1] == pytest.approx(np.hypot(4, 121), abs=1e-3)
    female = build(50, "female")
    assert neck_length_mm(female) < lengths[1] - 3.0
    assert female.total_mass_kg < build().total_mass_kg
    assert 0.85 < female.scale_factors["C5"][2] < 0.97


def test_joint_limits_follow_the_range_of_motion_tables(neck):
    lim = np.degrees(neck.rotation_limits_rad)
    # C1-C2 axial rotation: Wen et al. 1993, 75.9 (8.3)° total → (75.9 + 16.6) / 2 per side.
    assert lim[LEVELS.index("C1-C2"), 2] == pytest.approx((75.9 + 2 * 8.3) / 2, abs=1e-9)
    # C0-C1 flexion/extension: Nightingale et al. 2002, 58.4 (10.7)° → 39.9° each way.
    assert lim[LEVELS.index("C0-C1"), 0] == pytest.approx((58.4 + 2 * 10.7) / 2, abs=1e-9)
    # C7-T1 lateral bending: Moroney et al. 1988a, 9.4 (3.0)°.
    assert lim[LEVELS.index("C7-T1"), 1] == pytest.approx((9.4 + 6.0) / 2, abs=1e-9)
    # The thesis's protocol postures (section 4.2.1) lie inside the limits.
    for posture in [(0, 20, 0), (-30, 0, 0), (45, 0, 45), (-30, 0, 45), (0, 0, 45)]:
        neck.posture(*posture, rom_tolerance_deg=0.0)


def test_generated_tables_are_current():
    assert anatomy("joint_limits.yaml") == joint_limits_deg()
    stored = anatomy("scale_factors.yaml")
    fresh = scale_table(range(1, 100, 7))
    for sex in fresh:
        for p, segs in fresh[sex].items():
            for seg, f in segs.items():
                np.testing.assert_allclose(stored[sex][p][seg], f, atol=2e-6)


@pytest.mark.parametrize("seed", [0, 1, 2])
def test_pinocchio_and_yourdfpy_agree_on_every_link(seed):
    neck = build(35, "female", "hNVG")
    robot = yourdfpy.URDF.load(io.StringIO(neck.urdf), load_meshes=False, build_scene_graph=True)
    rng = np.random.default_rng(seed)
    # drawn here, not by pin.randomConfiguration (Pinocchio's own generator, which the seed does not reach)
    q = rng.uniform(neck.model.lowerPositionLimit, neck.model.upperPositionLimit)
    q[neck.translational_index.ravel()] = rng.uniform(-0.002, 0.002, 24)
    robot.update_cfg({name: float(q[i]) for i, name in enumerate(neck.dof_names)})
    d = neck.model.createData()
    pin.framesForwardKinematics(neck.model, d, q)
    links = [f for f in neck.model.frames if f.type == pin.FrameType.BODY]
    assert len(links) >= 9 * 1 + 8 * 5
    for frame in links:
        pose = robot.get_transform(frame.name, "T1")
        np.testing.assert_allclose(d.oMf[neck.model.getFrameId(frame.name)].homogeneous, pose, atol=1e-12,
                                   err_msg=frame.name)


def test_xacro_run_directly_matches_the_python_build():
    # As a user running `xacro cspine.urdf.xacro percentile:=5 sex:=female helmet:=hOnly`: no
    # scale arguments, so the factors come from the eq 3.1 table.
    doc = xacro.process_file(str(xacro_path()), mappings={"percentile": "5", "sex": "female", "helmet": "hOnly"})
    direct = pin.buildModelFromXML(doc.toprettyxml())
    built = build(5, "female", "hOnly").model
    for j in range(1, built.njoints):
        np.testing.assert_allclose(direct.jointPlacements[j].homogeneous, built.jointPlacements[j].homogeneous,
                                   atol=3e-8)   # the table stores factors to 1e-6
        assert direct.inertias[j].mass == pytest.approx(built.inertias[j].mass, rel=1e-5)


def test_helmet_is_a_point_mass_at_the_table_5_1_offset():
    neck = build(helmet="hNVG")
    skull = neck.model.inertias[neck.model.getJointId("C0_C1_axial_rotation")]
    bare = build().model.inertias[neck.model.getJointId("C0_C1_axial_rotation")]
    m_h = 25.0 / 9.81
    assert skull.mass == pytest.approx(bare.mass + m_h, rel=1e-9)
    helmet_com = (skull.mass * skull.lever - bare.mass * bare.lever) / m_h
    np.testing.assert_allclose(helmet_com * 1e3, [15 + 63, 0, 48 + 92], atol=1e-4)


@pytest.mark.parametrize("kwargs, field", [
    ({"percentile": 0}, "percentile"), ({"percentile": 100}, "percentile"), ({"percentile": -5}, "percentile"),
    ({"percentile": float("nan")}, "percentile"), ({"percentile": "tall"}, "percentile"),
    ({"sex": "other"}, "sex"), ({"helmet": "HGU-56"}, "helmet"),
    ({"scale_factors": {"C5": [1, 1]}}, "scale_factors[C5]"), ({"scale_factors": {"C9": [1, 1, 1]}}, "scale_factors"),
])
def test_bad_model_input_names_the_field(kwargs, field):
    with pytest.raises(InvalidInputError) as err:
        NeckModel.build(**kwargs)
    assert err.value.field == field


def test_explicit_scale_factors_move_joints_and_meshes():
    text = urdf_text(scale_factors={"C5": [1.1, 1.0, 1.2]})
    model = pin.buildModelFromXML(text)
    ref = build().model
    j = model.getJointId("C4_C5_ap_shear")
    np.testing.assert_allclose(model.jointPlacements[j].translation,
                               ref.jointPlacements[j].translation * [1.1, 1.0, 1.2], atol=1e-12)
    # the numbers, whatever text xacro makes of them
    scales = [[float(v) for v in mesh.get("scale").split()] for mesh in ElementTree.fromstring(text).iter("mesh")
              if mesh.get("filename").endswith("/C5.stl")]
    assert scales and all(s == pytest.approx([1.1, 1.0, 1.2], rel=1e-9) for s in scales), scales


def test_repr_says_what_it_holds(neck):
    assert "50th-percentile male" in repr(neck) and "nq=48" in repr(neck)


def test_the_names_are_those_of_the_data_files():
    """cspine_pin.names holds the helmets and segments in the order of the data files that describe them."""
    assert tuple(anatomy("helmets.yaml")["helmets"]) == names.HELMETS
    assert tuple(anatomy("segments.yaml")["segments"]) == names.SEGMENTS
    assert names.DOFS == names.TRANSLATIONS + names.ROTATIONS and len(names.LEVELS) == 8
    with pytest.raises(InvalidInputError, match="helmet"):
        NeckModel.build(helmet="hNVG2")
