"""Benchmark: batch throughput on a LocalCluster of 1 worker against 2 (and more).

    python scripts/bench_batch.py [--trials N] [--seconds S] [--workers 1,2] [--repeat R] [--dir DIR] [--json]

N synthetic trials (benchmark.bench_trial: a slow head movement with normalised EMG on the ten thesis
channels, S seconds at 50 Hz, written as C3D files) run through run_batch on a fresh
LocalCluster for each worker count (batch.local_client, as run_batch makes it), undriven muscles at
2 % MVE (every frame solved).  The
throughput (trials/s) is timed from submission to the last trial written, on workers that have
already built the model (warm_up on each, as they are after their first trial of a subject);
the cold figure adds starting the cluster and building the model.  The ratio of each count's
throughput to that of 1 worker (or of the first count) is the figure of issue 6 (target: 2 workers >= 1.6x 1).  The
machine's load average is printed too: other processes on the cores lower the ratio; ``--repeat``
times each count R times in turn and reports the medians.
"""

from __future__ import annotations

import argparse
import json
import os
import shutil
import statistics
import sys
import tempfile
import time
from pathlib import Path

os.environ.update({"OMP_NUM_THREADS": "1", "OPENBLAS_NUM_THREADS": "1", "MKL_NUM_THREADS": "1"})

from cspine_pin.study.batch import local_client, run_batch, warm_up  # noqa: E402
from cspine_pin.study.benchmark import BENCH_UNDRIVEN, bench_trial  # noqa: E402
from cspine_pin.io import write_trial_c3d  # noqa: E402

RATE_HZ = 50.0


def write_cohort(directory: Path, trials: int, seconds: float) -> Path:
    """``trials`` C3D files and their manifest in ``directory``; returns the manifest."""
    frames = max(int(round(seconds * RATE_HZ)), 6)
    trial = bench_trial(frames, RATE_HZ)
    rows = ["trial,c3d,repetition"]
    for i in range(trials):
        write_trial_c3d(directory / f"trial_{i:03d}.c3d", trial)
        rows.append(f"trial_{i:03d},trial_{i:03d}.c3d,{i + 1}")
    manifest = directory / "manifest.csv"
    manifest.write_text("\n".join(rows) + "\n")
    return manifest


def time_batch(manifest: Path, out: Path, workers: int) -> dict:
    """Seconds of one batch on a fresh LocalCluster of ``workers`` processes, warm and cold."""
    rule, value = BENCH_UNDRIVEN
    shutil.rmtree(out, ignore_errors=True)
    cold = time.perf_counter()
    if workers == 0:                    # the reference: this process, no Dask
        warm_up()
        start = time.perf_counter()
        result = run_batch(manifest, out, workers=0, undriven=rule, undriven_value=value)
        end = time.perf_counter()
    else:
        with local_client(workers) as client:
            client.wait_for_workers(workers)
            client.run(warm_up)
            start = time.perf_counter()
            result = run_batch(manifest, out, scheduler=client, undriven=rule, undriven_value=value)
            end = time.perf_counter()
    if result.failed:
        raise RuntimeError(f"benchmark trials failed: {result.errors}")
    n = len(result.done)
    frames = int(sum(json.loads((out / "trials" / t / "trial.json").read_text())["frames"] for t in result.done))
    return {"workers": workers, "trials": n, "seconds": end - start, "cold_seconds": end - cold,
            "trials_per_s": n / (end - start), "frames_per_s": frames / (end - start),
            "cold_trials_per_s": n / (end - cold), "solved_fraction": float(result.status["solved_fraction"].min())}


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--trials", type=int, default=8, help="trials in the cohort (default 8)")
    parser.add_argument("--seconds", type=float, default=21.0, help="length of each trial, s at 50 Hz (default 21, "
                        "a trial of the §4.2.1 protocol)")
    parser.add_argument("--workers", default="1,2", help="worker counts to time, comma-separated (default 1,2; 0: "
                                                        "in this process without Dask, for reference)")
    parser.add_argument("--repeat", type=int, default=1, help="time every count this many times, in turn, and "
                                                              "report the medians (default 1)")
    parser.add_argument("--dir", help="directory for the trials and outputs (default: a temporary one, removed)")
    parser.add_argument("--json", action="store_true", help="print JSON")
    args = parser.parse_args()
    counts = list(dict.fromkeys(int(w) for w in args.workers.split(",")))
    if args.trials < 1 or args.repeat < 1 or any(w < 0 for w in counts):
        parser.error("--trials and --repeat must be at least 1 and the --workers counts at least 0")
    load_before = os.getloadavg()
    timings: dict[int, list[dict]] = {w: [] for w in counts}
    with tempfile.TemporaryDirectory(prefix="bench_batch-", dir=args.dir) as tmp:
        directory = Path(tmp)
        manifest = write_cohort(directory, args.trials, args.seconds)
        for _ in range(args.repeat):
            for w in counts:
                timings[w].append(time_batch(manifest, directory / f"out_{w}", w))
    runs = []
    for w, repeats in timings.items():
        r = min(repeats, key=lambda x: abs(x["trials_per_s"] - statistics.median(y["trials_per_s"] for y in repeats)))
        runs.append({**r, "trials_per_s": statistics.median(x["trials_per_s"] for x in repeats),
                     "frames_per_s": statistics.median(x["frames_per_s"] for x in repeats),
                     "seconds": statistics.median(x["seconds"] for x in repeats),
                     "cold_seconds": statistics.median(x["cold_seconds"] for x in repeats),
                     "trials_per_s_all": [x["trials_per_s"] for x in repeats]})
    base = next((r for r in runs if r["workers"] == 1), runs[0])["trials_per_s"]
    for r in runs:
        r["ratio"] = r["trials_per_s"] / base
    out = {"trials": args.trials, "seconds_per_trial": args.seconds, "frames_per_trial": int(round(args.seconds * RATE_HZ)),
           "repeat": args.repeat, "runs": runs, "cpu_count": os.cpu_count(), "load_average_before": load_before,
           "load_average_after": os.getloadavg()}
    if args.json:
        print(json.dumps(out))
        return
    print(f"{args.trials} trials x {args.seconds:g} s at 50 Hz (emg_assisted, undriven 2 % MVE), "
          f"LocalCluster, 1 thread per worker, {os.cpu_count()} CPUs" + (f"; medians of {args.repeat} runs"
                                                                         if args.repeat > 1 else ""))
    print(f"{'workers':>7s} {'trials/s':>9s} {'frames/s':>9s} {'seconds':>8s} {'ratio':>6s} {'cold s':>7s}  all trials/s")
    for r in runs:
        print(f"{r['workers']:7d} {r['trials_per_s']:9.2f} {r['frames_per_s']:9.0f} {r['seconds']:8.2f} "
              f"{r['ratio']:6.2f} {r['cold_seconds']:7.2f}  " + " ".join(f"{x:.2f}" for x in r["trials_per_s_all"]))
    print("load average (1, 5, 15 min): before " + ", ".join(f"{x:.2f}" for x in load_before)
          + "; after " + ", ".join(f"{x:.2f}" for x in out["load_average_after"]))


if __name__ == "__main__":
    sys.exit(main())
