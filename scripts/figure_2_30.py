"""Figure 2.30: the activation models of §2.3.1 driven by a box function.

    python scripts/figure_2_30.py [--out figure_2_30.png] [--csv] [--rate-hz 1500] [--cutoff-hz 4.0]

A box from 0.5 s to 1.5 s, sampled at ``--rate-hz`` over 3 s.  Each model answers on its own
kind of input (ActivationModel.respond): Winter, Hof, Winters-Stark and Buchanan take the box as
rectified EMG (Buchanan's is first smoothed by its dual-pass Butterworth at 6 Hz, as the thesis
notes), Zajac and OpenSim as the neural excitation u of eq 2.9 and 2.10.  Writes a PNG through
matplotlib when it is installed, else (or with ``--csv``) a CSV of the responses, and prints
each model's 50 % rise and fall times.  All arguments are checked before anything is written.
"""

from __future__ import annotations

import argparse
import os
import sys
import tempfile
from pathlib import Path

import numpy as np

from cspine_pin.emg.activation import ACTIVATION_MODELS, activation_model
from cspine_pin.exceptions import CspinePinError, InvalidInputError

BOX_START_S, BOX_END_S, DURATION_S = 0.5, 1.5, 3.0


def responses(rate_hz: float, cutoff_hz: float) -> tuple[np.ndarray, np.ndarray, dict[str, np.ndarray]]:
    """(time_s, box, {model: response}) of every model of :data:`ACTIVATION_MODELS`."""
    t = np.arange(int(round(DURATION_S * rate_hz))) / rate_hz
    box = ((t >= BOX_START_S) & (t < BOX_END_S)).astype(float)
    return t, box, {name: activation_model(name).respond(box, rate_hz, cutoff_hz) for name in ACTIVATION_MODELS}


def crossing_s(t: np.ndarray, y: np.ndarray, level: float, after_s: float, rising: bool) -> float:
    """First time after ``after_s`` that ``y`` crosses ``level`` upwards (or downwards)."""
    mask = (t >= after_s) & ((y >= level) if rising else (y <= level))
    return float(t[np.argmax(mask)]) if mask.any() else float("nan")


def _atomic(path: Path, write) -> None:
    path.parent.mkdir(parents=True, exist_ok=True)
    fd, tmp = tempfile.mkstemp(dir=path.parent, prefix=f".{path.name}.", suffix=path.suffix)
    os.close(fd)
    try:
        write(tmp)
        umask = os.umask(0)
        os.umask(umask)
        os.chmod(tmp, 0o666 & ~umask)
        os.replace(tmp, path)
    except BaseException:
        Path(tmp).unlink(missing_ok=True)
        raise


def write_csv(path: Path, t: np.ndarray, box: np.ndarray, out: dict[str, np.ndarray]) -> None:
    header = ",".join(["time_s", "box"] + list(out))
    table = np.column_stack([t, box] + list(out.values()))
    _atomic(path, lambda tmp: np.savetxt(tmp, table, delimiter=",", header=header, comments="", fmt="%.6g"))


def write_png(path: Path, t: np.ndarray, box: np.ndarray, out: dict[str, np.ndarray]) -> None:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, (top, bottom) = plt.subplots(2, 1, figsize=(7, 6), sharex=True)
    for ax, names in ((top, [n for n in out if n != "buchanan"]), (bottom, ["buchanan"])):
        ax.plot(t, box, color="0.6", lw=1, label="box input")
        for name in names:
            ax.plot(t, out[name], lw=1.5, label=name.replace("_", "-"))
        ax.set_ylabel("activation")
        ax.legend(loc="upper right", fontsize=8)
        ax.set_ylim(-0.05, 1.1)
    bottom.set_xlabel("time (s)")
    top.set_title("Figure 2.30: activation models, box-function input")
    fig.tight_layout()
    _atomic(path, lambda tmp: fig.savefig(tmp, dpi=120, format="png"))
    plt.close(fig)


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--out", default="figure_2_30.png", help="output file (.png, or .csv with --csv)")
    parser.add_argument("--csv", action="store_true", help="write the responses as CSV instead of a PNG")
    parser.add_argument("--rate-hz", type=float, default=1500.0)
    parser.add_argument("--cutoff-hz", type=float, default=4.0, help="Winter's cut-off (40 ms EMD)")
    args = parser.parse_args(argv)
    try:
        if not (np.isfinite(args.rate_hz) and args.rate_hz >= 100):
            raise InvalidInputError("--rate-hz", f"need at least 100 Hz to resolve the models, got {args.rate_hz:g}")
        t, box, out = responses(args.rate_hz, args.cutoff_hz)
        use_csv = args.csv
        if not use_csv:
            try:
                import matplotlib  # noqa: F401
            except ImportError:
                use_csv = True
        path = Path(args.out)
        if use_csv and path.suffix.lower() == ".png":
            path = path.with_suffix(".csv")
        (write_csv if use_csv else write_png)(path, t, box, out)
    except CspinePinError as exc:
        print(f"error: {exc}", file=sys.stderr)
        return 2
    for name, y in out.items():
        rise = crossing_s(t, y, 0.5, BOX_START_S, True) - BOX_START_S
        fall = crossing_s(t, y, 0.5, BOX_END_S, False) - BOX_END_S
        print(f"{name:14s} 50 % rise {1e3 * rise:6.1f} ms, 50 % fall {1e3 * fall:6.1f} ms, peak {y.max():.3f}")
    print(f"wrote {path}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
