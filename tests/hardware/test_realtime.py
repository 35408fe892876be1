"""What the real-time loop asks of the system, and that it gives it all back."""

from __future__ import annotations

import gc
import os
import sys

from famsim.hardware.realtime import CPU_DMA_LATENCY, release_realtime, request_realtime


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
