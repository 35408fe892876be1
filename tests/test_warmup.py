"""``famsim warmup`` (famsim.warmup): a group that fails, or whose process dies, is named and
leaves the other groups compiled; the number of processes follows the cores this process
may use. The groups here are stand-ins (the real ones compile for a minute)."""

from __future__ import annotations

import os

import pytest

from famsim import reproduce, warmup
from famsim.cli import main


def _fine() -> None:
    pass


def _raises() -> None:
    raise RuntimeError("a group's own error")


def _ends_its_process() -> None:
    os._exit(9)


@pytest.fixture
def stand_in_groups(monkeypatch):
    if not hasattr(os, "fork"):
        pytest.skip("the stand-in groups reach forked processes only")
    monkeypatch.setattr(reproduce, "_start_method", lambda: "fork")  # the patched GROUPS reach them
    monkeypatch.setattr("famsim._jit.JIT_ENABLED", True)  # the stand-ins run with FAMSIM_NOJIT too
    groups = {"first": _fine, "raises": _raises, "ends its process": _ends_its_process, "last": _fine}
    monkeypatch.setattr(warmup, "GROUPS", groups)
    return groups


def test_a_failed_group_is_named_and_the_others_are_compiled(stand_in_groups):
    times, failed = warmup.warmup(processes=2)
    assert set(times) == {"first", "last"}
    assert set(failed) == {"raises", "ends its process"}
    assert "RuntimeError" in failed["raises"] and "a group's own error" in failed["raises"]
    assert failed["ends its process"] == warmup.ENDED_ABRUPTLY


def test_the_command_names_each_failed_group_in_one_line_and_exits_1(stand_in_groups, capsys):
    assert main(["warmup", "--processes", "1"]) == 1
    captured = capsys.readouterr()
    assert "compiled 2 of 4 groups" in captured.out
    lines = [line for line in captured.err.splitlines() if line.startswith("famsim: warning:")]
    assert len(lines) == 2
    assert any("'raises'" in line and "a group's own error" in line for line in lines)
    assert any("'ends its process'" in line and "ended abruptly" in line for line in lines)
    assert "Traceback" not in captured.err and "internal error" not in captured.err


def test_one_process_per_core_this_process_may_use(monkeypatch):
    """A container or taskset narrows the cores; os.cpu_count() still counts the machine's."""
    if not hasattr(os, "sched_getaffinity"):
        pytest.skip("no CPU affinity on this system")
    monkeypatch.setattr(os, "sched_getaffinity", lambda pid: {0})
    monkeypatch.setattr(os, "cpu_count", lambda: 64)
    assert warmup.default_processes() == 1


def test_without_processes_the_groups_compile_here(stand_in_groups, monkeypatch):
    """A system that cannot start processes (no /dev/shm, a sandbox) compiles in this
    process (before, the pool's OSError ended the warm-up as a file error)."""
    import concurrent.futures

    def refused(*args, **kwargs):
        raise OSError(38, "Function not implemented")

    monkeypatch.setattr(concurrent.futures, "ProcessPoolExecutor", refused)
    del stand_in_groups["ends its process"]  # it would end this process
    times, failed = warmup.warmup(processes=2)
    assert set(times) == {"first", "last"} and set(failed) == {"raises"}
