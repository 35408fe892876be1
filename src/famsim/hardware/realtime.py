"""Real-time waiting and scheduling for a sampled loop in Python.

A loop keeps absolute deadlines ``t0 + k T`` (never ``now + T``, which drifts by every
overrun) and waits for each by sleeping to shortly before it, then spinning on the clock:
``time.sleep`` alone wakes 50-100 us late on a stock kernel, spinning alone burns the core.
When the system allows it the loop's thread is pinned to one core and scheduled SCHED_FIFO;
when it does not (an unprivileged process in a container, say) it runs on the normal
scheduler and says so (:class:`Scheduling`).

Two more things a sleeping loop loses time to, both held off for the run when allowed:

- the processor's idle states: between samples a core sleeps, and on a quiet machine (or a
  virtual one, where a halted core is a trip to the hypervisor) waking it again costs tens to
  hundreds of microseconds. Writing 0 to ``/dev/cpu_dma_latency`` and keeping the file open
  asks the kernel's PM QoS to keep every core in its shallowest state, as ``cyclictest`` and
  real-time control stacks do; it is released when the file is closed;
- Python's cyclic garbage collector, whose full collections stop the interpreter for
  milliseconds: it is frozen (:func:`gc.freeze`) and disabled for the run. The loop allocates
  little, and only reference-counted objects;
- page faults: memory the process has mapped but never touched (``np.zeros`` of the loop's
  arrays, a ring buffer's later rows) is only given pages when first written, inside the
  loop; on a virtual machine whose free memory is handed back to the hypervisor each such
  fault is a trip to it. ``mlockall(MCL_CURRENT | MCL_FUTURE)`` makes every page resident
  now and every later allocation resident when made (as ``cyclictest`` and real-time stacks
  do; it needs CAP_IPC_LOCK or a large enough ``ulimit -l``, and costs the process's whole
  mapped size in resident memory, some 0.4 GB for famsim with numba); it is undone after the
  run.
"""

from __future__ import annotations

import ctypes
import gc
import os
import sys
import time
from dataclasses import dataclass

import numpy as np

SPIN_NS = 300_000
"""[ns] how long before a deadline :func:`wait_until` stops sleeping and spins."""
FIFO_PRIORITY = 50
"""SCHED_FIFO priority asked for (1-99; below the kernel's own threads at 99)."""
HELPER_PRIORITY = 1
"""SCHED_FIFO priority of a real-time loop's helper thread (its log): below the loop's, so
that the loop preempts it the moment it wakes, above every normal process, so that none
preempts it while it holds the interpreter's lock the loop is about to need."""
MCL_CURRENT, MCL_FUTURE = 1, 2  # Linux's mlockall flags
CPU_DMA_LATENCY = "/dev/cpu_dma_latency"
"""The PM QoS file through which a process bounds the cores' wake-up latency (Linux)."""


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
    ``realtime_priority`` (SCHED_FIFO granted), ``shallow_idle`` (the cores held out of their
    deep idle states), ``collector_paused`` (the garbage collector off) and ``notes`` saying
    why not."""

    cpu: int | None
    realtime_priority: bool
    notes: list[str]
    previous_cpus: frozenset[int] | None = None
    shallow_idle: bool = False
    collector_paused: bool = False
    latency_file: int | None = None
    memory_locked: bool = False

    def to_dict(self) -> dict:
        return {
            "cpu": self.cpu,
            "realtime_priority": self.realtime_priority,
            "memory_locked": self.memory_locked,
            "shallow_idle": self.shallow_idle,
            "collector_paused": self.collector_paused,
            "notes": self.notes,
        }


def _hold_shallow_idle(notes: list[str]) -> int | None:
    """The open ``/dev/cpu_dma_latency`` holding a 0 us wake-up bound, or None (and a note)."""
    try:
        descriptor = os.open(CPU_DMA_LATENCY, os.O_WRONLY)
    except OSError as error:
        notes.append(
            f"could not hold the cores out of deep idle states ({CPU_DMA_LATENCY}: {error.strerror}); "
            f"a quiet machine may wake late"
        )
        return None
    try:
        os.write(descriptor, (0).to_bytes(4, sys.byteorder))
    except OSError as error:
        os.close(descriptor)
        notes.append(f"could not write {CPU_DMA_LATENCY} ({error.strerror}); a quiet machine may wake late")
        return None
    return descriptor


def _libc() -> ctypes.CDLL | None:
    try:
        return ctypes.CDLL(None, use_errno=True)
    except OSError:
        return None


def lock_memory(notes: list[str]) -> bool:
    """Every page of the process resident and locked, now and for what it maps later (True), or
    a note why not."""
    libc = _libc()
    if libc is None or not hasattr(libc, "mlockall") or not sys.platform.startswith("linux"):
        notes.append("this system cannot lock the process's memory (no mlockall)")
        return False
    if libc.mlockall(MCL_CURRENT | MCL_FUTURE) != 0:
        error = ctypes.get_errno()
        notes.append(
            f"could not lock the process's memory (mlockall: {os.strerror(error)}); pages first touched "
            f"in the loop fault there: grant CAP_IPC_LOCK or raise `ulimit -l`"
        )
        return False
    return True


def unlock_memory() -> None:
    libc = _libc()
    if libc is not None and hasattr(libc, "munlockall"):
        libc.munlockall()


def request_realtime(enabled: bool = True, cpu: int | None = None, lock: bool = True) -> Scheduling:
    """Pin the calling thread to ``cpu`` (default the last one it may run on), ask for
    SCHED_FIFO and (``lock``) lock the process's memory; whatever is refused is recorded in the
    notes (and the caller says so). A caller that locked the memory earlier itself
    (:func:`lock_memory`: making a process resident takes a good part of a second) passes
    ``lock=False`` and sets :attr:`Scheduling.memory_locked`, so that the release undoes it."""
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
    latency_file = _hold_shallow_idle(notes)
    gc.collect()
    gc.freeze()  # what exists now is never scanned again
    gc.disable()
    locked = lock_memory(notes) if lock else False
    return Scheduling(pinned, fifo, notes, previous, latency_file is not None, True, latency_file, locked)


def release_realtime(scheduling: Scheduling) -> None:
    """Back to the normal scheduler and every core the thread had (the files are written
    at normal priority), the idle states and the garbage collector as they were."""
    if scheduling.collector_paused and not gc.isenabled():
        gc.enable()
        gc.unfreeze()
    if scheduling.memory_locked:
        unlock_memory()
    if scheduling.latency_file is not None:
        try:
            os.close(scheduling.latency_file)
        except OSError:
            pass
        scheduling.latency_file = None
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


def lower_this_thread() -> bool:
    """Run the calling thread (a loop's helper) at :data:`HELPER_PRIORITY` when it inherited
    the loop's SCHED_FIFO; True when it did.

    A thread made by a SCHED_FIFO loop inherits its priority, and two threads of equal FIFO
    priority on one core never preempt each other: the loop, waking at its deadline, waited
    for the helper to finish (or block) whatever it was doing, and the helper, waking while
    the loop computed, forced the interpreter's lock from it after the switch interval. One
    priority lower, the helper runs only while the loop sleeps, and the loop takes the lock
    back within the switch interval (:func:`quieter_interpreter`)."""
    if not hasattr(os, "sched_getscheduler") or os.sched_getscheduler(0) != os.SCHED_FIFO:
        return False
    try:
        os.sched_setscheduler(0, os.SCHED_FIFO, os.sched_param(HELPER_PRIORITY))
    except OSError:
        return False
    return True


def thread_usage() -> tuple[int, int, int]:
    """The calling thread's page faults (minor and major) and its voluntary and involuntary
    context switches so far; zeros where the system cannot say (for timing.json)."""
    try:
        import resource

        usage = resource.getrusage(resource.RUSAGE_THREAD)
    except (ImportError, AttributeError, OSError):
        return (0, 0, 0)
    return (usage.ru_minflt + usage.ru_majflt, usage.ru_nvcsw, usage.ru_nivcsw)


def usage_entries(before: tuple[int, int, int], after: tuple[int, int, int]) -> dict:
    """timing.json's entries of what the loop's thread went through between ``before`` and
    ``after`` (:func:`thread_usage`)."""
    return {
        "loop_page_faults": after[0] - before[0],
        "loop_voluntary_switches": after[1] - before[1],
        "loop_involuntary_switches": after[2] - before[2],
    }


def quieter_interpreter() -> float:
    """Make the interpreter hand the GIL back to a waking loop within 0.1 ms (not its 5 ms
    default): the log's drain thread must not hold the loop past its deadline. Returns the
    previous switch interval, for :func:`sys.setswitchinterval`."""
    previous = sys.getswitchinterval()
    sys.setswitchinterval(1e-4)
    return previous


def missed_episodes(late: np.ndarray) -> dict:
    """How the missed deadlines came: ``missed_deadline_episodes``, the runs of consecutive
    late samples, and ``longest_missed_run`` [samples]. One stall of the loop (or of the
    machine under it) of ``n`` periods makes about ``n`` missed deadlines in a row: the count
    of episodes says how often the loop was held up, the count of misses for how long."""
    late = np.asarray(late, dtype=bool)
    if late.size == 0 or not late.any():
        return {"missed_deadline_episodes": 0, "longest_missed_run": 0}
    edges = np.diff(np.concatenate(([0], late.astype(np.int8), [0])))
    starts, ends = np.flatnonzero(edges == 1), np.flatnonzero(edges == -1)
    return {"missed_deadline_episodes": int(starts.size), "longest_missed_run": int((ends - starts).max())}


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
    (the stand could not apply it at its next sample), split into those the loop made late
    itself (its wake-up latency plus its compute over that share) and those it sent late
    because it waited for the stand's measurement."""
    samples = int(wake_ns.shape[0])
    result: dict = {"samples": samples, "sample_period_s": sample_period}
    if samples >= 2:
        periods = np.diff(wake_ns) * 1e-9
        latency = (wake_ns - deadline_ns) * 1e-9
        compute = (sent_ns - ready_ns) * 1e-9
        late = (sent_ns - deadline_ns) * 1e-9 > miss_fraction * sample_period
        # whose fault: the loop's own delay is its wake-up latency plus its compute; the rest of a
        # late command's delay is the wait for a measurement the stand had not sent yet
        own = (wake_ns - deadline_ns + sent_ns - ready_ns) * 1e-9 > miss_fraction * sample_period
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
                "missed_deadlines_by_the_loop": int(np.count_nonzero(late & own)),
                "missed_deadlines_waiting_for_the_stand": int(np.count_nonzero(late & ~own)),
                **missed_episodes(late),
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
        result["missed_deadlines_by_the_loop"] = 0
        result["missed_deadlines_waiting_for_the_stand"] = 0
        result.update(missed_episodes(np.zeros(0, dtype=bool)))
    result["missed_deadline_rule"] = (
        f"the command left more than {miss_fraction:g} of a sample period after its deadline"
    )
    result["realtime_priority"] = scheduling.realtime_priority
    result["pinned_cpu"] = scheduling.cpu
    result["shallow_idle"] = scheduling.shallow_idle
    result["collector_paused"] = scheduling.collector_paused
    result["memory_locked"] = scheduling.memory_locked
    result["scheduling_notes"] = scheduling.notes
    return result
