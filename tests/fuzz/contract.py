"""The command line's contract, checked in-process: ``famsim.cli.main(argv)`` either succeeds,
or refuses with exit status 2 and exactly one ``famsim: error:`` line on standard error; it
never prints a traceback or an internal error, and a refusal writes nothing."""

from __future__ import annotations

import contextlib
import io
import os
from dataclasses import dataclass
from pathlib import Path

from famsim.cli import COMPILING_NOTICE, main


@dataclass
class Outcome:
    code: int
    out: str
    err: str
    exception: BaseException | None = None

    @property
    def error_lines(self) -> list[str]:
        return [line for line in self.err.splitlines() if line.startswith("famsim: error:")]


def run_cli(argv: list[str], cwd: Path | None = None) -> Outcome:
    """``famsim ARGV`` in-process (in ``cwd``), its status, output and any exception it let out."""
    out, err = io.StringIO(), io.StringIO()
    before = Path.cwd()
    exception = None
    code = -1
    try:
        if cwd is not None:
            os.chdir(cwd)
        with contextlib.redirect_stdout(out), contextlib.redirect_stderr(err):
            try:
                code = main(argv)
            except SystemExit as exit_:  # --help, --version
                code = exit_.code if isinstance(exit_.code, int) else 0
            except BaseException as error:  # noqa: BLE001 - what the contract forbids, reported below
                exception = error
    finally:
        os.chdir(before)
    text = "".join(
        line for line in err.getvalue().splitlines(keepends=True) if line.rstrip() != COMPILING_NOTICE
    )
    log = os.environ.get("FAMSIM_FUZZ_LOG")
    if log:  # the big local fuzz keeps a line per input: its status and first error line
        first = next((line for line in text.splitlines() if "error" in line), "")
        with open(log, "a", encoding="utf-8") as stream:
            stream.write(
                f"{code}\t{type(exception).__name__ if exception else ''}\t{' '.join(argv)[:100]!r}\t{first[:300]!r}\n"
            )
    return Outcome(code, out.getvalue(), text, exception)


def files_under(folder: Path) -> set[Path]:
    return {path.relative_to(folder) for path in folder.rglob("*")}


def assert_contract(outcome: Outcome, written: set[Path] | None = None) -> None:
    """Success (0, or 1 for a run that failed numerically), or exit 2 with one error line and
    (``written``: what appeared in the work folder) nothing written."""
    assert outcome.exception is None, f"main raised {outcome.exception!r}"
    assert "Traceback" not in outcome.err, outcome.err
    assert "internal error" not in outcome.err, outcome.err
    if outcome.code == 2:
        assert len(outcome.error_lines) == 1, outcome.err
        if written is not None:
            assert not written, f"a refusal wrote {sorted(map(str, written))}"
    else:
        assert outcome.code in (0, 1), (outcome.code, outcome.err)
        assert not outcome.error_lines, outcome.err
