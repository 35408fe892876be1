"""Issue 16, defects 6-8: a journal famsim did not write is refused on resume (never
counted, never deleted), a sweep whose stands or faults no run could use is refused before
any run, and an unreachable scheduler is refused before anything is written."""

from __future__ import annotations

import json
import shutil
from pathlib import Path

import pytest
from tests.fuzz.contract import assert_contract, files_under, run_cli

from famsim.sweep import load_sweep, resolve_gains
from famsim.sweep.execute import expand
from famsim.sweep.journal import FORMAT, JOURNAL_NAME, LOCK_NAME

HERE = Path(__file__).parent
_DROP = object()
SWEEP = '[sweep]\nname = "tiny"\nexperiment = "stand.toml"\ntrajectory = "move"\nlaws = ["smc"]\n'


@pytest.fixture
def folder(tmp_path: Path) -> Path:
    shutil.copy(HERE / "stand.toml", tmp_path / "stand.toml")
    (tmp_path / "sweep.toml").write_text(SWEEP)
    (tmp_path / "out").mkdir()
    return tmp_path


def _header(folder: Path) -> dict:
    spec = load_sweep(folder / "sweep.toml")
    gains = resolve_gains(spec)
    return {
        "format": FORMAT,
        "digest": spec.digest(),
        "sweep": spec.name,
        "runs": spec.run_count,
        "gains": {k: v.to_dict() for k, v in gains.items()},
    }


def _row(folder: Path, **changes: object) -> dict:
    """A whole row as famsim writes it (every column), with ``changes``."""
    from famsim.experiments.spec import METRIC_UNITS
    from famsim.sweep.execute import RESULT_COLUMNS

    case = expand(load_sweep(folder / "sweep.toml"))[0]
    row = {"run_id": 0, "point": 0, "sample": 0, "law": case.law, "scenario": case.scenario, "seed": 1}
    row.update(dict.fromkeys(RESULT_COLUMNS))
    row.update(dict.fromkeys(METRIC_UNITS))
    row.update(status="success", message="completed", safe=True, in_tolerance=True, rms_error_m=1e-4)
    row.update(changes)
    return {key: value for key, value in row.items() if value is not _DROP}


def _resume(folder: Path, *words: str) -> None:
    before = files_under(folder)
    journal = (
        (folder / "out" / JOURNAL_NAME).read_bytes() if (folder / "out" / JOURNAL_NAME).is_file() else None
    )
    outcome = run_cli(["sweep", "sweep.toml", "--out", "out", "--no-figures"], folder)
    assert outcome.code == 2, (outcome.out, outcome.err)
    assert_contract(outcome, files_under(folder) - before - {Path("out") / LOCK_NAME})
    for word in words:
        assert word in outcome.error_lines[0], outcome.error_lines[0]
    if journal is not None:
        assert (folder / "out" / JOURNAL_NAME).read_bytes() == journal  # neither deleted nor truncated
    assert not (folder / "out" / "runs.parquet").exists()


@pytest.mark.parametrize(
    ("line", "words"),
    [
        ('{"foo":1}', ("line 2", "run_id None")),
        ("[1,2]", ("line 2", "JSON array")),
        ("42", ("line 2", "JSON number")),
        ('{"run_id":"abc"}', ("line 2", "'abc'")),
        ("not json at all", ("line 2", "not a whole JSON line")),
    ],
    ids=["object", "array", "number", "text-id", "garbage"],
)
def test_a_line_famsim_did_not_write_is_refused(folder: Path, line: str, words: tuple[str, ...]) -> None:
    header = json.dumps(_header(folder))
    (folder / "out" / JOURNAL_NAME).write_text(header + "\n" + line + "\n" + json.dumps(_row(folder)) + "\n")
    _resume(folder, *words)


@pytest.mark.parametrize(
    ("changes", "words"),
    [
        ({"run_id": 99}, ("run 99 is not one of this sweep's 1 runs",)),
        ({"law": _DROP}, ("has no law",)),
        ({"law": "qsmc"}, ("not qsmc",)),
        ({"rms_error_m": "big"}, ("rms_error_m is 'big'",)),
        ({"safe": "yes"}, ("safe is 'yes'",)),
        ({"command_within_limit": _DROP}, ("missing columns (command_within_limit)",)),
        ({"bogus": 1.0}, ("other columns (bogus)",)),
    ],
    ids=["unknown-id", "no-law", "other-law", "text-metric", "text-flag", "missing-column", "extra-column"],
)
def test_a_row_that_is_not_a_run_of_this_sweep_is_refused(
    folder: Path, changes: dict, words: tuple[str, ...]
) -> None:
    row = _row(folder, **changes)
    (folder / "out" / JOURNAL_NAME).write_text(json.dumps(_header(folder)) + "\n" + json.dumps(row) + "\n")
    _resume(folder, *words)


def test_a_header_with_an_unknown_gain_is_refused(folder: Path) -> None:
    header = _header(folder)
    header["gains"]["smc"]["zzz"] = 1.0
    (folder / "out" / JOURNAL_NAME).write_text(json.dumps(header) + "\n")
    _resume(folder, "gains famsim cannot read", "zzz")


def test_a_garbage_journal_is_refused_not_deleted(folder: Path) -> None:
    (folder / "out" / JOURNAL_NAME).write_text("garbage\nmore\n")
    _resume(folder, "not a famsim sweep journal")


@pytest.mark.parametrize("name", [JOURNAL_NAME, LOCK_NAME])
def test_a_folder_where_the_journal_goes_is_refused(folder: Path, name: str) -> None:
    (folder / "out" / name).mkdir()
    _resume(folder, f"{name} is a folder")


def test_a_torn_last_line_is_still_dropped_and_run_again(folder: Path) -> None:
    header = json.dumps(_header(folder))
    (folder / "out" / JOURNAL_NAME).write_text(header + "\n" + json.dumps(_row(folder))[:40])
    outcome = run_cli(["sweep", "sweep.toml", "--out", "out", "--no-figures"], folder)
    assert_contract(outcome)
    assert outcome.code == 0
    lines = (folder / "out" / JOURNAL_NAME).read_text().splitlines()
    assert len(lines) == 2 and json.loads(lines[1])["run_id"] == 0
    assert (folder / "out" / "runs.parquet").is_file()


# ---- 7. stands and faults checked before any run ---------------------------------------------------------


def _refused_spec(folder: Path, extra: str, *words: str) -> None:
    (folder / "sweep.toml").write_text(SWEEP + extra)
    shutil.rmtree(folder / "out")
    before = files_under(folder)
    outcome = run_cli(["sweep", "sweep.toml", "--out", "out", "--no-figures"], folder)
    assert outcome.code == 2, (outcome.out, outcome.err)
    assert_contract(outcome, files_under(folder) - before)
    for word in words:
        assert word in outcome.error_lines[0], outcome.error_lines[0]


def test_a_slow_valve_fault_faster_than_the_valve_is_refused_before_any_run(folder: Path) -> None:
    _refused_spec(
        folder,
        '[[scenarios]]\nname = "slow"\nfaults = [{ kind = "slow-valve", start = "0.5 s", duration = "0.3 s", '
        'magnitude = "500 Hz" }]\n',
        "scenario 'slow'",
        "100 Hz",
    )


def test_a_slow_valve_fault_faster_than_a_drawn_valve_is_refused(folder: Path) -> None:
    _refused_spec(
        folder,
        '[[vary]]\nfield = "plant.valve.bandwidth"\nvalues = ["100 Hz", "20 Hz"]\n'
        '[[scenarios]]\nname = "slow"\nfaults = [{ kind = "slow-valve", start = "0.5 s", duration = "0.3 s", '
        'magnitude = "50 Hz" }]\n',
        "vary[0]",
        "20 Hz",
    )


def test_a_wall_no_tube_can_have_is_refused_before_any_run(folder: Path) -> None:
    text = (folder / "stand.toml").read_text().replace('plant = "pam-23mm-linear"', 'plant = "pam-23mm-full"')
    (folder / "stand.toml").write_text(text)
    _refused_spec(
        folder,
        '[[vary]]\nfield = "plant.tube.wall_thickness"\nvalues = ["1 mm", "20 mm"]\n',
        "wall_thickness",
    )


def test_a_value_over_a_fields_maximum_is_refused(folder: Path) -> None:
    text = (folder / "stand.toml").read_text().replace('plant = "pam-23mm-linear"', 'plant = "pam-23mm-full"')
    (folder / "stand.toml").write_text(text)
    _refused_spec(
        folder, '[[vary]]\nfield = "plant.valve.discharge_coefficient"\nvalues = [0.8, 1.5]\n', "at most 1"
    )


# ---- 8. an unreachable scheduler ---------------------------------------------------------------------


def test_an_unreachable_scheduler_is_refused_before_anything_is_written(folder: Path) -> None:
    shutil.rmtree(folder / "out")
    before = files_under(folder)
    outcome = run_cli(["sweep", "sweep.toml", "--out", "out", "--scheduler", "tcp://127.0.0.1:9"], folder)
    assert outcome.code == 2
    assert_contract(outcome, files_under(folder) - before)
    assert "cannot reach the Dask scheduler" in outcome.error_lines[0]
