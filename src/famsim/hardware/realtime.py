"""Real-time waiting and scheduling for a sampled loop in Python.

A loop keeps absolute deadlines ``t0 + k T`` (never ``now + T``, which drifts by every
overrun) and waits for each by sleeping to shortly before it, then spinning on the clock:
``time.sleep`` alone wakes 50-100 us late on a stock kernel, spinning alone burns the core.
When the system allows it the loop's thread is pinned to one core and scheduled SCHED_FIFO;
when it does not (an unprivileged process in a container, say) it runs on the normal
scheduler and says so (:class:`Scheduling`).
"""

from __future__ import annotations

import os
import sys
import time
from dataclasses import dataclass

import numpy as np

SPIN_NS = 300_000
"""[ns] how long before a deadline :func:`wait_until` stops sleeping and spins."""
FIFO_PRIORITY = 50
"""SCHED_FIFO priority asked for (1-99; below the kernel's own threads at 99)."""


def wait_until(deadline_ns: int, spin_ns: int = SPIN_NS) -> int:
    """Sleep, then spin, until ``time.monotonic_ns() >= deadline_ns``; the wake-up time [ns]."""
    remaining = deadline_ns - time.monotonic_ns()
    if remaining > spin_ns:
        time.sleep((remaining - spin_ns) * 1e-9)
    now = time.monotonic_ns()
    while now < deadline_ns:
        now = time.monotonic_ns()
    return now


@dataclass
class Scheduling:
    """What the loop got from the system: ``cpu`` it is pinned to (None: not pinned),
    ``realtime_priority`` (SCHED_FIFO granted) and ``notes`` saying why not."""

    cpu: int | None
    realtime_priority: bool
    notes: list[str]
    previous_cpus: frozenset[int] | None = None

    def to_dict(self) -> dict:
        return {"cpu": self.cpu, "realtime_priority": self.realtime_priority, "notes": self.notes}


def request_realtime(enabled: bool = True, cpu: int | None = None) -> Scheduling:
    """Pin the calling thread to ``cpu`` (default the last one it may run on) and ask for
    SCHED_FIFO; whatever is refused is recorded in the notes (and the caller says so)."""
    if not enabled:
        return Scheduling(None, False, ["real-time scheduling not asked for (--no-realtime)"])
    notes: list[str] = []
    pinned: int | None = None
    previous: frozenset[int] | None = None
    if hasattr(os, "sched_setaffinity"):
        allowed = sorted(os.sched_getaffinity(0))
        previous = frozenset(allowed)
        target = allowed[-1] if cpu is None else cpu
        try:
            os.sched_setaffinity(0, {target})
            pinned = target
        except OSError as error:
            notes.append(f"could not pin the loop to cpu {target}: {error.strerror}")
    else:
        notes.append("this system cannot pin a thread to a core")
    fifo = False
    if hasattr(os, "sched_setscheduler"):
        try:
            os.sched_setscheduler(0, os.SCHED_FIFO, os.sched_param(FIFO_PRIORITY))
            fifo = True
        except OSError as error:
            notes.append(
                f"SCHED_FIFO refused ({error.strerror}): the loop runs on the normal scheduler; "
                f"run as root or grant CAP_SYS_NICE (or an rtprio limit) for real-time priority"
            )
    else:
        notes.append("this system has no SCHED_FIFO")
    return Scheduling(pinned, fifo, notes, previous)


def release_realtime(scheduling: Scheduling) -> None:
    """Back to the normal scheduler and every core the thread had (the files are written
    at normal priority)."""
    if scheduling.realtime_priority:
        try:
            os.sched_setscheduler(0, os.SCHED_OTHER, os.sched_param(0))
        except OSError:
            pass
    if scheduling.cpu is not None and scheduling.previous_cpus:
        try:
            os.sched_setaffinity(0, scheduling.previous_cpus)
        except OSError:
            pass


def quieter_interpreter() -> float:
    """Make the interpreter hand the GIL back to a waking loop within 0.1 ms (not its 5 ms
    default): the log's drain thread must not hold the loop past its deadline. Returns the
    previous switch interval, for :func:`sys.setswitchinterval`."""
    previous = sys.getswitchinterval()
    sys.setswitchinterval(1e-4)
    return previous


def timing_summary(
    wake_ns: np.ndarray,
    deadline_ns: np.ndarray,
    ready_ns: np.ndarray,
    sent_ns: np.ndarray,
    sample_period: float,
    scheduling: Scheduling,
    miss_fraction: float = 0.5,
) -> dict:
    """timing.json: period percentiles from successive wake-ups, the wake-up latency (wake
    minus deadline), the compute time (measurement in hand to command sent) and the deadlines missed: the
    samples whose command left later than ``miss_fraction`` of a period after the deadline
    (the stand could not apply it at its next sample)."""
    samples = int(wake_ns.shape[0])
    result: dict = {"samples": samples, "sample_period_s": sample_period}
    if samples >= 2:
        periods = np.diff(wake_ns) * 1e-9
        latency = (wake_ns - deadline_ns) * 1e-9
        compute = (sent_ns - ready_ns) * 1e-9
        late = (sent_ns - deadline_ns) * 1e-9 > miss_fraction * sample_period
        result.update(
            {
                "period_p50_s": float(np.percentile(periods, 50)),
                "period_p99_s": float(np.percentile(periods, 99)),
                "period_max_s": float(periods.max()),
                "period_min_s": float(periods.min()),
                "period_error_p99_s": float(np.percentile(np.abs(periods - sample_period), 99)),
                "wakeup_latency_p50_s": float(np.percentile(latency, 50)),
                "wakeup_latency_p99_s": float(np.percentile(latency, 99)),
                "wakeup_latency_max_s": float(latency.max()),
                "compute_p50_s": float(np.percentile(compute, 50)),
                "compute_p99_s": float(np.percentile(compute, 99)),
                "compute_max_s": float(compute.max()),
                "missed_deadlines": int(np.count_nonzero(late)),
            }
        )
    else:
        result.update(
            {
                key: None
                for key in (
                    "period_p50_s",
                    "period_p99_s",
                    "period_max_s",
                    "wakeup_latency_p99_s",
                    "compute_p99_s",
                )
            }
        )
        result["missed_deadlines"] = 0
    result["missed_deadline_rule"] = (
        f"the command left more than {miss_fraction:g} of a sample period after its deadline"
    )
    result["realtime_priority"] = scheduling.realtime_priority
    result["pinned_cpu"] = scheduling.cpu
    result["scheduling_notes"] = scheduling.notes
    return result
