"""Benchmark: the §3.2.3 EMG pipeline on a 15-s trial, 10 channels at 1500 Hz.

    python scripts/bench_emg.py [--duration-s 15] [--repeats 20] [--json]

Times ``process_emg`` (detrend, rectify, per-channel critically damped low-pass, MVE
normalisation, resampling onto 50 Hz frames) followed by ``map_to_muscles``, best of N repeats
on one core, on synthetic amplitude-modulated noise: once with the MVE peaks precomputed (the
cost per trial: a subject's MVE trials are processed once for all their trials) and once with
three 5-s MVE trials processed alongside.  The target is under 50 ms per trial.
"""

from __future__ import annotations

import argparse
import json
import os
import sys
import time

os.environ.setdefault("OMP_NUM_THREADS", "1")
os.environ.setdefault("OPENBLAS_NUM_THREADS", "1")

import numpy as np  # noqa: E402

from cspine_pin.emg import EmgMap, EmgRecording, map_to_muscles, mve_peaks, process_emg  # noqa: E402

TARGET_MS = 50.0
EMG_RATE_HZ, FRAME_RATE_HZ = 1500.0, 50.0


def synthetic(duration_s: float, channels: tuple[str, ...], seed: int, gain: float = 1.0) -> EmgRecording:
    rng = np.random.default_rng(seed)
    t = np.arange(int(round(duration_s * EMG_RATE_HZ))) / EMG_RATE_HZ
    modulation = 1.0 + 0.8 * np.sin(2 * np.pi * 0.3 * t[:, None] + np.arange(len(channels)))
    return EmgRecording(gain * 0.05 * modulation * rng.standard_normal((len(t), len(channels))), channels, EMG_RATE_HZ)


def best_ms(fn, repeats: int) -> float:
    fn()
    best = np.inf
    for _ in range(repeats):
        start = time.perf_counter()
        fn()
        best = min(best, time.perf_counter() - start)
    return best * 1e3


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--duration-s", type=float, default=15.0)
    parser.add_argument("--repeats", type=int, default=20)
    parser.add_argument("--json", action="store_true")
    args = parser.parse_args(argv)
    emg_map = EmgMap.default()
    channels = emg_map.channels
    muscles = sorted({m for e in emg_map.electrodes.values() for m in e.drives})
    trial = synthetic(args.duration_s, channels, 0)
    mve = [synthetic(5.0, channels, 1 + k, gain=2.0) for k in range(3)]
    frames = np.arange(int(args.duration_s * FRAME_RATE_HZ)) / FRAME_RATE_HZ
    peaks = dict(zip(channels, mve_peaks(mve, channels, emg_map=emg_map)))

    def per_trial() -> None:
        map_to_muscles(process_emg(trial, frames, peaks, emg_map=emg_map), muscles, emg_map=emg_map)

    def with_mve() -> None:
        map_to_muscles(process_emg(trial, frames, mve, emg_map=emg_map), muscles, emg_map=emg_map)

    out = {"duration_s": args.duration_s, "channels": len(channels), "emg_rate_hz": EMG_RATE_HZ,
           "frames": len(frames), "ms_per_trial": best_ms(per_trial, args.repeats),
           "ms_per_trial_with_mve": best_ms(with_mve, args.repeats), "target_ms": TARGET_MS}
    out["meets_target"] = bool(out["ms_per_trial"] < TARGET_MS)
    if args.json:
        print(json.dumps(out))
    else:
        print(f"{out['duration_s']:g}-s trial, {out['channels']} channels at {EMG_RATE_HZ:g} Hz -> {out['frames']} "
              f"frames: {out['ms_per_trial']:.1f} ms per trial with the MVE peaks precomputed, "
              f"{out['ms_per_trial_with_mve']:.1f} ms processing three 5-s MVE trials too "
              f"(target < {TARGET_MS:g} ms: {'met' if out['meets_target'] else 'MISSED'})")
    return 0


if __name__ == "__main__":
    sys.exit(main())
