"""The anatomical dataset on the model: inventory, symmetry, Jacobians, actions, clearance, capacity."""

import functools
import json
import pickle
import shutil

import numpy as np
import pytest
import yaml

from cspine_pin import LEVELS
from cspine_pin.exceptions import ModelBuildError
from cspine_pin import resources
from cspine_pin.anatomy.anatomy import Anatomy, capacity_Nm, landmarks_mm, muscle_summary
from cspine_pin.cli import main
from cspine_pin.anatomy.authoring.clearance import BoneClearance
from cspine_pin.anatomy.paths import finite_difference_jacobian
from cspine_pin.resources import anatomy as load_yaml
from conftest import build

DISC_LEVELS = ["C2-C3", "C3-C4", "C4-C5", "C5-C6", "C6-C7", "C7-T1"]
UPPER_LIGAMENTS = ["TM", "TL", "alar", "apical", "AAOM", "PAOM", "AAAM", "PAAM"]
LOWER_LIGAMENTS = ["ALL", "PLL", "LF", "CL", "ISL"]


@functools.lru_cache(maxsize=None)
def anatomy_of(percentile=50.0, sex="male"):
    return Anatomy(build(percentile, sex))


@pytest.fixture(scope="module")
def anat():
    return anatomy_of()


def test_inventory(anat):
    t = anat.muscles
    assert len(t.names) >= 58 and len(t.names) % 2 == 0
    assert 180 <= t.n_elements <= 280                 # the thesis: 218 elements for 58 muscles
    element_sides = np.array(t.sides)[t.element_muscle]
    assert t.n_elements == 2 * int(np.sum(element_sides == "left"))
    names = set(t.names)
    for muscle in ["sternocleidomastoid", "semispinalis_capitis", "splenius_capitis", "levator_scapulae",
                   "longus_colli_longitudinal", "longus_capitis", "anterior_scalene", "upper_trapezius",
                   "sternohyoid", "multifidus"]:
        assert muscle in names, muscle
    lig = anat.ligaments
    assert 350 <= lig.n_elements <= 560               # the thesis: 482 elements
    present = set(zip(lig.names, lig.levels))
    for name in LOWER_LIGAMENTS:
        for lvl in DISC_LEVELS:
            assert (name, lvl) in present, (name, lvl)
    for name in UPPER_LIGAMENTS:
        assert name in lig.names, name
    assert anat.disc_levels == tuple(DISC_LEVELS) + ("C0-C1", "C1-C2")   # discs, then the calibrated articulations


def test_every_element_names_its_source():
    for m in load_yaml("muscles.yaml")["muscles"]:
        assert m.get("source"), m["name"]
        assert m["pcsa_cm2"] > 0
    lig = load_yaml("ligaments.yaml")
    for name, par in lig["parameters"].items():
        assert par.get("source"), name
    for entry in lig["ligaments"]:
        assert entry.get("source") or lig["parameters"][entry["parameters"]].get("source"), entry["name"]


def test_pcsa_is_table_2_8_shared_among_elements(anat):
    t = anat.muscles
    table_2_8 = {"sternocleidomastoid": 4.92, "semispinalis_capitis": 5.52, "splenius_capitis": 3.09,
                 "levator_scapulae": 3.12, "upper_trapezius": 13.73, "longus_capitis": 1.37}
    for mi, name in enumerate(t.names):
        idx = t.element_muscle == mi
        assert t.element_pcsa_cm2[idx].sum() == pytest.approx(t.pcsa_cm2[mi])
        if name in table_2_8:
            assert t.pcsa_cm2[mi] == pytest.approx(table_2_8[name])
    np.testing.assert_allclose(t.element_f_max_N, 35.0 * t.element_pcsa_cm2)


def mirror_pairs(names):
    index = {n: i for i, n in enumerate(names)}
    pairs = []
    for n, i in index.items():
        if n.endswith("_left"):
            pairs.append((i, index[n[:-5] + "_right"]))
    return np.array(pairs)


def test_left_and_right_are_exact_mirror_images(anat):
    names = anat.paths.names
    pairs = mirror_pairs(names)
    assert len(pairs) >= anat.muscles.n_elements // 2
    ps = anat.paths
    data = ps.create_data()
    p = ps.evaluate(data, anat.neck.neutral()).points_world_m
    # Neutral: every left point mirrors its right twin (the same path index).
    for li, ri in pairs[:: max(1, len(pairs) // 50)]:
        segs_l = np.flatnonzero(ps.seg_path == li)
        segs_r = np.flatnonzero(ps.seg_path == ri)
        np.testing.assert_allclose(p[ps.seg_a[segs_l]] * [1, -1, 1], p[ps.seg_a[segs_r]], atol=1e-12)
        np.testing.assert_allclose(p[ps.seg_b[segs_l]] * [1, -1, 1], p[ps.seg_b[segs_r]], atol=1e-12)
    # A posture and its mirror: left lengths become right lengths.
    q = anat.neck.posture(20, 10, 30)
    qm = anat.neck.posture(20, -10, -30)
    lengths, mirrored = ps.lengths(data, q), ps.lengths(data, qm)
    np.testing.assert_allclose(lengths[pairs[:, 0]], mirrored[pairs[:, 1]], atol=1e-12)


@pytest.mark.parametrize("seed", [0, 1, 2])
def test_analytic_jacobian_equals_tendon_excursion_for_every_element(anat, seed):
    rng = np.random.default_rng(seed)
    neck = anat.neck
    q = neck.posture(*rng.uniform([-35, -15, -50], [35, 15, 50]))
    q[neck.translational_index.ravel()] = rng.uniform(-5e-4, 5e-4, 24)
    data = anat.paths.create_data()
    jac = anat.paths.evaluate(data, q).jacobian
    np.testing.assert_allclose(jac, finite_difference_jacobian(anat.paths, data, q, step=1e-6), atol=1e-6)


SIGN_NAMES = {"flexion": 0, "lateral_bending": 1, "axial_rotation": 2}


def test_moment_arm_signs_agree_with_the_muscles_actions(anat):
    summary = {(m["name"], m["side"]): m for m in muscle_summary(anat)}
    checked = 0
    for entry in load_yaml("muscles.yaml")["muscles"]:
        for action in entry.get("actions", []):
            for side in ("left", "right"):
                m = summary[(entry["name"], side)]
                levels = list(m["moment_arm_mm"]) if action["levels"] == "crossed" else action["levels"]
                sign = action["sign"] * (-1 if side == "right" and action["dof"] != "flexion" else 1)
                for lvl in levels:
                    arm = m["moment_arm_mm"][lvl][action["dof"]]
                    assert np.sign(arm) == sign, (entry["name"], side, lvl, action["dof"], arm)
                    checked += 1
    assert checked > 200


def test_scm_and_extensors_as_the_literature_says(anat):
    summary = {(m["name"], m["side"]): m["moment_arm_mm"] for m in muscle_summary(anat)}
    scm = summary[("sternocleidomastoid", "left")]
    for lvl in ["C4-C5", "C5-C6", "C6-C7", "C7-T1"]:
        assert scm[lvl]["flexion"] > 0 and scm[lvl]["lateral_bending"] > 0
    for muscle in ["semispinalis_capitis", "splenius_capitis"]:
        arms = summary[(muscle, "left")]
        assert all(a["flexion"] < 0 for a in arms.values()), muscle
    # Moment-arm sizes like those of Vasavada et al. 1998 (mm, C4-C5 flexion-extension).
    assert 5 < scm["C4-C5"]["flexion"] < 40
    assert 15 < -summary[("semispinalis_capitis", "left")]["C4-C5"]["flexion"] < 60


def rom_postures():
    """Neutral and the Tables 2.14-2.16 postures: every level at half its Ivancic 2013 mean range."""
    rom = load_yaml("rom.yaml")
    neck = build()
    out = [("neutral", neck.neutral())]
    for k, direction in enumerate(["flexion", "lateral_bending", "axial_rotation"]):
        for sign, label in [(1, "+"), (-1, "-")]:
            q = neck.neutral()
            for li, lvl in enumerate(LEVELS):
                q[neck.rotational_index[li, k]] = sign * np.radians(rom[direction]["Ivancic 2013"][lvl][0] / 2)
            out.append((direction + label, q))
    return out


@pytest.mark.parametrize("label, q", rom_postures(), ids=[p[0] for p in rom_postures()])
def test_no_path_passes_through_bone(anat, label, q):
    clearance = _clearance(anat)
    crossings = clearance.crossings(q)
    assert not crossings, [(c.element, c.segment, c.bone) for c in crossings[:20]]
    embedded = clearance.embedded_points(q)
    assert not embedded, [(e.element, e.point, e.bone, round(e.depth_mm, 1)) for e in embedded[:20]]


@functools.lru_cache(maxsize=None)
def _clearance_cached(key):
    return BoneClearance(anatomy_of())


def _clearance(anat):
    return _clearance_cached("default")


# The capacity measure is the all-level isometric strength (tests/test_strength.py, issue 16): each
# level alone with every muscle of a direction fully active is an upper bound no subject reaches, so
# it is checked for its ordering only, no longer against measured strength.
@pytest.mark.parametrize("level", ["C4-C5", "C0-C1"])
def test_extension_is_the_strongest_direction(anat, level):
    cap = capacity_Nm(anat)[level]
    assert cap["extension"] == max(cap.values())


@pytest.mark.parametrize("level", ["C4-C5", "C0-C1", "C7-T1"])
def test_each_level_alone_is_stronger_than_all_levels_together(anat, level):
    """The all-level strength's moment at a level never exceeds that level's capacity alone."""
    from cspine_pin.study.strength import strength_table
    table = strength_table(anat.neck, exertions=["flexion", "extension"])
    cap = capacity_Nm(anat)[level]
    for exertion in ("flexion", "extension"):
        assert table[exertion].moment_Nm[level] <= cap[exertion] + 1e-6, (level, exertion)


def test_points_scale_with_their_segments():
    small = anatomy_of(5.0, "female")
    ref = anatomy_of()
    s = small.neck.scale_factors
    ps_s, ps_r = small.paths, ref.paths
    body_seg = {0: "T1"}
    for seg, jname in [("C7", "C7_T1"), ("C6", "C6_C7"), ("C5", "C5_C6"), ("C4", "C4_C5"), ("C3", "C3_C4"),
                       ("C2", "C2_C3"), ("C1", "C1_C2"), ("skull", "C0_C1")]:
        body_seg[ref.model.getJointId(f"{jname}_axial_rotation")] = seg
    factors = np.array([s[body_seg[j]] for j in ps_r.point_joint])
    np.testing.assert_allclose(ps_s.point_local, ps_r.point_local * factors, atol=1e-12)


def test_info_command_reports_the_inventory(capsys):
    assert main(["info", "--json", "--moment-arms"]) == 0
    info = json.loads(capsys.readouterr().out)
    for key in ("levels", "dof", "muscles", "ligaments", "capacity_Nm"):
        assert key in info
    assert info["levels"] == list(LEVELS) and len(info["dof"]) == 48
    m = info["muscles"][0]
    assert set(m) >= {"name", "side", "elements", "pcsa_cm2", "moment_arm_mm"}
    assert set(info["ligaments"][0]) == {"name", "level", "elements"}
    assert set(info["capacity_Nm"]["C4-C5"]) == {"flexion", "extension", "left_bending", "right_bending",
                                                 "left_rotation", "right_rotation"}
    assert main(["info"]) == 0 and "muscle" in capsys.readouterr().out


# --- the data files ----------------------------------------------------------------------------------
def test_data_files_are_shared_read_only():
    """resources hands every caller one parsed copy of a file, so the copy refuses changes, deep down."""
    data = load_yaml("muscles.yaml")
    assert load_yaml("muscles.yaml") is data
    with pytest.raises(TypeError, match="read-only"):
        data["muscles"] = []
    with pytest.raises(TypeError, match="read-only"):
        data["muscles"][0]["pcsa_cm2"] = 1.0
    with pytest.raises(TypeError, match="read-only"):
        data["muscles"][0].update(pcsa_cm2=1.0)
    with pytest.raises(TypeError, match="read-only"):
        data.setdefault("extra", 1)
    with pytest.raises(AttributeError):
        data["muscles"].append({})                      # lists are tuples
    assert isinstance(data, dict) and isinstance(data["muscles"], tuple)
    assert pickle.loads(pickle.dumps(data)) == data
    copy = {**data["muscles"][0], "pcsa_cm2": 1.0}     # a copy is the caller's
    assert copy["pcsa_cm2"] == 1.0 != data["muscles"][0]["pcsa_cm2"]
    marks = landmarks_mm()
    with pytest.raises(TypeError, match="read-only"):
        marks["T1"]["x"] = np.zeros(3)
    with pytest.raises(ValueError, match="read-only"):
        next(iter(marks["T1"].values()))[0] = 1.0


@pytest.fixture()
def data_dir(tmp_path, monkeypatch):
    """A copy of models/anatomy that a test may break; the file caches emptied before and after."""
    copy = tmp_path / "anatomy"
    shutil.copytree(resources.anatomy_dir(), copy)
    monkeypatch.setattr(resources, "anatomy_dir", lambda: copy)
    resources.anatomy.cache_clear()
    landmarks_mm.cache_clear()
    yield copy
    resources.anatomy.cache_clear()
    landmarks_mm.cache_clear()


@pytest.mark.parametrize("name, damage", [
    *((name, "missing") for name in ("muscles.yaml", "ligaments.yaml", "landmarks.yaml", "discs.yaml",
                                     "segments.yaml")),
    # landmarks.yaml, empty or missing, used to become an empty table
    ("landmarks.yaml", "empty"), ("landmarks.yaml", "not YAML"), ("landmarks.yaml", "unreadable")])
def test_a_missing_or_broken_data_file_stops_the_build_naming_it(data_dir, neck, name, damage):
    path = data_dir / name
    if damage == "missing":
        path.unlink()
    elif damage == "empty":
        path.write_text("# nothing but a comment\n")
    elif damage == "not YAML":
        path.write_text("muscles: [unclosed\n")
    else:
        path.write_bytes(b"\xff\xfe not utf-8")
    with pytest.raises(ModelBuildError, match=name.replace(".", r"\.")):
        Anatomy(neck)


def edit_ligaments(directory, change):
    path = directory / "ligaments.yaml"
    data = yaml.safe_load(path.read_text())
    change(data)
    path.write_text(yaml.safe_dump(data))


def test_ligament_factors_are_given_or_refused(data_dir, neck):
    """A type with level factors must list the level; the subject's sex must have an entry (empty = 1)."""
    edit_ligaments(data_dir, lambda d: d["parameters"]["ALL"]["level_factors"].pop("C5-C6"))
    with pytest.raises(ModelBuildError, match="'ALL' have level_factors but none for C5-C6"):
        Anatomy(neck)
    shutil.copy(resources.models_dir() / "anatomy" / "ligaments.yaml", data_dir / "ligaments.yaml")
    resources.anatomy.cache_clear()
    edit_ligaments(data_dir, lambda d: d["sex_factors"].pop("male"))
    with pytest.raises(ModelBuildError, match="sex_factors has no entry for 'male'"):
        Anatomy(neck)
