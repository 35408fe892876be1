"""What the real-time loop asks of the system, and that it gives it all back."""

from __future__ import annotations

import gc
import os
import sys

import numpy as np

from famsim.hardware.realtime import CPU_DMA_LATENCY, release_realtime, request_realtime, timing_summary


def _latency_bound_us() -> int | None:
    """The kernel's present PM QoS wake-up bound [us], or None where it cannot be read."""
    try:
        descriptor = os.open(CPU_DMA_LATENCY, os.O_RDONLY)
    except OSError:
        return None
    try:
        return int.from_bytes(os.read(descriptor, 4), sys.byteorder)
    finally:
        os.close(descriptor)


def test_a_run_holds_the_idle_states_and_the_collector_and_gives_them_back():
    before = _latency_bound_us()
    affinity = os.sched_getaffinity(0)
    assert gc.isenabled()
    scheduling = request_realtime(True)
    try:
        assert scheduling.collector_paused and not gc.isenabled()
        if scheduling.shallow_idle:
            assert _latency_bound_us() == 0
        else:  # refused: the notes say so, naming the file
            assert any(CPU_DMA_LATENCY in note for note in scheduling.notes), scheduling.notes
    finally:
        release_realtime(scheduling)
    assert gc.isenabled() and gc.get_freeze_count() == 0
    assert _latency_bound_us() == before
    assert os.sched_getaffinity(0) == affinity
    assert os.sched_getscheduler(0) == os.SCHED_OTHER


def test_without_real_time_nothing_is_asked():
    scheduling = request_realtime(False)
    assert not (scheduling.shallow_idle or scheduling.collector_paused or scheduling.realtime_priority)
    assert gc.isenabled()
    release_realtime(scheduling)
    assert gc.isenabled()


def test_timing_tells_the_loops_own_late_commands_from_those_that_waited_for_the_stand():
    """Four samples of 1 ms, times in us after each deadline (wake, measurement in hand, sent):
    on time; woke 0.6 ms late (the loop's fault); waited 0.7 ms for the measurement (the
    stand's); woke 0.2 ms late and computed 0.2 ms (late, but under half a period)."""
    period_ns = 1_000_000
    deadline = np.arange(4, dtype=np.int64) * period_ns
    after = np.array([(10, 10, 40), (600, 600, 630), (10, 710, 740), (200, 200, 400)], dtype=np.int64) * 1000
    timing = timing_summary(
        deadline + after[:, 0],
        deadline,
        deadline + after[:, 1],
        deadline + after[:, 2],
        1e-3,
        request_realtime(False),
    )
    assert timing["missed_deadlines"] == 2
    assert timing["missed_deadlines_by_the_loop"] == 1
    assert timing["missed_deadlines_waiting_for_the_stand"] == 1
    assert timing["wakeup_latency_p50_s"] == np.percentile([10e-6, 600e-6, 10e-6, 200e-6], 50)
