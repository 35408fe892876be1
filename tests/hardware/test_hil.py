"""Hardware in the loop on loopback: ``famsim stand run`` against ``famsim stand serve``.

Each simulator is a subprocess started with the others (module fixture); each run is a few
seconds of real time. Nothing here asserts timing: a loaded machine makes a run late, and
what is asserted holds for a late run too (the watchdog's test waits 250 samples, past any
stall of this VM, for a silence longer still). The comparisons with
``famsim run`` (tracking, fitting the log back) run against a ``--lockstep`` stand, whose
samples wait for the host's answers, so that a late loop cannot move them.
"""

from __future__ import annotations

import contextlib
import dataclasses
import io
import json
import re
import signal
import subprocess
import time
from pathlib import Path

import numpy as np
import pytest
import standkit
from standkit import PATIENT, famsim_command, short_experiment, start_servers, stop_servers

from famsim.cli import main
from famsim.data import read_dynamic
from famsim.experiments.run import outcome_of
from famsim.experiments.spec import load_experiment

experiment = (
    standkit.experiment
)  # the short experiment file, a fixture (standkit.py says why not conftest.py)

TIMING_KEYS = (
    "samples",
    "period_p50_s",
    "period_p99_s",
    "period_max_s",
    "wakeup_latency_p99_s",
    "compute_p99_s",
    "missed_deadlines",
    "realtime_priority",
)


@pytest.fixture(scope="module")
def servers(experiment: Path):
    started = start_servers(
        experiment,
        {
            # lockstep: its samples wait for the host, so no stall of the machine (this VM's
            # reach 90 ms) may vent it or trip the host's watchdog: the test is of commands
            "track": ["--lockstep", "--command-timeout", "2 s"],
            # a silence longer than the host's watchdog (250 samples, WATCHFUL), which is longer
            # than any stall of this VM, and a stand patient past both: only the silence trips it
            "watchdog": [
                *["--loss", "0.05", "--silence", "1 s,600 ms", "--wire-seed", "3"],
                *["--command-timeout", "2 s"],
            ],
            "limit": ["--command-timeout", "2 s"],  # the limit, not a stall, must stop it
            # two sessions at once, so off the cores the others are pinned to, with timeouts
            # no stall of a loaded machine reaches (the timeouts are not what they test)
            "killed": ["--no-realtime", "--command-timeout", "0.5 s"],
            "terminated": ["--no-realtime", "--command-timeout", "2 s"],
            "fault": [
                "--command-timeout",
                "2 s",
                "--fault",
                'kind = "encoder-glitch", start = "0.5 s", duration = "0.1 s", magnitude = "60 mm"',
            ],
        },
    )
    yield started
    stop_servers(started)


def stand_run(experiment: Path, device: str, out: Path, *options: str) -> int:
    return main(["stand", "run", str(experiment), "--device", device, "--out", str(out), *options])


@pytest.fixture(scope="module")
def tracked(servers, experiment, tmp_path_factory):
    """PAM case study 1's qSMC, tuned as famsim run tunes it, run through the wire:
    (output folder, exit status, standard error)."""
    folder = tmp_path_factory.mktemp("tracked")
    patient = short_experiment(folder, PATIENT, name="patient.toml")  # the same run, stall-proof
    out = folder / "run"
    err = io.StringIO()
    with contextlib.redirect_stderr(err), contextlib.redirect_stdout(io.StringIO()):
        code = stand_run(patient, servers["track"].device, out, "--gains", "tuned")
    return out, code, err.getvalue()


def test_hil_qsmc_tracks_as_famsim_run_does(tracked, servers, experiment):
    """Through the wire to a lockstep stand, the tuned qSMC acts exactly as in famsim run's
    simulation of the same file and seed: the same command at every sample, the stand's
    encoder reading the simulation's contraction to the count, and so an RMS error within 1%
    (what remains is the encoder's rounding: famsim run scores the true contraction, a stand
    can score only what it measures). On a stand that keeps its own clock the answer depends
    on how many deadlines the machine keeps: benchmarks/bench_realtime.py measures that."""
    out, code, err = tracked
    assert code == 0, err
    summary = servers["track"].summary()
    assert summary["ended_by"] == "the host stopped the run" and summary["lockstep"]
    comparison = json.loads((out / "comparison.json").read_text())
    spec = load_experiment(experiment)
    law = spec.laws[0]
    (entry,) = json.loads((out / "results.json").read_text())
    gains = dataclasses.replace(law.tuning_start, **entry["gain_values"])  # the run's tuned gains
    simulated = outcome_of(spec, law, spec.trajectories[0], gains, "tuned")
    log = read_dynamic(out / "log.parquet")
    assert log.time.shape == simulated.result.time.shape
    # each sample's held command answers the sample before, as the simulation's one-sample delay
    np.testing.assert_allclose(log.command, simulated.result.command, rtol=0, atol=1e-12)
    count = spec.sensors.position_resolution
    assert count > 0
    encoder = np.round(simulated.result.contraction / count) * count
    np.testing.assert_allclose(log.contraction, encoder, rtol=0, atol=1e-15)
    assert comparison["simulated_rms_error_m"] == pytest.approx(simulated.metrics["rms_error_m"], rel=1e-12)
    assert abs(comparison["relative_difference"]) <= 0.01, comparison
    # the run's entry has famsim run's keys and metrics
    reference = simulated.to_dict()
    assert entry.keys() == reference.keys()
    assert entry["metrics"].keys() == reference["metrics"].keys()
    assert entry["status"] == "success"
    # it tracked: the comparison is not of two runs that sat still
    assert entry["metrics"]["rms_error_m"] < 0.1 * 5.4e-3 * 2
    timing = json.loads((out / "timing.json").read_text())
    assert all(key in timing for key in TIMING_KEYS)
    assert timing["samples"] > 2700 and timing["stand_samples_received"] == 2751
    # the log is what famsim fit dynamic reads, the same in both formats
    csv, parquet = read_dynamic(out / "log.csv"), read_dynamic(out / "log.parquet")
    assert csv.time.shape == (2751,)
    np.testing.assert_allclose(csv.contraction, parquet.contraction, rtol=1e-11, atol=1e-15)
    np.testing.assert_allclose(csv.command, parquet.command, rtol=1e-11, atol=1e-15)
    assert np.ptp(csv.command) > 1.0 and np.ptp(csv.contraction) > 5e-3
    assert (out / "overlay.png").stat().st_size > 0 and "RMS error" in (out / "report.md").read_text()


START_PRESET = """[preset]
base = "pam-23mm-full"
name = "fit-start"
[geometry]
dead_volume = "6 cm^3"
[load]
damping = "50 N*s/m"
[friction]
coefficient = "0.6 s/m"
[valve]
max_area = "1.1 mm^2"
bandwidth = "100 Hz"
"""


def test_the_hil_log_fits_back_to_the_simulators_parameters(tracked, experiment, tmp_path, capsys):
    """famsim fit dynamic on the stand's log, from a start off by 20-70%, finds the
    simulated stand's damping, friction, valve area and dead volume within its intervals."""
    out, code, _ = tracked
    assert code == 0
    start = tmp_path / "start.toml"
    start.write_text(START_PRESET)
    fitted = tmp_path / "fitted.toml"
    assert (
        main(["fit", "dynamic", str(out / "log.csv"), "--preset", str(start), "--out", str(fitted), "--json"])
        == 0
    )
    estimates = json.loads(capsys.readouterr().out)["estimates"]
    truth = load_experiment(experiment).plant
    for name, value in {
        "damping": truth.load.damping,
        "coefficient": truth.friction.coefficient,
        "max_area": truth.valve.max_area,
        "dead_volume": truth.dead_volume,
    }.items():
        low, high = estimates[name]["interval_95"]
        assert low <= value <= high, (name, value, estimates[name])


WATCHFUL = "[safety]\nwatchdog_samples = 250\n"


def test_packet_loss_and_silence_trip_the_watchdog_and_the_stand_vents(servers, tmp_path):
    """5% of datagrams lost each way does not stop the run (fewer than 250 in a row); the
    600 ms without measurements from 1 s does: the host vents and the stand reports it.

    The watchdog waits 250 samples, not the default 20: a stall of this VM (90 ms measured)
    would trip 20 before the silence, and the test would be of the machine."""
    watchful = short_experiment(tmp_path, WATCHFUL, name="watchful.toml")
    out = tmp_path / "run"
    code = stand_run(watchful, servers["watchdog"].device, out, "--gains", "seed")
    assert code == 1
    (entry,) = json.loads((out / "results.json").read_text())
    assert entry["status"] == "stopped"
    assert entry["message"].startswith("watchdog: no measurement from the stand for 250 samples")
    trace = np.genfromtxt(out / "trace.csv", delimiter=",", names=True)
    fresh = trace["fresh_1"]
    assert np.count_nonzero(fresh[:900] == 0.0) > 10  # measurements were lost before the silence
    summary = servers["watchdog"].summary()
    # the stand's clock reached the silence, and 5% of its ~1,000 measurements before it were lost
    assert summary["samples"] >= 1000
    assert summary["measurements_dropped"] > 10
    assert summary["vented"] and summary["vent_reason"] == "the host sent the vent command"
    assert 1.0 <= summary["vent_time_s"] <= 1.6  # vented within the silence, not before it
    assert summary["ended_by"] == "the host stopped the run"


def test_a_limit_breach_stops_the_run_with_its_reason(servers, tmp_path):
    limited = short_experiment(tmp_path, PATIENT + 'position_max = "9 mm"\n', name="limited.toml")
    out = tmp_path / "run"
    code = stand_run(limited, servers["limit"].device, out, "--gains", "seed")
    assert code == 1
    (entry,) = json.loads((out / "results.json").read_text())
    assert entry["status"] == "stopped"
    assert re.fullmatch(
        r"limit: contraction 9\.\d+ mm outside \[-5\.444, 9\] mm \(safety\.position_min/position_max\)",
        entry["message"],
    ), entry["message"]
    log = read_dynamic(out / "log.csv")
    # the stand's log ends at the breach: every sample before it within the limit
    breach = int(np.argmax(log.contraction > 9e-3))
    assert log.contraction[breach] > 9e-3 and breach >= log.time.shape[0] - 3
    summary = servers["limit"].summary()
    assert summary["vented"] and summary["vent_reason"] == "the host sent the vent command"


def test_a_fault_of_the_simulated_stand_reaches_the_loop_through_the_wire(servers, experiment, tmp_path):
    """An encoder glitch of 60 mm from 0.5 s (famsim.faults, injected by the simulator):
    the loop reads a contraction past the braid's limit and stops on it at that sample."""
    out = tmp_path / "run"
    patient = short_experiment(tmp_path, PATIENT, name="patient.toml")
    assert stand_run(patient, servers["fault"].device, out, "--gains", "seed") == 1
    (entry,) = json.loads((out / "results.json").read_text())
    assert entry["message"].startswith("limit: contraction 6")  # 60 mm + where it is
    log = read_dynamic(out / "log.csv")
    glitched = log.contraction > 0.06
    first = int(np.argmax(glitched))
    assert log.time[first] == pytest.approx(0.5) and glitched[first:].all()  # stopped on the glitch
    assert servers["fault"].summary()["vent_reason"] == "the host sent the vent command"


def _host(experiment: Path, device: str, out: Path) -> subprocess.Popen:
    return subprocess.Popen(
        famsim_command(
            "stand",
            "run",
            str(experiment),
            "--device",
            device,
            "--out",
            str(out),
            "--gains",
            "seed",
            "--no-figures",
            "--no-realtime",
        ),
        stdout=subprocess.PIPE,
        stderr=subprocess.PIPE,
        text=True,
    )


def _when_logged(host: subprocess.Popen, log: Path, rows: int) -> None:
    give_up = time.monotonic() + 90
    while time.monotonic() < give_up and host.poll() is None:
        if log.exists() and log.read_text().count("\n") > rows:
            return
        time.sleep(0.05)
    raise AssertionError(f"the run ended or did not log {rows} rows: {host.communicate()}")


def test_killed_and_terminated_runs_leave_their_log_and_the_stand_vents(servers, experiment, tmp_path):
    """SIGKILL: no chance to vent or write, yet log.csv reads up to the kill and the stand
    vents on its command timeout. SIGTERM: the run vents, stops and writes every file."""
    killed, terminated = tmp_path / "killed", tmp_path / "terminated"
    patient = short_experiment(tmp_path, PATIENT)
    hosts = (
        _host(patient, servers["killed"].device, killed),
        _host(patient, servers["terminated"].device, terminated),
    )  # started together: each takes seconds to import
    _when_logged(hosts[0], killed / "log.csv", 500)
    hosts[0].send_signal(signal.SIGKILL)
    hosts[0].communicate()
    _when_logged(hosts[1], terminated / "log.csv", 500)
    hosts[1].send_signal(signal.SIGTERM)
    _, err = hosts[1].communicate(timeout=60)
    assert hosts[1].returncode == 130, err

    data = read_dynamic(killed / "log.csv")
    assert 500 <= data.time.shape[0] < 2751
    summary = servers["killed"].summary()
    assert summary["vented"] and summary["vent_reason"].startswith("no command for 500 samples")

    (entry,) = json.loads((terminated / "results.json").read_text())
    assert (entry["status"], entry["message"]) == ("interrupted", "interrupted (SIGTERM)")
    logged = read_dynamic(terminated / "log.parquet")
    assert 500 <= logged.time.shape[0] < 2751
    assert (
        logged.time.shape[0] == json.loads((terminated / "timing.json").read_text())["stand_samples_received"]
    )
    summary = servers["terminated"].summary()
    assert summary["vented"] and summary["vent_reason"] == "the host sent the vent command"
