"""The viewer without a browser: colour scale, frames, bad input, the exported scene read back."""

from __future__ import annotations

import os
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

from cspine_pin.cli import main
from cspine_pin.exceptions import InvalidInputError
from cspine_pin.viz import ColourScale, SceneRecorder, export_model_html, export_result_html
from cspine_pin.viz.animation import MAX_KEYS, key_frames
from cspine_pin.viz.colour import STOPS, UNKNOWN_RGB, nice_ceiling
from cspine_pin.viz.result_file import open_result, select_frames
from cspine_pin.viz.scene import ROOT

from viz_support import FAILED_FRAMES, SOFT_FRAMES, animation_clips, html_commands


@pytest.fixture(scope="module")
def result(viz_result):
    return viz_result


@pytest.fixture(scope="module")
def exported(result, tmp_path_factory):
    path = tmp_path_factory.mktemp("viz") / "trial.html"
    drawn = export_result_html(result, path)
    return path, drawn, html_commands(path.read_text())


def test_colour_scale_stops_and_unknown():
    scale = ColourScale(20.0)
    rgb = scale.rgb(np.array([0.0, 5.0, 10.0, 15.0, 20.0, 40.0, np.nan]))
    assert np.allclose(rgb[:5], [s[1] for s in STOPS]) and np.allclose(rgb[5], STOPS[-1][1])
    assert np.allclose(rgb[6], UNKNOWN_RGB)
    assert np.allclose(scale.rgb(2.5), 0.5 * (np.array(STOPS[0][1]) + STOPS[1][1]))
    assert [nice_ceiling(v) for v in (0.3, 1.0, 1.2, 3.0, 7.0, 18.0)] == [0.5, 1.0, 2.0, 5.0, 10.0, 20.0]
    assert ColourScale.for_forces(np.r_[np.linspace(0, 17, 1000), np.nan]).full_scale_N == 20.0


def test_frames_are_checked():
    assert select_frames(None, 5).tolist() == [0, 1, 2, 3, 4]
    assert select_frames("3", 5).tolist() == [3]
    assert select_frames("1:5:2", 5).tolist() == [1, 3]
    for bad, words in (("7", "frame 7 is outside the trial (frames 0-4)"), ("2:9", "stop frame 9 is outside"),
                       ("a:b", "not N or START:STOP"), ("3:3", "selects no frame"), ("::0", "must be positive")):
        with pytest.raises(InvalidInputError, match="--frames") as info:
            select_frames(bad, 5)
        assert words in str(info.value)


def test_decimation_keeps_the_last_frame():
    frames = np.arange(3000)
    keys = key_frames(frames)
    assert len(keys) <= MAX_KEYS + 1 and keys[0] == 0 and keys[-1] == 2999
    assert key_frames(np.arange(10)).tolist() == list(range(10))


def test_not_a_result(tmp_path, result):
    text = tmp_path / "notes.nc"
    text.write_text("not NetCDF")
    with pytest.raises(InvalidInputError, match="RESULT: .* is not a NetCDF result file"):
        open_result(text)
    other = tmp_path / "other.nc"
    result.dataset[["joint_load_N"]].to_netcdf(other)
    with pytest.raises(InvalidInputError, match="no variable 'q'"):
        open_result(other)


def test_export_holds_every_bone_and_element(exported, result):
    path, drawn, commands = exported
    objects = {c["path"] for c in commands if c["type"] == "set_object"}
    ds = result.dataset
    bones = sorted(p for p in objects if p.startswith(f"{ROOT}/visuals/"))
    assert len(bones) == 9
    assert {f"{ROOT}/muscles/{e}" for e in ds["muscle_element"].values} <= objects
    assert {f"{ROOT}/ligaments/{e}" for e in ds["ligament_element"].values} <= objects
    assert sum(p.startswith(f"{ROOT}/muscles/") for p in objects) == ds.sizes["muscle_element"] == 220
    assert sum(p.startswith(f"{ROOT}/ligaments/") for p in objects) == ds.sizes["ligament_element"] == 418
    assert sum(p.startswith(f"{ROOT}/centres/") for p in objects) == 8 and f"{ROOT}/helmet" in objects
    assert sum(p.startswith(f"{ROOT}/loads/") for p in objects) == 8
    grid = [c for c in commands if c["type"] == "set_property" and c["path"] == "/Grid"]
    assert grid and grid[-1]["value"] is False


def test_exported_colour_is_the_scale_colour_of_the_force(exported, result):
    _, drawn, commands = exported
    clips = animation_clips(commands)
    ds = result.dataset
    keys, scale = drawn["keys"], drawn["colours"].muscles
    force = ds["gained_force_N"].values
    busiest = np.argsort(np.nanmax(force, axis=0))[::-1]
    for i in (*busiest[:3], 0, 111):                      # the three most loaded elements, and two others
        element = str(ds["muscle_element"].values[i])
        track = clips[f"{ROOT}/muscles/{element}"]["s0.material.color"]
        values = track["values"].reshape(-1, 3)
        assert np.allclose(track["times"], ds["time"].values[keys] - ds["time"].values[0], atol=1e-5)
        solved = ~np.isin(keys, np.arange(ds.sizes["time"])[FAILED_FRAMES])
        assert np.allclose(values[solved], scale.rgb(force[keys, i])[solved], atol=1e-6)
        assert np.allclose(values[~solved], UNKNOWN_RGB)
    ligament = str(ds["ligament_element"].values[5])
    track = clips[f"{ROOT}/ligaments/{ligament}"]["s0.material.color"]
    assert np.allclose(track["values"].reshape(-1, 3)[0], drawn["colours"].ligaments.rgb(ds["ligament_force_N"].values[keys[0], 5]),
                       atol=1e-6)


def test_soft_and_unsolved_frames_are_marked(exported, result):
    _, _, commands = exported
    clips = animation_clips(commands)
    time = result.dataset["time"].values - result.dataset["time"].values[0]
    for name, frames in (("soft", SOFT_FRAMES), ("unsolved", FAILED_FRAMES)):
        (track,) = [c[".visible"] for p, c in clips.items() if p.endswith(f"status_{name}")]
        on = np.array(track["values"])
        times = track["times"]
        assert np.allclose(times[on][0], time[frames.start], atol=1e-5)
        assert np.allclose(times[~on][1], time[frames.stop], atol=1e-5)        # switched off right after
    arrows = clips[f"{ROOT}/loads/C5-C6"][".visible"]
    assert not np.array(arrows["values"])[np.isclose(arrows["times"], time[FAILED_FRAMES.start], atol=1e-5)].any()


def test_model_export(tmp_path, neck):
    path = export_model_html(neck, tmp_path / "model.html", neck.posture(flexion=45, axial_rotation=30))
    commands = html_commands(path.read_text())
    assert not any(c["type"] == "set_animation" for c in commands)
    assert sum(c["type"] == "set_object" and c["path"].startswith(f"{ROOT}/muscles/") for c in commands) == 220




@pytest.mark.parametrize("args, field", [
    (["view", "{notes}", "--html", "{out}"], "RESULT"),
    (["view", "{result}", "--frames", "5000", "--html", "{out}"], "--frames"),
    (["view", "--model", "--posture", "flexion=150", "--html", "{out}"], "--posture"),
    (["view", "--model", "--posture", "tilt=5"], "--posture"),
    (["view", "{result}", "--frames", "9999"], "--frames"),                # server mode: nothing started
])
def test_bad_input_is_one_line_naming_the_field(tmp_path, result, args, field, capsys):
    notes = tmp_path / "notes.nc"
    notes.write_text("not a result")
    path = tmp_path / "result.nc"
    result.to_netcdf(path)
    out = tmp_path / "out.html"
    assert main([a.format(notes=notes, result=path, out=out) for a in args]) == 2
    printed = capsys.readouterr()
    lines = printed.err.strip().splitlines()
    assert len(lines) == 1 and lines[0].startswith(f"cspine view: error: {field}:"), printed.err
    # checked before anything starts: no server (its URL never printed, no meshcat process of ours)
    assert not out.exists() and "meshcat viewer at" not in printed.out
    assert not [c for c in child_commands() if "meshcat" in " ".join(c)]


def test_recorder_keeps_the_last_object_and_its_properties():
    import meshcat.geometry as g
    recorder = SceneRecorder()
    import meshcat
    vis = meshcat.Visualizer(window=recorder)
    vis["a"].set_object(g.Box([1, 1, 1]))
    vis["a"].set_property("visible", False)
    vis["a"].set_object(g.Sphere(1.0))
    assert len(recorder.commands()) == 1
    vis["a"].delete()
    assert recorder.commands() == []


def child_commands() -> list[list[str]]:
    """The command lines of this process's children (from /proc: no psutil needed)."""
    out = []
    for entry in Path("/proc").iterdir():
        if not entry.name.isdigit():
            continue
        try:
            fields = (entry / "stat").read_text().rsplit(")", 1)[1].split()
            if int(fields[1]) == os.getpid():
                out.append((entry / "cmdline").read_bytes().decode(errors="replace").split("\0"))
        except (OSError, IndexError, ValueError):
            continue
    return out


def test_the_package_does_not_import_the_viewer():
    """meshcat's import makes ZeroMQ contexts and threads: not in every process (batch worker) that
    imports cspine_pin or its command line, only where the viewer is used."""
    code = "import sys, cspine_pin, cspine_pin.cli; print(sorted(m for m in sys.modules if m.startswith(('meshcat', 'zmq', 'cspine_pin.viz'))))"
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, timeout=120)
    assert out.returncode == 0 and out.stdout.strip() == "[]", out.stdout + out.stderr
