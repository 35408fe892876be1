"""Whole sweeps: the files they write, resuming after a stop or a kill, and the summary."""

from __future__ import annotations

import json
import os
import re
import shutil
import signal
import subprocess
import sys
import time
from pathlib import Path

import pytest

from famsim.cli import main
from famsim.experiments.run import run_metrics
from famsim.sweep import load_sweep, read_table, run_sweep
from famsim.sweep.execute import expand, make_context, simulate_case
from famsim.sweep.journal import JOURNAL_NAME

HERE = Path(__file__).parent
SMALL = HERE / "small_sweep.toml"
MAIN = HERE / "data" / "small_sweep_main.json"


@pytest.fixture(scope="module")
def finished(tmp_path_factory):  # noqa: ANN001, ANN201
    out = tmp_path_factory.mktemp("sweep")
    spec = load_sweep(SMALL)
    return spec, out, run_sweep(spec, out, workers=2, progress=False)


def test_a_sweep_writes_its_table_summary_and_figures(finished):  # noqa: ANN001
    spec, out, outcome = finished
    for name in (
        "runs.parquet",
        "summary.json",
        "error_distributions.png",
        "tolerance.png",
        "worst_case.png",
        JOURNAL_NAME,
    ):
        assert (out / name).stat().st_size > 0, name
    rows = read_table(out / "runs.parquet")
    assert [row["run_id"] for row in rows] == list(range(spec.run_count))
    assert outcome.ran == spec.run_count and outcome.resumed == 0
    summary = json.loads((out / "summary.json").read_text())
    assert summary["runs"] == summary["recorded"] == spec.run_count
    assert sum(group["runs"] for group in summary["groups"]) == spec.run_count
    for group in summary["groups"]:
        chosen = [r for r in rows if r["law"] == group["law"] and r["scenario"] == group["scenario"]]
        assert group["in_tolerance"] == sum(r["in_tolerance"] for r in chosen)
        rms = sorted(r["rms_error_m"] for r in chosen if r["status"] == "success")
        assert group["rms_error_m"]["max"] == rms[-1]
    assert summary["units"]["plant.tube.stiffness"] == "N/m"
    assert summary["units"]["rms_error_m"] == "m"


def test_the_journal_table_and_summary_are_mains_to_the_last_bit(finished):  # noqa: ANN001
    """The small sweep's journal rows, table and summary are exactly what famsim wrote before
    the sweep's own cost per run was cut (controllers made once, resting states and noise
    remembered, plants' typed lists of a remembered type, the metrics' inputs checked once):
    ``data/small_sweep_main.json``, written by main at 1378643 (its ``made_by`` says how). A
    change that moves a run's numbers on purpose writes it again the same way."""
    spec, out, outcome = finished
    reference = json.loads(MAIN.read_text())
    journal = [json.loads(line) for line in (out / JOURNAL_NAME).read_text().splitlines()[1:]]
    assert len(reference["rows"]) == spec.run_count
    assert sorted(journal, key=lambda row: row["run_id"]) == reference["rows"]
    assert read_table(out / "runs.parquet") == reference["rows"]
    # the digest fingerprints the spec and the plant's whole parameter list for resuming, so it
    # changes when famsim's parameters gain a field (load.guide_friction, ...); the numbers may not
    unfingerprinted = re.compile(r'"digest": "[0-9a-f]+"')
    assert unfingerprinted.sub('"digest"', (out / "summary.json").read_text()) == unfingerprinted.sub(
        '"digest"', reference["summary_text"]
    )


def test_each_row_is_the_single_run_of_its_case(finished):  # noqa: ANN001
    spec, out, outcome = finished
    cases = expand(spec)
    context = make_context(spec, {law.name: law.tuning_start for law in spec.laws})
    for run_id in (0, 5, 17, spec.run_count - 1):
        case = cases[run_id]
        row = outcome.rows[run_id]
        assert row["plant.tube.stiffness"] == dict(case.values)["plant.tube.stiffness"]
        result = simulate_case(context, case)
        metrics = run_metrics(spec.trajectory, result)
        assert row["rms_error_m"] == metrics["rms_error_m"]
        assert row["max_abs_error_m"] == metrics["max_abs_error_m"]


def test_a_varied_field_reaches_the_plant(finished):  # noqa: ANN001
    """Paired runs (same sample, other law or scenario) share the drawn values; different
    samples differ, and so do their errors."""
    spec, out, outcome = finished
    rows = outcome.rows
    same_sample = [r for r in rows if r["sample"] == 0]  # every grid point, law and scenario
    assert {r["point"] for r in same_sample} == {0, 1}
    assert len({r["plant.tube.stiffness"] for r in same_sample}) == 1
    assert len({r["seed"] for r in same_sample}) == 1
    nominal = [r for r in rows if r["law"] == "qsmc" and r["scenario"] == "nominal" and r["point"] == 0]
    assert len({r["plant.tube.stiffness"] for r in nominal}) == spec.samples
    assert len({r["rms_error_m"] for r in nominal}) == spec.samples


def test_uniform_draws_stay_in_their_bounds(finished):  # noqa: ANN001
    spec, out, outcome = finished
    for variation in spec.random_variations:
        values = [r[variation.field] for r in outcome.rows]
        assert min(values) >= variation.low and max(values) <= variation.high


def test_commands_stay_finite_and_saturated_under_the_fault(finished):  # noqa: ANN001
    spec, out, outcome = finished
    completed = [r for r in outcome.rows if r["status"] == "success"]
    assert completed
    assert all(r["command_finite"] and r["command_within_limit"] for r in completed)


def test_a_stopped_sweep_resumes_to_the_same_table(finished, tmp_path):  # noqa: ANN001
    spec, out, outcome = finished
    first = run_sweep(spec, tmp_path, workers=1, progress=False, figures=False, stop_after=10)
    assert first.ran == 10 and not (tmp_path / "runs.parquet").exists()
    second = run_sweep(spec, tmp_path, workers=2, progress=False, figures=False)
    assert second.resumed == 10 and second.ran == spec.run_count - 10
    assert read_table(tmp_path / "runs.parquet") == read_table(out / "runs.parquet")
    third = run_sweep(spec, tmp_path, progress=False, figures=False)
    assert third.ran == 0 and third.resumed == spec.run_count


def test_a_folder_of_another_sweep_is_refused(finished, tmp_path, capsys):  # noqa: ANN001
    spec, out, outcome = finished
    other = tmp_path / "other.toml"
    shutil.copy(HERE / "stand.toml", tmp_path / "stand.toml")
    other.write_text(SMALL.read_text().replace("seed = 7", "seed = 99"))
    journal_before = (out / JOURNAL_NAME).read_bytes()
    assert main(["sweep", str(other), "--out", str(out), "--no-figures"]) == 2
    error = capsys.readouterr().err
    assert "holds runs of another sweep" in error and "--restart" in error and "Traceback" not in error
    assert (out / JOURNAL_NAME).read_bytes() == journal_before


def test_a_malformed_spec_exits_2_before_any_run(tmp_path, capsys):  # noqa: ANN001
    shutil.copy(HERE / "stand.toml", tmp_path / "stand.toml")
    bad = tmp_path / "bad.toml"
    bad.write_text(SMALL.read_text().replace("relative = 0.2", 'relative = "20 %"', 1))
    out = tmp_path / "out"
    assert main(["sweep", str(bad), "--out", str(out)]) == 2
    error = capsys.readouterr().err
    assert "vary[0].relative" in error and "'20 %'" in error and "fraction between 0 and 1" in error
    assert not out.exists()


def _cli(*arguments: str) -> list[str]:
    return [sys.executable, "-m", "famsim.cli", *arguments]


def test_a_killed_sweep_resumes_and_ends_with_the_uninterrupted_table(tmp_path):  # noqa: ANN001
    shutil.copy(HERE / "stand.toml", tmp_path / "stand.toml")
    text = SMALL.read_text().replace("samples = 6", "samples = 30")
    spec_path = tmp_path / "sweep.toml"
    spec_path.write_text(text)
    spec = load_sweep(spec_path)
    killed = tmp_path / "killed"
    process = subprocess.Popen(
        _cli("sweep", str(spec_path), "--out", str(killed), "--workers", "1", "--no-figures"),
        stdout=subprocess.DEVNULL,
        stderr=subprocess.DEVNULL,
    )
    journal = killed / JOURNAL_NAME
    deadline = time.monotonic() + 300
    try:
        while time.monotonic() < deadline and process.poll() is None:
            if journal.exists() and journal.read_bytes().count(b"\n") > 40:
                break
            time.sleep(0.005)
        assert process.poll() is None, "the sweep finished before it could be killed; give it more runs"
        os.kill(process.pid, signal.SIGKILL)
    finally:
        process.wait()
    done = journal.read_bytes().count(b"\n") - 1
    assert 40 <= done < spec.run_count
    assert not (killed / "runs.parquet").exists()
    resumed = subprocess.run(
        _cli("sweep", str(spec_path), "--out", str(killed), "--no-figures"),
        capture_output=True,
        text=True,
        timeout=600,
    )
    assert resumed.returncode == 0, resumed.stderr
    assert f"{done} of {spec.run_count} runs already done" in resumed.stderr
    lines = journal.read_text().splitlines()
    assert len(lines) == spec.run_count + 1  # each run written once: the resumed sweep ran only the rest
    whole = tmp_path / "whole"
    run_sweep(spec, whole, progress=False, figures=False)
    assert read_table(killed / "runs.parquet") == read_table(whole / "runs.parquet")


def test_progress_reports_count_and_eta(tmp_path, capsys):  # noqa: ANN001
    shutil.copy(HERE / "stand.toml", tmp_path / "stand.toml")
    spec_path = tmp_path / "sweep.toml"
    spec_path.write_text(
        SMALL.read_text()
        .replace("samples = 6", "samples = 1")
        .replace(
            'relative = 0.2\n\n[[vary]]\nfield = "plant.load.moving_mass"\nrelative = 0.2', "relative = 0.2"
        )
    )
    assert main(["sweep", str(spec_path), "--out", str(tmp_path / "out"), "--no-figures"]) == 0
    captured = capsys.readouterr()
    assert "ETA" in captured.err and "8/8" in captured.err
    assert "runs/s" in captured.out and "stuck valve" in captured.out


def test_a_restart_discards_the_old_outputs(finished, tmp_path):  # noqa: ANN001
    spec, out, outcome = finished
    folder = tmp_path / "again"
    shutil.copytree(out, folder)
    partial = run_sweep(spec, folder, progress=False, figures=False, restart=True, stop_after=3)
    assert partial.ran == 3 and partial.resumed == 0
    assert not (folder / "runs.parquet").exists() and not (folder / "worst_case.png").exists()
