"""Segmental ranges of motion (Tables 2.14-2.16) and the joint limits drawn from them.

Each table lists, per study, the total range (both directions) of every level it tested.  The
limit of a level in one direction is half the largest ``mean + 2 SD`` over the studies (``mean``
where no SD is given): in-vitro ranges under 0.3-2.5 N·m understate the living range, so the most
permissive study bounds the model.  Flexion and extension, tabulated as one range, are split
symmetrically.
"""

from __future__ import annotations

from ..names import LEVELS, ROTATIONS
from ..resources import anatomy


def joint_limits_deg() -> dict[str, dict[str, float]]:
    """``{level: {rotation: limit_deg}}``, the symmetric bound |angle| <= limit of each rotary DOF."""
    rom = anatomy("rom.yaml")
    out: dict[str, dict[str, float]] = {lvl: {} for lvl in LEVELS}
    for rotation in ROTATIONS:
        for lvl in LEVELS:
            spans = [mean + 2.0 * (sd or 0.0)
                     for study in rom[rotation].values() if lvl in study
                     for mean, sd in [study[lvl]]]
            out[lvl][rotation] = round(max(spans) / 2.0, 4)
    return out
