"""Benchmark: the full per-frame pipeline (run_trial) against the thesis's method, one core.

    python scripts/bench_pipeline.py [--frames N] [--reference-frames K] [--solver S]
                                     [--undriven RULE] [--undriven-value X] [--stages] [--json]

What ``cspine bench`` measures (cspine_pin.study.benchmark.benchmark): run_trial on the default model, a
synthetic slow head movement with normalised EMG on the ten thesis channels (benchmark.bench_trial),
the fast path on N frames and the reference path (finite-difference Jacobians + scipy's solver)
on K frames, then the README's table row.  ``--stages`` adds where a frame's time goes (posture
and rates, RNEA, EMG, paths and tissues, the solver, the loads) and the spread of the solver's
time per frame, timed on the same trial by the stages run_trial chains.
"""

from __future__ import annotations

import argparse
import json
import os
import time

os.environ.update({"OMP_NUM_THREADS": "1", "OPENBLAS_NUM_THREADS": "1", "MKL_NUM_THREADS": "1"})

import numpy as np  # noqa: E402

from cspine_pin import NeckModel  # noqa: E402
from cspine_pin.study.benchmark import BENCH_REFERENCE_FRAMES, BENCH_UNDRIVEN, bench_trial, benchmark, one_thread  # noqa: E402


CHUNK = 200


def stages(model: NeckModel, frames: int, solver: str, undriven: tuple[str, float]) -> dict:
    """Seconds per frame of each stage of run_trial, and the solver's time per frame (ms)."""
    from cspine_pin.model.kinematics import posture_from_angles, rates
    from cspine_pin.solve.optimization import Solver
    from cspine_pin.pipeline import NeckEvaluator

    ev = NeckEvaluator(model)
    trial = bench_trial(frames)
    clock = {}

    def timed(name, fn):
        start = time.perf_counter()
        out = fn()
        clock[name] = (time.perf_counter() - start) / frames * 1e3
        return out

    q, v, a = timed("posture_and_rates", lambda: rates(posture_from_angles(model, trial.angles_deg), trial.rate_hz))
    tau = timed("rnea", lambda: ev.dynamics.compute(q, v, a).tau)
    names = list(dict.fromkeys(ev.anatomy.muscles.names))
    rule, value = undriven

    def emg():
        ma = trial.muscle_activation(names, undriven=rule, undriven_value=value)
        return ev.element_activation(ma.muscles, ma.sides, np.clip(ma.activation, 0.0, 1.0))

    act = timed("emg", emg)
    # in chunks of CHUNK frames as run_trial does: a batch holds (frames, elements, 48) Jacobians
    chunks = [slice(k, min(k + CHUNK, frames)) for k in range(0, frames, CHUNK)]
    batches = timed("paths_and_tissues", lambda: [ev.frames(q[c], v[c], tau[c], act[c]) for c in chunks])
    qp = Solver(solver)
    per_frame = np.empty(frames)
    forces = np.empty((frames, ev.n_muscle))
    solved = 0
    for c, batch in zip(chunks, batches):
        for k, i in enumerate(range(c.start, c.stop)):
            start = time.perf_counter()
            res = qp.solve(batch.A_muscle[k], batch.b_Nm[k], force_N=batch.force_N[k], max_force_N=batch.f_max_N,
                           passive_force_N=batch.force_passive_N[k])
            per_frame[i] = time.perf_counter() - start
            forces[i] = res.force_N
            solved += res.solved
    clock["solver"] = per_frame.mean() * 1e3
    timed("loads", lambda: [ev.joint_loads_N(b, forces[c]) for c, b in zip(chunks, batches)])
    return {"ms_per_frame": clock, "solver_ms_median": float(np.median(per_frame) * 1e3),
            "solver_ms_p99": float(np.percentile(per_frame, 99) * 1e3), "solver_ms_max": float(per_frame.max() * 1e3),
            "slowest_solver_frame": int(per_frame.argmax()), "solved_fraction": solved / frames}


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--frames", type=int, default=1000)
    parser.add_argument("--reference-frames", type=int, default=BENCH_REFERENCE_FRAMES)
    parser.add_argument("--solver", default="emg_assisted")
    parser.add_argument("--undriven", default=BENCH_UNDRIVEN[0], help="passive, constant or group_mean")
    parser.add_argument("--undriven-value", type=float, default=BENCH_UNDRIVEN[1])
    parser.add_argument("--stages", action="store_true", help="time each stage and the solver frame by frame")
    parser.add_argument("--json", action="store_true")
    args = parser.parse_args(argv)
    assert one_thread()
    model = NeckModel.build()
    undriven = (args.undriven, args.undriven_value)
    out = benchmark(args.frames, args.reference_frames, args.solver, undriven, model=model)
    if args.stages:
        out["stages"] = stages(model, args.frames, args.solver, undriven)
    if args.json:
        print(json.dumps(out))
        return 0
    print(f"run_trial on {out['frames']} frames ({out['solver']}, undriven {out['undriven']} "
          f"{out['undriven_value']:g}, solved {100 * out['solved_fraction']:.0f} %): {out['frames_per_s']:.0f} "
          f"frames/s, {out['ms_per_frame']:.2f} ms per frame; reference on {out['reference_frames']} frames: "
          f"{out['reference_ms_per_frame']:.0f} ms per frame; speed-up {out['speedup']:.0f}x; gains agree to "
          f"{out['max_gain_difference']:.1e}")
    if args.stages:
        s = out["stages"]
        print("stages, ms per frame: " + ", ".join(f"{k} {v:.3f}" for k, v in s["ms_per_frame"].items()))
        print(f"solver per frame: median {s['solver_ms_median']:.3f} ms, 99th percentile {s['solver_ms_p99']:.3f} ms, "
              f"max {s['solver_ms_max']:.1f} ms (frame {s['slowest_solver_frame']})")
    print("\nREADME row:")
    print(f"| full per-frame pipeline (`run_trial`: kinematics, RNEA, {out['muscle_elements']} muscle and "
          f"{out['ligament_elements']} ligament paths, tissues, EMG, {out['solver']} QP, loads) | "
          f"{out['ms_per_frame']:.2f} ms per frame, {out['frames_per_s']:.0f} frames/s (reference: finite "
          f"differences + scipy, {out['reference_ms_per_frame']:.0f} ms per frame, {out['speedup']:.0f}× slower) | "
          f"`python scripts/bench_pipeline.py` |")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
