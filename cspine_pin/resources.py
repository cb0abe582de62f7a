"""Where the model's data files live, and a reader of them that hands out read-only data.

The ``models/`` directory of the source tree is installed as the package ``cspine_pin.data``
(see pyproject.toml), so the same lookup works from a checkout, an editable install and a wheel.

A data file is parsed once per process and every caller shares that copy, so the copy is frozen
(mappings are :class:`FrozenDict`, lists are tuples): a caller that changed it would change it
for all the others.  A missing, unreadable or empty file is a ModelBuildError naming it: a
dataset with a file missing is a broken installation, never an empty table.
"""

from __future__ import annotations

import functools
import hashlib
from importlib import resources
from pathlib import Path
from typing import Any, NoReturn

import yaml

from .exceptions import ModelBuildError


class FrozenDict(dict):
    """A dict that refuses every change (TypeError): what :func:`anatomy` hands out.

    A dict still (``isinstance(d, dict)``, ``json``, pickling work); ``dict(d)`` or ``{**d}`` is a
    mutable shallow copy.
    """

    __slots__ = ()

    def _refuse(self, *args: Any, **kwargs: Any) -> NoReturn:
        raise TypeError("a data file's content is shared by every caller and read-only; change a copy (dict(...))")

    __setitem__ = __delitem__ = __ior__ = clear = pop = popitem = setdefault = update = _refuse

    def __reduce__(self) -> tuple[type, tuple[dict]]:
        return FrozenDict, (dict(self),)


def freeze(value: Any) -> Any:
    """A deep read-only copy of parsed YAML: mappings become FrozenDicts, lists tuples."""
    if isinstance(value, dict):
        return FrozenDict({k: freeze(v) for k, v in value.items()})
    if isinstance(value, list):
        return tuple(freeze(v) for v in value)
    return value


def models_dir() -> Path:
    """The directory holding ``cspine.urdf.xacro``, ``anatomy/`` and ``meshes/``."""
    return Path(str(resources.files("cspine_pin.data")))


def xacro_path() -> Path:
    return models_dir() / "cspine.urdf.xacro"


def meshes_dir() -> Path:
    return models_dir() / "meshes"


@functools.lru_cache(maxsize=None)
def model_data_digest() -> str:
    """SHA-256 (hex, 16 characters) of the model's data: the xacro and every file of ``anatomy/``.

    What a result depends on beyond the code: a batch's fingerprint carries it, so that results made
    with other data (a new passive calibration, say) are recomputed, never reused.
    """
    h = hashlib.sha256()
    for path in [xacro_path(), *sorted((models_dir() / "anatomy").glob("*"))]:
        if path.is_file():
            h.update(path.name.encode() + b"\0" + path.read_bytes() + b"\0")
    return h.hexdigest()[:16]


def marker_sets_dir() -> Path:
    """The built-in marker sets, ``models/marker_sets/*.yaml`` (:mod:`cspine_pin.io.marker_sets`)."""
    return models_dir() / "marker_sets"


def anatomy_dir() -> Path:
    return models_dir() / "anatomy"


@functools.lru_cache(maxsize=None)
def anatomy(name: str) -> Any:
    """The parsed ``models/anatomy/<name>`` YAML file: parsed once, frozen, shared.

    Raises ModelBuildError naming the file when it is missing, unreadable, not YAML, or not a
    mapping (every file of the dataset is one; an empty file parses to nothing).
    """
    path = anatomy_dir() / name
    try:
        data = yaml.safe_load(path.read_text(encoding="utf-8"))
    except OSError as exc:
        raise ModelBuildError(f"cannot read the data file {path}: {exc.strerror or exc}") from exc
    except (UnicodeDecodeError, yaml.YAMLError) as exc:
        raise ModelBuildError(f"the data file {path} is not valid YAML: {exc}") from exc
    if not isinstance(data, dict):
        raise ModelBuildError(f"the data file {path} holds {'nothing' if data is None else type(data).__name__}, "
                              "not a mapping")
    return freeze(data)
