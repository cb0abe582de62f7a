"""The viewer in a real browser: headless Chromium (Debian's ``chromium``) opens the exported HTML
from a file:// path and the live server's page, and the tests read the pixels and the scene tree.

Without chromium the tests fail in CI (``CI`` or ``CSPINE_CI`` set: ``.ci/run`` installs it) and are
skipped elsewhere.  ``CSPINE_SCREENSHOT=docs/viewer.png`` also writes the export's screenshot there
(the README's picture).
"""

from __future__ import annotations

import os
import re
import signal
import subprocess
import sys
import time
import urllib.request
from pathlib import Path

import numpy as np
import pytest
from PIL import Image

from cspine_pin.viz import export_result_html
from cspine_pin.viz.colour import ColourScale

from browser import Browser, chromium_path
from processes import AS_FROM_A_TERMINAL

WIDTH, HEIGHT = 1000, 800
SCENE = "viewer.scene_tree.find(['meshcat', 'cspine', {}])"
COUNTS = ("[" + ", ".join(f"Object.keys({SCENE.format(repr(k))}.children).length"
                          for k in ("visuals", "muscles", "ligaments")) + "]")
BONES_ARE_MESHES = (f"Object.values({SCENE.format(repr('visuals'))}.children)"
                    ".every(n => n.children['<object>'] && n.children['<object>'].object.type === 'Mesh')")


@pytest.fixture(scope="module")
def result(viz_result):
    return viz_result


@pytest.fixture(scope="module")
def browser():
    if chromium_path() is None:
        if os.environ.get("CI") or os.environ.get("CSPINE_CI"):
            pytest.fail("chromium is not installed: the browser tests need it (apt-get install chromium)",
                        pytrace=False)
        pytest.skip("chromium is not installed (apt-get install chromium)")
    with Browser(WIDTH, HEIGHT) as b:
        yield b


def _seek(browser: Browser, t: float) -> np.ndarray:
    browser.evaluate(f"viewer.animator.pause(); viewer.animator.seek({t}); viewer.render(); "
                     "new Promise(r => requestAnimationFrame(() => requestAnimationFrame(r)))")
    return browser.screenshot()


def _background(image: np.ndarray) -> np.ndarray:
    return np.median(image[-5:, -200:].reshape(-1, 3), axis=0)


def _check_drawing(image: np.ndarray, scale: ColourScale) -> None:
    """Bones and coloured muscle lines in the middle of the view, the scale's colours among them."""
    middle = image[HEIGHT // 8: 7 * HEIGHT // 8, WIDTH // 4: 3 * WIDTH // 4].reshape(-1, 3).astype(int)
    drawn = np.abs(middle - _background(image)).max(axis=1) > 12
    assert drawn.mean() > 0.10, f"only {100 * drawn.mean():.1f} % of the middle is drawn"
    r, g, b = middle.T
    bone = (r > 120) & (abs(r - g) < 25) & (r - b > 8) & (r - b < 60)
    assert bone.sum() > 5000, "no bone-coloured pixels"
    samples = (255 * scale.rgb(np.linspace(0.0, scale.full_scale_N, 200))).round()
    near = np.abs(middle[:, None, :] - samples[None]).max(axis=2)
    closest = near.argmin(axis=1)
    on_scale = near.min(axis=1) <= 3
    assert on_scale.sum() > 800, f"{on_scale.sum()} pixels of the force scale"
    # the low end (blue-cyan) and the middle or top (green to red) of the scale are both drawn
    assert (on_scale & (closest < 50)).sum() > 300 and (on_scale & (closest >= 90)).sum() > 30


def _check_tree(browser: Browser, ds) -> None:
    assert browser.evaluate(COUNTS) == [9, ds.sizes["muscle_element"], ds.sizes["ligament_element"]]
    assert browser.evaluate(BONES_ARE_MESHES)


def _head_moved(before: np.ndarray, after: np.ndarray) -> float:
    """Fraction of the top half (the skull's region) that changed between two screenshots."""
    top = slice(0, HEIGHT // 2)
    return float((np.abs(before[top].astype(int) - after[top].astype(int)).max(axis=2) > 30).mean())


def test_exported_html_from_file(browser, result, tmp_path):
    path = tmp_path / "flex45.html"
    drawn = export_result_html(result, path)
    ds = result.dataset
    browser.open(path.resolve().as_uri())
    browser.wait_for("window.cspine_ready && viewer.animator.actions.length > 0 && viewer.animator.duration > 0",
                     timeout_s=60)
    _check_tree(browser, ds)
    neutral = _seek(browser, 0.0)
    _check_drawing(neutral, drawn["colours"].muscles)
    # the hold: flexed, later in the animation
    hold = float(ds["time"].values[int(np.argmax(np.abs(ds["q"].values).sum(axis=1)))] - ds["time"].values[0])
    flexed = _seek(browser, hold)
    assert _head_moved(neutral, flexed) > 0.03
    # colours read back from the scene at a key: the scale's colour of the force at that frame
    keys, times = drawn["keys"], drawn["times_s"]
    k = int(np.argmin(np.abs(times - hold)))
    _seek(browser, float(times[k]))
    force = ds["gained_force_N"].values[keys[k]]
    for i in np.argsort(force)[[0, len(force) // 2, -1]]:
        element = str(ds["muscle_element"].values[i])
        colour = browser.evaluate(f"(c => [c.r, c.g, c.b])({SCENE.format(repr('muscles'))}.children[{element!r}]"
                                  ".children['<object>'].object.children[0].material.color)")
        assert np.allclose(colour, drawn["colours"].muscles.rgb(force[i]), atol=1e-4), element
    target = os.environ.get("CSPINE_SCREENSHOT")
    if target:
        Image.fromarray(flexed).save(target)


def _free_port_gone(url: str) -> bool:
    try:
        urllib.request.urlopen(url, timeout=2)
    except OSError:
        return True
    return False


def test_live_server(browser, result, tmp_path):
    path = tmp_path / "result.nc"
    result.to_netcdf(path)
    proc = subprocess.Popen([sys.executable, "-m", "cspine_pin.cli", "view", str(path)], stdout=subprocess.PIPE,
                            stderr=subprocess.PIPE, text=True, **AS_FROM_A_TERMINAL)
    try:
        url = None
        deadline = time.monotonic() + 60
        while url is None and time.monotonic() < deadline:
            line = proc.stdout.readline()
            if not line:
                break
            match = re.search(r"meshcat viewer at (\S+)", line)
            url = match and match.group(1)
        assert url, proc.stderr.read() if proc.poll() is not None else "no URL printed"
        ds = result.dataset
        browser.open(url)
        browser.wait_for(f"viewer.animator.actions.length > 600 && {COUNTS}[1] === {ds.sizes['muscle_element']}",
                         timeout_s=60)
        _check_tree(browser, ds)
        neutral = _seek(browser, 0.0)
        hold = float(ds["time"].values[int(np.argmax(np.abs(ds["q"].values).sum(axis=1)))] - ds["time"].values[0])
        flexed = _seek(browser, hold)
        keys_scale = ColourScale.for_forces(np.where(np.isin(ds["status"].values, ("solved", "soft"))[:, None],
                                                     ds["gained_force_N"].values, np.nan))
        _check_drawing(neutral, keys_scale)
        assert _head_moved(neutral, flexed) > 0.03
        browser.open("about:blank")
    finally:
        proc.send_signal(signal.SIGINT)
        out, err = proc.communicate(timeout=30)
    assert proc.returncode == 0, err
    assert "viewer stopped" in out
    assert _free_port_gone(url), "the meshcat server is still running"
