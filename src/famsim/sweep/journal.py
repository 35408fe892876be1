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
from collections.abc import Callable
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
    def open(
        cls,
        folder: Path,
        digest: str,
        header: dict[str, Any],
        restart: bool = False,
        check_row: RowCheck | None = None,
    ) -> Journal:
        """Open (or create) the journal in ``folder``.

        An existing journal of the same sweep (same ``digest``) is continued, and its header
        kept (it holds the gains the first start resolved); one of another sweep is refused
        unless ``restart``, which discards it. ``check_row(row)`` returns why a recorded row
        is not a run of this sweep (or None); such a row is refused with its line.
        """
        path = Path(folder) / JOURNAL_NAME
        _check_not_folder(path)
        lock = _lock(Path(folder))
        try:
            return cls._open(path, digest, header, restart, lock, check_row)
        except BaseException:
            os.close(lock)
            raise

    @classmethod
    def _open(
        cls,
        path: Path,
        digest: str,
        header: dict[str, Any],
        restart: bool,
        lock: int,
        check_row: RowCheck | None = None,
    ) -> Journal:
        folder = path.parent
        rows: dict[int, dict[str, Any]] = {}
        kept_header: dict[str, Any] | None = None
        if path.exists() and restart:
            path.unlink()
        if path.exists():
            kept_header, rows, good_length = _read(path, check_row, digest)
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
        _check_not_folder(path)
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


def _check_not_folder(path: Path) -> None:
    for item in (path, path.parent / LOCK_NAME):
        if item.is_dir():
            raise JournalError(
                f"{item} is a folder, where famsim keeps its sweep's {item.name}; move it away or use "
                "another --out folder"
            )


def _lock(folder: Path) -> int:
    """An exclusive lock on the folder's sweep (``journal.lock``), held while it runs: a
    second sweep started on the same folder is refused rather than running everything twice.
    A killed process's lock goes with it."""
    import fcntl

    try:
        handle = os.open(folder / LOCK_NAME, os.O_WRONLY | os.O_CREAT, 0o666)
    except OSError as error:
        raise JournalError(
            f"{folder / LOCK_NAME}: cannot be opened ({error.strerror}); use another --out folder"
        ) from None
    try:
        fcntl.flock(handle, fcntl.LOCK_EX | fcntl.LOCK_NB)
    except BlockingIOError:
        os.close(handle)
        raise JournalError(
            f"{folder}: another famsim sweep is running on this folder; wait for it, or use another "
            "--out folder"
        ) from None
    return handle


RowCheck = Callable[[dict[str, Any]], "str | None"]


def _refuse(path: Path, number: int, why: str) -> JournalError:
    return JournalError(
        f"{path}, line {number}: {why}; this is not a journal famsim wrote for this sweep: move the "
        "folder away, or --restart to discard its runs"
    )


def _read(
    path: Path, check_row: RowCheck | None = None, digest: str | None = None
) -> tuple[dict[str, Any] | None, dict[int, dict[str, Any]], int]:
    """``(header, rows by run id, length of the whole lines)``.

    Only the last line may be torn (a power cut while it was written): it is dropped. Any
    other line that is not a run's JSON object, a header that is not famsim's, a run id met
    twice or a row ``check_row`` refuses makes the journal one famsim did not write: refused
    (never deleted), naming the line. An empty file, or one whose only line is a torn header
    (a sweep killed before it ran anything), counts as no journal. When the header's digest
    is not ``digest`` the rows are not read (the journal is another sweep's)."""
    header: dict[str, Any] | None = None
    rows: dict[int, dict[str, Any]] = {}
    good = 0
    try:
        data = path.read_bytes()
    except OSError as error:
        raise JournalError(f"{path}: cannot be read ({error.strerror}); use another --out folder") from None
    lines = data.splitlines(keepends=True)
    for number, raw in enumerate(lines, start=1):
        last = number == len(lines)
        try:
            item = json.loads(raw) if raw.endswith(b"\n") else None
        except (json.JSONDecodeError, UnicodeDecodeError):
            item = None
        if item is None:
            if last:  # torn by a power cut: dropped
                if header is None and not raw.lstrip().startswith(b'{"format"'):
                    raise JournalError(f"{path} is not a famsim sweep journal; use another --out folder")
                break
            if header is None:
                raise JournalError(f"{path} is not a famsim sweep journal; use another --out folder")
            raise _refuse(path, number, "not a whole JSON line")
        if header is None:
            if not isinstance(item, dict) or item.get("format") != FORMAT:
                raise JournalError(f"{path} is not a famsim sweep journal; use another --out folder")
            header = item
            if digest is not None and header.get("digest") != digest:
                return header, rows, good + len(raw)
        else:
            if not isinstance(item, dict):
                raise _refuse(path, number, f"not a run's record (a JSON {_json_kind(item)})")
            run_id = item.get("run_id")
            if isinstance(run_id, bool) or not isinstance(run_id, int) or run_id < 0:
                raise _refuse(path, number, f"run_id {run_id!r} is not a run number")
            if run_id in rows:
                raise _refuse(path, number, f"run {run_id} is recorded twice")
            why = check_row(item) if check_row is not None else None
            if why:
                raise _refuse(path, number, why)
            rows[run_id] = item
        good += len(raw)
    return header, rows, good


def _json_kind(item: Any) -> str:
    return {list: "array", int: "number", float: "number", str: "string", bool: "boolean"}.get(
        type(item), type(item).__name__
    )
