"""The simulator's lockstep mode, driven by a bare socket on 127.0.0.1: it takes a sample
only once the one before has been answered, and vents when its host falls silent."""

from __future__ import annotations

import standkit
from standkit import next_measurement, served_in_a_thread

from famsim.experiments.spec import load_experiment
from famsim.hardware import protocol as wire
from famsim.hardware.serve import ServeSettings

experiment = standkit.experiment  # the short experiment file, a fixture (standkit.py says why)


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
    with served_in_a_thread(settings) as (host, thread, summary):
        host.send(wire.CommandPacket(0, 0, 0, 1, 0, (0.0, 0.0)).pack())
        first = next_measurement(host, 5.0)
        assert first is not None and first.sequence == 0
        # 0.1 s without an answer (100 sample periods): a clocked stand would have sent 100
        # measurements; a lockstep one sends none
        assert next_measurement(host, 0.1) is None
        host.send(wire.CommandPacket(1, 0, wire.FLAG_ENABLE, 1, 0, (2.5, 0.0)).pack())
        second = next_measurement(host, 5.0)
        assert second is not None and second.sequence == 1
        assert second.held[0] == 2.5 and second.command_sequence == 1
        # then silence: after command_timeout the stand vents, on its own, with the reason
        thread.join(timeout=10.0)
        assert not thread.is_alive()
    assert summary["vented"] and summary["vent_reason"] == "no command answering sample 1 for 0.4 s"
    assert summary["vent_time_s"] == 2 * settings.sample_period
