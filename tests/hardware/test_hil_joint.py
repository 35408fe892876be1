"""The antagonistic joint over the wire: ``famsim stand run JOINT`` against ``famsim stand serve JOINT``.

As tests/hardware/test_hil.py for the slider: the simulators are subprocesses started
together (module fixture), each run is a few seconds of real time, nothing asserts timing.
The comparison with ``famsim run`` runs against a ``--lockstep`` joint stand, so that a late
loop cannot move its samples; the limit breach against a clocked one. The vent is checked
in-process with a bare socket, channel by channel.
"""

from __future__ import annotations

import contextlib
import io
import json
import re
import socket
import threading
from pathlib import Path

import numpy as np
import pyarrow.parquet as pq
import pytest
from standkit import PATIENT, next_measurement, served_in_a_thread, start_servers, stop_servers

from famsim.cli import main
from famsim.experiments.joint import joint_experiment_folder, load_joint_experiment, run_one
from famsim.hardware import protocol as wire
from famsim.hardware.serve import JointSetup, ServeSettings, StandSimulator
from famsim.rigs import joint_loop
from famsim.rigs.antagonist import resting_state


def joint_experiment(folder: Path, safety: str = "", name: str = "joint.toml") -> Path:
    """joint-pam (its rig, sensors, estimator, both laws with their gains) with an optional
    ``[safety]`` table; its first trajectory is the 2 s move from -30 to +30 deg."""
    text = (joint_experiment_folder() / "joint-pam.toml").read_text(encoding="utf-8")
    head, rest = text.split("[[trajectories]]", 1)
    path = folder / name
    path.write_text(head + (safety + "\n" if safety else "") + "[[trajectories]]" + rest)
    return path


@pytest.fixture(scope="module")
def experiment(tmp_path_factory: pytest.TempPathFactory) -> Path:
    return joint_experiment(tmp_path_factory.mktemp("joint"))


@pytest.fixture(scope="module")
def servers(experiment: Path):
    # lockstep, patient on both sides (standkit.PATIENT): the comparison is of commands, and a
    # stall of this VM (up to 90 ms measured) must not vent the stand or trip the watchdog
    started = start_servers(
        experiment,
        {"track": ["--lockstep", "--command-timeout", "2 s"], "limit": ["--command-timeout", "2 s"]},
    )
    yield started
    stop_servers(started)


def stand_run(experiment: Path, device: str, out: Path, *options: str) -> int:
    return main(["stand", "run", str(experiment), "--device", device, "--out", str(out), *options])


def read_log(path: Path) -> dict[str, np.ndarray]:
    return {
        name: column.to_numpy()
        for name, column in zip(pq.read_table(path).column_names, pq.read_table(path).columns)
    }


def test_a_joint_law_through_the_wire_commands_as_famsim_run_does(servers, experiment, tmp_path):
    """Through the wire to a lockstep joint stand, the joint SMC (the file's first law, its
    gains, the first co-contraction) sends at every sample the commands famsim run's
    simulation of the same file and seed holds, and the stand's encoder reads the angle
    the simulation's sensors read."""
    out = tmp_path / "run"
    patient = joint_experiment(tmp_path, PATIENT, name="patient.toml")
    err = io.StringIO()
    with contextlib.redirect_stderr(err), contextlib.redirect_stdout(io.StringIO()):
        code = stand_run(patient, servers["track"].device, out)
    assert code == 0, err.getvalue()
    summary = servers["track"].summary()
    assert summary["ended_by"] == "the host stopped the run" and summary["lockstep"]
    spec = load_joint_experiment(experiment)
    law, trajectory, total = spec.laws[0], spec.trajectories[0], spec.pressure_sums[0]
    simulated = run_one(spec, law, trajectory, total)
    assert simulated.status == "success"
    record = simulated.result.record
    log = read_log(out / "log.parquet")
    assert log["time [s]"].shape == (record.shape[0],) == (2001,)
    # each sample's held commands answer the sample before, as the simulation's one-sample delay
    np.testing.assert_allclose(
        log["flexor command [V]"], record[:, joint_loop.FLEXOR_COMMAND], rtol=0, atol=1e-12
    )
    np.testing.assert_allclose(
        log["extensor command [V]"], record[:, joint_loop.EXTENSOR_COMMAND], rtol=0, atol=1e-12
    )
    np.testing.assert_array_equal(log["angle [rad]"], record[:, joint_loop.MEASURED_ANGLE])
    np.testing.assert_allclose(
        log["flexor force [N]"], record[:, joint_loop.FLEXOR_TENSION], rtol=1e-12, atol=1e-9
    )
    np.testing.assert_allclose(
        log["extensor force [N]"], record[:, joint_loop.EXTENSOR_TENSION], rtol=1e-12, atol=1e-9
    )
    # it moved: 60 deg of travel, both valves working
    assert np.ptp(log["angle [rad]"]) > np.radians(55)
    assert np.ptp(log["flexor command [V]"]) > 1.0 and np.ptp(log["extensor command [V]"]) > 1.0
    # the pressures read are the true ones plus the file's 1 kPa noise
    assert np.max(np.abs(log["flexor pressure [kPa]"] * 1e3 - record[:, joint_loop.FLEXOR_PRESSURE])) < 6e3
    document = json.loads((out / "results.json").read_text())
    (entry,) = document["runs"]
    reference = simulated.to_dict(spec.name)
    assert entry.keys() == reference.keys()
    assert entry["metrics"].keys() == reference["metrics"].keys()
    assert entry["command_activity"].keys() == reference["command_activity"].keys()
    assert entry["status"] == "success" and entry["pressure_sum_pa"] == total
    comparison = json.loads((out / "comparison.json").read_text())
    assert comparison["simulated_rms_error_rad"] == pytest.approx(
        simulated.metrics["rms_error_rad"], rel=1e-12
    )
    # what remains is the encoder's count: the stand scores the measured angle, famsim run the true one
    assert abs(comparison["relative_difference"]) <= 0.01, comparison
    timing = json.loads((out / "timing.json").read_text())
    assert timing["stand_samples_received"] == 2001 and "period_p99_s" in timing
    csv = np.genfromtxt(out / "log.csv", delimiter=",", names=True)
    assert csv.shape == (2001,)
    np.testing.assert_allclose(csv["angle_rad"], log["angle [rad]"], rtol=1e-11, atol=1e-15)
    assert (out / "overlay.png").stat().st_size > 0 and "RMS error" in (out / "report.md").read_text()


def test_a_joint_angle_limit_breach_stops_the_run_with_its_reason(servers, tmp_path):
    limited = joint_experiment(tmp_path, PATIENT + 'angle_max = "-20 deg"\n', name="limited.toml")
    out = tmp_path / "run"
    code = stand_run(limited, servers["limit"].device, out)
    assert code == 1
    (entry,) = json.loads((out / "results.json").read_text())["runs"]
    assert entry["status"] == "stopped"
    assert re.fullmatch(
        r"limit: angle -19\.\d+ deg \(-0\.34\d+ rad\) outside \[-44, -20\] deg "
        r"\(safety\.angle_min/angle_max\)",
        entry["message"],
    ), entry["message"]
    log = read_log(out / "log.parquet")
    angle = log["angle [rad]"]
    breach = int(np.argmax(angle > np.radians(-20)))
    assert angle[breach] > np.radians(-20) and breach >= angle.shape[0] - 3
    assert np.all(angle[:breach] <= np.radians(-20))
    summary = servers["limit"].summary()
    assert summary["vented"] and summary["vent_reason"] == "the host sent the vent command"


def _next(host: socket.socket) -> wire.MeasurementPacket:
    packet = next_measurement(host)
    assert packet is not None, "no measurement"
    return packet


def test_the_vent_reaches_both_muscles_of_a_joint_stand(experiment):
    """Filling both muscles at +3 V, then the vent flag: from the next sample both channels
    hold their full exhaust command and both chambers lose pressure."""
    spec = load_joint_experiment(experiment)
    p = spec.rig.parameters()
    rest = resting_state(p, 0.0, spec.pressure_sums[0])
    settings = ServeSettings(
        joint=JointSetup(p, spec.sensors, tuple(rest)),
        sample_period=spec.sample_period,
        dt=spec.integrator_step,
        duration=2.0,
        command_timeout=0.5,
        idle_timeout=30.0,
        realtime=False,
        lockstep=True,
    )
    with served_in_a_thread(settings) as (host, thread, summary):
        host.send(wire.CommandPacket(0, 0, 0, 2, 0, (0.0, 0.0)).pack())
        packet = _next(host)
        assert packet.muscles == 2 and packet.sequence == 0
        sequence = 0
        for _ in range(40):  # fill both chambers
            sequence += 1
            host.send(
                wire.CommandPacket(sequence, packet.sequence, wire.FLAG_ENABLE, 2, 0, (3.0, 3.0)).pack()
            )
            packet = _next(host)
        assert packet.held == (3.0, 3.0)
        filled = packet.pressure
        assert filled[0] > rest[2] + 5e3 and filled[1] > rest[3] + 5e3
        sequence += 1
        host.send(wire.CommandPacket(sequence, packet.sequence, wire.FLAG_VENT, 2, 0, (0.0, 0.0)).pack())
        vented = [_next(host) for _ in range(60)]  # vented, the stand keeps its clock
        sequence += 1
        host.send(
            wire.CommandPacket(
                sequence, vented[-1].sequence, wire.FLAG_STOP | wire.FLAG_VENT, 2, 0, (0.0, 0.0)
            ).pack()
        )
        thread.join(timeout=10.0)
        assert not thread.is_alive()
    limits = (p.flexor.valve.max_command, p.extensor.valve.max_command)
    assert all(m.held == (-limits[0], -limits[1]) for m in vented)
    assert all(m.status & wire.STATUS_VENTED and not m.status & wire.STATUS_ENABLED for m in vented)
    # both chambers empty towards the atmosphere (beyond the pressure noise)
    assert vented[-1].pressure[0] < filled[0] - 20e3 and vented[-1].pressure[1] < filled[1] - 20e3
    assert summary["vent_reason"] == "the host sent the vent command"
    assert len(summary["pressure_at_vent_pa"]) == 2 and summary["ended_by"] == "the host stopped the run"


def test_a_joint_host_refuses_a_slider_stand_in_one_line(tmp_path):
    """A joint experiment's host meeting a slider's stand (one muscle on the wire) stops at
    the first measurement with a DeviceError naming both, before any command is sent."""
    from standkit import short_experiment

    from famsim.experiments.spec import load_experiment
    from famsim.hardware.stand import DeviceError, HardwareStand

    spec = load_experiment(short_experiment(tmp_path))
    settings = ServeSettings(
        spec.plant,
        spec.sensors,
        sample_period=spec.sample_period,
        dt=spec.integrator_step,
        duration=1.0,
        command_timeout=0.2,
        idle_timeout=10.0,
        realtime=False,
    )
    simulator = StandSimulator(settings)
    summary: dict = {}
    thread = threading.Thread(target=lambda: summary.update(simulator.serve()), daemon=True)
    thread.start()
    stand = HardwareStand(f"udp://127.0.0.1:{simulator.port}", 1e-3, answer_timeout=5.0, muscles=2)
    try:
        with pytest.raises(DeviceError, match=r"is a slider \(one muscle\); this experiment drives a joint"):
            stand.reset()
        thread.join(timeout=10.0)
    finally:
        simulator.close()
    assert summary["ended_by"] == "the host stopped the run" and summary["commands_received"] >= 1
