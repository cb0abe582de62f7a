"""Benchmark: lengths, lengthening velocities and the full ∂ℓ/∂q of every element, per frame.

    python scripts/bench_paths.py [--frames N] [--json]

Times PathSet.evaluate_batch on the default model's anatomy (muscles and ligaments) over N
postures of a head movement in chunks of 50 (what run_trial does), on one core; PathSet.evaluate
(the same code, one frame at a time) on the same postures; and the thesis's finite-difference
reference on a few of them.
"""

from __future__ import annotations

import argparse
import json
import os
import time

os.environ.setdefault("OMP_NUM_THREADS", "1")
os.environ.setdefault("OPENBLAS_NUM_THREADS", "1")

import numpy as np  # noqa: E402

from cspine_pin import NeckModel  # noqa: E402
from cspine_pin.anatomy.anatomy import Anatomy  # noqa: E402
from cspine_pin.anatomy.paths import finite_difference_jacobian  # noqa: E402


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--frames", type=int, default=2000)
    parser.add_argument("--json", action="store_true")
    args = parser.parse_args()
    neck = NeckModel.build()
    anat = Anatomy(neck)
    t = np.linspace(0, 2 * np.pi, args.frames)
    angles = np.column_stack([40 * np.sin(t), 15 * np.sin(2 * t), 40 * np.sin(3 * t)])
    qs = np.stack([neck.posture(*a) for a in angles])
    vs = np.gradient(qs, axis=0) * 50.0
    ps = anat.paths
    data = ps.create_data()
    ps.evaluate(data, qs[0], vs[0])
    start = time.perf_counter()
    for q, v in zip(qs, vs):
        ps.evaluate(data, q, v)
    per_frame = (time.perf_counter() - start) / args.frames
    # the pipeline's way: chunks of 50 frames at once, the Jacobian in blocks (PathSet.evaluate_batch)
    ps.evaluate_batch(data, qs[:50], vs[:50])
    start = time.perf_counter()
    for k in range(0, args.frames, 50):
        ps.evaluate_batch(data, qs[k:k + 50], vs[k:k + 50])
    per_frame_batch = (time.perf_counter() - start) / args.frames
    n_ref = 5
    start = time.perf_counter()
    for q in qs[:n_ref]:
        finite_difference_jacobian(ps, data, q)
    ref = (time.perf_counter() - start) / n_ref
    out = {"elements": ps.n_paths, "points": len(ps.point_local), "segments": len(ps.seg_a),
           "ms_per_frame": per_frame * 1e3, "batch_ms_per_frame": per_frame_batch * 1e3,
           "reference_ms_per_frame": ref * 1e3, "speedup": ref / per_frame}
    if args.json:
        print(json.dumps(out))
    else:
        print(f"{out['elements']} elements ({out['points']} points, {out['segments']} segments): "
              f"{out['ms_per_frame']:.3f} ms per frame for lengths, velocities and the {ps.n_paths} x "
              f"{neck.model.nv} Jacobian ({out['batch_ms_per_frame']:.3f} ms in chunks of 50 frames); "
              f"finite-difference reference {out['reference_ms_per_frame']:.1f} ms ({out['speedup']:.0f}x)")


if __name__ == "__main__":
    main()
