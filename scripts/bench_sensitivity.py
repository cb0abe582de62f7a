"""Time the full local sensitivity analysis, and extrapolate the finite-difference reference (issue 18).

The local analysis: every parameter, the synthetic subject's three thesis trials (15-s holds),
compression and both shears at the eight levels, in this process on one core (``run_local``).  The
reference: one block of K parameters by central differences of run_trial (2 runs per parameter and
trial, the model rebuilt for each), in this process on one core; its seconds per parameter times the
number of parameters is the time the thesis's method would take on one core (and divided by the
workers of a cluster).

    python scripts/bench_sensitivity.py [--block 4] [--quick] [--json]
"""

from __future__ import annotations

import argparse
import json
import subprocess
import time
from pathlib import Path

from threadpoolctl import threadpool_limits

from cspine_pin.sensitivity.cases import model_key, thesis_sources
from cspine_pin.sensitivity.reference import block_derivatives
from cspine_pin.sensitivity.study import run_local, sample_parameters


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    parser.add_argument("--block", type=int, default=4, help="parameters of the reference block timed")
    parser.add_argument("--quick", action="store_true", help="1-s holds (a smoke run)")
    parser.add_argument("--json", action="store_true")
    args = parser.parse_args()
    with threadpool_limits(limits=1):
        t0 = time.perf_counter()
        sources = thesis_sources(quick=args.quick)
        key = model_key(sources)
        table = key.perturber().table
        setup_s = time.perf_counter() - t0
        t0 = time.perf_counter()
        run_local(key, sources)
        local_s = time.perf_counter() - t0
        block = list(sample_parameters(table, 1, seed=4)[:: max(1, 24 // args.block)][: args.block])
        t0 = time.perf_counter()
        block_derivatives(key, sources, block)
        block_s = time.perf_counter() - t0
    per_parameter = block_s / len(block)
    commit = subprocess.run(["git", "rev-parse", "--short", "HEAD"], capture_output=True, text=True,
                            cwd=Path(__file__).parent).stdout.strip()
    out = {"date": time.strftime("%Y-%m-%d %H:%M UTC", time.gmtime()), "commit": commit, "quick": args.quick,
           "parameters": len(table), "trials": [s.name for s in sources], "outputs": 24,
           "setup_s": setup_s, "local_s": local_s,
           "reference_block_parameters": len(block), "reference_block_s": block_s,
           "reference_s_per_parameter": per_parameter,
           "reference_all_h_one_core": per_parameter * len(table) / 3600.0,
           "speedup": per_parameter * len(table) / local_s}
    if args.json:
        print(json.dumps(out, indent=1))
        return
    print(f"{out['date']}, commit {commit}: {len(table)} parameters x 24 outputs x {len(sources)} trials")
    print(f"local analysis: {local_s:.1f} s (setup {setup_s:.1f} s)")
    print(f"reference: {len(block)} parameters in {block_s:.1f} s = {per_parameter:.2f} s per parameter -> "
          f"{out['reference_all_h_one_core']:.1f} h for all on one core ({out['speedup']:.0f}x the local analysis)")


if __name__ == "__main__":
    main()
