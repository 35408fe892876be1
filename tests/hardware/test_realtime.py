"""What the real-time loop asks of the system, and that it gives it all back."""

from __future__ import annotations

import gc
import os
import sys

import numpy as np
import pytest

from famsim.hardware.realtime import (
    CPU_DMA_LATENCY,
    lower_this_thread,
    missed_episodes,
    release_realtime,
    request_realtime,
    thread_usage,
    timing_summary,
)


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


def _locked_kib() -> int | None:
    """The process's locked memory [KiB] (VmLck), or None where /proc cannot say."""
    try:
        for line in open("/proc/self/status", encoding="ascii"):
            if line.startswith("VmLck:"):
                return int(line.split()[1])
    except OSError:
        pass
    return None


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
        locked = _locked_kib()
        if scheduling.memory_locked:
            assert locked is None or locked > 0
        else:
            assert any("mlockall" in note for note in scheduling.notes), scheduling.notes
    finally:
        release_realtime(scheduling)
    assert gc.isenabled() and gc.get_freeze_count() == 0
    assert _locked_kib() in (None, 0)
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
    assert timing["missed_deadline_episodes"] == 1 and timing["longest_missed_run"] == 2  # samples 1 and 2


def test_missed_deadlines_are_counted_as_runs_of_consecutive_late_samples():
    late = np.array([0, 1, 1, 1, 0, 0, 1, 0, 1, 1], dtype=bool)
    assert missed_episodes(late) == {"missed_deadline_episodes": 3, "longest_missed_run": 3}
    assert missed_episodes(np.ones(5, dtype=bool)) == {"missed_deadline_episodes": 1, "longest_missed_run": 5}
    assert missed_episodes(np.zeros(5, dtype=bool))["missed_deadline_episodes"] == 0


def test_a_helper_thread_of_a_fifo_loop_runs_one_notch_below_it():
    """The log's thread inherits the loop's SCHED_FIFO priority and lowers itself below it;
    a thread of a normal process is left alone. Skipped where SCHED_FIFO is refused."""
    import threading

    seen: dict = {}

    def helper() -> None:
        seen["lowered"] = lower_this_thread()
        seen["policy"] = os.sched_getscheduler(0)
        seen["priority"] = os.sched_getparam(0).sched_priority

    thread = threading.Thread(target=helper)
    thread.start()
    thread.join()
    assert seen == {"lowered": False, "policy": os.SCHED_OTHER, "priority": 0}
    scheduling = request_realtime(True)
    try:
        if not scheduling.realtime_priority:
            pytest.skip("SCHED_FIFO refused here")
        thread = threading.Thread(target=helper)
        thread.start()
        thread.join()
        assert seen["lowered"] and seen["policy"] == os.SCHED_FIFO
        assert 0 < seen["priority"] < os.sched_getparam(0).sched_priority
    finally:
        release_realtime(scheduling)


def test_the_loops_thread_usage_counts_its_page_faults():
    import mmap

    with mmap.mmap(-1, 4 << 20) as fresh:  # anonymous memory never touched: a fault per page
        before = thread_usage()
        for offset in range(0, 4 << 20, mmap.PAGESIZE):
            fresh[offset] = 1
        after = thread_usage()
    assert after[0] - before[0] >= 2  # even as 2 MiB huge pages
