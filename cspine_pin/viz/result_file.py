"""A trial result read back for the viewer: ``result.nc`` checked, its model rebuilt, frames chosen."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import xarray as xr

from ..exceptions import InvalidInputError
from ..model.neck import NeckModel

#: what the viewer reads from a result (TrialResult's names)
REQUIRED_VARIABLES = ("q", "gained_force_N", "ligament_force_N", "joint_load_N", "status")
REQUIRED_ATTRIBUTES = ("percentile", "sex", "helmet", "scale_factors")


def open_result(path: str | Path, field: str = "RESULT") -> xr.Dataset:
    """The dataset of a ``TrialResult.to_netcdf`` file, loaded; InvalidInputError naming ``field``
    (and the variable or attribute missing) for anything else."""
    path = Path(path)
    if not path.is_file():
        raise InvalidInputError(field, f"{path} is not a file" if path.exists() else f"{path} does not exist")
    try:
        with xr.open_dataset(path, engine="netcdf4") as ds:
            ds = ds.load()
    except Exception as exc:                       # netCDF4 and xarray raise OSError, ValueError, ...
        raise InvalidInputError(field, f"{path} is not a NetCDF result file ({type(exc).__name__}: {exc})") from None
    for name in REQUIRED_VARIABLES:
        if name not in ds.data_vars:
            raise InvalidInputError(field, f"{path} is not a cspine result: it has no variable {name!r}"
                                    + (" (written before results kept the posture: run the trial again)"
                                       if name == "q" and "joint_load_N" in ds.data_vars else ""))
    for name in REQUIRED_ATTRIBUTES:
        if name not in ds.attrs:
            raise InvalidInputError(field, f"{path} is not a cspine result: it has no attribute {name!r}")
    if ds.sizes["time"] == 0:
        raise InvalidInputError(field, f"{path} holds no frames")
    return ds


def model_of(ds: xr.Dataset, field: str = "RESULT") -> NeckModel:
    """The NeckModel the result was computed on (its percentile, sex, helmet and eq 3.1 factors)."""
    try:
        factors = json.loads(ds.attrs["scale_factors"])
        return NeckModel.build(float(ds.attrs["percentile"]), str(ds.attrs["sex"]), str(ds.attrs["helmet"]),
                               scale_factors=factors)
    except (InvalidInputError, ValueError, TypeError) as exc:
        raise InvalidInputError(field, f"the result's model cannot be rebuilt: {exc}") from None


def select_frames(spec: str | None, n_frames: int, field: str = "--frames") -> np.ndarray:
    """Frame indices (0-based) of ``spec``: None (all), ``N`` (one frame) or ``START:STOP[:STEP]``
    (Python's slice, STOP excluded, either end may be left out)."""
    if spec is None or not str(spec).strip():
        return np.arange(n_frames)
    text = str(spec).strip()
    try:
        parts = [int(p) if p.strip() else None for p in text.split(":")]
    except ValueError:
        raise InvalidInputError(field, f"{text!r} is not N or START:STOP[:STEP] (frame numbers, from 0)") from None
    if len(parts) == 1:
        (index,) = parts
        if index is None or not 0 <= index < n_frames:
            raise InvalidInputError(field, f"frame {index} is outside the trial (frames 0-{n_frames - 1})")
        return np.array([index])
    if len(parts) > 3:
        raise InvalidInputError(field, f"{text!r} is not N or START:STOP[:STEP]")
    start, stop, step = (parts + [None])[:3]
    if step is not None and step <= 0:
        raise InvalidInputError(field, f"step {step} must be positive")
    for name, value in (("start", start), ("stop", stop)):
        if value is not None and not 0 <= value <= n_frames - (name == "start"):
            raise InvalidInputError(field, f"{name} frame {value} is outside the trial (frames 0-{n_frames - 1})")
    frames = np.arange(n_frames)[slice(start, stop, step)]
    if frames.size == 0:
        raise InvalidInputError(field, f"{text!r} selects no frame of the trial (frames 0-{n_frames - 1})")
    return frames
