"""Measure: the offline viewer file of the demo's flex45 trial, its export time and size.

    python scripts/bench_viewer.py [--result RESULT.nc] [--hold S] [--tile N --rate HZ] [--repeat N] [--json]

Without ``--result``, the demo's flex45 trial is made and analysed first (the synthetic subject of
seed 0, the NVG helmet, repetition 1, a 15-s hold: 1,050 frames at 50 Hz, what ``cspine demo`` runs),
then ``cspine_pin.viz.export_result_html`` writes it ``--repeat`` times (default 3) into a temporary
directory: the wall time of each export (reading nothing: the result in memory; the model, the
anatomy, the kinematics of the keys, the colours and the HTML written) and the file's size.
``--tile 6000 --rate 100`` repeats the result along time to N frames at HZ (a 60-s trial at 100 Hz,
for the decimation's figures).  The README's viewer figures come from this script.
"""

from __future__ import annotations

import argparse
import json
import sys
import tempfile
import time
from pathlib import Path

import numpy as np
import xarray as xr

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

from cspine_pin.model.neck import NeckModel  # noqa: E402
from cspine_pin.pipeline import run_trial  # noqa: E402
from cspine_pin.study.synthetic import SyntheticSubject  # noqa: E402
from cspine_pin.viz import export_result_html  # noqa: E402
from cspine_pin.viz.result_file import open_result  # noqa: E402


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--result", help="a result.nc to export instead of the demo's flex45 trial")
    parser.add_argument("--hold", type=float, default=15.0, help="hold of the made trial, s (default 15, the demo's)")
    parser.add_argument("--tile", type=int, help="repeat the result along time to this many frames")
    parser.add_argument("--rate", type=float, default=100.0, help="frame rate of the tiled result, Hz (default 100)")
    parser.add_argument("--repeat", type=int, default=3)
    parser.add_argument("--json", action="store_true")
    args = parser.parse_args()
    if args.result:
        result = open_result(args.result)
    else:
        st = SyntheticSubject(seed=0).trial("flex45", helmet="hNVG", repetition=1, hold_s=args.hold)
        result = run_trial(NeckModel.build(helmet="hNVG"), st.trial)
    if args.tile:
        ds = getattr(result, "dataset", result)
        copies = -(-args.tile // ds.sizes["time"])
        tiled = xr.concat([ds] * copies, dim="time", data_vars="all").isel(time=slice(0, args.tile))
        result = tiled.assign_coords(time=np.arange(args.tile) / args.rate)
    frames = getattr(result, "dataset", result).sizes["time"]
    seconds, sizes, keys = [], [], 0
    with tempfile.TemporaryDirectory() as tmp:
        for k in range(args.repeat):
            path = Path(tmp) / f"flex45_{k}.html"
            started = time.perf_counter()
            drawn = export_result_html(result, path)
            seconds.append(time.perf_counter() - started)
            sizes.append(path.stat().st_size)
            keys = len(drawn["keys"])
    out = {"frames": frames, "keys": keys, "seconds": seconds, "best_s": min(seconds), "bytes": max(sizes),
           "MB": max(sizes) / 1e6}
    if args.json:
        print(json.dumps(out))
    else:
        print(f"{frames} frames, {keys} animation keys: export {min(seconds):.2f}-{max(seconds):.2f} s, "
              f"{max(sizes) / 1e6:.1f} MB")


if __name__ == "__main__":
    main()
