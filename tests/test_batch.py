"""Batch processing (cspine_pin.study.batch, `cspine batch`): outputs equal run_trial's, one failing trial
never stops the others, reruns do only what is missing, a killed batch loses no finished trial, a
bad manifest names its line and column.

The cohort is a few short synthetic trials (1-2 s at 50 Hz, C3D and CSV) with the default undriven
rule, 2 % MVE (with the thesis's passive rule no frame balances: test_pipeline.py).  Most runs are in
this process (``workers=0``); one uses a LocalCluster of 2 workers, one kills a `cspine batch`
subprocess mid-run.
"""

import json
import os
import re
import shutil
import signal
import subprocess
import sys
import threading
import time
from concurrent.futures import ThreadPoolExecutor
from pathlib import Path

import numpy as np
import pandas as pd
import psutil
import pytest
import xarray as xr

from cspine_pin import InvalidInputError
from cspine_pin.io.manifest import MANIFEST_COLUMNS, read_manifest
from cspine_pin.study.batch import SUMMARY_COLUMNS, run_batch, subject
from cspine_pin.study.batch_outputs import LOCK_FILE, locked
from cspine_pin.study.benchmark import ONE_THREAD_ENV, bench_trial
from cspine_pin.cli import main
from cspine_pin.io import read_trial_csv, trial_from_c3d, write_trial_c3d
from cspine_pin.pipeline import NeckEvaluator, run_trial
from cspine_pin.io.trial import Subject

from conftest import build
from test_pipeline import motion_angles, normalised_emg, still_trial

DEFAULT_UNDRIVEN: dict = {}                     # run_trial's own default rule
ROOT = Path(__file__).resolve().parents[1]
HEADER = "trial,c3d,angles,emg,emg_units,angles_rate,percentile,sex,undriven_value,hold_start_s,hold_end_s,posture,repetition,site"


@pytest.fixture(scope="module")
def cohort(tmp_path_factory):
    """Four trials and their manifest: C3D still (helmet none), C3D flexed with the hOnly helmet in
    the file and a hold window, CSV with headers (a 25th-percentile woman), headerless thesis CSV
    with its own undriven value.  Returns (manifest path, {trial: expected Trial, settings})."""
    d = tmp_path_factory.mktemp("cohort")
    neutral = still_trial(50, name="neutral")
    flexed = still_trial(60, angles=(20.0, 0.0, 0.0), helmet="hOnly")
    write_trial_c3d(d / "neutral.c3d", neutral)
    write_trial_c3d(d / "flexed.c3d", flexed)
    n = 75
    angles = motion_angles(n)
    emg = normalised_emg(n)
    pd.DataFrame(angles, columns=["flexion", "lateral_bending", "axial_rotation"]).to_csv(d / "moving_angles.csv",
                                                                                        index=False)
    pd.DataFrame(emg.samples, columns=list(emg.channels)).to_csv(d / "moving_emg.csv", index=False)
    np.savetxt(d / "thesis_angles.csv", angles[:50, [1, 2, 0]], delimiter=",", fmt="%.9g")
    np.savetxt(d / "thesis_emg.csv", emg.samples[: 50 * 30], delimiter=",", fmt="%.9g")
    (d / "cohort.csv").write_text(f"""{HEADER}
# still trials from C3D; the flexed one carries its helmet in the file
s01_neutral_1,neutral.c3d,,,,,,,,,,neutral,1,lab A
s01_flexed_1,flexed.c3d,,,,,,,,0.2,0.8,flexed,1,lab A
s02_moving_1,,moving_angles.csv,moving_emg.csv,fraction,,25,female,,,,moving,1,lab B
s02_thesis_2,,thesis_angles.csv,thesis_emg.csv,fraction,50,,,0.05,,,moving,2,lab B
""")
    return d / "cohort.csv"


def expected_results(manifest):
    """run_trial on each trial read independently of the batch: {trial: (TrialResult, window)}."""
    d = manifest.parent
    units = dict(emg_units="fraction_mve")
    trials = {
        "s01_neutral_1": (trial_from_c3d(d / "neutral.c3d"), DEFAULT_UNDRIVEN, None),
        "s01_flexed_1": (trial_from_c3d(d / "flexed.c3d"), DEFAULT_UNDRIVEN, (0.2, 0.8)),
        "s02_moving_1": (read_trial_csv(d / "moving_angles.csv", d / "moving_emg.csv", subject=Subject(25, "female"),
                                        **units), DEFAULT_UNDRIVEN, None),
        "s02_thesis_2": (read_trial_csv(d / "thesis_angles.csv", d / "thesis_emg.csv", angles_rate=50, **units),
                         dict(undriven="constant", undriven_value=0.05), None),
    }
    out = {}
    for name, (trial, undriven, window) in trials.items():
        model = build(trial.subject.percentile, trial.subject.sex, trial.helmet)
        out[name] = (run_trial(model, trial, **undriven), window)
    return out


def mtimes(out):
    return {p.parent.name: p.stat().st_mtime_ns for p in (out / "trials").glob("*/trial.json")}


def statuses(out):
    return dict(pd.read_csv(out / "batch.csv", keep_default_na=False)[["trial", "status"]].values)


def check_complete(out, trial, frames=None):
    """A finished trial's directory is whole: readable NetCDF, its summary, trial.json saying done."""
    d = out / "trials" / trial
    record = json.loads((d / "trial.json").read_text())
    assert record["status"] == "done" and record["error"] == ""
    with xr.open_dataset(d / "result.nc") as ds:
        ds.load()
    assert ds.sizes["time"] == (frames or record["frames"]) and ds.attrs["trial"] == trial
    summary = pd.read_csv(d / "summary.csv")
    assert list(summary.columns) == list(SUMMARY_COLUMNS) and len(summary) == 8
    return ds


# --- the whole cohort ------------------------------------------------------------------------------
def test_every_trial_is_done_and_equals_run_trial(cohort, tmp_path):
    out = tmp_path / "out"
    result = run_batch(cohort, out, workers=0)
    assert result.ok and result.failed == [] and result.skipped == []
    assert result.done == ["s01_neutral_1", "s01_flexed_1", "s02_moving_1", "s02_thesis_2"]
    assert "4 trials" in repr(result) and "4 done" in repr(result)
    assert statuses(out) == dict.fromkeys(result.done, "done")
    expected = expected_results(cohort)
    for name, (reference, window) in expected.items():
        ds = check_complete(out, name)
        ref = reference.dataset
        assert ds["solved"].all() and ds.attrs["helmet"] == ref.attrs["helmet"]
        for var in ("joint_load_N", "gain", "emg_force_N", "net_force_N"):     # float32 on disk (netcdf_encoding)
            np.testing.assert_allclose(ds[var].values, ref[var].values, rtol=2e-7, atol=4e-6, err_msg=var)
        np.testing.assert_allclose(ds["max_moment_residual_Nm"].values, ref["max_moment_residual_Nm"].values,
                                   rtol=1e-10, atol=1e-12)
        summary = pd.read_csv(out / "trials" / name / "summary.csv")
        pd.testing.assert_frame_equal(summary, reference.summary(window=window)[list(SUMMARY_COLUMNS)],
                                      check_exact=False, rtol=1e-10)
    assert expected["s01_flexed_1"][0].dataset.attrs["helmet"] == "hOnly"
    # the combined summary: trial, conditions in the manifest's order (helmet first: not a column), loads
    combined = pd.read_csv(out / "summary.csv")
    assert list(combined.columns) == ["trial", "helmet", "percentile", "sex", "posture", "repetition", "site",
                                      *SUMMARY_COLUMNS]
    assert len(combined) == 4 * 8 and list(combined["trial"].unique()) == result.done
    flexed = combined[combined["trial"] == "s01_flexed_1"]
    assert set(flexed["helmet"]) == {"hOnly"} and set(flexed["posture"]) == {"flexed"}
    assert set(combined[combined["trial"] == "s02_moving_1"]["sex"]) == {"female"}
    pd.testing.assert_frame_equal(result.summary.reset_index(drop=True), combined, check_dtype=False)
    assert result.summary["repetition"].dtype.kind == "i" and pd.api.types.is_string_dtype(result.summary["site"])
    assert not [p for p in (out / "trials").iterdir() if p.name.startswith(".")]


def test_local_cluster_of_two_workers_gives_the_same_results(cohort, tmp_path):
    out = tmp_path / "out"
    result = run_batch(cohort, out, workers=2)
    assert result.ok and sorted(result.done) == sorted(["s01_neutral_1", "s01_flexed_1", "s02_moving_1",
                                                        "s02_thesis_2"])
    pids = {json.loads((out / "trials" / t / "trial.json").read_text())["pid"] for t in result.done}
    assert os.getpid() not in pids and len(pids) <= 2
    for name, (reference, _) in expected_results(cohort).items():
        ds = check_complete(out, name)
        np.testing.assert_allclose(ds["joint_load_N"].values, reference.dataset["joint_load_N"].values, rtol=2e-7,
                                   atol=4e-6)


def test_a_running_scheduler_by_address(cohort, tmp_path):
    from distributed import LocalCluster

    # a scheduler with one in-process worker of 2 threads: quick to start, the address path all the same, and
    # two trials at once in one process (models built one at a time: xacro is not thread-safe)
    with LocalCluster(n_workers=1, threads_per_worker=2, processes=False, dashboard_address=None) as cluster:
        result = run_batch(cohort, tmp_path / "out", scheduler=cluster.scheduler_address)
        assert result.ok and len(result.done) == 4
        assert not cluster.scheduler.tasks          # nothing left on the shared scheduler
    for name in result.done:
        check_complete(tmp_path / "out", name)


# --- failures ----------------------------------------------------------------------------------------
def test_trials_of_one_subject_in_threads_at_once_equal_each_alone():
    """A worker's threads share a subject's model and anatomy (descriptions, built once); each trial
    runs on its own NeckEvaluator, so trials at once give what each gives alone."""
    neck, anatomy = subject(50, "male", "none")
    assert subject(50.0, "male", "none")[1] is anatomy
    trials = [bench_trial(n) for n in (40, 55, 70, 85)]

    def run(trial):
        return run_trial(neck, trial, evaluator=NeckEvaluator(neck, anatomy)).dataset["joint_load_N"].values

    alone = [run(t) for t in trials]
    with ThreadPoolExecutor(4) as pool:
        together = list(pool.map(run, trials * 2))
    for got, want in zip(together, alone * 2):
        np.testing.assert_array_equal(got, want)


def test_a_corrupt_file_fails_its_trial_only_and_the_cli_exits_1(cohort, tmp_path, capsys):
    d = cohort.parent
    garbage = np.random.default_rng(0).bytes(4096)       # the same bytes every run; no C3D signature
    assert garbage[1] != 0x50
    (tmp_path / "garbage.c3d").write_bytes(garbage)
    angles = np.loadtxt(d / "thesis_angles.csv", delimiter=",")
    angles[7, 2] = np.nan
    np.savetxt(tmp_path / "nan_angles.csv", angles, delimiter=",", fmt="%.9g")
    manifest = tmp_path / "m.csv"
    manifest.write_text(f"""trial,c3d,angles,emg,emg_units,hold_end_s,posture
good_1,{d / 'neutral.c3d'},,,,,neutral
corrupt,garbage.c3d,,,,,neutral
nan_angles,,nan_angles.csv,{d / 'thesis_emg.csv'},fraction,,moving
late_hold,{d / 'neutral.c3d'},,,,5.0,neutral
good_2,,{d / 'thesis_angles.csv'},{d / 'thesis_emg.csv'},fraction,,moving
""")
    out = tmp_path / "out"
    assert main(["batch", str(manifest), "--out", str(out), "--workers", "0"]) == 1
    captured = capsys.readouterr()
    assert "5 trials: 0 already done, 5 to run" in captured.out and "2 done, 0 skipped, 3 failed" in captured.out
    err = captured.err.strip().splitlines()
    assert len(err) == 3 and all(line.startswith("cspine batch: ") for line in err)
    status = pd.read_csv(out / "batch.csv", keep_default_na=False).set_index("trial")
    assert list(status["status"]) == ["done", "failed", "failed", "failed", "done"]
    errors = status["error"]
    assert errors["corrupt"].startswith("InvalidInputError: ") and "garbage.c3d: not a C3D file" in errors["corrupt"]
    assert "nan_angles.csv line 8: non-finite angle (frame 7" in errors["nan_angles"]
    assert "hold_end_s: the hold 0-5 s reaches beyond the trial (0-0.98 s)" in errors["late_hold"]
    for trial in ("corrupt", "nan_angles", "late_hold"):
        d_trial = out / "trials" / trial
        assert sorted(p.name for p in d_trial.iterdir()) == ["error.txt", "trial.json"]
        text = (d_trial / "error.txt").read_text()
        assert text.startswith(errors[trial]) and "Traceback" in text
        assert any(trial in line and errors[trial] in line for line in err)
    for trial in ("good_1", "good_2"):
        check_complete(out, trial)
    assert list(pd.read_csv(out / "summary.csv")["trial"].unique()) == ["good_1", "good_2"]
    # fixed, a rerun retries the failed trials only
    before = mtimes(out)
    (tmp_path / "garbage.c3d").write_bytes((d / "neutral.c3d").read_bytes())
    result = run_batch(manifest, out, workers=0)
    assert result.skipped == ["good_1", "good_2"] and result.done == ["corrupt"]
    assert sorted(result.failed) == ["late_hold", "nan_angles"] and "non-finite" in result.errors["nan_angles"]
    after = mtimes(out)
    assert {t: after[t] for t in ("good_1", "good_2")} == {t: before[t] for t in ("good_1", "good_2")}
    assert sorted(p.name for p in (out / "trials" / "corrupt").iterdir()) == ["result.nc", "summary.csv",
                                                                                "trial.json"]


def test_a_rerun_skips_what_is_done_and_redoes_what_is_missing_or_changed(cohort, tmp_path):
    out = tmp_path / "out"
    run_batch(cohort, out, workers=0)
    first = mtimes(out)
    again = run_batch(cohort, out, workers=0)
    assert again.done == [] and len(again.skipped) == 4 and mtimes(out) == first
    assert set(statuses(out).values()) == {"skipped"}
    assert len(again.summary) == 32 and set(again.status["solved_fraction"]) == {1.0}
    # one trial's outputs deleted, another's row changed, a third's file touched
    shutil.rmtree(out / "trials" / "s01_neutral_1")
    manifest = cohort.parent / "cohort_changed.csv"
    manifest.write_text(cohort.read_text().replace(",0.05,", ",0.04,"))
    emg = cohort.parent / "moving_emg.csv"
    os.utime(emg, ns=(emg.stat().st_atime_ns, emg.stat().st_mtime_ns + 10**9))
    counts = {}
    rerun = run_batch(manifest, out, workers=0, on_start=counts.update)
    assert rerun.done == ["s01_neutral_1", "s02_moving_1", "s02_thesis_2"] and rerun.skipped == ["s01_flexed_1"]
    assert counts == {"trials": 4, "skipped": 1, "new": 1, "failed": 0, "changed": 2, "forced": 0, "corrupt": 0}
    assert mtimes(out)["s01_flexed_1"] == first["s01_flexed_1"]
    record = json.loads((out / "trials" / "s02_thesis_2" / "trial.json").read_text())
    assert record["undriven_value"] == 0.04
    # batch-wide settings are part of a trial's fingerprint too; --force redoes everything
    assert len(run_batch(manifest, out, workers=0, undriven="constant", undriven_value=0.03).done) == 3
    assert len(run_batch(manifest, out, workers=0, force=True, undriven="constant", undriven_value=0.03).done) == 4


def c3d_cohort(directory, n_trials, frames):
    """``n_trials`` C3D trials t0, t1, ... of ``frames`` frames and their manifest in ``directory``."""
    for i in range(n_trials):
        write_trial_c3d(directory / f"t{i}.c3d", bench_trial(frames))
    manifest = directory / "m.csv"
    manifest.write_text("trial,c3d\n" + "".join(f"t{i},t{i}.c3d\n" for i in range(n_trials)))
    return manifest


def finished_records(out: Path) -> list[Path]:
    """trial.json of the trials written so far; the hidden ``.<trial>.tmp-*`` directories of trials
    still being written (renamed into place when complete) do not count: pathlib's ``*`` matches them."""
    return [r for r in out.glob("trials/*/trial.json") if not r.parent.name.startswith(".")]


def test_a_killed_batch_loses_no_finished_trial_and_the_rerun_does_only_the_rest(tmp_path):
    n_trials, frames = 6, 150
    manifest = c3d_cohort(tmp_path, n_trials, frames)
    out = tmp_path / "out"
    proc = subprocess.Popen([sys.executable, "-m", "cspine_pin.cli", "batch", str(manifest), "--out", str(out),
                             "--workers", "1"], start_new_session=True,
                            env={**os.environ, **ONE_THREAD_ENV}, stdout=subprocess.PIPE, stderr=subprocess.PIPE)
    deadline = time.monotonic() + 120
    while not finished_records(out):
        assert proc.poll() is None, proc.communicate()
        assert time.monotonic() < deadline, "no trial finished within 120 s"
        time.sleep(0.01)
    os.killpg(proc.pid, signal.SIGKILL)            # the client, the nanny and the worker at once
    proc.wait()
    deadline = time.monotonic() + 10
    while [p for p in psutil.process_iter(["status"]) if _in_group(p, proc.pid)]:
        assert time.monotonic() < deadline, "processes of the killed batch survive"
        time.sleep(0.1)
    finished = sorted(p.name for p in (out / "trials").iterdir() if not p.name.startswith("."))
    assert 1 <= len(finished) < n_trials, finished
    for trial in finished:
        check_complete(out, trial, frames)
    before = mtimes(out)
    result = run_batch(manifest, out, workers=0)
    assert result.ok and result.skipped == finished
    assert sorted(result.done) == sorted(set(f"t{i}" for i in range(n_trials)) - set(finished))
    assert {t: mtimes(out)[t] for t in finished} == before
    assert not [p for p in (out / "trials").iterdir() if p.name.startswith(".")]     # leftovers removed
    for i in range(n_trials):
        check_complete(out, f"t{i}", frames)


def test_a_killed_worker_loses_no_finished_trial_and_its_trial_runs_again(tmp_path):
    n_trials, frames = 4, 150
    manifest = c3d_cohort(tmp_path, n_trials, frames)
    out = tmp_path / "out"
    killed = []

    def kill_the_worker_after_its_first_trial():
        deadline = time.monotonic() + 120
        while not (records := finished_records(out)) and time.monotonic() < deadline:
            time.sleep(0.01)
        if records:
            pid = json.loads(records[0].read_text())["pid"]
            os.kill(pid, signal.SIGKILL)            # its nanny starts another; the scheduler reruns its task
            killed.append((records[0].parent.name, pid, records[0].stat().st_mtime_ns))

    killer = threading.Thread(target=kill_the_worker_after_its_first_trial, daemon=True)
    killer.start()
    result = run_batch(manifest, out, workers=1)
    killer.join()
    ((first, pid, mtime),) = killed
    assert result.ok and len(result.done) == n_trials
    pids = {json.loads((out / "trials" / f"t{i}" / "trial.json").read_text())["pid"] for i in range(n_trials)}
    assert pid in pids and len(pids) == 2, "the trials after the kill ran on the worker's replacement"
    assert (out / "trials" / first / "trial.json").stat().st_mtime_ns == mtime
    for i in range(n_trials):
        check_complete(out, f"t{i}", frames)


def _in_group(process, pgid):
    try:
        return os.getpgid(process.pid) == pgid and process.info["status"] != psutil.STATUS_ZOMBIE
    except (ProcessLookupError, psutil.Error):
        return False


def test_two_batches_cannot_write_one_directory(cohort, tmp_path):
    out = tmp_path / "out"
    out.mkdir()
    with locked(out):
        with pytest.raises(InvalidInputError, match="another cspine batch is writing"):
            run_batch(cohort, out, workers=0)
    assert sorted(p.name for p in out.iterdir()) == [LOCK_FILE]


# --- the manifest ----------------------------------------------------------------------------------
BAD_MANIFESTS = {
    # case: (header, row, the field's words)
    "no trial column": ("c3d,posture", "neutral.c3d,neutral", "line 1, column trial"),
    "duplicate id": ("trial,c3d", "a,neutral.c3d\nA,neutral.c3d", "line 3, column trial"),
    "unsafe id": ("trial,c3d", "../up,neutral.c3d", "line 2, column trial"),
    "unknown helmet": ("trial,c3d,helmet", "a,neutral.c3d,HGU-56", "line 2 (trial a), column helmet"),
    "missing file": ("trial,c3d", "a,neutral.c3d\nb,nope.c3d", "line 3 (trial b), column c3d"),
    "c3d and angles": ("trial,c3d,angles,emg", "a,neutral.c3d,thesis_angles.csv,thesis_emg.csv",
                       "line 2 (trial a), column angles"),
    "no kinematics": ("trial,c3d,posture", "a,,neutral", "line 2 (trial a), column c3d"),
    "not a number": ("trial,c3d,hold_start_s", "a,neutral.c3d,soon", "line 2 (trial a), column hold_start_s"),
    "misspelt option": ("trial,c3d,angle_rate", "a,neutral.c3d,50", "line 1, column angle_rate"),
    "commas in a list": ("trial,angles,emg,exclude_channels", 'a,thesis_angles.csv,thesis_emg.csv,"L_UT,R_UT"',
                         "line 2 (trial a), column exclude_channels"),
    "value with passive": ("trial,c3d,undriven,undriven_value", "a,neutral.c3d,passive,0.02",
                           "line 2 (trial a), column undriven_value"),
    "EMG needed": ("trial,angles", "a,thesis_angles.csv", "line 2 (trial a), column emg"),
    "too many cells": ("trial,c3d", "a,neutral.c3d,extra", "line 2"),
    "a load cell": ("trial,c3d,force", "a,neutral.c3d,neutral.c3d", "line 1, column force"),
}


@pytest.mark.parametrize("case", list(BAD_MANIFESTS))
def test_a_bad_manifest_names_its_line_and_column_and_nothing_runs(cohort, tmp_path, capsys, case):
    header, rows, field = BAD_MANIFESTS[case]
    manifest = cohort.parent / f"bad_{re.sub(r'[^a-z]', '_', case)}.csv"
    manifest.write_text(f"{header}\n{rows}\n")
    out = tmp_path / "out"
    with pytest.raises(InvalidInputError) as exc:
        run_batch(manifest, out, workers=0)
    assert exc.value.field == f"{manifest.name} {field}", exc.value
    assert not out.exists()
    assert main(["batch", str(manifest), "--out", str(out)]) == 2
    err = capsys.readouterr().err.strip()
    assert len(err.splitlines()) == 1 and err.startswith("cspine batch: error: ") and field in err
    assert not out.exists()


def test_manifest_reading(cohort):
    m = read_manifest(cohort)
    assert len(m) == 4 and m.condition_columns == ("helmet", "percentile", "sex", "posture", "repetition", "site")
    spec = m.trials[2]
    assert spec.trial == "s02_moving_1" and spec.line == 5 and spec.angles == cohort.parent / "moving_angles.csv"
    assert spec.percentile == 25.0 and spec.sex == "female" and spec.emg_units == "fraction"
    assert spec.conditions == {"percentile": "25", "sex": "female", "posture": "moving", "repetition": "1",
                               "site": "lab B"}
    assert m.trials[1].window == (0.2, 0.8) and m.trials[0].window is None
    assert m.trials[3].undriven_value == 0.05 and m.trials[3].angles_rate == 50.0
    assert "4 trials" in repr(m) and "s01_neutral_1" in repr(m.trials[0])


def test_the_manifest_document_describes_every_column():
    text = (ROOT / "docs" / "manifest.md").read_text()
    missing = [c for c in MANIFEST_COLUMNS if f"`{c}`" not in text]
    assert not missing, f"docs/manifest.md does not describe {missing}"


def test_workers_and_scheduler_exclude_each_other(cohort, tmp_path, capsys):
    with pytest.raises(InvalidInputError, match="workers"):
        run_batch(cohort, tmp_path / "out", workers=2, scheduler="tcp://127.0.0.1:1")
    assert main(["batch", str(cohort), "--out", str(tmp_path / "out"), "--workers", "-1"]) == 2
    assert "workers" in capsys.readouterr().err


def test_results_made_with_other_model_data_are_recomputed_not_reused(cohort, tmp_path, monkeypatch):
    """A new passive calibration (or any change to models/) changes every load: a rerun must redo the
    trials, and each result says which data and passive tissues made it."""
    from cspine_pin import resources
    import cspine_pin.study.batch as batch_module
    out = tmp_path / "out"
    run_batch(cohort, out, workers=0)
    ds = xr.open_dataset(next((out / "trials").glob("*/result.nc")))
    assert ds.attrs["passive_tissues"] == "calibrated"
    assert ds.attrs["model_data_digest"] == resources.model_data_digest() and len(ds.attrs["model_data_digest"]) == 16
    ds.close()
    assert run_batch(cohort, out, workers=0).done == []
    monkeypatch.setattr(batch_module, "model_data_digest", lambda: "0" * 16)
    assert len(run_batch(cohort, out, workers=0).done) == 4
