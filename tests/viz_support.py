"""What the viewer's tests share: a short solved trial with soft and unsolved frames marked, and the
commands of an exported HTML file decoded."""

from __future__ import annotations

import base64
import re

import numpy as np
import umsgpack

from cspine_pin import NeckModel, SyntheticSubject, run_trial

#: frames the fixture marks soft and failed (to see them marked in the viewer)
SOFT_FRAMES = slice(40, 50)
FAILED_FRAMES = slice(60, 66)


def short_result():
    """flex45 with the NVG helmet, a 1-s hold (about 300 frames at 50 Hz), some frames marked."""
    st = SyntheticSubject(seed=3).trial("flex45", helmet="hNVG", hold_s=1.0)
    result = run_trial(NeckModel.build(helmet="hNVG"), st.trial)
    status = result.dataset["status"].values.astype(object)
    status[SOFT_FRAMES] = "soft"
    status[FAILED_FRAMES] = "failed"
    result.dataset["status"] = ("time", status.astype(str))
    result.dataset["joint_load_N"][FAILED_FRAMES] = np.nan
    return result


def html_commands(html: str) -> list[dict]:
    """The meshcat commands an exported file replays, decoded (typed arrays as numpy arrays)."""
    out = []
    for text in re.findall(r'replay\("([A-Za-z0-9+/=]+)"\)', html):
        out.append(umsgpack.unpackb(base64.b64decode(text), ext_handlers={
            0x17: lambda ext: np.frombuffer(ext.data, dtype=np.float32),
            0x16: lambda ext: np.frombuffer(ext.data, dtype=np.uint32),
            0x12: lambda ext: np.frombuffer(ext.data, dtype=np.uint8)}))
    return out


def animation_clips(commands: list[dict]) -> dict[str, dict[str, dict]]:
    """path → track name → track of the file's set_animation command."""
    (animation,) = [c for c in commands if c["type"] == "set_animation"]
    return {a["path"]: {t["name"]: t for t in a["clip"]["tracks"]} for a in animation["animations"]}
