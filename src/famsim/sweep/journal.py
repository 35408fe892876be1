"""The sweep's journal: every finished run, written the moment it finishes, so that nothing is
lost when a sweep is stopped and a restarted sweep runs only what is missing.

The journal is one file of JSON lines, ``DIR/journal.jsonl``. Its first line is a header
(the sweep's digest and its resolved gains); every further line is one finished run. A run's
line is written by a single ``write`` to a file opened for appending: a process killed at
any moment has either written the whole line or none of it (a kill cannot interrupt a write
to a regular file half-way), and a line torn by a power cut fails to parse and is dropped
when the journal is opened again. Lines are flushed to disk (``fsync``) at most every
second and when the sweep ends, which bounds what a power cut (not a kill) can take.

One file of lines, rather than a file per run, keeps a sweep of 100,000 runs one file, and
reading it back costs one pass.
"""

from __future__ import annotations

import json
import os
import time
from pathlib import Path
from typing import Any

JOURNAL_NAME = "journal.jsonl"
LOCK_NAME = "journal.lock"
FORMAT = "famsim-sweep-journal/1"
_FSYNC_INTERVAL = 1.0  # [s]


class JournalError(ValueError):
    """The output folder holds a journal this sweep cannot continue."""


class Journal:
    """``Journal.open(folder, digest, header)``; ``append(row)`` per finished run; ``close()``."""

    def __init__(
        self, path: Path, header: dict[str, Any], rows: dict[int, dict[str, Any]], handle: int, lock: int = -1
    ) -> None:
        self.path = path
        self.header = header
        self.rows = rows
        self._handle = handle
        self._lock = lock
        self._last_sync = time.monotonic()

    @classmethod
    def open(cls, folder: Path, digest: str, header: dict[str, Any], restart: bool = False) -> Journal:
        """Open (or create) the journal in ``folder``.

        An existing journal of the same sweep (same ``digest``) is continued, and its header
        kept (it holds the gains the first start resolved); one of another sweep is refused
        unless ``restart``, which discards it.
        """
        path = Path(folder) / JOURNAL_NAME
        lock = _lock(Path(folder))
        try:
            return cls._open(path, digest, header, restart, lock)
        except BaseException:
            os.close(lock)
            raise

    @classmethod
    def _open(cls, path: Path, digest: str, header: dict[str, Any], restart: bool, lock: int) -> Journal:
        folder = path.parent
        rows: dict[int, dict[str, Any]] = {}
        kept_header: dict[str, Any] | None = None
        if path.exists() and restart:
            path.unlink()
        if path.exists():
            kept_header, rows, good_length = _read(path)
            if kept_header is None:
                path.unlink()  # not even a whole header: nothing was run
            elif kept_header.get("digest") != digest:
                raise JournalError(
                    f"{folder} holds runs of another sweep (digest {kept_header.get('digest')}, this one {digest}); "
                    "use another --out folder, or --restart to discard those runs"
                )
            else:
                with open(path, "r+b") as stream:  # drop a torn last line
                    stream.truncate(good_length)
        handle = os.open(path, os.O_WRONLY | os.O_APPEND | os.O_CREAT, 0o666)
        journal = cls(path, kept_header or {"format": FORMAT, "digest": digest, **header}, rows, handle, lock)
        if kept_header is None:
            journal._write(journal.header)
            os.fsync(handle)
        return journal

    @staticmethod
    def header_of(folder: Path, digest: str, restart: bool = False) -> dict[str, Any] | None:
        """The header of the journal in ``folder`` if it is this sweep's (``None`` if there is
        none, or ``restart``); a journal of another sweep is refused, as by :meth:`open`."""
        path = Path(folder) / JOURNAL_NAME
        if restart or not path.exists():
            return None
        header, _, _ = _read(path)
        if header is not None and header.get("digest") != digest:
            raise JournalError(
                f"{folder} holds runs of another sweep (digest {header.get('digest')}, this one {digest}); "
                "use another --out folder, or --restart to discard those runs"
            )
        return header

    def append(self, row: dict[str, Any]) -> None:
        """Record one finished run (``row["run_id"]`` identifies it)."""
        self._write(row)
        self.rows[int(row["run_id"])] = row
        now = time.monotonic()
        if now - self._last_sync >= _FSYNC_INTERVAL:
            os.fsync(self._handle)
            self._last_sync = now

    def _write(self, item: dict[str, Any]) -> None:
        line = (json.dumps(item, allow_nan=True, separators=(",", ":")) + "\n").encode("utf-8")
        written = os.write(self._handle, line)
        if written != len(line):  # a full disk: say so rather than leave a torn line unexplained
            raise OSError(f"{self.path}: wrote {written} of {len(line)} bytes of a run; is the disk full?")

    def close(self) -> None:
        if self._handle >= 0:
            os.fsync(self._handle)
            os.close(self._handle)
            self._handle = -1
        if self._lock >= 0:
            os.close(self._lock)  # closing the descriptor releases the lock
            self._lock = -1

    def __enter__(self) -> Journal:
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()


def _lock(folder: Path) -> int:
    """An exclusive lock on the folder's sweep (``journal.lock``), held while it runs: a
    second sweep started on the same folder is refused rather than running everything twice.
    A killed process's lock goes with it."""
    import fcntl

    handle = os.open(folder / LOCK_NAME, os.O_WRONLY | os.O_CREAT, 0o666)
    try:
        fcntl.flock(handle, fcntl.LOCK_EX | fcntl.LOCK_NB)
    except BlockingIOError:
        os.close(handle)
        raise JournalError(
            f"{folder}: another famsim sweep is running on this folder; wait for it, or use another "
            "--out folder"
        ) from None
    return handle


def _read(path: Path) -> tuple[dict[str, Any] | None, dict[int, dict[str, Any]], int]:
    """``(header, rows by run id, length of the whole lines)``; reading stops at the first
    line that is not whole JSON (only the last can be, after a power cut)."""
    header: dict[str, Any] | None = None
    rows: dict[int, dict[str, Any]] = {}
    good = 0
    with open(path, "rb") as stream:
        for raw in stream:
            if not raw.endswith(b"\n"):
                break
            try:
                item = json.loads(raw)
            except (json.JSONDecodeError, UnicodeDecodeError):
                break
            if header is None:
                if not isinstance(item, dict) or item.get("format") != FORMAT:
                    raise JournalError(f"{path} is not a famsim sweep journal; use another --out folder")
                header = item
            else:
                rows[int(item["run_id"])] = item
            good += len(raw)
    return header, rows, good
