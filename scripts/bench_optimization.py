"""Benchmark: the indeterminacy solvers per frame on a 24 × 220 problem sequence.

    python scripts/bench_optimization.py [--frames N] [--reference-frames K] [--json]

A slowly varying sequence (moment arms of 1-50 mm, EMG forces of 0-200 N, moments the muscles can
balance) is solved frame after frame by each solver three ways: warm-started (the default
``Solver``: previous active set, then ProxSuite warm-started), ProxSuite only (warm-started, no
active-set prediction) and cold (every frame from scratch); and the scipy reference on K frames.
One core.
"""

from __future__ import annotations

import argparse
import json
import os
import time

os.environ.setdefault("OMP_NUM_THREADS", "1")
os.environ.setdefault("OPENBLAS_NUM_THREADS", "1")

import numpy as np  # noqa: E402

from cspine_pin.solve import optimization as opt  # noqa: E402

N_ROT, N_MUSCLE = 24, 220


def problem_sequence(n_frames: int, seed: int = 0) -> list[tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]]:
    """(A, b, F, F_max) per frame: arms ±5 %, forces ±20 %, demanded gains ±10 % over 100 frames."""
    rng = np.random.default_rng(seed)
    arm0 = rng.uniform(0.001, 0.05, (N_ROT, N_MUSCLE)) * rng.choice([-1.0, 1.0], (N_ROT, N_MUSCLE))
    arm0 *= rng.random((N_ROT, N_MUSCLE)) < 0.3
    force0 = rng.uniform(0.0, 200.0, N_MUSCLE)
    gain = np.clip(np.exp(rng.normal(0.0, 0.4, N_MUSCLE)), 0.55, 1.45)
    f_max = np.maximum(gain * force0, 20.0) * rng.uniform(1.6, 3.0, N_MUSCLE)
    phase = rng.uniform(0.0, 2 * np.pi, N_MUSCLE)
    frames = []
    for k in range(n_frames):
        t = 2 * np.pi * k / 100
        arm = arm0 * (1 + 0.05 * np.sin(t + phase))
        force = force0 * (1 + 0.2 * np.sin(t + phase))
        frames.append((arm, arm @ (gain * (1 + 0.1 * np.cos(t)) * force), force, f_max))
    return frames


def time_solver(name: str, frames, **kw) -> tuple[float, float, bool]:
    """(ms per frame, mean iterations, every frame solved), after one untimed frame."""
    solver = opt.Solver(name, **kw)
    solve = (lambda arm, b, force, f_max: solver.solve(arm, b, force_N=force, max_force_N=f_max))
    solve(*frames[0])
    start = time.perf_counter()
    results = [solve(*frame) for frame in frames]
    ms = (time.perf_counter() - start) / len(frames) * 1e3
    return ms, float(np.mean([r.iterations for r in results])), all(r.solved for r in results)


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--frames", type=int, default=300)
    parser.add_argument("--reference-frames", type=int, default=2)
    parser.add_argument("--json", action="store_true")
    args = parser.parse_args(argv)
    frames = problem_sequence(args.frames)
    out: dict = {"n_rot": N_ROT, "n_muscle": N_MUSCLE, "frames": args.frames, "solvers": {}}
    for name in (name for name, spec in opt.SOLVERS.items() if not spec.reference):
        warm_ms, warm_it, warm_ok = time_solver(name, frames)
        prox_ms, prox_it, prox_ok = time_solver(name, frames, active_set_prediction=False)
        cold_ms, cold_it, cold_ok = time_solver(name, frames, warm_start=False)
        row = {"warm_ms_per_frame": warm_ms, "warm_iterations": warm_it,
               "proxsuite_warm_ms_per_frame": prox_ms, "proxsuite_warm_iterations": prox_it,
               "cold_ms_per_frame": cold_ms, "cold_iterations": cold_it,
               "all_solved": warm_ok and prox_ok and cold_ok}
        if args.reference_frames > 0:
            start = time.perf_counter()
            for arm, b, force, f_max in frames[:args.reference_frames]:
                opt.solve(opt.SOLVERS[name].reference_name, arm, b, force_N=force, max_force_N=f_max)
            row["reference_ms_per_frame"] = (time.perf_counter() - start) / args.reference_frames * 1e3
        out["solvers"][name] = row
    if args.json:
        print(json.dumps(out))
        return 0
    print(f"{args.frames} frames of {N_ROT} DOF x {N_MUSCLE} elements, ms per frame (mean iterations):")
    print(f"{'solver':28s} {'warm':>16s} {'ProxSuite warm':>16s} {'cold':>16s} {'scipy reference':>16s}")
    for name, row in out["solvers"].items():
        ref = f"{row['reference_ms_per_frame']:10.1f}" if "reference_ms_per_frame" in row else f"{'-':>10s}"
        print(f"{name:28s} {row['warm_ms_per_frame']:8.3f} ({row['warm_iterations']:5.1f})"
              f" {row['proxsuite_warm_ms_per_frame']:8.3f} ({row['proxsuite_warm_iterations']:5.1f})"
              f" {row['cold_ms_per_frame']:8.3f} ({row['cold_iterations']:5.1f}) {ref}"
              + ("" if row["all_solved"] else "  NOT ALL SOLVED"))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
