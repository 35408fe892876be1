"""The simulator's lockstep mode, driven by a bare socket on 127.0.0.1: it takes a sample
only once the one before has been answered, and vents when its host falls silent."""

from __future__ import annotations

import select
import socket
import threading

import standkit

from famsim.experiments.spec import load_experiment
from famsim.hardware import protocol as wire
from famsim.hardware.serve import ServeSettings, StandSimulator

experiment = standkit.experiment  # the short experiment file, a fixture (standkit.py says why)


def _next_measurement(host: socket.socket, timeout: float) -> wire.MeasurementPacket | None:
    readable, _, _ = select.select([host], [], [], timeout)
    return wire.unpack_measurement(host.recv(2048)) if readable else None


def test_a_lockstep_stand_waits_for_each_answer_and_vents_when_none_comes(experiment):
    spec = load_experiment(experiment)
    settings = ServeSettings(
        spec.plant,
        spec.sensors,
        sample_period=spec.sample_period,
        dt=spec.integrator_step,
        duration=1.0,
        command_timeout=0.4,
        idle_timeout=10.0,
        realtime=False,
        lockstep=True,
    )
    simulator = StandSimulator(settings)
    summary: dict = {}
    thread = threading.Thread(target=lambda: summary.update(simulator.serve()), daemon=True)
    thread.start()
    host = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
    try:
        host.bind(("127.0.0.1", 0))
        host.connect(("127.0.0.1", simulator.port))
        host.send(wire.CommandPacket(0, 0, 0, 1, 0, (0.0, 0.0)).pack())
        first = _next_measurement(host, 5.0)
        assert first is not None and first.sequence == 0
        # 0.1 s without an answer (100 sample periods): a clocked stand would have sent 100
        # measurements; a lockstep one sends none
        assert _next_measurement(host, 0.1) is None
        host.send(wire.CommandPacket(1, 0, wire.FLAG_ENABLE, 1, 0, (2.5, 0.0)).pack())
        second = _next_measurement(host, 5.0)
        assert second is not None and second.sequence == 1
        assert second.held[0] == 2.5 and second.command_sequence == 1
        # then silence: after command_timeout the stand vents, on its own, with the reason
        thread.join(timeout=10.0)
        assert not thread.is_alive()
    finally:
        host.close()
        simulator.close()
    assert summary["vented"] and summary["vent_reason"] == "no command answering sample 1 for 0.4 s"
    assert summary["vent_time_s"] == 2 * settings.sample_period
