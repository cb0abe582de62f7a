"""Where the model's data files live, and cached readers for them.

The ``models/`` directory of the source tree is installed as the package ``cspine_pin.data``
(see pyproject.toml), so the same lookup works from a checkout, an editable install and a wheel.
"""

from __future__ import annotations

import functools
from importlib import resources
from pathlib import Path
from typing import Any

import yaml


def models_dir() -> Path:
    """The directory holding ``cspine.urdf.xacro``, ``anatomy/`` and ``meshes/``."""
    return Path(str(resources.files("cspine_pin.data")))


def xacro_path() -> Path:
    return models_dir() / "cspine.urdf.xacro"


def meshes_dir() -> Path:
    return models_dir() / "meshes"


@functools.lru_cache(maxsize=None)
def _load(name: str) -> Any:
    return yaml.safe_load((models_dir() / "anatomy" / name).read_text())


def anatomy(name: str) -> Any:
    """The parsed ``models/anatomy/<name>`` YAML file (cached; treat as read-only)."""
    return _load(name)
