"""`cspine demo` and cspine_pin.study.demo: the synthetic protocol end to end, its outputs and findings.

One quick demo (neutral and 45° flexion under every helmet, 3-s holds, analysed in this process)
is shared by the module; the full protocol's timing is a figure in the README, not a test.
"""

import matplotlib.image
import numpy as np
import pandas as pd
import pytest
import xarray as xr

from cspine_pin import NeckModel
from cspine_pin.study.demo import (DEMO_COLUMNS, ap_shear_profile, describe_shortfall, findings, level_profile_ratios,
                             report, run_demo)

LEVELS = list(NeckModel.build().levels)


@pytest.fixture(scope="module")
def demo(tmp_path_factory):
    out = tmp_path_factory.mktemp("demo")
    return run_demo(out, quick=True, workers=0, hold_s=3.0)


def test_the_quick_demo_writes_its_outputs(demo):
    out = demo.out_dir
    summary = pd.read_csv(out / "summary.csv")
    assert tuple(summary.columns) == DEMO_COLUMNS
    assert sorted(summary["posture"].unique()) == ["flex45", "neutral"]
    assert sorted(summary["helmet"].unique()) == ["hCW_NVG", "hNVG", "hOnly", "none"]
    assert len(summary) == 8 * len(LEVELS) and not summary.isna().any().any()
    assert not demo.failed and not demo.unsolved
    assert demo.beyond_capacity == []          # the model's muscles hold neutral and 45° flexion
    for trial in summary["trial"].unique():
        ds = xr.open_dataset(out / "batch" / "trials" / trial / "result.nc")
        assert bool(ds["solved"].all())
        # the summary is the median over the hold, as the per-trial results give it
        hold = ds.sel(time=slice(3.0, 6.0))["joint_load_N"].sel(component="compression").median("time")
        row = summary[summary["trial"] == trial].set_index("level")["compression_N"]
        np.testing.assert_allclose(row.loc[LEVELS].values, hold.sel(level=LEVELS).values, atol=0.01)
        ds.close()
    assert [p.name for p in demo.figures] == ["compression_by_level.png", "ap_shear_by_level.png", "c5_c6_by_helmet.png",
                                              "c5_c6_ap_shear_by_helmet.png", "c5_c6_ml_shear_by_helmet.png",
                                              "muscle_gain_by_posture.png"]          # Figures 4.1-4.7 (issue 17)
    # issue 17: the offline viewer of the representative trials that ran, and where they are printed
    assert [p.name for p in demo.viewers] == ["neutral_none.html", "flex45_hNVG.html"]
    assert all(p.parent == out / "viewer" and "window.cspine_ready = true" in p.read_text() for p in demo.viewers)
    assert str(demo.viewers[-1]) in report(demo)
    for p in demo.figures:
        assert drawn_pixels(p) > 1000, p.name
    # the data a user would bring: C3D files, their MVE trials and a manifest
    assert len(list((out / "data").rglob("*.c3d"))) >= 8 and (out / "data" / "manifest.csv").exists()


def drawn_pixels(png) -> int:
    """Pixels of a figure drawn in colour: its data (the axes, grid and text are black and grey).
    An empty set of axes has none; its PNG file alone is over 10 kB."""
    rgb = matplotlib.image.imread(png)[..., :3]
    return int(np.sum(rgb.max(axis=-1) - rgb.min(axis=-1) > 0.25))


def printed_table(text, heading, index):
    """The table printed below the line holding ``heading``: (its header's words, {row label: the
    numbers on that row}) for the labels ``index``, whatever pandas' column widths."""
    lines = text.splitlines()
    below = lines[next(i for i, line in enumerate(lines) if heading in line) + 1:]
    header = next(line.split() for line in below if line.strip())
    rows = {}
    for line in below:
        words = line.split()
        if words and words[0] in index and words[0] not in rows:
            rows[words[0]] = [float(w) for w in words[1:]]
        if len(rows) == len(index):
            break
    return header, rows


def test_the_report_prints_c5_c6_by_helmet_and_posture(demo):
    text = report(demo)
    table = demo.table()
    assert list(table.columns) == ["none", "hOnly", "hNVG", "hCW_NVG"] and list(table.index) == ["neutral", "flex45"]
    assert "C5-C6 compression" in text
    # every value in its row and column, to the newton (printed rounded to whole newtons)
    header, rows = printed_table(text, "C5-C6 compression", list(table.index))
    assert header[-len(table.columns):] == list(table.columns)
    for posture in table.index:
        np.testing.assert_allclose(rows[posture], table.loc[posture].values, rtol=0, atol=0.5 + 1e-9, err_msg=posture)
    assert all(f.claim in text for f in demo.findings)
    # the AP shear by level, no helmet (thesis Figure 5.2): the medians of the summary
    profile = ap_shear_profile(demo.summary, LEVELS)
    assert list(profile.index) == ["neutral", "flex45"] and list(profile.columns) == list(LEVELS)
    expected = demo.summary[(demo.summary["helmet"] == "none") & (demo.summary["posture"] == "flex45")]
    np.testing.assert_allclose(profile.loc["flex45"].values,
                               expected.groupby("level")["ap_shear_N"].median().reindex(LEVELS).values)
    assert "Anteroposterior shear" in text
    header, rows = printed_table(text, "Anteroposterior shear", list(profile.index))
    assert header[-len(LEVELS):] == list(LEVELS)
    for posture in profile.index:
        np.testing.assert_allclose(rows[posture], profile.loc[posture].values, rtol=0, atol=0.5 + 1e-9, err_msg=posture)


def test_flexion_about_doubles_compression(demo):
    table = demo.table()
    ratio = table.loc["flex45", "none"] / table.loc["neutral", "none"]
    assert 1.5 <= ratio <= 3.0, f"flex45 / neutral at C5-C6: {ratio:.2f}"
    assert {f.claim: f.holds for f in demo.findings}["45° flexion about doubles compression"]


def test_helmets_raise_c5_c6_compression_and_the_counterweight_does_not_undo_it(demo):
    table = demo.table()
    for posture in table.index:
        c56 = table.loc[posture]
        assert c56["hOnly"] > c56["none"] and c56["hNVG"] > c56["hOnly"], posture
        assert c56["hNVG"] - c56["hCW_NVG"] < (c56["hNVG"] - c56["none"]) / 3, posture
    claim = "helmets raise C5-C6 compression; the counterweight does not bring it back down"
    assert {f.claim: f.holds for f in demo.findings}[claim]


@pytest.mark.xfail(strict=True, reason="issue 6: the synthetic subject's own neutral compression is flat from "
                                       "C0-C1 to C4-C5 and rises ~28 % below it; none of the 24 co-contraction "
                                       "settings tried meets both (scripts/level_profile.py; README, Demo)")
def test_compression_rises_to_c4_c5_then_levels_off(demo):
    claim = "compression rises from C0-C1 to C4-C5 and then levels off"
    assert {f.claim: f.holds for f in demo.findings}[claim]


def test_findings_are_checked_on_the_numbers():
    """The checks themselves, on a hand-made summary: each holds when the numbers say so, and not otherwise."""
    rows = []
    for posture, scale in (("neutral", 1.0), ("flex45", 2.0)):
        for helmet, extra in (("none", 0.0), ("hOnly", 20.0), ("hNVG", 60.0), ("hCW_NVG", 60.0)):
            for k, lvl in enumerate(LEVELS):
                c = scale * (60.0 + 20.0 * min(k, 4)) + extra
                rows.append(dict(trial=f"{posture}_{helmet}", posture=posture, helmet=helmet, level=lvl,
                                 compression_N=c, ap_shear_N=0.0, ml_shear_N=0.0))
    good = pd.DataFrame(rows)
    assert all(f.holds for f in findings(good, LEVELS))
    flat = good.copy()
    flat.loc[flat["posture"] == "flex45", "compression_N"] *= 0.6            # flexion ×1.2 only
    flat.loc[(flat["helmet"] == "hCW_NVG"), "compression_N"] -= 55.0          # the counterweight takes it all back
    held = [f.holds for f in findings(flat, LEVELS)]
    assert held == [True, False, False]
    # a posture left out of the helmet finding does not count against it
    odd = good.copy()
    odd.loc[odd["posture"] == "flex45", "compression_N"] = 100.0       # no helmet effect in flexion
    assert [f.holds for f in findings(odd, LEVELS)][2] is False
    assert [f.holds for f in findings(odd, LEVELS, exclude=["flex45"])][2] is True
    # still rising below C4-C5 (C7-T1 at 1.3 × C4-C5), or not rising above it (C0-C1 at 0.85 × C4-C5)
    for level, value in (("C7-T1", 1.3 * 140.0), ("C0-C1", 0.85 * 140.0)):
        bent = good.copy()
        bent.loc[(bent["level"] == level) & (bent["posture"] == "neutral"), "compression_N"] = value
        assert [f.holds for f in findings(bent, LEVELS)] == [False, True, True], level
    assert level_profile_ratios(np.array([60.0, 70, 80, 90, 100, 110, 120, 126]), LEVELS) == pytest.approx((100 / 60, 1.26))



def test_the_report_says_where_the_muscles_fall_short(demo):
    import dataclasses

    levels = list(LEVELS)
    r = np.zeros((8, 3))
    assert describe_shortfall(r, levels).startswith("held still")
    r[1, 2] = -6.93
    assert describe_shortfall(r, levels) == "C1-C2 axial rotation short by 6.9 N·m"
    shown = dataclasses.replace(demo, beyond_capacity=["rot45"], shortfall={"rot45": describe_shortfall(r, levels)})
    assert "rot45: C1-C2 axial rotation short by 6.9 N·m when held still" in report(shown)
    assert demo.shortfall == {}                 # the quick demo's postures are all held


def test_the_report_shows_the_subjects_own_neutral_profile(demo):
    # what the analysis should recover: the known solution held still (SyntheticSubject.hold_loads_N)
    assert list(demo.truth_neutral_N) == list(LEVELS)
    assert all(v > 4.69 * 9.81 for v in demo.truth_neutral_N.values())
    text = report(demo)
    line = next(t for t in text.splitlines() if "synthetic subject's own neutral compression" in t)
    assert f"C4-C5 {demo.truth_neutral_N['C4-C5']:.0f} N" in line and "scripts/level_profile.py" in line
